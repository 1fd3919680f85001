"""The motion-matching database: every frame of the real clips (and their mirror
images), with the features reverse matching compares.

Features of frame f, in f's own floor frame (origin under the pelvis, +Y its facing),
all lengths divided by the clip's leg length (pelvis height in the rest pose), so a
query from a different skeleton compares like with like:

    pose        10 joints' positions (pelvis, knees, ankles, toes, wrists, head)    30
    velocity    forward velocity (f -> f+1) of pelvis, toes, wrists, per second     15
    past        pelvis floor position 10, 20 and 30 frames earlier                   6
                pelvis height 15 and 30 frames earlier                               2
                facing direction 30 frames earlier (cos, sin of the yaw change)      2

A frame is a valid match when its clip holds the 30 frames before it and one after it.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from core.motion.canonical import facing_yaw
from core.rotations import matrix_from_quat
from core.skeleton import JOINT_INDEX, MIRROR_INDEX, forward_kinematics

POSE_JOINTS = tuple(JOINT_INDEX[n] for n in (
    "pelvis", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_foot", "right_foot",
    "left_wrist", "right_wrist", "head"))
VELOCITY_JOINTS = tuple(JOINT_INDEX[n] for n in ("pelvis", "left_foot", "right_foot", "left_wrist", "right_wrist"))
PAST_STEPS = (10, 20, 30)
HEIGHT_STEPS = (15, 30)
HISTORY = 30
FEATURE_SLICES = {
    "pose": slice(0, 30), "velocity": slice(30, 45), "past_xy": slice(45, 51),
    "past_height": slice(51, 53), "past_facing": slice(53, 55),
}
FEATURE_SIZE = 55
DEFAULT_CATEGORIES = ("sit", "lift", "locomotion", "idle")
DATABASE_VERSION = 1


def _rot_z_2d(yaw: np.ndarray) -> np.ndarray:
    """(...) -> (..., 2, 2) rotation of the floor plane by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def frame_features(joints: np.ndarray, leg: float, fps: float = 30.0) -> np.ndarray:
    """(F, 22, 3) joints of one clip -> (F, 55) features (rows without full context hold
    whatever clamped indices give; the database masks them)."""
    f_count = joints.shape[0]
    yaw = facing_yaw(joints)                                     # (F,)
    to_local = _rot_z_2d(-yaw)                                   # (F, 2, 2)
    pelvis = joints[:, 0]
    origin = np.concatenate([pelvis[:, :2], np.zeros((f_count, 1))], -1)
    rel = joints[:, POSE_JOINTS] - origin[:, None]
    rel_xy = np.einsum("fij,fkj->fki", to_local, rel[..., :2])
    pose = np.concatenate([rel_xy, rel[..., 2:]], -1).reshape(f_count, -1) / leg
    nxt = np.minimum(np.arange(f_count) + 1, f_count - 1)
    vel = (joints[nxt][:, VELOCITY_JOINTS] - joints[:, VELOCITY_JOINTS]) * fps
    vel_xy = np.einsum("fij,fkj->fki", to_local, vel[..., :2])
    velocity = np.concatenate([vel_xy, vel[..., 2:]], -1).reshape(f_count, -1) / leg / 4.0
    idx = np.arange(f_count)
    past = []
    for k in PAST_STEPS:
        prev = np.maximum(idx - k, 0)
        d = pelvis[prev, :2] - pelvis[:, :2]
        past.append(np.einsum("fij,fj->fi", to_local, d) / leg)
    heights = [pelvis[np.maximum(idx - k, 0), 2:3] / leg for k in HEIGHT_STEPS]
    dyaw = yaw[np.maximum(idx - HISTORY, 0)] - yaw
    facing = np.stack([np.cos(dyaw), np.sin(dyaw)], -1)
    return np.concatenate([pose, velocity] + past + heights + [facing], -1).astype(np.float32)


@dataclass
class MotionDatabase:
    """Flat arrays over all clips. ``quats`` (M, 22, 4) local rotations, ``root`` (M, 3),
    ``features`` (M, 55), ``valid`` (M,) bool, ``clip_id`` (M,), ``frame`` (M,) index in
    its clip, ``leg`` (M,) the clip's leg length, ``yaw`` (M,) facing yaw, ``names`` per
    clip id (a trailing ``~m`` marks a mirror image)."""

    quats: torch.Tensor
    root: torch.Tensor
    features: torch.Tensor
    valid: torch.Tensor
    clip_id: torch.Tensor
    frame: torch.Tensor
    leg: torch.Tensor
    yaw: torch.Tensor
    names: list[str]
    categories: list[str]

    def __len__(self) -> int:
        return self.features.shape[0]

    @classmethod
    def from_motions(cls, motions, names, categories, *, mirror: bool = True) -> "MotionDatabase":
        """``motions``: Motion objects at 30 fps on the floor (z = 0)."""
        parts = {k: [] for k in ("quats", "root", "features", "valid", "clip_id", "frame", "leg", "yaw")}
        out_names, out_cats = [], []
        for motion, name, cat in zip(motions, names, categories):
            variants = [(motion.rotations, motion.root_translation, motion.skeleton, name)]
            if mirror:
                # M R M with M = diag(-1, 1, 1) is the quaternion (w, x, -y, -z)
                q = motion.rotations[:, list(MIRROR_INDEX)] * np.array([1.0, 1.0, -1.0, -1.0])
                variants.append((q, motion.root_translation * np.array([-1.0, 1.0, 1.0]),
                                 motion.skeleton.mirrored(), name + "~m"))
            for quat, trans, skel, nm in variants:
                n = quat.shape[0]
                if n < HISTORY + 2:
                    continue
                rot = matrix_from_quat(quat.astype(np.float32))
                joints, _ = forward_kinematics(torch.from_numpy(rot), torch.from_numpy(trans.astype(np.float32)),
                                               skel.offsets)
                joints = joints.numpy().astype(np.float64)
                leg = skel.pelvis_height()
                cid = len(out_names)
                out_names.append(nm)
                out_cats.append(cat)
                parts["quats"].append(quat.astype(np.float32))
                parts["root"].append(trans.astype(np.float32))
                parts["features"].append(frame_features(joints, leg))
                v = np.zeros(n, bool)
                v[HISTORY:n - 1] = True
                parts["valid"].append(v)
                parts["clip_id"].append(np.full(n, cid, np.int64))
                parts["frame"].append(np.arange(n, dtype=np.int64))
                parts["leg"].append(np.full(n, leg, np.float32))
                parts["yaw"].append(facing_yaw(joints).astype(np.float32))
        arrays = {k: torch.from_numpy(np.concatenate(v)) for k, v in parts.items()}
        return cls(**arrays, names=out_names, categories=out_cats)

    @classmethod
    def from_mocap(cls, dataset, categories=DEFAULT_CATEGORIES, *, mirror: bool = True,
                   exclude_clips=(), cache_dir: str | os.PathLike | None = "default") -> "MotionDatabase":
        """The database of a MocapDataset's clips of ``categories``; cached on disk
        (``cache_dir``, default ~/.cache/nifty; None: no cache) keyed by the clips."""
        clips = [c for c in dataset.clips if c.info.category in categories and c.info.clip not in exclude_clips]
        digest = hashlib.sha256(f"matching-db-{DATABASE_VERSION}-{mirror}".encode())
        for c in clips:
            digest.update(c.info.clip.encode() + c.info.category.encode())
            digest.update(np.ascontiguousarray(c.motion.rotations[::7]).tobytes())
            digest.update(np.ascontiguousarray(c.motion.root_translation[::7]).tobytes())
        path = None
        if cache_dir is not None:
            from core.factory.mocap.cached_set import default_cache_dir

            root = default_cache_dir() if cache_dir == "default" else Path(cache_dir)
            path = root / f"matching-db-{digest.hexdigest()[:16]}.npz"
            if path.exists():
                try:
                    return cls.load(path)
                except Exception:
                    path.unlink(missing_ok=True)
        db = cls.from_motions([c.motion for c in clips], [c.info.clip for c in clips],
                              [c.info.category for c in clips], mirror=mirror)
        if path is not None:
            try:
                db.save(path)
            except OSError:
                pass
        return db

    _ARRAYS = ("quats", "root", "features", "valid", "clip_id", "frame", "leg", "yaw")

    def save(self, path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
        np.savez(tmp, names=np.array(self.names), categories=np.array(self.categories),
                 **{k: getattr(self, k).numpy() for k in self._ARRAYS})
        os.replace(tmp, path)

    @classmethod
    def load(cls, path) -> "MotionDatabase":
        with np.load(path, allow_pickle=False) as d:
            arrays = {k: torch.from_numpy(d[k]) for k in cls._ARRAYS}
            return cls(**arrays, names=[str(x) for x in d["names"]], categories=[str(x) for x in d["categories"]])

    def rotation_matrices(self, index: torch.Tensor) -> torch.Tensor:
        """(...) flat frame indices -> (..., 22, 3, 3) float32."""
        return matrix_from_quat(self.quats[index])
