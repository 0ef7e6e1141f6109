"""Writes no_triangles_base.npz: the scenes of test_scenes_without_triangles_render_bit_identical_
to_before, rendered by the tracer in TREE (a checkout of the code before triangles).

  .venv/bin/python tests/data/make_no_triangles_base.py /path/to/base/checkout tests/data/no_triangles_base.npz

Rerun it from the pre-triangles main whenever that code's images change on purpose (e.g. a new
default sampler), so the test keeps comparing with what the code without triangles renders.
"""
import sys

sys.path.insert(0, sys.argv[1])

import numpy as np  # noqa: E402

from tests.helpers import render  # noqa: E402
from tracer import load_scene, parse_scene  # noqa: E402

out = {}
for name in ["smallpaint.json", "smallpaint_lecture.json"]:
    for integrator in ["nee", "path"]:
        d = load_scene(name).model_dump(mode="json")
        if load_scene(name).render.sampler.value == "sobol":
            d["render"]["sampler"] = "halton"  # as the test renders it (it says why)
        d["render"].update(width=48, height=48, spp=8, integrator=integrator)
        out[f"{name}:{integrator}"] = render(parse_scene(d)).image()
np.savez(sys.argv[2], **out)
print(f"wrote {sys.argv[2]}: {', '.join(out)}")
