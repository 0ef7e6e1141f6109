"""The HTTP face of the service: the FastAPI app, its routes, request and response schemas, the
scene's JSON Schema for the OpenAPI document, body limits, multipart forms, pagination, media
types, the access log's redaction, the serving process's interpreter settings (runtime: GIL
switch interval, garbage-collector pauses) and the web pages (pages/, web/).

May import service.course, service.auth, service.jobs, service.config and service.errors (and
through them workers and tracer); nothing below imports from here.
"""
