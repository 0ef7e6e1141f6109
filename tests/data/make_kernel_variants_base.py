"""Writes kernel_variants_base.npz: a scene of every feature (two of feature_scenes.json, the
built-in rooms, cornell_quad and a finer-cut twin of it), rendered by the tracer in TREE, for
test_kernel_variants.py.

  .venv/bin/python tests/data/make_kernel_variants_base.py /path/to/checkout tests/data/kernel_variants_base.npz [--only NAME,...]

It was rendered by the commit before the kernels' compile split (f38ae00, every helper inlined
at Numba IR level), so the test showed that compiling helpers once and sharing them between
variants changes no bit; and again when the kernels' fused multiply-adds became explicit
(kernels.vec.fma), and when the samplers' azimuths moved to kernels.trig: both changed last
bits on purpose. Rerun it only when the images change on
purpose, with an empty kernel cache (PAINTFARM_CACHE_DIR), so each scene's own variant renders. With --only NAME[,NAME] it renders those cases
and keeps the file's other images (cases added later were rendered at f38ae00 the same way).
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
#: The cases' scenes from feature_scenes.json: feature sets other tests compile as well, so this
#: test adds few compiles of its own (the mirror and the planes are in the rooms).
FEATURE_SCENES = ["spheres_diffuse", "spheres_glass"]
#: Quads per box edge in cornell_grid: 6 faces x 2 x 2 x 2 triangles, with the quad light's two
#: and the sphere 51 bounded objects, past tracer.constants.BVH_MIN_OBJECTS (48).
GRID_QUADS = 2


def _subdivided_box(n: int) -> dict:
    """cornell_quad's unit box as a mesh of n x n quads a face (shared vertices, outward faces)."""
    vertices, index, faces = [], {}, []

    def vertex(p):
        p = tuple(float(c) for c in p)
        if p not in index:
            index[p] = len(vertices)
            vertices.append(list(p))
        return index[p]

    # Each face of the unit cube: a corner and two edge directions (x and z shifted by -0.5, as
    # the box's own vertices are); a quad whose normal points into the box is turned around.
    for corner, u, v in [((0, 0, 0), (1, 0, 0), (0, 0, 1)), ((0, 1, 0), (1, 0, 0), (0, 0, 1)),
                         ((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
                         ((0, 0, 0), (0, 1, 0), (0, 0, 1)), ((1, 0, 0), (0, 1, 0), (0, 0, 1))]:
        inward = [0.5 - c if d == 0 and e == 0 else 0.0 for c, d, e in zip(corner, u, v)]
        normal = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
        flip = sum(a * b for a, b in zip(normal, inward)) > 0
        for i in range(n):
            for j in range(n):
                quad = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
                points = [[corner[k] - 0.5 * (k != 1) + (a * u[k] + b * v[k]) / n
                           for k in range(3)] for a, b in quad]
                faces.append([vertex(p) for p in (points[::-1] if flip else points)])
    return {"vertices": vertices, "faces": faces}


def cases() -> dict[str, dict]:
    """name -> scene dict of every case the test renders."""
    scenes = json.loads((Path(__file__).parent / "feature_scenes.json").read_text())
    out = {name: scenes[name] for name in FEATURE_SCENES}
    for name in ["smallpaint.json", "smallpaint_lecture.json", "cornell.json"]:
        out[name] = load_scene(name).model_dump(mode="json")
    path = load_scene("smallpaint.json").model_dump(mode="json")
    path["render"]["integrator"] = "path"
    out["smallpaint.json:path"] = path
    # Triangles: cornell_quad (a quad light, a box mesh; the linear loop), and the same room with
    # the box cut finer, so the float64 BVH holds them.
    quad = json.loads((Path(__file__).parent / "cornell_quad.json").read_text())
    out["cornell_quad"] = quad
    grid = json.loads(json.dumps(quad))
    box = next(o for o in grid["objects"] if o["type"] == "mesh")
    box.update(_subdivided_box(GRID_QUADS))
    out["cornell_grid"] = grid
    for d in out.values():
        d["render"].update(SIZE)
    return out


if __name__ == "__main__":
    only = sys.argv[4].split(",") if sys.argv[3:4] == ["--only"] else None
    todo = {name: d for name, d in cases().items() if only is None or name in only}
    images = {name: render(parse_scene(d)).image() for name, d in todo.items()}
    if only is not None:
        with np.load(sys.argv[2]) as kept:
            images = {**{name: kept[name] for name in kept.files if name in cases()}, **images}
    np.savez_compressed(sys.argv[2], **images)
    print(f"wrote {sys.argv[2]}: {', '.join(sorted(images))}")
