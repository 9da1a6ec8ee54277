"""Celery workers: arrive with issue 4."""
