"""Who may do what: bearer tokens with roles (student, staff), and per-token quotas and rate
limits.

May import service.jobs (to count a caller's active work), service.config and service.errors;
never service.api or service.course.
"""
