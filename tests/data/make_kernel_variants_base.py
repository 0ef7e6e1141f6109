"""Writes kernel_variants_base.npz: a scene of every feature set (feature_scenes.json, and the
built-in rooms), rendered by the tracer in TREE, for test_kernel_variants.py.

  .venv/bin/python tests/data/make_kernel_variants_base.py /path/to/checkout tests/data/kernel_variants_base.npz

It was rendered by the commit before the kernels' compile split (f38ae00, every helper inlined
at Numba IR level), so the test shows that compiling helpers once and sharing them between
variants changes no bit. Rerun it only when the images change on purpose.
"""
import json
import sys
from pathlib import Path

if __name__ == "__main__":  # the tree to render with (imported by the test, it is the test's own)
    sys.path.insert(0, sys.argv[1])

import numpy as np  # noqa: E402

from tests.helpers import render  # noqa: E402
from tracer import load_scene, parse_scene  # noqa: E402

SIZE = {"width": 24, "height": 24, "spp": 8}


def cases() -> dict[str, dict]:
    """name -> scene dict of every case the test renders."""
    out = json.loads((Path(__file__).parent / "feature_scenes.json").read_text())
    for name in ["smallpaint.json", "smallpaint_lecture.json", "cornell.json"]:
        out[name] = load_scene(name).model_dump(mode="json")
    path = load_scene("smallpaint.json").model_dump(mode="json")
    path["render"]["integrator"] = "path"
    out["smallpaint.json:path"] = path
    for d in out.values():
        d["render"].update(SIZE)
    return out


if __name__ == "__main__":
    images = {name: render(parse_scene(d)).image() for name, d in cases().items()}
    np.savez_compressed(sys.argv[2], **images)
    print(f"wrote {sys.argv[2]}: {', '.join(images)}")
