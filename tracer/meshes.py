"""Meshes as arrays: reading mesh files (trimesh), splitting faces, applying transforms.

Everything here works on numpy arrays and raises ValueError with the rule; tracer.scene turns
that into a field error (``objects[3].file: ...``). No filesystem access happens after a scene
has been validated: the triangles live on the validated Scene.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from . import constants as C


def limit(default: int, env: str) -> int:
    """A limit from the environment variable env if set (an integer), else default."""
    value = os.environ.get(env)
    if value is None:
        return default
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"{env}={value!r} is not an integer") from None


def rotation(degrees) -> np.ndarray:
    """Rz Ry Rx: rotation about X, then Y, then Z (degrees, right-handed)."""
    rx, ry, rz = (math.radians(a) for a in degrees)
    x = np.array([[1, 0, 0], [0, math.cos(rx), -math.sin(rx)], [0, math.sin(rx), math.cos(rx)]])
    y = np.array([[math.cos(ry), 0, math.sin(ry)], [0, 1, 0], [-math.sin(ry), 0, math.cos(ry)]])
    z = np.array([[math.cos(rz), -math.sin(rz), 0], [math.sin(rz), math.cos(rz), 0], [0, 0, 1]])
    return z @ y @ x


def transform_vertices(vertices: np.ndarray, faces: np.ndarray, scale, rotate, translate):
    """(vertices, faces) with p' = translate + R (scale * p). A mirroring scale reverses the
    winding so that faces wound outward stay outward (glass tells inside from it)."""
    s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    m = rotation(rotate) @ np.diag(s)
    out = vertices @ m.T + np.asarray(translate, dtype=np.float64)
    if np.linalg.det(m) < 0:
        faces = faces[:, ::-1]
    return out, faces


def split_faces(faces: list) -> np.ndarray:
    """Faces of 3 or 4 indices -> triangles (m, 3); a quad i,j,k,l -> ijk, ikl."""
    tris = [f for f in faces if len(f) == 3]
    quads = [f for f in faces if len(f) == 4]
    out = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    if quads:
        q = np.asarray(quads, dtype=np.int64)
        out = np.concatenate([out, q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return out


def fan_split(polygons) -> np.ndarray:
    """Polygons (sequences of >= 3 indices) -> triangles (m, 3): i,j,k,l,... -> ijk, ikl, ..."""
    out = [(f[0], f[j], f[j + 1]) for f in polygons for j in range(1, len(f) - 1)]
    return np.asarray(out, dtype=np.int64).reshape(-1, 3)


def _read_ply_polygons(path: Path, name: str, first_error: Exception):
    import plyfile
    try:
        ply = plyfile.PlyData.read(str(path))
        v = ply["vertex"]
        vertices = np.stack([np.asarray(v[c], dtype=np.float64) for c in "xyz"], axis=1)
        face = ply["face"]
        key = "vertex_indices" if "vertex_indices" in face.data.dtype.names else "vertex_index"
        polygons = face[key]
    except Exception as err:
        raise ValueError(f"cannot read {name!r} as a mesh: {type(first_error).__name__}: "
                         f"{first_error} (and as a PLY: {type(err).__name__}: {err})") from None
    if any(len(f) < 3 for f in polygons):
        raise ValueError(f"{name!r} has a face of fewer than 3 vertices")
    return vertices, fan_split(polygons)


def resolve_inside(base_dir: Path, name: str) -> Path:
    """The file name names inside base_dir (symlinks resolved), or ValueError."""
    if Path(name).is_absolute():
        raise ValueError("must be a relative path (inside the scene's folder), not an absolute one")
    base = Path(base_dir).resolve()
    path = (base / name).resolve()
    if not path.is_relative_to(base):
        raise ValueError(f"{name!r} leaves the scene's folder")
    return path


def load_mesh_file(base_dir: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64, faces (m, 3) int64) of an OBJ or PLY file inside base_dir."""
    vertices, faces, _ = load_mesh_file_uv(base_dir, name)
    return vertices, faces


def checked_file(base_dir: Path, name: str, suffixes: tuple, max_bytes: int, max_bytes_env: str) -> Path:
    """The file a scene names (mesh, texture, sky), inside base_dir, with one of suffixes, readable
    and within its byte limit (max_bytes, or the variable max_bytes_env): ValueError naming the
    file and the rule otherwise. One set of rules and words for every file a scene brings."""
    path = resolve_inside(base_dir, name)
    if path.suffix.lower() not in suffixes:
        raise ValueError(f"must be one of {', '.join(suffixes)} (got {path.suffix or 'no suffix'!r})")
    if not path.is_file():
        raise ValueError(f"{name!r} does not exist (or is not a file)")
    try:
        size = path.stat().st_size
        with open(path, "rb"):
            pass
    except OSError as err:
        raise ValueError(f"cannot read {name!r}: {err.strerror}") from None
    limit_bytes = limit(max_bytes, max_bytes_env)
    if size > limit_bytes:
        raise ValueError(f"{name!r} has {size} bytes, more than the limit of {limit_bytes} "
                         f"({max_bytes_env})")
    return path


def load_mesh_file_uv(base_dir: Path, name: str):
    """load_mesh_file and the file's texture coordinates per vertex ((n, 2) float64, or None):
    OBJ vt with v flipped (v = 1 - vt's v: OBJ counts from the bottom, Mitsuba's and our (0, 0)
    is an image's top-left), a PLY's u/v (or s/t) as they are (Mitsuba reads them so)."""
    uvs = None
    path = checked_file(base_dir, name, C.MESH_FILE_SUFFIXES, C.MAX_MESH_FILE_BYTES,
                        C.MAX_MESH_FILE_BYTES_ENV)
    import trimesh  # heavy: only scenes with mesh files pay for the import
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
        faces = np.asarray(getattr(mesh, "faces", np.empty((0, 3))), dtype=np.int64).reshape(-1, 3)
        vertices = np.asarray(getattr(mesh, "vertices", np.empty((0, 3))), dtype=np.float64).reshape(-1, 3)
        uv = getattr(getattr(mesh, "visual", None), "uv", None)
        if uv is not None and len(uv) == len(vertices):
            uvs = np.asarray(uv, dtype=np.float64).reshape(-1, 2).copy()
            if path.suffix.lower() == ".obj":
                uvs[:, 1] = 1.0 - uvs[:, 1]
    except ImportError as err:
        raise ValueError(f"cannot read {name!r}: a library trimesh needs is missing ({err})") from None
    except Exception as err:  # trimesh raises anything from ValueError to IndexError on bad files
        if path.suffix.lower() != ".ply":
            raise ValueError(f"cannot read {name!r} as a mesh: {type(err).__name__}: {err}") from None
        # trimesh 5.2 cannot read a binary PLY whose faces mix triangles and quads; plyfile reads
        # any PLY, and its polygons are fan-split here.
        vertices, faces = _read_ply_polygons(path, name, err)
    if len(faces) == 0:
        raise ValueError(f"{name!r} holds no triangles (not a mesh)")
    max_tris = limit(C.MAX_FILE_TRIANGLES, C.MAX_FILE_TRIANGLES_ENV)
    if len(faces) > max_tris:
        raise ValueError(f"{name!r} has {len(faces)} triangles, more than the limit of {max_tris} "
                         f"per file ({C.MAX_FILE_TRIANGLES_ENV})")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(f"{name!r} has a face index outside its {len(vertices)} vertices")
    return vertices, faces, uvs


def degenerate(triangles: np.ndarray) -> np.ndarray:
    """Mask of triangles (n, 3, 3) with zero area or a non-finite coordinate."""
    e = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    with np.errstate(invalid="ignore", over="ignore"):
        area2 = np.einsum("ij,ij->i", e, e)
    return ~(np.isfinite(triangles).all(axis=(1, 2)) & np.isfinite(area2) & (area2 > 0.0))
