"""A batch's reference image: set up when the batch is created (a file kept in the batch folder,
a scene rendered once as a job of its own, an existing job, or each submission's own scene), and
read once it is ready (kept in memory per batch, so the watcher loads it once).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from tracer import parse_scene, write_durably

from service.config import Settings
from service.course import grading
from service.course.batch_records import Batch, BatchOptions, Reference
from service.course.submissions import BatchInputError
from service.jobs.limits import scene_limits
from service.jobs.manager import FINISHED, JobManager, JobNotFound, JobStatus


class References:
    """Every batch's reference image, by batch id (None: none, or it failed)."""

    def __init__(self, settings: Settings, jobs: JobManager):
        self.settings = settings
        self.jobs = jobs
        self._images: dict[str, np.ndarray | None] = {}

    def set_up(self, batch_id: str, root: Path, options: BatchOptions, reference_file,
               reference_scene, owner: str | None) -> Reference | None:
        """Where a new batch's reference comes from; raises BatchInputError naming the field."""
        if options.own_scene:
            return Reference(kind="own_scene")
        if reference_file is not None:
            try:
                image = grading.load_reference(reference_file)
            except (grading.ReferenceImageError, OSError, ValueError) as err:
                raise BatchInputError([f"reference: {err}"]) from None
            root.mkdir(parents=True, exist_ok=True)
            write_durably(root / "reference.npy", lambda tmp: np.save(tmp, image))
            self._images[batch_id] = image
            return Reference(kind="file", path=str(root / "reference.npy"))
        if reference_scene is not None:
            data = reference_scene.model_dump(mode="json")
            data["render"]["spp"] = self.settings.batch_reference_spp
            scene = parse_scene(data)
            over = scene_limits(scene, self.settings, "reference")
            if over:
                raise BatchInputError(over)
            job = self.jobs.create(scene, f"batch {batch_id}: reference", options.priority + 1,
                                   options.tile_size, None, None, [], owner=owner,
                                   job_id=f"{batch_id}-reference")
            return Reference(kind="job", job_id=job.id)
        if options.reference_job is not None:
            try:
                self.jobs.get(options.reference_job)
            except JobNotFound:
                raise BatchInputError([f"reference_job: no job {options.reference_job!r}"]) from None
            return Reference(kind="job", job_id=options.reference_job)
        return None

    def image(self, batch: Batch) -> tuple[bool, np.ndarray | None]:
        """(ready, image): ready is False while a reference job still renders; image None when
        there is no reference or it failed."""
        ref = batch.record.reference
        if ref is None:
            return True, None
        if ref.kind == "own_scene":
            return True, None   # each submission's job is its own reference (BatchWatcher)
        if batch.id in self._images:
            return True, self._images[batch.id]
        if ref.kind == "file":
            self._images[batch.id] = np.load(ref.path)
            return True, self._images[batch.id]
        try:
            job = self.jobs.get(ref.job_id)
        except JobNotFound:
            self._images[batch.id] = None
            return True, None
        if job.status not in FINISHED:
            return False, None
        image = self.jobs.film_image(ref.job_id) if job.status == JobStatus.done else None
        self._images[batch.id] = None if image is None else grading.check_reference(image)
        return True, self._images[batch.id]
