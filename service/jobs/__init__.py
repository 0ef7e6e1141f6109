"""Render jobs: the job state machine (manager), its records and their SQLite store, the scene
limits a job must keep, the denoised preview and the convergence study (error against time).

May import workers, tracer, service.config and service.errors; never service.api,
service.course or service.auth.
"""
