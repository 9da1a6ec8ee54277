# One image for the API and the workers (the same code as `gaitplan serve`, other URLs).
FROM python:3.11-slim
# gcc: the gait OCP's dynamics are compiled to C once per model structure (cached in /cache).
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY solver solver
COPY service service
COPY worker worker
COPY migrations migrations
COPY examples examples
# Editable, so that the package is this directory: `gaitplan migrate` finds migrations/ beside service/.
RUN pip install --no-cache-dir -e .
ENV GAITPLAN_CACHE_DIR=/cache PYTHONUNBUFFERED=1
EXPOSE 8000
