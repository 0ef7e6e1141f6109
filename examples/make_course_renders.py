"""Make examples/course_renders: students' scenes with their own renders beside them, correct
and wrong, for an own_scene assignment (examples/renders_assignment.toml; docs/batches.md).

Every image is rendered by paintfarm's tracer (`paintfarm render`); a wrong one is rendered from
a scene that differs from the one handed in exactly as the student's renderer would (a light it
lost, a lamp it under-weights), or post-processed where the post-process IS the bug (double
gamma). Run from the repository root: `python examples/make_course_renders.py`.
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tracer import read_image, write_image  # noqa: E402

HERE = Path(__file__).resolve().parent / "course_renders"
SIZE = 48


def scene() -> dict:
    s = json.loads((ROOT / "tracer" / "scenes" / "smallpaint.json").read_text())
    s["name"] = "a room with two lamps"
    s["materials"]["lamp2"] = {"type": "diffuse", "albedo": [0, 0, 0], "emission": [30, 24, 16]}
    s["objects"].append({"type": "sphere", "center": [-1.6, -1.9, -4.2], "radius": 0.35,
                         "material": "lamp2"})
    s["render"] = {"width": SIZE, "height": SIZE, "spp": 64}
    return s


def render(data: dict, out: Path, spp: int, seed: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scene.json"
        path.write_text(json.dumps(data))
        subprocess.run([sys.executable, "-m", "service.cli", "render", str(path), "--spp", str(spp),
                        "--seed", str(seed), "--quiet", "-o", str(out)], cwd=ROOT, check=True)


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055).astype(np.float32)


def student(name: str) -> Path:
    folder = HERE / name
    folder.mkdir(exist_ok=True)
    (folder / "scene.json").write_text(json.dumps(scene(), indent=1) + "\n")
    return folder / "image.exr"


if __name__ == "__main__":
    render(scene(), student("ana"), 16, 101)                  # correct, noisy
    render(scene(), student("ben"), 256, 102)                 # correct, clean
    cai = student("cai")                                      # double gamma
    render(scene(), cai, 64, 103)
    write_image(cai, srgb(read_image(cai)))
    lost = scene()                                            # a lost light: the second lamp
    lost["objects"] = lost["objects"][:-1]
    render(lost, student("dev"), 64, 104)
    dim = scene()                                             # the lamp's radiance under-weighted
    dim["materials"]["lamp"]["emission"] = dim["materials"]["lamp"]["emission"] * 0.8
    render(dim, student("eli"), 64, 105)
    print("wrote", ", ".join(sorted(p.name for p in HERE.iterdir() if p.is_dir())))
