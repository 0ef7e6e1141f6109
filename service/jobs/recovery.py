"""What a restart finds on disk, checked against the records that point at it, and repaired.

A job's film (jobs/<id>/film.npz) is written durably after every pass with its SHA-256 in the
record (tracer.durable). On start the manager asks check_film() whether the file is the one the
record was written for; when it is not (missing, cut short, overwritten, another job's), repair()
says so in the log with the job's id and the reason, and:
- a job that finished `done` renders again, replaying the passes its convergence curve records:
  the image is a function of the scene, its seed and those passes, so it comes back the same
  bits (its warnings say so). Never `done` without an image.
- a job that was still rendering starts again from its first pass.
- a failed or canceled job keeps its state; the partial image is gone and its warnings say so.
- where the scene cannot be had again (its files in scene_dir gone or changed), the job fails
  with that reason instead.
"""
from __future__ import annotations

import logging
from pathlib import Path

from tracer import Film, Scene, check_file, sha256_file

from service.jobs.records import ACTIVE, JobRecord, JobStatus, StopReason


def scene_checksums(scene_dir: str | Path) -> dict[str, str]:
    """SHA-256 of every file under scene_dir, by its path relative to it."""
    root = Path(scene_dir)
    if not root.is_dir():
        return {}
    return {p.relative_to(root).as_posix(): sha256_file(p)
            for p in sorted(root.rglob("*")) if p.is_file()}


def scene_files_problem(record: JobRecord) -> str | None:
    """Why the job's scene files are not those it was made with; None when they are."""
    if not record.scene_dir:
        return None
    for name, digest in record.scene_files.items():
        why = check_file(Path(record.scene_dir) / name, digest)
        if why:
            return f"its scene file {name} is {why}"
    return None


def check_film(record: JobRecord, path: Path, scene: Scene | None) -> tuple[Film | None, str | None]:
    """(the film, None) when path holds the film the record was written for (or a pass newer:
    the film is written before the record); (None, reason) when it does not; (None, None) when
    the job has no film yet."""
    if not path.exists():
        return None, ("missing" if record.passes_done > 0 else None)
    try:
        film = Film.load(path)
    except Exception as err:
        return None, f"unreadable ({type(err).__name__}: {err})"
    r = scene.render if scene is not None else None
    if r is not None and (film.width, film.height) != (r.width, r.height):
        return None, (f"damaged: it is {film.width}x{film.height}, the job's scene "
                      f"{r.width}x{r.height}")
    if record.film_sha256 is not None and film.passes_done <= record.passes_done:
        why = check_file(path, record.film_sha256)
        if why:
            return None, why
    return film, None


def repair(record: JobRecord, problem: str, scene_error: str | None, path: Path,
           log: logging.Logger) -> None:
    """Put the record right for a film that check_film() refused (see the module's docstring)."""
    was = record.status
    if was in (JobStatus.failed, JobStatus.canceled):
        log.error("job %s: film %s is %s; the job stays %s without its partial image",
                  record.id, path, problem, was)
        record.warnings = [*record.warnings, f"film {problem} at restart: the partial image is lost"]
        _forget_passes(record)
        return
    if scene_error:
        log.error("job %s: film %s is %s and %s: marked failed", record.id, path, problem,
                  scene_error)
        record.status, record.stop_reason = JobStatus.failed, StopReason.failed
        record.error = f"film {problem} at restart, and it cannot render again: {scene_error}"
        _forget_passes(record)
        return
    if was == JobStatus.done:
        replay = [c.spp for c in record.convergence]
        log.error("job %s: film %s is %s; rendering it again from its scene and seed (%d passes, "
                  "%d spp): the same bits", record.id, path, problem, len(replay),
                  replay[-1] if replay else 0)
        record.replay_spp, record.replay_stop = replay, record.stop_reason
        record.status, record.stop_reason, record.finished_at = JobStatus.queued, None, None
        record.warnings = [*record.warnings, (
            f"film {problem} at restart: rendered again from the scene and seed with the same "
            f"{len(replay)} passes; the image is a function of them, so it is the same bits")]
    else:
        assert was in ACTIVE
        log.error("job %s: film %s is %s; rendering again from the first pass", record.id, path,
                  problem)
        record.warnings = [*record.warnings, f"film {problem}; rendering again from the first pass"]
    _forget_passes(record)


def _forget_passes(record: JobRecord) -> None:
    record.spp_done = record.passes_done = 0
    record.spp_mean, record.elapsed_s, record.convergence = 0.0, 0.0, []
    record.samples = record.rays = record.invalid_samples = 0
    record.invalid_sample_records, record.film_sha256, record.image_at = [], None, None
