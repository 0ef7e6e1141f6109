"""One submission made ready to render: its scene read and validated (every error as "field:
rule", as /jobs reports them), the batch's budget applied (spp and size caps), its seed derived,
and, for own-scene assignments, the student's own render found beside it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tracer import SceneError, compile_scene, parse_scene

from service.config import STUDENT_REFERENCE_SPP, Settings
from service.course.assignment import scene_features
from service.course.batch_records import BatchOptions, submission_seed
from service.course.submissions import Submission
from service.jobs.job_files import scene_data
from service.jobs.limits import scene_errors, scene_limits
from service.jobs.uploads import UploadRefused


def capped_size(w: int, h: int, cap: tuple[int, int]) -> tuple[int, int]:
    scale = min(cap[0] / w, cap[1] / h)
    return max(1, round(w * scale)), max(1, round(h * scale))


@dataclass
class Prepared:
    scene: object | None        # tracer.Scene, as it will render
    errors: list[str]
    notes: list[str]
    warnings: list[str]
    features: dict | None = None
    #: The student's own render (own_scene assignments), copied with the submission.
    student_image: Path | None = None


#: A student's own render beside its scene: the first of these names found in the folder.
STUDENT_IMAGE_NAMES = ("image.exr", "render.exr", "image.png", "render.png")


def student_image(folder: Path | None) -> Path | None:
    if folder is None:
        return None
    for name in STUDENT_IMAGE_NAMES:
        if (folder / name).is_file():
            return folder / name
    found = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in (".exr", ".png"))
    return found[0] if found else None


def prepare(sub: Submission, options: BatchOptions, settings: Settings) -> Prepared:
    """One submission as the scene that will render (budget applied, seed derived), or its
    errors: every error as "field: rule", as /jobs reports them."""
    if sub.errors or sub.scene_file is None:
        return Prepared(None, sub.errors or ["submission: no scene file"], [], [])
    try:
        data = scene_data(sub.scene_file.read_bytes())
    except UploadRefused as err:
        return Prepared(None, err.errors, [], [])
    base = sub.scene_file.parent
    try:
        scene = parse_scene(data, base_dir=base)
    except SceneError as err:
        return Prepared(None, scene_errors(err), [], [])
    notes = []
    data = scene.model_dump(mode="json")
    r = data["render"]
    image_file = None
    if options.own_scene:
        # The job renders the reference of the student's scene: at the reference's spp, at the
        # scene's own size (the student's image must be compared pixel for pixel).
        image_file = student_image(sub.scene_file.parent)
        if image_file is None:
            return Prepared(None, ["submission: no render (expected image.exr, or image.png in "
                                   "sRGB, beside the scene)"], [], [])
        r["spp"] = options.spp or STUDENT_REFERENCE_SPP
        notes.append(f"reference of the student's scene rendered at {r['spp']} spp")
    elif options.spp is not None and r["spp"] > options.spp:
        notes.append(f"spp capped from {r['spp']} to {options.spp} (--spp {options.spp})")
        r["spp"] = options.spp
    cap = None if options.own_scene else options.size_cap()
    if cap and (r["width"] > cap[0] or r["height"] > cap[1]):
        w, h = capped_size(r["width"], r["height"], cap)
        notes.append(f"size capped from {r['width']}x{r['height']} to {w}x{h} (--size {options.size})")
        r["width"], r["height"] = w, h
    r["seed"] = submission_seed(options.seed, sub.student)
    try:
        scene = parse_scene(data, base_dir=base)
    except SceneError as err:
        return Prepared(None, scene_errors(err), notes, [])
    over = scene_limits(scene, settings)
    if over:
        return Prepared(None, over, notes, [])
    return Prepared(scene, [], notes, list(compile_scene(scene).warnings), scene_features(scene),
                    image_file)
