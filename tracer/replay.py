"""Replay one sample: the same radiance the renderer computed for (pixel, sample index), with
the path that produced it, vertex by vertex. The way to debug an invalid sample."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import constants as C
from .compile import CompiledScene
from .embree import attach
from .kernels import codes
from .specialise import first_run, rendering_variant, tile_kernel
from .tiles import TileState

MATERIAL_NAMES = {codes.MAT_DIFFUSE: "diffuse", codes.MAT_MIRROR: "mirror",
                  codes.MAT_GLASS: "glass", codes.MAT_CONDUCTOR: "conductor",
                  codes.MAT_ROUGH_GLASS: "rough glass"}


@dataclass
class Vertex:
    depth: int
    object_id: int
    t: float
    point: tuple[float, float, float]
    material: str
    throughput: tuple[float, float, float]
    radiance: tuple[float, float, float]


@dataclass
class Replay:
    pixel: tuple[int, int]
    sample: int
    radiance: tuple[float, float, float]
    rays: int
    vertices: list[Vertex]

    def format(self) -> str:
        r = self.radiance
        lines = [f"pixel ({self.pixel[0]}, {self.pixel[1]}) sample {self.sample}: radiance "
                 f"({r[0]:.6g}, {r[1]:.6g}, {r[2]:.6g}), {self.rays} rays"]
        for v in self.vertices:
            lines.append(
                f"  depth {v.depth:3d}  object {v.object_id:3d} ({v.material:7s})  t {v.t:.6g}  "
                f"at ({v.point[0]:.6g}, {v.point[1]:.6g}, {v.point[2]:.6g})  throughput "
                f"({v.throughput[0]:.4g}, {v.throughput[1]:.4g}, {v.throughput[2]:.4g})  "
                f"radiance ({v.radiance[0]:.4g}, {v.radiance[1]:.4g}, {v.radiance[2]:.4g})")
        return "\n".join(lines)


def replay(scene: CompiledScene, x: int, y: int, sample: int, max_vertices: int = 64) -> Replay:
    if not (0 <= x < scene.width and 0 <= y < scene.height):
        raise ValueError(f"pixel ({x}, {y}) lies outside the {scene.width}x{scene.height} image")
    if sample < 0:
        raise ValueError("sample: must be >= 0")
    # The tile kernel itself on a 1x1 tile and one sample, its path written to the log: the
    # sample is computed as rendering computed it (the same bits on every variant).
    variant = rendering_variant(scene.features)
    log = np.full((max_vertices, C.PATH_LOG_FIELDS), np.nan)
    last = np.empty(3)
    sums = TileState.empty(1, 1)  # the 1x1 tile's sums, not read
    with first_run(variant):
        rays, _ = tile_kernel(variant)(
            scene.fparams, scene.iparams, attach(scene), scene.materials, x, y, 1, 1, sample, 1,
            sums.sum_a, sums.sum_b, sums.sum_sq, sums.count, np.zeros((1, 3), dtype=np.int64),
            log, last)
    vertices = [Vertex(int(row[0]), int(row[1]), float(row[2]), tuple(row[3:6]),
                       MATERIAL_NAMES.get(int(row[6]), "?"), tuple(row[7:10]), tuple(row[10:13]))
                for row in log if not np.isnan(row[0])]
    return Replay((x, y), sample, tuple(float(v) for v in last), int(rays), vertices)
