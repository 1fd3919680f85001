"""Reading an object mesh from a file, the one loader of every command (``sample --mesh``,
``metrics --mesh``): world metres, Z up, as Blender's world.

* glTF (``.gltf``, ``.glb``) is Y up by its specification (+Y up, +Z forward, metres): it is
  turned to Z up as Blender's glTF importer turns it, (x, y, z) -> (x, -z, y). Every other
  format (.obj, .ply, .stl, .off) is read as it is (Z up, metres), as the README says.
* Caps, checked before heavy work: a file over :data:`MAX_MESH_FILE_BYTES` is refused
  before it is parsed; a mesh over :data:`MAX_MESH_TRIANGLES` triangles or
  :data:`MAX_MESH_VERTICES` vertices before anything is computed from it (the generation
  only samples 5,000 surface points: decimate such a mesh first).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from core.errors import MeshError

#: A dense target works (4 million triangles: 0.5 s to read in the add-on); beyond this
#: the memory of the surface sampling and the distance queries grows to several GB.
MAX_MESH_TRIANGLES = 5_000_000
MAX_MESH_VERTICES = 5_000_000
#: No mesh file of MAX_MESH_TRIANGLES triangles is larger than this (an ASCII OBJ needs ~60 bytes a triangle).
MAX_MESH_FILE_BYTES = 1 << 30
Y_UP_SUFFIXES = (".gltf", ".glb")
#: glTF -> Blender: (x, y, z) Y up -> (x, -z, y) Z up (rows: the new axes).
GLTF_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def check_mesh_size(num_vertices: int, num_triangles: int, name: str = "the object") -> None:
    """MeshError when a mesh is over the caps (cheap: counts only)."""
    if num_triangles > MAX_MESH_TRIANGLES or num_vertices > MAX_MESH_VERTICES:
        raise MeshError(
            f"{name} has {num_triangles:,} triangles and {num_vertices:,} vertices: more than the "
            f"{MAX_MESH_TRIANGLES:,} triangles / {MAX_MESH_VERTICES:,} vertices NIFTY takes (it only samples "
            "5,000 points of the surface). Decimate it (in Blender: a Decimate modifier) or use a low-poly "
            "proxy of the object")


def _read_plain_obj(path: Path, size: int):
    """(vertices, faces) of a plain OBJ, or (None, None): not an OBJ, too large for the
    small reader, or one it does not take (trimesh reads it then)."""
    from core.geometry.obj_file import FAST_OBJ_BYTES, NotPlainObj, read_obj

    if path.suffix.lower() != ".obj" or size > FAST_OBJ_BYTES:
        return None, None
    try:
        vertices, faces = read_obj(path)
    except NotPlainObj:
        return None, None
    except OSError as exc:
        raise MeshError(f"cannot read mesh {path}: {exc}") from exc
    return (vertices, faces) if len(faces) else (None, None)


def _read_with_trimesh(path: Path):
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise MeshError(f"cannot read mesh {path}: {str(exc)[:300] or type(exc).__name__}") from exc
    return (np.asarray(getattr(mesh, "vertices", np.zeros((0, 3)))),
            np.asarray(getattr(mesh, "faces", np.zeros((0, 3)))))


def load_mesh_file(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64 metres Z up, faces (T, 3) int64) of a mesh file, every
    part merged (a glTF scene's node transforms applied). MeshError, saying what to do,
    for a missing, unreadable, empty or oversized file. A plain OBJ is read by
    ``obj_file.read_obj`` (no trimesh import: issue 18), every other file by trimesh."""
    path = Path(path)
    if not path.exists():
        raise MeshError(f"no mesh file {path}")
    if path.is_dir():
        raise MeshError(f"the mesh {path} is a folder: name a mesh file (.obj, .ply, .stl, .glb, ...)")
    size = path.stat().st_size
    if size > MAX_MESH_FILE_BYTES:
        raise MeshError(f"the mesh file {path} is {size / 2**30:.1f} GB, more than the {MAX_MESH_FILE_BYTES / 2**30:.0f} "
                        f"GB of a {MAX_MESH_TRIANGLES:,}-triangle mesh NIFTY takes: decimate it first")
    vertices, faces = _read_plain_obj(path, size)
    if vertices is None:
        vertices, faces = _read_with_trimesh(path)
    if faces.ndim != 2 or faces.shape[1:] != (3,) or len(faces) == 0 or vertices.ndim != 2 \
            or vertices.shape[1:] != (3,):
        raise MeshError(f"the mesh file {path} holds no triangles: is it a mesh (.obj, .ply, .stl, .glb, ...)?")
    check_mesh_size(len(vertices), len(faces), f"the mesh {path.name}")
    try:
        vertices = vertices.astype(np.float64)
        faces = faces.astype(np.int64)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"the mesh file {path} holds values that are not numbers: {exc}") from exc
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"the mesh file {path} has faces that index vertices that do not exist")
    if path.suffix.lower() in Y_UP_SUFFIXES:
        vertices = vertices @ GLTF_TO_Z_UP.T
    return vertices, faces
