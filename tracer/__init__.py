"""paintfarm's tracer: a Numba path tracer with everything of smallpaint, physically normalised.

Public API: load_scene / parse_scene (validate), compile_scene (arrays + features),
render_tile (one rectangle x sample range), Film (accumulate, estimate error), write_image,
closest_hits (cast single rays), triangle_backend / embree_available (what triangles trace
through in this process: Embree 4, or the float64 BVH where it cannot load).
"""
from .compile import CompiledScene, Features, compile_scene
from .durable import check_file, fsync_dir, fsync_tree, sha256_file, write_bytes_durably, write_durably
from .embree import available as embree_available, describe as triangle_backend
from .film import Film, relmse
from .image_io import encode_image, read_image, to_display, write_image
from .rays import closest_hits
from .replay import Replay, replay
from .scene import (DEFAULT_SCENE, Scene, SceneError, builtin_scenes, error_path, inline_meshes, load_scene, parse_scene,
                    scene_path)
from .tiles import Rect, TileResult, TileState, pass_schedule, render_tile, tile_grid, warm_up

__all__ = ["check_file", "fsync_dir", "fsync_tree", "sha256_file", "write_bytes_durably", "write_durably", "DEFAULT_SCENE", "CompiledScene", "Features", "compile_scene", "Film", "relmse", "encode_image",
           "read_image", "to_display", "write_image", "Scene", "SceneError", "builtin_scenes",
           "load_scene", "parse_scene", "error_path", "Rect", "TileResult", "TileState", "pass_schedule",
           "render_tile", "tile_grid", "warm_up", "Replay", "replay",
           "scene_path", "inline_meshes", "closest_hits", "embree_available", "triangle_backend"]
