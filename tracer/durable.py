"""Files that survive a crash or a power cut whole or not at all, with a checksum to check them by.

write_durably(path, write): `write` fills a temporary file beside path; it is fsynced, renamed
over path (atomic on POSIX) and the folder is fsynced so the rename itself is on disk. A reader
sees the old file or the new one, never half of one. The SHA-256 it returns is stored with the
record that points at the file (a job's film, a batch's outputs), so a restart can tell a file
that was cut short, overwritten or replaced from the one the record was written for.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Callable

#: Bytes read at a time when hashing a file.
HASH_CHUNK_BYTES = 1 << 20


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(HASH_CHUNK_BYTES):
            h.update(chunk)
    return h.hexdigest()


def fsync_dir(folder: str | Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # a platform without directory handles (Windows): nothing to sync
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_tree(folder: str | Path) -> None:
    """fsync every file and folder under folder (and folder itself), deepest first: files that
    were written plainly (an upload, unpacked) are then on disk before a rename publishes them."""
    root = Path(folder)
    for path in sorted(root.rglob("*"), key=lambda p: len(p.parts), reverse=True):
        if path.is_symlink():
            continue
        if path.is_dir():
            fsync_dir(path)
        else:
            with open(path, "rb") as f:
                os.fsync(f.fileno())
    fsync_dir(root)


def partial_path(path: Path) -> Path:
    """The temporary file beside path: hidden, and with path's suffix, so writers that pick a
    format by the file name (EXR, PNG) write the right one."""
    return path.with_name(f".{path.name}.partial{path.suffix}")


def write_durably(path: str | Path, write: Callable[[Path], None]) -> str:
    """Write path via write(tmp_path), atomically and durably; the new file's SHA-256."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        digest = sha256_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return digest


def write_bytes_durably(path: str | Path, data: bytes) -> str:
    return write_durably(path, lambda tmp: tmp.write_bytes(data))


def check_file(path: str | Path, sha256: str | None) -> str | None:
    """Why path is not the file the checksum was taken of (missing, or its bytes differ); None
    when it is (or when no checksum was kept: a record from before checksums)."""
    path = Path(path)
    if not path.is_file():
        return "missing"
    if sha256 is None:
        return None
    actual = sha256_file(path)
    if actual != sha256:
        return f"damaged: its SHA-256 is {actual[:12]}..., the record's {sha256[:12]}... " \
               f"({path.stat().st_size} bytes)"
    return None
