"""Keep tokens out of the logs.

Browsers cannot set headers on an EventSource or an <img>, so the pages send the token as
``?token=`` on GET. uvicorn's access log writes every request's path with its query string, so
without this filter a token would land in the log (and in whatever collects it), readable by
anyone with access to the logs. The filter rewrites the value to ``***`` before the record is
formatted; the request itself is untouched.
"""
from __future__ import annotations

import logging
import re

#: `token=<value>` in a query string, up to the next `&`, `#` or whitespace.
_TOKEN_IN_QUERY = re.compile(r"([?&]token=)[^&#\s]*", re.IGNORECASE)
REDACTED = "***"
#: The loggers that write request lines (uvicorn's access log; its error log quotes paths too).
REQUEST_LOGGERS = ("uvicorn.access", "uvicorn.error")


def redact(text: str) -> str:
    return _TOKEN_IN_QUERY.sub(lambda m: m.group(1) + REDACTED, text)


class TokenRedactingFilter(logging.Filter):
    """Rewrites ?token= values in a record's message and string arguments."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: redact(v) if isinstance(v, str) else v for k, v in record.args.items()}
        return True


def install() -> None:
    """Attach the filter to uvicorn's request loggers (idempotent)."""
    for name in REQUEST_LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, TokenRedactingFilter) for f in logger.filters):
            logger.addFilter(TokenRedactingFilter())
