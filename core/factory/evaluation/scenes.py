"""Seeded test scenes for ``python -m core eval``: an object, where it stands relative to
the person, and the person's start pose.

Two sources:

* ``scenes_from_dataset(DIR)`` -- a held-out split of ``python -m core data`` (its
  ``val`` folder): each scene takes one motion's fitted object (rebuilt from the shard's
  JSON), its start pose (a pose the time-reversed motion model reached: the paper's
  "random start pose from the motion model") and its object placement turned by up to
  20 degrees about the person, with the distance rescaled by 0.85-1.15 and kept in 1-5 m.
* ``scenes_from_library(action)`` -- no dataset needed: a random library object of the
  action (chairs, stools, benches, sofas... / boxes, crates, suitcases...), 1-5 m in
  front of the person within 45 degrees of its facing, its front turned towards the
  person within 60 degrees; the start pose is the model's default standing pose.

Every scene is in the person's canonical frame (the pose-state frame): R_o maps the
object's canonical frame there, and the metrics are computed in the object's frame.
``TestScene.request`` turns a scene into the request the add-on would make
(``core.generate``), in one of two world frames:

* ``front="given"`` -- the world is the person's canonical frame and the request names
  the object's true canonical frame (``object_frame``): the path is measured with the
  front known;
* ``front="auto"`` -- the world is the object's canonical frame (the object upright and
  axis-aligned, as a chair stands in a scene) and the request gives only the mesh, as
  the add-on does: the candidates spread over the four fronts and the ranking picks.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InputError, MotionFormatError
from core.generate import GenerationRequest

MIN_START_M, MAX_START_M = 1.0, 5.0


@dataclass(frozen=True)
class TestScene:
    """One scene.

    vertices (V, 3), faces (T, 3): the object mesh in its canonical frame.
    object_pose (4, 4): R_o, object canonical frame -> person canonical frame.
    start_pose (336,): the first pose state; offsets (22, 3): the skeleton.
    kind: the object's kind; source: where the scene came from (for the report).
    """

    vertices: np.ndarray
    faces: np.ndarray
    object_pose: np.ndarray
    start_pose: np.ndarray
    offsets: np.ndarray
    kind: str
    source: str

    @property
    def start_distance(self) -> float:
        """Horizontal distance from the person's start (the origin) to the object, m."""
        return float(np.linalg.norm(self.object_pose[:2, 3]))

    def world_from_object(self, front: str = "given") -> np.ndarray:
        """(4, 4) the object's true canonical frame in the request's world (module docstring)."""
        return np.asarray(self.object_pose, np.float64) if front == "given" else np.eye(4)

    def request(self, action: str, seed: int, num_samples: int, front: str = "given") -> GenerationRequest:
        """The request the add-on would make for this scene (see the module docstring)."""
        offsets, start = np.asarray(self.offsets, np.float64), np.asarray(self.start_pose, np.float32)
        if front == "given":
            pose = np.asarray(self.object_pose, np.float64)
            vertices = np.asarray(self.vertices, np.float64) @ pose[:3, :3].T + pose[:3, 3]
            return GenerationRequest(action=action, vertices=vertices, faces=self.faces, start_xy=(0.0, 0.0),
                                     facing_deg=0.0, num_samples=num_samples, seed=seed, object_frame=pose,
                                     skeleton_offsets=offsets, start_state=start)
        if front != "auto":
            raise InputError(f"a scene's front is 'given' or 'auto', got {front!r}")
        person = np.linalg.inv(np.asarray(self.object_pose, np.float64))   # person canonical -> object frame
        yaw = math.degrees(math.atan2(-person[0, 1], person[1, 1]))
        return GenerationRequest(action=action, vertices=np.asarray(self.vertices, np.float64), faces=self.faces,
                                 start_xy=(float(person[0, 3]), float(person[1, 3])), facing_deg=yaw,
                                 num_samples=num_samples, seed=seed, front="auto", skeleton_offsets=offsets,
                                 start_state=start)


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def _shard_json(npz: str) -> dict:
    path = Path(npz).with_suffix(".json")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MotionFormatError(f"cannot read the shard description {os.fspath(path)!r}: {exc}") from exc


def scenes_from_dataset(directory: str | os.PathLike, count: int, seed: int = 0) -> list[TestScene]:
    """``count`` seeded scenes from a dataset split folder (see module docstring)."""
    from core.factory.anchors.objects import ObjectSpec
    from core.factory.data.mapped import open_dataset_dir
    from core.objects.point_cloud import MODEL_POINT_COUNT

    data = open_dataset_dir(directory, max_points=MODEL_POINT_COUNT)
    rng = np.random.default_rng(20_000 + seed)
    starts = data.states.starts
    scenes, specs = [], {}
    for _ in range(count):
        row = int(rng.integers(len(data)))
        shard = int(np.searchsorted(starts, row, side="right") - 1)
        if shard not in specs:
            specs[shard] = ObjectSpec.from_json(_shard_json(data.files[shard])["object"])
        vertices, faces = specs[shard].mesh()
        pose = _yaw(math.radians(rng.uniform(-20.0, 20.0))) @ data.object_pose[row].astype(np.float64)
        distance = float(np.linalg.norm(pose[:2, 3]))
        wanted = float(np.clip(distance * rng.uniform(0.85, 1.15), MIN_START_M, MAX_START_M))
        pose[:2, 3] *= wanted / max(distance, 1e-6)
        scenes.append(TestScene(
            np.asarray(vertices, np.float64), np.asarray(faces, np.int64), pose,
            data.states[row, 0].astype(np.float32), data.offsets[row].astype(np.float32),
            specs[shard].kind, f"{Path(data.files[shard]).name}#{row - int(starts[shard])}",
        ))
    return scenes


def scenes_from_library(action: str, count: int, start_state: np.ndarray, offsets: np.ndarray,
                        seed: int = 0) -> list[TestScene]:
    """``count`` seeded scenes with library objects (see module docstring).

    start_state (336,) and offsets (22, 3): the person (e.g. the model's default start).
    """
    from core.objects.library import OBJECT_KINDS, make_object

    kinds = [k for k, acts in OBJECT_KINDS.items() if action in acts]
    if not kinds:
        raise InputError(f"no library objects for action {action!r}")
    rng = np.random.default_rng(30_000 + seed)
    scenes = []
    for s in range(count):
        kind = kinds[int(rng.integers(len(kinds)))]
        obj = make_object(kind, int(rng.integers(1 << 30)))
        distance = rng.uniform(MIN_START_M, MAX_START_M)
        bearing = math.radians(rng.uniform(-45.0, 45.0))          # from the person's facing (+Y)
        where = np.array([-math.sin(bearing), math.cos(bearing)]) * distance
        # the object's front (+Y of its frame) points back at the person, give or take 60 degrees
        facing_back = math.atan2(where[0], -where[1])  # yaw that turns +Y into -where
        pose = _yaw(facing_back + math.radians(rng.uniform(-60.0, 60.0)))
        pose[:2, 3] = where
        scenes.append(TestScene(
            np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64), pose,
            np.asarray(start_state, np.float32), np.asarray(offsets, np.float32), kind, f"library:{kind}:{obj.seed}",
        ))
    return scenes
