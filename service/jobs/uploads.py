"""Files that arrive over the network, read safely: the rules every upload keeps, shared by a
course's batch submissions (service.course.submissions) and a job posted with its files
(service.jobs.job_files), so both refuse the same input with the same words.

Hostile input, and what stops it:
- zip slip: an entry name that is absolute, has a drive letter, a ``..`` or empty component or a
  NUL is never written (unsafe_name, entry_parts).
- symlinks (zip entries marked as links) are never written.
- zip bombs and floods: caps on the entry count and the total uncompressed size, and per file on
  the size and the compression ratio (Caps). Sizes are counted while decompressing
  (copy_capped), so a header that lies about its size does not help.
Each cap names its setting (PAINTFARM_...) in its error.
"""
from __future__ import annotations

import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path

from service.config import Settings

#: Read and write in chunks of this size, so caps are checked while decompressing.
CHUNK_BYTES = 1 << 20
#: Files smaller than this are never judged by their compression ratio (tiny files of zeros
#: compress thousands of times and are harmless).
RATIO_MIN_BYTES = 1 << 20


@dataclass(frozen=True)
class Caps:
    """What one upload may hold, and the setting that names each cap in its error."""
    max_entries: int
    max_total_bytes: int
    max_file_bytes: int
    max_ratio: int
    entries_setting: str
    total_setting: str
    file_setting: str
    ratio_setting: str
    #: The field an error about the whole upload names ("input" for a batch).
    field: str

    @classmethod
    def batch(cls, s: Settings) -> "Caps":
        return cls(s.batch_max_entries, s.batch_max_total_bytes, s.batch_max_file_bytes,
                   s.batch_max_compression_ratio, "PAINTFARM_BATCH_MAX_ENTRIES",
                   "PAINTFARM_BATCH_MAX_TOTAL_BYTES", "PAINTFARM_BATCH_MAX_FILE_BYTES",
                   "PAINTFARM_BATCH_MAX_COMPRESSION_RATIO", "input")

    @classmethod
    def job(cls, s: Settings, field: str) -> "Caps":
        return cls(s.job_max_files, s.job_max_total_bytes, s.job_max_file_bytes,
                   s.job_max_compression_ratio, "PAINTFARM_JOB_MAX_FILES",
                   "PAINTFARM_JOB_MAX_TOTAL_BYTES", "PAINTFARM_JOB_MAX_FILE_BYTES",
                   "PAINTFARM_JOB_MAX_COMPRESSION_RATIO", field)


class UploadRefused(ValueError):
    """The upload as a whole breaks a rule or a cap. ``errors``: one "field: rule" line each;
    ``too_large``: the rule broken is a size (HTTP 413 rather than 422)."""

    def __init__(self, errors: list[str], too_large: bool = False):
        self.errors = errors
        self.too_large = too_large
        super().__init__("; ".join(errors))


class FileRefused(Exception):
    """One file is refused (its rule, without its name: the caller says which file)."""

    def __init__(self, rule: str, too_large: bool = False):
        self.rule = rule
        self.too_large = too_large
        super().__init__(rule)


def unsafe_name(parts: tuple[str, ...]) -> str | None:
    """Why a relative path may not be written, or None if it is safe."""
    for p in parts:
        if p in ("", ".", ".."):
            return "path escapes its folder ('..' or an empty component)"
        if "\x00" in p:
            return "path contains a NUL byte"
        if len(p.encode("utf-8", "surrogateescape")) > 255:
            return "path component longer than 255 bytes"
    return None


def name_parts(name: str) -> tuple[tuple[str, ...], str | None]:
    """A sent path's components ("\\" counts as "/"), and why it is unsafe (None if safe)."""
    name = name.replace("\\", "/")
    if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return tuple(p for p in name.split("/") if p), "absolute path refused"
    parts = tuple(name.rstrip("/").split("/"))
    return parts, unsafe_name(parts)


def entry_parts(info: zipfile.ZipInfo) -> tuple[tuple[str, ...], str | None]:
    """A zip entry's path components, and why it is unsafe (None if safe)."""
    parts, problem = name_parts(info.filename)
    if problem:
        return parts, problem
    if stat.S_ISLNK(info.external_attr >> 16):
        return parts, "symbolic link refused (links are never followed)"
    return parts, None


def copy_capped(src, dst: Path, caps: Caps, budget: list[int],
                compressed: int | None = None) -> None:
    """Copy a stream to dst, counting bytes against the per-file cap, the ratio cap (when the
    stream is a zip entry of `compressed` packed bytes) and the upload's remaining total
    (budget[0]). FileRefused for a per-file cap, UploadRefused for the total."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    written = 0
    with open(dst, "wb") as out:
        while True:
            chunk = src.read(CHUNK_BYTES)
            if not chunk:
                break
            written += len(chunk)
            if written > caps.max_file_bytes:
                raise FileRefused(f"larger than {caps.max_file_bytes} bytes (setting "
                                  f"{caps.file_setting})", too_large=True)
            if compressed is not None and written > RATIO_MIN_BYTES and \
                    written > caps.max_ratio * max(compressed, 1):
                raise FileRefused(f"compressed more than {caps.max_ratio}:1, refused as a zip "
                                  f"bomb (setting {caps.ratio_setting})")
            budget[0] -= len(chunk)
            if budget[0] < 0:
                raise UploadRefused([f"{caps.field}: more than {caps.max_total_bytes} bytes "
                                     f"uncompressed (setting {caps.total_setting})"], too_large=True)
            out.write(chunk)


def open_zip(path: Path, caps: Caps) -> zipfile.ZipFile:
    """The zip at path, its entry count within the cap; UploadRefused otherwise."""
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as err:
        raise UploadRefused([f"{caps.field}: not a readable zip file ({err})"]) from None
    n = len(zf.infolist())
    if n > caps.max_entries:
        zf.close()
        raise UploadRefused([f"{caps.field}: {n} zip entries exceed the limit of "
                             f"{caps.max_entries} (setting {caps.entries_setting})"])
    return zf


def extract_entry(zf: zipfile.ZipFile, info: zipfile.ZipInfo, dst: Path, caps: Caps,
                  budget: list[int]) -> None:
    """Extract one (safe) entry to dst under the caps; FileRefused (dst removed) when it breaks
    a per-file cap or cannot be extracted."""
    try:
        with zf.open(info) as src:
            copy_capped(src, dst, caps, budget, info.compress_size)
    except FileRefused:
        dst.unlink(missing_ok=True)
        raise
    except (zipfile.BadZipFile, RuntimeError, OSError, EOFError) as err:
        # RuntimeError: an encrypted entry; BadZipFile: a CRC mismatch (or a size that lied).
        dst.unlink(missing_ok=True)
        raise FileRefused(f"cannot be extracted ({err})") from None
    except UploadRefused:
        dst.unlink(missing_ok=True)
        raise
