"""HTTP service (FastAPI): arrives with issue 4."""
