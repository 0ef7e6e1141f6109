"""Who may do what: bearer tokens with roles (student, staff), and per-token quotas and rate
limits. No HTTP here (the `paintfarm token` command imports it without FastAPI): the request's
caller is worked out by service.api.deps.get_caller.

May import service.jobs (to count a caller's active work), service.config and service.errors;
never service.api or service.course.
"""
