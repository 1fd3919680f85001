"""One shard of an interaction dataset (``python -m core data`` writes them; the
diffusion model and the interaction field train on them).

A shard is one ``.npz`` holding N samples that share a table of K objects:

    states        (N, F, 336) float32  motion in the person canonical frame of its first
                                        pose (``core.motion.pose_state``), F = 150 at 30 fps
    offsets       (N, 22, 3)  float32  the skeleton's rest offsets, metres
    object_index  (N,)        int64    row of the object table
    object_pose   (N, 4, 4)   float32  R_o: object canonical frame -> person canonical frame
    anchor_id     (N,)        int64    which anchor pose the motion ends in
    object_points (K, P, 3)   float32  each object's surface points in its canonical frame
    object_kind   (K,)        str      library kind ("chair", "box", ...) or "user"
    action        ()          str      "sit" or "lift"
    fps           ()          float64

The body-shape condition is the skeleton's bone lengths (computed from ``offsets``); the
start pose is ``states[:, 0]``. Shards are written atomically (temp file + rename), so a
shard file that exists is complete.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import MotionFormatError
from core.motion.pose_state import STATE_SIZE

ACTIONS = ("sit", "lift")


@dataclass(frozen=True)
class InteractionShard:
    states: np.ndarray
    offsets: np.ndarray
    object_index: np.ndarray
    object_pose: np.ndarray
    anchor_id: np.ndarray
    object_points: np.ndarray
    object_kind: np.ndarray
    action: str
    fps: float = 30.0

    def __post_init__(self):
        n = self.states.shape[0]
        if self.states.ndim != 3 or self.states.shape[-1] != STATE_SIZE:
            raise MotionFormatError(f"states must be (N, F, {STATE_SIZE}), got {self.states.shape}")
        expect = {"offsets": (n, 22, 3), "object_index": (n,), "object_pose": (n, 4, 4), "anchor_id": (n,)}
        for name, shape in expect.items():
            if getattr(self, name).shape != shape:
                raise MotionFormatError(f"{name} must be {shape}, got {getattr(self, name).shape}")
        k = self.object_points.shape[0]
        if self.object_points.ndim != 3 or self.object_points.shape[-1] != 3 or self.object_kind.shape != (k,):
            raise MotionFormatError("object_points must be (K, P, 3) with one object_kind per object")
        if n and (self.object_index.min() < 0 or self.object_index.max() >= k):
            raise MotionFormatError("object_index points outside the object table")
        if self.action not in ACTIONS:
            raise MotionFormatError(f"action must be one of {ACTIONS}, got {self.action!r}")

    def __len__(self) -> int:
        return self.states.shape[0]

    @property
    def bone_lengths(self) -> np.ndarray:
        """(N, 21) the body-shape condition."""
        return np.linalg.norm(self.offsets[:, 1:], axis=-1)

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(
            tmp,
            states=self.states.astype(np.float32), offsets=self.offsets.astype(np.float32),
            object_index=self.object_index.astype(np.int64), object_pose=self.object_pose.astype(np.float32),
            anchor_id=self.anchor_id.astype(np.int64), object_points=self.object_points.astype(np.float32),
            object_kind=np.asarray(self.object_kind).astype(str), action=np.array(self.action), fps=np.float64(self.fps),
        )
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "InteractionShard":
        try:
            with np.load(os.fspath(path), allow_pickle=False) as d:
                return cls(
                    d["states"], d["offsets"], d["object_index"], d["object_pose"], d["anchor_id"],
                    d["object_points"], d["object_kind"], str(d["action"]), float(d["fps"]),
                )
        except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise MotionFormatError(f"cannot read dataset shard {os.fspath(path)!r}: {exc}") from exc


def concatenate_shards(shards: list[InteractionShard]) -> InteractionShard:
    """Join shards of one action; object tables are stacked and indices shifted."""
    if not shards:
        raise MotionFormatError("no shards to join")
    actions = {s.action for s in shards}
    if len(actions) != 1:
        raise MotionFormatError(f"cannot join shards of different actions: {sorted(actions)}")
    shift = np.cumsum([0] + [s.object_points.shape[0] for s in shards[:-1]])
    return InteractionShard(
        np.concatenate([s.states for s in shards]),
        np.concatenate([s.offsets for s in shards]),
        np.concatenate([s.object_index + k for s, k in zip(shards, shift)]),
        np.concatenate([s.object_pose for s in shards]),
        np.concatenate([s.anchor_id for s in shards]),
        np.concatenate([s.object_points for s in shards]),
        np.concatenate([s.object_kind for s in shards]),
        shards[0].action,
        shards[0].fps,
    )


def dataset_files(directory: str | os.PathLike) -> list[Path]:
    """The finished ``shard-*.npz`` files of a dataset folder, in name order."""
    files = sorted(Path(directory).glob("shard-*.npz"))
    files = [f for f in files if not f.name.endswith(".tmp.npz")]
    if not files:
        raise MotionFormatError(f"no dataset shards (shard-*.npz) in {os.fspath(directory)!r}")
    return files


def load_dataset_dir(directory: str | os.PathLike) -> InteractionShard:
    """Every ``shard-*.npz`` of a dataset folder, joined in name order (in memory; for
    large folders see ``core.factory.data.mapped.open_dataset_dir``)."""
    return concatenate_shards([InteractionShard.load(f) for f in dataset_files(directory)])
