"""The request body limit, as ASGI middleware (setting PAINTFARM_MAX_BODY_BYTES).

A client that writes its whole body before it reads (Python's urllib and requests do) gets
"connection reset" if the server answers early and closes: the kernel drops the unread body
and resets. So an oversized body is read and thrown away, up to a bound (setting
PAINTFARM_MAX_DRAIN_BYTES), before the 413 goes out; only a body beyond that bound gets the
connection closed on it. A body without Content-Length (chunked) is counted as it streams and
gets the same 413 once it passes the limit, so the limit holds however the body is sent.
"""
from __future__ import annotations

import json

from service.errors import body as error_body


#: Routes with a limit of their own: a batch upload is a zip of a whole class's scenes; a job
#: posted as multipart brings its meshes and images (a JSON POST /jobs keeps the body limit).
UPLOAD_ROUTE = ("POST", "/batches")
JOB_FILES_ROUTE = ("POST", "/jobs")


class BodyLimit:
    def __init__(self, app, limit: int, drain: int, upload_limit: int | None = None,
                 job_files_limit: int | None = None):
        self.app = app
        self.body_limit = limit
        self.upload_limit = upload_limit or limit
        self.job_files_limit = job_files_limit or limit
        self.drain = drain

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        route = (scope["method"], scope["path"].rstrip("/"))
        headers = dict(scope["headers"])
        if route == UPLOAD_ROUTE:
            limit, setting = self.upload_limit, "PAINTFARM_BATCH_MAX_UPLOAD_BYTES"
        elif route == JOB_FILES_ROUTE and headers.get(b"content-type", b"").lower().startswith(
                b"multipart/form-data"):
            limit, setting = self.job_files_limit, "PAINTFARM_JOB_MAX_UPLOAD_BYTES"
        else:
            limit, setting = self.body_limit, "PAINTFARM_MAX_BODY_BYTES"
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > limit:
            return await self._reject(receive, send, f"{int(length)} bytes", int(length),
                                      limit=limit, setting=setting)
        if length is not None:
            return await self.app(scope, receive, send)  # the server enforces the length
        # Streamed: buffer up to the limit, then hand the body on (the routes read it whole).
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            size += len(message.get("body", b""))
            chunks.append(message)
            if size > limit:
                return await self._reject(receive, send, f"more than {limit} bytes (chunked)",
                                          None, size, limit=limit, setting=setting)
            if not message.get("more_body", False):
                break
        replay = iter(chunks)

        async def replayed():
            try:
                return next(replay)
            except StopIteration:
                return await receive()

        return await self.app(scope, replayed, send)

    async def _reject(self, receive, send, what: str, declared: int | None, read: int = 0, *,
                      limit: int, setting: str):
        # Read what the client is sending anyway, so that it gets to read the answer.
        close = declared is not None and declared > self.drain
        while not close:
            message = await receive()
            if message["type"] != "http.request":
                break
            read += len(message.get("body", b""))
            if not message.get("more_body", False):
                break
            if read > self.drain:
                close = True
        content = json.dumps(error_body([
            f"body: {what} exceeds the limit of {limit} bytes "
            f"(setting {setting})"])).encode()
        headers = [(b"content-type", b"application/json"),
                   (b"content-length", str(len(content)).encode())]
        if close:
            headers.append((b"connection", b"close"))
        await send({"type": "http.response.start", "status": 413, "headers": headers})
        await send({"type": "http.response.body", "body": content})
