"""Tokens: who is calling, and in which role.

Off for the embedded single-user run: while the data dir has no tokens, every caller is the
anonymous staff user. On as soon as one exists (`paintfarm token add NAME --role student`):
every request but /health then needs a token, else 401.

A token is 32 random bytes (URL-safe text, prefix `pf_`). The data dir keeps only its SHA-256:
a slow password hash buys nothing for a random 256-bit secret, and a fast one keeps each request
cheap. The file (tokens.json) is re-read when it changes, so `token add` and `revoke` take effect
on a running service at its next request.

Where a request may carry its token:
  - `Authorization: Bearer <token>`: every method (scripts, the CLI, the pages' fetch()).
  - `?token=<token>` or the cookie `paintfarm_token`: GET and HEAD only, for what a browser
    fetches without letting a page set headers (<img src>, EventSource). Never for a change,
    so a link or a cross-site form cannot act on a student's behalf.
"""
from __future__ import annotations

import hashlib
import json
import os
import secrets
import threading
import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path


TOKEN_FILE = "tokens.json"
TOKEN_PREFIX = "pf_"
COOKIE = "paintfarm_token"
#: Methods that may carry the token in the query or a cookie (they change nothing).
SAFE_METHODS = {"GET", "HEAD"}


class Role(str, Enum):
    staff = "staff"      # everything: all jobs and batches
    student = "student"  # creates jobs; sees, cancels and deletes only its own


@dataclass(frozen=True)
class Caller:
    """Who makes a request. name None: the anonymous staff user of a service without tokens."""
    name: str | None
    role: Role
    #: The token's own quota overrides (setting name -> value), see service.auth.quotas.
    limits: dict = field(default_factory=dict, hash=False, compare=False)

    @property
    def staff(self) -> bool:
        return self.role == Role.staff

    def may_see(self, owner: str | None) -> bool:
        return self.staff or owner == self.name


ANONYMOUS = Caller(None, Role.staff)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


class TokenStore:
    """tokens.json in the data dir: [{name, role, sha256, created_at, limits}]."""

    def __init__(self, data_dir: Path):
        self.path = Path(data_dir) / TOKEN_FILE
        self._lock = threading.Lock()
        self._stamp: tuple | None = None
        self._by_hash: dict[str, Caller] = {}

    # --- reading, on every request ------------------------------------------------------------
    def _entries(self) -> list[dict]:
        try:
            return json.loads(self.path.read_text())["tokens"]
        except FileNotFoundError:
            return []

    def _current(self) -> dict[str, Caller]:
        try:
            st = self.path.stat()
            stamp = (st.st_mtime_ns, st.st_size, st.st_ino)
        except FileNotFoundError:
            stamp = None
        with self._lock:
            if stamp != self._stamp:
                entries = self._entries() if stamp else []
                self._by_hash = {e["sha256"]: Caller(e["name"], Role(e["role"]), e.get("limits", {}))
                                 for e in entries}
                self._stamp = stamp
            return self._by_hash

    @property
    def enabled(self) -> bool:
        return bool(self._current())

    def caller(self, token: str) -> Caller | None:
        # A lookup by digest leaks nothing useful through timing: a caller cannot choose the
        # digest's leading bytes without a preimage.
        return self._current().get(hash_token(token))

    # --- the `paintfarm token` command ------------------------------------------------------
    def _write(self, entries: list[dict]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            json.dump({"tokens": entries}, f, indent=1)
        os.replace(tmp, self.path)

    def add(self, name: str, role: Role, limits: dict | None = None) -> str:
        """A new token for name (replacing its old one); returns the token, kept nowhere."""
        if not name or "/" in name or len(name) > 100 or name != name.strip():
            raise ValueError("NAME: must be 1-100 characters, no '/', no surrounding spaces")
        token = TOKEN_PREFIX + secrets.token_urlsafe(32)
        entries = [e for e in self._entries() if e["name"] != name]
        entries.append({"name": name, "role": Role(role).value, "sha256": hash_token(token),
                        "created_at": time.time(), "limits": limits or {}})
        self._write(entries)
        return token

    def list(self) -> list[dict]:
        return [{k: v for k, v in e.items() if k != "sha256"} for e in self._entries()]

    def revoke(self, name: str) -> bool:
        entries = self._entries()
        kept = [e for e in entries if e["name"] != name]
        if len(kept) == len(entries):
            return False
        self._write(kept)
        return True
