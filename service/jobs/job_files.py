"""A job posted with its files: the scene's meshes and images, received, checked and kept with
the job (POST /jobs as multipart; the route is service.api.routes.job_upload).

Two forms arrive here as plain streams: the files one by one (each named by the relative path
the scene uses, e.g. ``textures/wood.png``), or one zip of the scene's folder (``scene.json`` at
its root or in its one top-level folder). Either way the files go through the rules every upload
keeps (service.jobs.uploads: zip slip, absolute paths, ``..``, NUL, symlinks, zip bombs, the
count and size caps, each named by its PAINTFARM_JOB_* setting) into a staging folder under
``<data>/uploads/``. The scene is then validated with that folder as its base, so a file it
references and that did not come is an error naming the scene's field
(``scene.objects[3].file: 'crate.obj' does not exist``), as from the command line.

What is kept: every file that came and passed the rules, in ``jobs/<id>/files/`` beside the
job's film, fsynced and then renamed into place (a restart never sees half an upload). The job
record points there (scene_dir) with each file's SHA-256 (scene_files), so a restart, a replay
and the job view read and show the same bytes; deleting the job removes the folder. A file the
scene does not reference is kept but unused, and the job's warnings name it (a folder picked in
a browser often holds a render or notes beside the scene: refusing them would only annoy).
Dot-files and ``__MACOSX/`` are dropped, as batches drop them.
"""
from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path
from typing import BinaryIO, Iterable

from tracer import Scene, fsync_dir, fsync_tree

from service.jobs.uploads import (Caps, FileRefused, UploadRefused, copy_capped, entry_parts,
                                  extract_entry, name_parts, open_zip)

#: Folder of the data dir where uploads are staged until their job exists (emptied at start).
UPLOADS_DIR = "uploads"
#: A job's files, inside its folder (jobs/<id>/), beside film.npz.
FILES_DIR = "files"
#: The scene file of a zip, looked for at its root and then in its one top-level folder.
ARCHIVE_SCENE = "scene.json"
#: Entries that archivers add and nobody sent.
IGNORED = ("__MACOSX",)
#: Unreferenced files named in the job's warning (then "and N more").
WARN_NAMES = 10


def _ignored(parts: tuple[str, ...]) -> bool:
    return any(p.startswith(".") for p in parts) or parts[0] in IGNORED


def new_staging(data_dir: Path) -> Path:
    """A fresh, empty staging folder for one upload."""
    folder = Path(data_dir) / UPLOADS_DIR / uuid.uuid4().hex
    folder.mkdir(parents=True)
    return folder


def clear_staging(data_dir: Path) -> None:
    """Remove uploads a crash left half-staged (they never became jobs)."""
    shutil.rmtree(Path(data_dir) / UPLOADS_DIR, ignore_errors=True)


def _refuse(errors: list[str], sizes: int) -> None:
    if errors:
        raise UploadRefused(errors, too_large=sizes == len(errors))


def stage_files(files: Iterable[tuple[str, BinaryIO]], staging: Path, caps: Caps) -> Path:
    """Write each (relative path, stream) into staging/files under the caps; that folder."""
    root = staging / FILES_DIR
    root.mkdir()
    files = list(files)
    errors, sizes, seen = [], 0, set()
    if len(files) > caps.max_entries:
        raise UploadRefused([f"{caps.field}: {len(files)} files exceed the limit of "
                             f"{caps.max_entries} (setting {caps.entries_setting})"])
    budget = [caps.max_total_bytes]
    for name, stream in files:
        parts, problem = name_parts(name)
        if not problem and not parts:
            problem = "a file part needs a filename (the path the scene uses)"
        if not problem and _ignored(parts):
            continue
        key = "/".join(parts)
        if not problem and key in seen:
            problem = "sent twice"
        if problem:
            errors.append(f"{caps.field}[{name}]: {problem}")
            continue
        seen.add(key)
        try:
            copy_capped(stream, root.joinpath(*parts), caps, budget)
        except FileRefused as err:
            root.joinpath(*parts).unlink(missing_ok=True)
            errors.append(f"{caps.field}[{name}]: {err.rule}")
            sizes += err.too_large
        except OSError as err:  # a name that is a file and a folder at once ("a" and "a/b")
            errors.append(f"{caps.field}[{name}]: cannot be stored ({err.strerror})")
    _refuse(errors, sizes)
    return root


def stage_archive(archive: BinaryIO, staging: Path, caps: Caps) -> tuple[Path, Path]:
    """Unpack a zip of a scene's folder into staging under the caps: (the scene's folder, its
    scene file)."""
    packed = staging / "upload.zip"
    with open(packed, "wb") as out:
        shutil.copyfileobj(archive, out)
    tree = staging / FILES_DIR
    tree.mkdir()
    errors, sizes = [], 0
    with open_zip(packed, caps) as zf:
        budget = [caps.max_total_bytes]
        for info in zf.infolist():
            parts, problem = entry_parts(info)
            if not parts or (not problem and _ignored(parts)):
                continue
            if problem:
                errors.append(f"{caps.field}[{info.filename}]: {problem}")
                continue
            target = tree.joinpath(*parts)
            try:
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                else:
                    extract_entry(zf, info, target, caps, budget)
            except FileRefused as err:
                errors.append(f"{caps.field}[{info.filename}]: {err.rule}")
                sizes += err.too_large
            except OSError as err:
                errors.append(f"{caps.field}[{info.filename}]: cannot be stored ({err.strerror})")
    packed.unlink()
    _refuse(errors, sizes)
    return _scene_folder(tree, caps.field)


def _scene_folder(tree: Path, field: str) -> tuple[Path, Path]:
    """Where the zip's scene is: scene.json at the root, or in the one top-level folder (what
    "compress folder" makes); the only .json file there will do too."""
    entries = [e for e in tree.iterdir() if not e.name.startswith(".")]
    candidates = [tree]
    if len(entries) == 1 and entries[0].is_dir():
        candidates.append(entries[0])
    for folder in candidates:
        if (folder / ARCHIVE_SCENE).is_file():
            return folder, folder / ARCHIVE_SCENE
    for folder in candidates:
        jsons = [e for e in folder.iterdir() if e.is_file() and e.suffix.lower() == ".json"]
        if len(jsons) == 1:
            return folder, jsons[0]
    raise UploadRefused([f"{field}: no {ARCHIVE_SCENE} at the zip's root or in its one "
                         "top-level folder"])


def scene_data(raw: bytes, field: str = "scene") -> dict:
    """A scene file's bytes as the JSON object it must be; UploadRefused naming field otherwise.
    NaN and Infinity are read as numbers so that validation names their field."""
    if not raw.strip():
        raise UploadRefused([f"{field}: the scene file is empty"])
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise UploadRefused([f"{field}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset "
                             f"{err.start})"]) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise UploadRefused([f"{field}: not valid JSON (line {err.lineno} column {err.colno}: "
                             f"{err.msg})"]) from None
    if not isinstance(data, dict):
        raise UploadRefused([f"{field}: must be a JSON object, not {type(data).__name__}"])
    return data


def referenced(scene: Scene) -> set[str]:
    """The files the scene names (mesh files, image textures, the sky map), as posix paths."""
    out: set[str] = set()

    def walk(node) -> None:
        if isinstance(node, dict):
            if isinstance(node.get("file"), str):
                out.add(Path(node["file"].replace("\\", "/")).as_posix())
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(scene.model_dump(mode="json"))
    return out


def unreferenced_warning(folder: Path, scene: Scene, scene_file: Path | None) -> str | None:
    """The job's warning naming the files that came but that the scene does not use."""
    used = {os.path.normpath(n) for n in referenced(scene)}
    extra = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                   if p.is_file() and p != scene_file
                   and os.path.normpath(p.relative_to(folder).as_posix()) not in used)
    if not extra:
        return None
    names = ", ".join(extra[:WARN_NAMES]) + (f" and {len(extra) - WARN_NAMES} more"
                                             if len(extra) > WARN_NAMES else "")
    return f"files: not referenced by the scene, kept with the job but unused: {names}"


def keep(folder: Path, job_dir: Path) -> Path:
    """Move a staged folder to job_dir/files durably (its files and folders fsynced first, then
    one rename): the folder the job's scene resolves in from now on."""
    fsync_tree(folder)
    job_dir.mkdir(parents=True, exist_ok=True)
    dest = job_dir / FILES_DIR
    os.replace(folder, dest)
    fsync_dir(job_dir)
    fsync_dir(job_dir.parent)
    return dest
