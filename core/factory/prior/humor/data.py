"""Training data: CMU clips played backwards, cut into windows, with foot contacts.

A clip of F frames (30 fps, floor at z = 0) is reversed in time, so "the next frame" of
the reversed clip is the previous frame of the real one and the model learns x_t ->
x_{t-1}. Each clip is also used mirrored left-right (as the matching database does).

A window of a rollout of L steps holds L + 2 consecutive reversed frames: frames 0 and 1
make the first input state (velocities 0 -> 1), frames 2 .. L + 1 are the targets.

Foot contacts (4 joints, ``core.skeleton.FOOT_JOINTS``: left/right ankle, left/right
toe): a joint is in contact when it is below its height threshold (ankle 10 cm: a
planted CMU ankle sits 5-8 cm above the floor; toe 5 cm) and its horizontal speed is
below 0.5 m/s (backward difference; frame 0 copies frame 1), HuMoR's rule with our
skeleton's ankle height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from core.motion.normalization import NormalizationStats
from core.factory.prior.humor.frames import frame_of, state_from_pair, to_local
from core.rotations import matrix_from_quat
from core.skeleton import FOOT_JOINTS, MIRROR_INDEX, forward_kinematics

CONTACT_HEIGHTS = (0.10, 0.10, 0.05, 0.05)   # m: left ankle, right ankle, left toe, right toe
CONTACT_SPEED = 0.5                           # m/s, horizontal
NORMALIZATION_PAIRS = 8192


def contact_labels(joints: torch.Tensor, fps: float = 30.0) -> torch.Tensor:
    """(..., F, 22, 3) world joints, F >= 2 -> (..., F, 4) float32 contact labels."""
    feet = joints[..., list(FOOT_JOINTS), :]
    speed = (feet[..., 1:, :, :2] - feet[..., :-1, :, :2]).norm(dim=-1) * fps
    speed = torch.cat([speed[..., :1, :], speed], -2)
    low = feet[..., 2] < torch.tensor(CONTACT_HEIGHTS, dtype=feet.dtype)
    return (low & (speed < CONTACT_SPEED)).float()


@dataclass(frozen=True)
class Window:
    """A batch of reversed windows: rot (N, L+2, 22, 3, 3), root (N, L+2, 3),
    offsets (N, 22, 3), contacts (N, L+2, 4)."""

    rot: torch.Tensor
    root: torch.Tensor
    offsets: torch.Tensor
    contacts: torch.Tensor

    def to(self, device) -> "Window":
        return Window(self.rot.to(device), self.root.to(device), self.offsets.to(device), self.contacts.to(device))


class ReversedClips:
    """All training clips, reversed, concatenated: ``rot`` (M, 22, 3, 3), ``root`` (M, 3),
    ``contacts`` (M, 4), ``offsets`` (C, 22, 3), clip ``starts`` / ``lengths`` (C,)."""

    def __init__(self, motions, *, mirror: bool = True, fps: float = 30.0):
        rots, roots, contacts, offsets, lengths = [], [], [], [], []
        for motion in motions:
            variants = [(motion.rotations, motion.root_translation, motion.skeleton.offsets)]
            if mirror:
                # M R M with M = diag(-1, 1, 1) is the quaternion (w, x, -y, -z)
                q = motion.rotations[:, list(MIRROR_INDEX)] * np.array([1.0, 1.0, -1.0, -1.0])
                variants.append((q, motion.root_translation * np.array([-1.0, 1.0, 1.0]),
                                 motion.skeleton.mirrored().offsets))
            for quat, trans, off in variants:
                rot = matrix_from_quat(torch.from_numpy(np.ascontiguousarray(quat[::-1], np.float32)))
                root = torch.from_numpy(np.ascontiguousarray(trans[::-1], np.float32))
                off_t = torch.from_numpy(np.asarray(off, np.float32))
                joints, _ = forward_kinematics(rot, root, off_t)
                rots.append(rot)
                roots.append(root)
                contacts.append(contact_labels(joints, fps))
                offsets.append(off_t)
                lengths.append(rot.shape[0])
        if not rots:
            raise ValueError("no clips to train on")
        self.rot = torch.cat(rots)
        self.root = torch.cat(roots)
        self.contacts = torch.cat(contacts)
        self.offsets = torch.stack(offsets)
        self.lengths = torch.tensor(lengths)
        self.starts = torch.cumsum(self.lengths, 0) - self.lengths
        self.fps = fps

    @classmethod
    def from_mocap(cls, dataset, categories, *, mirror: bool = True, max_clips: int = 0) -> "ReversedClips":
        clips = [c for c in dataset.clips if c.info.category in categories]
        if max_clips:
            clips = clips[:max_clips]
        return cls([c.motion for c in clips], mirror=mirror)

    @property
    def frames(self) -> int:
        return int(self.rot.shape[0])

    def sample(self, generator: torch.Generator, batch: int, steps: int) -> Window:
        """``batch`` windows of ``steps`` predicted steps (``steps + 2`` frames), clips
        drawn in proportion to how many windows they hold."""
        span = steps + 2
        room = (self.lengths - span + 1).clamp_min(0)
        if int(room.sum()) == 0:
            raise ValueError(f"no clip holds {span} frames")
        clip = torch.multinomial(room.double(), batch, replacement=True, generator=generator)
        start = (torch.rand(batch, generator=generator, dtype=torch.float64) * room[clip]).long()
        idx = (self.starts[clip] + start)[:, None] + torch.arange(span)[None]
        return Window(self.rot[idx], self.root[idx], self.offsets[clip], self.contacts[idx])


def first_pair_states(window: Window, fps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Teacher-forced (x_t, x_{t-1}) of each window's first step, both in x_t's frame:
    (N, 336) each."""
    yaw, origin = frame_of(window.rot[:, 1], window.root[:, 1], window.offsets)
    rot, root = to_local(window.rot[:, :3], window.root[:, :3], yaw, origin)
    x = state_from_pair(rot[:, 0], root[:, 0], rot[:, 1], root[:, 1], window.offsets, fps)
    y = state_from_pair(rot[:, 1], root[:, 1], rot[:, 2], root[:, 2], window.offsets, fps)
    return x, y


def normalization_for(clips: ReversedClips, seed: int = 0, pairs: int = NORMALIZATION_PAIRS) -> NormalizationStats:
    """Statistics of the targets x_{t-1} in x_t's frame over a seeded sample of pairs.
    (Targets, not inputs: the input's root is always at the origin facing +Y, which
    would floor those channels' spread and blow up the target's small offsets.)"""
    g = torch.Generator().manual_seed(seed)
    _, y = first_pair_states(clips.sample(g, pairs, 1), clips.fps)
    return NormalizationStats.from_states(y)
