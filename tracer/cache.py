"""Where compiled kernels are kept, versioned by the text of every kernel source.

Numba's cache checks only the timestamp of a function's own file: a kernel that inlined a
helper from another file would be served stale after that helper changed. Keying the whole
cache folder by a hash of all kernel sources (and the constants they freeze) rules that out.
"""
from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

_PACKAGE = Path(__file__).parent


def cache_root() -> Path:
    """PAINTFARM_CACHE_DIR, else ~/.cache/paintfarm/kernels."""
    root = os.environ.get("PAINTFARM_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "paintfarm" / "kernels"


@lru_cache(maxsize=1)
def source_digest() -> str:
    h = hashlib.sha256()
    for path in sorted([*(_PACKAGE / "kernels").rglob("*.py"), _PACKAGE / "constants.py"]):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """This version's folder: generated kernel variants and Numba's cache files."""
    return cache_root() / source_digest()
