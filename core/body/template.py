"""The shipped body template (made from Anny, see ``assets/README.md``) and one body of it.

``assets/body_template.npz`` holds S body shapes on one shared decimated, watertight
triangle mesh, in OUR rest pose: the T-pose of ``core.skeleton`` (facing +Y, Z up,
the person's left at -X), metres, the pelvis above the origin and the soles on z = 0.
Its arrays:

    vertices          (S, V, 3) float32  rest vertices per shape
    faces             (T, 3)    int32    shared triangles, wound outwards
    weights           (V, 22)   float32  skinning weights on our joints (rows sum to 1)
    rest_joints       (S, 22, 3) float64 rest joint positions per shape
    shape_names       (S,)      str
    phenotypes        (S, P)    float64  the Anny phenotype values each shape was made with
    phenotype_labels  (P,)      str
    joint_names       (22,)     str      must equal core.skeleton.JOINT_NAMES
    source            ()        str      provenance (Anny version, topology, decimation)
"""

from __future__ import annotations

import functools
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InputError, NiftyError
from core.skeleton import JOINT_NAMES, NUM_JOINTS, Skeleton

ASSET_PATH = Path(__file__).resolve().parent / "assets" / "body_template.npz"
DEFAULT_SHAPE = "average_male"


class BodyTemplateError(NiftyError):
    """The body template file is missing or damaged."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class BodyShape:
    """One body at rest, ready to pose.

    vertices (V, 3) float64 rest vertices; faces (T, 3) int64; weights (V, 22) float64;
    rest_joints (22, 3) float64; name: the template shape it came from.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    rest_joints: np.ndarray

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces, dtype=np.int64)
        w = np.asarray(self.weights, dtype=np.float64)
        j = np.asarray(self.rest_joints, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices must be (V, 3), got {v.shape}")
        if w.shape != (v.shape[0], NUM_JOINTS):
            raise ValueError(f"weights must be ({v.shape[0]}, {NUM_JOINTS}), got {w.shape}")
        if j.shape != (NUM_JOINTS, 3):
            raise ValueError(f"rest_joints must be ({NUM_JOINTS}, 3), got {j.shape}")
        for name, a in (("vertices", v), ("faces", f), ("weights", w), ("rest_joints", j)):
            object.__setattr__(self, name, _frozen(a))

    @property
    def num_vertices(self) -> int:
        return self.vertices.shape[0]

    @functools.cached_property
    def tensors(self) -> tuple:
        """(vertices (V, 3), weights (V, 22), rest_joints (22, 3)) as float64 torch tensors,
        made once (skinning many frames should not copy the arrays every call)."""
        import torch

        return tuple(torch.from_numpy(np.array(a)) for a in (self.vertices, self.weights, self.rest_joints))

    @functools.cached_property
    def skeleton(self) -> Skeleton:
        """The skeleton whose rest pose is this body's rest joints."""
        from core.body.skinning import offsets_from_rest_joints

        return Skeleton(offsets_from_rest_joints(self.rest_joints))

    def part(self, joints, min_weight: float = 0.5, outside: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vertices (S, 3), weights (S, 22), rest_joints (22, 3)) of the vertices skinned
        at least ``min_weight`` to ``joints`` (with ``outside``: less than that), ready
        for ``core.body.skinning.skin``."""
        mask = self.weights[:, list(joints)].sum(1) >= min_weight
        if outside:
            mask = ~mask
        return self.vertices[mask], self.weights[mask], self.rest_joints

    def adapted_to(self, skeleton: Skeleton) -> "BodyShape":
        """This body re-fitted to another skeleton (see ``core.body.adapt``)."""
        from core.body.adapt import adapt_rest_body

        vertices, joints = adapt_rest_body(self.vertices, self.weights, self.rest_joints, skeleton)
        return BodyShape(self.name, vertices, self.faces, self.weights, joints)


@dataclass(frozen=True, eq=False)
class BodyTemplate:
    """All shapes of the body template (see the module docstring for the arrays)."""

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    rest_joints: np.ndarray
    shape_names: tuple[str, ...]
    phenotypes: np.ndarray
    phenotype_labels: tuple[str, ...]
    source: str = ""

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float64)
        s = len(self.shape_names)
        if v.ndim != 3 or v.shape[0] != s or v.shape[2] != 3:
            raise ValueError(f"vertices must be ({s}, V, 3), got {v.shape}")
        object.__setattr__(self, "vertices", _frozen(v))
        object.__setattr__(self, "faces", _frozen(np.asarray(self.faces, dtype=np.int64)))
        object.__setattr__(self, "weights", _frozen(np.asarray(self.weights, dtype=np.float64)))
        object.__setattr__(self, "rest_joints", _frozen(np.asarray(self.rest_joints, dtype=np.float64)))
        object.__setattr__(self, "phenotypes", _frozen(np.asarray(self.phenotypes, dtype=np.float64)))
        object.__setattr__(self, "shape_names", tuple(self.shape_names))
        object.__setattr__(self, "phenotype_labels", tuple(self.phenotype_labels))

    @property
    def num_shapes(self) -> int:
        return len(self.shape_names)

    @property
    def num_vertices(self) -> int:
        return self.vertices.shape[1]

    def shape_index(self, shape: str | int) -> int:
        if isinstance(shape, (int, np.integer)):
            if not 0 <= int(shape) < self.num_shapes:
                raise InputError(f"body shape index {shape} is out of range 0..{self.num_shapes - 1}")
            return int(shape)
        try:
            return self.shape_names.index(shape)
        except ValueError:
            raise InputError(
                f"unknown body shape {shape!r}; the template has {', '.join(self.shape_names)}"
            ) from None

    def shape(self, shape: str | int = DEFAULT_SHAPE) -> BodyShape:
        """One shape of the template, by name or index."""
        i = self.shape_index(shape)
        return BodyShape(self.shape_names[i], self.vertices[i], self.faces, self.weights, self.rest_joints[i])

    def closest_shape(self, skeleton: Skeleton) -> str:
        """Name of the shape whose bone lengths are closest (relative, RMS) to ``skeleton``'s."""
        target = skeleton.bone_lengths
        errors = [np.sqrt(np.mean((self.shape(i).skeleton.bone_lengths / target - 1.0) ** 2)) for i in range(self.num_shapes)]
        return self.shape_names[int(np.argmin(errors))]


@functools.lru_cache(maxsize=4)
def _load_cached(path: str, mtime: float) -> BodyTemplate:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise BodyTemplateError(
            f"cannot read the body template {path!r} ({exc}); rebuild it with "
            "tools/build_body_template.py (see core/body/assets/README.md)"
        ) from exc
    missing = {"vertices", "faces", "weights", "rest_joints", "shape_names", "joint_names"} - set(arrays)
    if missing:
        raise BodyTemplateError(f"the body template {path!r} lacks {sorted(missing)}; rebuild it")
    if tuple(str(n) for n in arrays["joint_names"]) != JOINT_NAMES:
        raise BodyTemplateError(f"the body template {path!r} is skinned to other joints; rebuild it")
    # Stored as float32: renormalise in float64 so that rows sum to 1 to round-off and
    # identity rotations give the rest body back exactly.
    weights = arrays["weights"].astype(np.float64)
    weights /= weights.sum(axis=1, keepdims=True)
    return BodyTemplate(
        vertices=arrays["vertices"],
        faces=arrays["faces"],
        weights=weights,
        rest_joints=arrays["rest_joints"],
        shape_names=tuple(str(n) for n in arrays["shape_names"]),
        phenotypes=arrays.get("phenotypes", np.zeros((len(arrays["shape_names"]), 0))),
        phenotype_labels=tuple(str(n) for n in arrays.get("phenotype_labels", ())),
        source=str(arrays.get("source", "")),
    )


def load_body_template(path: str | os.PathLike | None = None) -> BodyTemplate:
    """Load (and cache) the body template; ``path`` defaults to the shipped asset."""
    p = Path(path) if path is not None else ASSET_PATH
    if not p.exists():
        raise BodyTemplateError(
            f"the body template {str(p)!r} is missing; build it with tools/build_body_template.py "
            "(see core/body/assets/README.md)"
        )
    return _load_cached(str(p.resolve()), p.stat().st_mtime)


def load_body_shape(shape: str | int = DEFAULT_SHAPE, skeleton: Skeleton | None = None) -> BodyShape:
    """One shape of the shipped template, adapted to ``skeleton`` when given (cached)."""
    body = _shape_cached(shape)
    return body if skeleton is None else _adapted_cached(body, skeleton.offsets.tobytes())


@functools.lru_cache(maxsize=16)
def _shape_cached(shape: str | int) -> BodyShape:
    return load_body_template().shape(shape)


@functools.lru_cache(maxsize=64)
def _adapted_cached(body: BodyShape, offsets_bytes: bytes) -> BodyShape:
    offsets = np.frombuffer(offsets_bytes, dtype=np.float64).reshape(NUM_JOINTS, 3)
    return body.adapted_to(Skeleton(offsets))
