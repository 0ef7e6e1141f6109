"""Batches for a course: reading submissions safely (folders, zips), one job per submission,
grading against a reference, and the report writers (CSV, JSON, Gradescope results, the contact
sheet, the offline index.html), plus the `paintfarm batch` command.

May import service.jobs, workers, tracer, service.config and service.errors; never service.api
or service.auth.
"""
