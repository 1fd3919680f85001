"""Small deterministic fixtures shared by the diffusion / sampler / field / training tests
(no CMU data needed): a procedural interaction shard and tiny models."""

from __future__ import annotations

import numpy as np
import torch

from core.factory.data.shard import InteractionShard
from core.diffusion.denoiser import Denoiser, DenoiserConfig
from core.factory.data.standin import Box, _frame_matrix, box_mesh
from core.objects.point_cloud import sample_surface_points
from core.motion.pose_state import pose_state_from_motion
from core.rotations import matrix_about_z
from core.skeleton import Skeleton

FRAMES = 30  # short motions keep the tests fast; the model's frames follow the data


def tiny_shard(n: int = 8, frames: int = FRAMES, seed: int = 0, action: str = "sit") -> InteractionShard:
    """n motions: a person walks forward along +Y with a slowly turning torso and
    lowers the pelvis at the end; a box stands under the last pelvis position."""
    rng = np.random.default_rng(seed)
    skel = Skeleton.template()
    states, poses, points, offsets = [], [], [], []
    for i in range(n):
        speed = rng.uniform(0.5, 1.2)
        t = np.arange(frames) / 30.0
        root = np.stack([np.zeros(frames), speed * t, 0.95 - 0.3 * np.clip(t - t[-1] + 0.4, 0, None)], axis=1)
        rot = np.repeat(np.eye(3)[None, None], frames, 0).repeat(22, 1)
        rot[:, 3] = matrix_about_z(0.2 * np.sin(3 * t + i))
        rot[:, 4] = np.asarray(matrix_about_z(0.1 * np.cos(2 * t)))
        s = pose_state_from_motion(torch.from_numpy(rot), torch.from_numpy(root), skel.offsets, 30.0).numpy()
        states.append(s)
        poses.append(_frame_matrix(root[-1, :2] - np.array([0.0, 0.05]), np.array([0.0, 1.0])))
        v, f = box_mesh([Box((0.0, 0.0, 0.25), (0.4, 0.4, 0.5))])
        points.append(sample_surface_points(v, f, 64, seed=seed * 100 + i))
        offsets.append(skel.offsets)
    return InteractionShard(
        np.asarray(states, np.float32), np.asarray(offsets, np.float32), np.arange(n), np.asarray(poses, np.float32),
        np.zeros(n, np.int64), np.asarray(points, np.float32), np.array(["box"] * n), action, 30.0,
    )


def tiny_config(**kw) -> DenoiserConfig:
    base = dict(frames=FRAMES, patch=5, d_model=32, layers=1, heads=2, dropout=0.0, fourier_features=8)
    base.update(kw)
    return DenoiserConfig(**base)


def tiny_denoiser(seed: int = 0, shard: InteractionShard | None = None, **kw) -> Denoiser:
    torch.manual_seed(seed)
    shard = shard if shard is not None else tiny_shard()
    from core.motion.normalization import NormalizationStats

    stats = NormalizationStats.from_states(shard.states)
    return Denoiser(tiny_config(**kw), stats.mean, stats.std).eval()
