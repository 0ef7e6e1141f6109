"""A course's submissions, read safely: a folder or a .zip in, one Submission per student out.

Each top-level entry is one submission: a file ``<student>.json`` or a folder ``<student>/``
holding exactly one scene JSON (plus the mesh files it references). ``__MACOSX/`` and dot-files
are ignored; a single top-level folder that wraps everything (what "compress folder" makes) is
looked through.

Everything is copied into the batch's own folder first (``dest/<student>/...``), so a batch is
self-contained: a restart re-reads the same bytes, and a student who edits a file after the
deadline changes nothing. Whatever is wrong with one submission becomes that submission's errors;
only input that cannot be read at all, or that breaks a batch-wide cap, raises BatchInputError.

Hostile input, and what stops it:
- zip slip: an entry name that is absolute, has a drive letter, a ``..`` component or a NUL is
  never written; its submission gets the error instead.
- symlinks (zip entries marked as links, or links in a folder) are never followed nor copied.
- zip bombs: caps on the entry count and the total uncompressed size (batch-wide), and per file
  on the size and the compression ratio. Sizes are counted while decompressing, so a header that
  lies about its size does not help.
"""
from __future__ import annotations

import json
import os
import shutil
import unicodedata
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from service.config import Settings
from service.course.report import student_dirname
from service.jobs.uploads import (Caps, FileRefused, UploadRefused, copy_capped, entry_parts,
                                  extract_entry, open_zip, unsafe_name)

#: Entries that archivers add and nobody submitted.
IGNORED_TOP_LEVEL = ("__MACOSX",)

#: The batch itself cannot run (unreadable input, a batch-wide cap); ``errors``: one line each.
#: The shared upload rules (service.jobs.uploads) raise it as UploadRefused.
BatchInputError = UploadRefused


@dataclass
class Submission:
    """One student's entry: where its copied files are, and what was wrong with it so far."""
    student: str
    folder: Path | None = None          # dest/<student>/, the submission's copied files
    scene_file: Path | None = None      # the one scene JSON inside folder
    errors: list[str] = field(default_factory=list)


def _ignored(name: str) -> bool:
    return name.startswith(".") or name in IGNORED_TOP_LEVEL


def _student_of(parts: tuple[str, ...]) -> str:
    """The student id a path belongs to: its first component, less .json for a file of its own."""
    top = parts[0]
    return top[:-5] if len(parts) == 1 and top.lower().endswith(".json") else top


def student_id_problem(student: str) -> str | None:
    """Why a student id cannot name a folder of its own, or None."""
    if unsafe_name((student,)):
        return unsafe_name((student,))
    if "/" in student or "\\" in student:
        return "contains a path separator"
    if any(ord(c) < 32 for c in student):
        return "contains a control character"
    return None


# --- zip ------------------------------------------------------------------------------------------
def _unpack_zip(path: Path, staging: Path, settings: Settings) -> dict[str, list[str]]:
    """Extract the safe entries of a zip into staging; return errors keyed by top-level name."""
    caps = Caps.batch(settings)
    errors: dict[str, list[str]] = {}
    with open_zip(path, caps) as zf:
        budget = [caps.max_total_bytes]
        for info in zf.infolist():
            parts, problem = entry_parts(info)
            if not parts or (not problem and any(p.startswith(".") for p in parts)) or \
                    parts[0] in IGNORED_TOP_LEVEL:
                continue  # dot-files (.DS_Store, .git) and __MACOSX/ are nobody's submission
            # A name that is unsafe from its first component on belongs to no student: its
            # whole name becomes the row, so the staff see exactly what was sent.
            absolute = problem == "absolute path refused" or unsafe_name(parts[:1]) is not None
            top = info.filename if absolute else _student_of(parts)
            if problem:
                errors.setdefault(top, []).append(f"{info.filename}: {problem}")
                continue
            if info.is_dir():
                (staging.joinpath(*parts)).mkdir(parents=True, exist_ok=True)
                continue
            try:
                extract_entry(zf, info, staging.joinpath(*parts), caps, budget)
            except FileRefused as err:
                errors.setdefault(top, []).append(f"{info.filename}: {err.rule}")
    return errors


# --- folder ---------------------------------------------------------------------------------------
def _copy_folder(src: Path, staging: Path, settings: Settings) -> dict[str, list[str]]:
    """Copy a submissions folder into staging, never following links."""
    caps = Caps.batch(settings)
    errors: dict[str, list[str]] = {}
    budget = [caps.max_total_bytes]
    count = 0
    for root, dirs, files in os.walk(src, followlinks=False):
        rel = Path(root).relative_to(src)
        dirs[:] = [d for d in dirs if not (rel == Path(".") and _ignored(d)) and not
                   (rel != Path(".") and d.startswith("."))]
        for name in [*dirs, *files]:
            p = Path(root) / name
            relp = p.relative_to(src)
            top = _student_of(relp.parts)
            if len(relp.parts) == 1 and _ignored(name):
                continue
            if len(relp.parts) > 1 and name.startswith("."):
                continue
            count += 1
            if count > settings.batch_max_entries:
                raise BatchInputError([f"input: more than {settings.batch_max_entries} files "
                                       f"(setting PAINTFARM_BATCH_MAX_ENTRIES)"])
            if p.is_symlink():
                errors.setdefault(top, []).append(f"{relp.as_posix()}: symbolic link refused "
                                                  "(links are never followed)")
                if name in dirs:
                    dirs.remove(name)
                continue
            if name in dirs:
                (staging / relp).mkdir(parents=True, exist_ok=True)
                continue
            try:
                with open(p, "rb") as f:
                    copy_capped(f, staging / relp, caps, budget)
            except FileRefused as err:
                (staging / relp).unlink(missing_ok=True)
                errors.setdefault(top, []).append(f"{relp.as_posix()}: {err.rule}")
            except OSError as err:
                errors.setdefault(top, []).append(f"{relp.as_posix()}: cannot be read ({err.strerror})")
    return errors


# --- submissions ------------------------------------------------------------------------------------
def _wrapper(staging: Path) -> Path:
    """Look through one folder that wraps everything: it holds folders or several JSON files
    (one student's folder holds one JSON file and perhaps meshes, never other folders of
    scenes)."""
    entries = [e for e in staging.iterdir() if not _ignored(e.name)]
    if len(entries) == 1 and entries[0].is_dir():
        inner = [e for e in entries[0].iterdir() if not _ignored(e.name)]
        jsons = [e for e in inner if e.is_file() and e.suffix.lower() == ".json"]
        if any(e.is_dir() for e in inner) or len(jsons) > 1:
            return entries[0]
    return staging


def write_json_submissions(scenes: list[tuple[str, dict]], input_dir: Path,
                           settings: Settings) -> list[Submission]:
    """(student, scene) pairs (POST /batches with JSON) become files like a zip's, so both take
    one path from here on."""
    subs, seen = [], set()
    for student, scene in scenes:
        if student in seen:
            subs.append(Submission(student, errors=[f"student: {student!r} submitted twice"]))
            continue
        seen.add(student)
        folder = input_dir / student_dirname(student)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "scene.json"
        path.write_text(json.dumps(scene), encoding="utf-8")
        subs.append(Submission(student, folder=folder, scene_file=path))
    if not subs:
        raise BatchInputError(["submissions: must hold at least one submission"])
    if len(subs) > settings.batch_max_submissions:
        raise BatchInputError([f"submissions: {len(subs)} exceed the limit of "
                               f"{settings.batch_max_submissions} (setting "
                               f"PAINTFARM_BATCH_MAX_SUBMISSIONS)"])
    return subs


def read_submissions(source: Path, dest: Path, settings: Settings) -> list[Submission]:
    """Copy the submissions in source (a folder or a .zip) into dest and split them per student.

    Raises BatchInputError when source cannot be read at all or breaks a batch-wide cap."""
    source = Path(source)
    if not source.exists():
        raise BatchInputError([f"input: {source} does not exist"])
    staging = dest.parent / (dest.name + ".staging")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    try:
        if source.is_dir():
            errors = _copy_folder(source, staging, settings)
        elif zipfile.is_zipfile(source):
            errors = _unpack_zip(source, staging, settings)
        else:
            raise BatchInputError([f"input: {source} is neither a folder nor a .zip file"])
        root = _wrapper(staging)
        if root is not staging:
            prefix = root.name
            errors = {k: v for k, v in errors.items() if k != prefix} | \
                     {_strip(line, prefix): [line] for line in errors.get(prefix, [])}
        subs = _split(root, errors)
        if len(subs) > settings.batch_max_submissions:
            raise BatchInputError([f"input: {len(subs)} submissions exceed the limit of "
                                   f"{settings.batch_max_submissions} (setting "
                                   f"PAINTFARM_BATCH_MAX_SUBMISSIONS)"])
        if not subs:
            raise BatchInputError(["input: no submissions found (expected <student>.json files "
                                   "or <student>/ folders)"])
        dest.mkdir(parents=True, exist_ok=True)
        for sub in subs:
            if sub.folder is not None:
                target = dest / student_dirname(sub.student)
                shutil.rmtree(target, ignore_errors=True)
                shutil.move(str(sub.folder), str(target))
                if sub.scene_file is not None:
                    sub.scene_file = target / sub.scene_file.relative_to(sub.folder)
                sub.folder = target
        return subs
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def lookalike_key(student: str) -> str:
    """What a student id is on a case-insensitive, normalising file system (macOS, Windows):
    "Ada" and "ada", or "bjørn" in NFC and in NFD, are one folder once results.zip is unpacked."""
    return unicodedata.normalize("NFC", student).casefold()


def _flag_lookalike_ids(subs: dict[str, "Submission"]) -> None:
    """Ids that differ only in case or Unicode normalisation are almost surely one student who
    submitted twice; unpacked on a laptop their folders would overwrite each other. Neither is
    graded until the staff rename one: each row says which ids collide."""
    groups: dict[str, list[str]] = {}
    for student in subs:
        groups.setdefault(lookalike_key(student), []).append(student)
    for ids in groups.values():
        if len(ids) > 1:
            names = ", ".join(repr(i) for i in sorted(ids))
            for student in ids:
                subs[student].errors.append(
                    f"student: {names} differ only in case or Unicode normalisation (one folder "
                    "on macOS and Windows); rename all but one")


def _strip(line: str, prefix: str) -> str:
    """The top-level name of an error line below a wrapper folder."""
    rest = line[len(prefix) + 1:] if line.startswith(prefix + "/") else line
    return rest.split("/", 1)[0].split(":", 1)[0]


def _split(root: Path, errors: dict[str, list[str]]) -> list[Submission]:
    """One Submission per top-level entry of root (plus one per entry refused while copying)."""
    subs: dict[str, Submission] = {}
    holding = root / ".submissions"   # each file submission moves into a folder of its own
    for entry in sorted(root.iterdir(), key=lambda p: p.name):
        if _ignored(entry.name):
            continue
        if entry.is_dir():
            student = entry.name
            sub = subs.setdefault(student, Submission(student))
            if sub.folder is not None or sub.scene_file is not None:
                sub.errors.append(f"submission: both {student}.json and {student}/ were submitted")
                continue
            sub.folder = entry
            scenes = sorted(p for p in entry.rglob("*") if p.is_file() and p.suffix.lower() == ".json")
            if not scenes:
                sub.errors.append("submission: no scene file (expected one .json file in the folder)")
            elif len(scenes) > 1:
                names = ", ".join(p.relative_to(entry).as_posix() for p in scenes)
                sub.errors.append(f"submission: {len(scenes)} scene files ({names}); expected exactly one")
            else:
                sub.scene_file = scenes[0]
        elif entry.suffix.lower() == ".json":
            student = entry.name[:-5]
            sub = subs.setdefault(student, Submission(student))
            if sub.folder is not None:
                sub.errors.append(f"submission: both {student}.json and {student}/ were submitted")
                continue
            folder = holding / student
            folder.mkdir(parents=True, exist_ok=True)
            sub.folder, sub.scene_file = folder, folder / entry.name
            shutil.move(str(entry), str(sub.scene_file))
        else:
            sub = subs.setdefault(entry.name, Submission(entry.name))
            sub.errors.append(f"submission: {entry.name} is not a scene (expected <student>.json "
                              "or a folder <student>/)")
    for top, lines in errors.items():
        sub = subs.setdefault(top, Submission(top))
        sub.errors[:0] = lines  # the cause first: what was refused while copying
    _flag_lookalike_ids(subs)
    for sub in subs.values():
        problem = student_id_problem(sub.student)
        if problem:
            sub.errors.insert(0, f"student: {sub.student!r} cannot be a student id ({problem})")
        if sub.errors or problem:
            sub.scene_file = None
            if problem:
                sub.folder = None
    return sorted(subs.values(), key=lambda s: s.student)
