# Beyond one machine: Postgres, Redis, the API and N workers (docker compose up --scale worker=N).
# The same code as the embedded `gaitplan serve`; only DATABASE_URL and REDIS_URL differ.
# No secret has a default here: set POSTGRES_PASSWORD and GAITPLAN_REPORT_LINK_SECRET (e.g. in .env)
# or compose refuses to start.
x-gaitplan: &gaitplan
  build: .
  image: gaitplan:latest
  environment:
    DATABASE_URL: postgresql+psycopg://gaitplan:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/gaitplan
    REDIS_URL: redis://redis:6379/0
    GAITPLAN_REPORT_LINK_SECRET: ${GAITPLAN_REPORT_LINK_SECRET:?set GAITPLAN_REPORT_LINK_SECRET}
    GAITPLAN_MAX_JOB_S: "3600"
    GAITPLAN_TRUSTED_PROXIES: ${GAITPLAN_TRUSTED_PROXIES:-}
  volumes:
    - solver-cache:/cache
  depends_on:
    postgres: {condition: service_healthy}
    redis: {condition: service_healthy}

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: gaitplan
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: gaitplan
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U gaitplan"]
      interval: 5s
      retries: 10

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10

  api:
    <<: *gaitplan
    # No access log (a report link's token is in its query string); X-Forwarded-For believed only
    # from GAITPLAN_TRUSTED_PROXIES (the TLS proxy); the port on this host's loopback, for that proxy.
    command: ["sh", "-c", "gaitplan migrate && uvicorn --factory service.app:create_app --host 0.0.0.0 --port 8000
              --no-access-log --forwarded-allow-ips \"$${GAITPLAN_TRUSTED_PROXIES:-}\""]
    ports: ["127.0.0.1:8000:8000"]
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health')"]
      interval: 10s
      retries: 10

  worker:
    <<: *gaitplan
    # One solve per process: CasADi/IPOPT with MUMPS are not thread-safe.
    command: ["celery", "-A", "worker.celery_app", "worker", "--pool=prefork", "--concurrency=1", "-Q", "gaitplan",
              "--loglevel=INFO"]
    deploy: {replicas: 2}
    healthcheck:
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping -d celery@$$HOSTNAME -t 10"]
      interval: 30s
      retries: 5

volumes:
  pgdata:
  solver-cache:
