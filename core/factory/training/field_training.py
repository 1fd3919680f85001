"""Training the interaction field on outputs of the trained diffusion model (the paper).

1. For every training motion and ``levels`` random noise levels k: noise the ground
   truth to step k and denoise it once with the trained denoiser. The last frame of the
   prediction is the "invalid" pose X, the ground truth's last frame the valid pose Y
   (both simplified, in the object's canonical frame).
2. Every training step draws a batch of (X, Y), applies a random rigid transform to X
   (a turn about the vertical through its root, a shift on the floor, a small lift),
   and fits F(X') ~ Y - X' with the L1 loss (one-cycle learning rate).

A multi-frame field (``FieldConfig.frames`` = T > 1, the paper's ablation) gets X as the
last T frames of the prediction, (T, 23, 3), moved by the same rigid transform; its
target is still the offset of the last frame.

The non-parametric ablation needs no training: its anchors are the Y poses.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field as dc_field

import numpy as np
import torch

from core.factory.data.shard import InteractionShard
from core.diffusion.conditions import conditions_from_shard
from core.diffusion.denoiser import Denoiser
from core.diffusion.schedule import NoiseSchedule
from core.factory.training.loop import DistInfo, TrainConfig, init_distributed, run_training, training_device
from core.field.model import FieldConfig, InteractionField, NearestAnchorField
from core.field.pose import (POSE_POINTS, ROOT_POINT, last_pose, simplified_last_pose, simplified_pose_window,
                             to_object_frame, window_to_object_frame)


@dataclass(frozen=True)
class FieldTrainConfig:
    train: TrainConfig = dc_field(default_factory=lambda: TrainConfig(lr=5e-5, one_cycle=True, weight_decay=0.0))
    levels: int = 8                  # noise levels per motion in the bank
    bank_motions: int = 4000         # motions (seeded sample) the bank is built from; 0 = all
    max_turn: float = math.pi        # radians, about the vertical through the root
    max_shift: float = 0.6           # metres on the floor
    max_lift: float = 0.1            # metres up or down
    untransformed_share: float = 0.25
    max_scale: float = 0.0           # the pose, its target and the object scaled together by 1 +- this
    # A share of each batch whose invalid pose is the valid pose itself moved a little
    # (turn, shift, lift below): guidance ends next to a valid pose, and the best of N is
    # chosen by the field there, so it must be precise within centimetres of it; the
    # denoised bank rarely lands that close (most noise levels are high).
    near_share: float = 0.0
    near_turn: float = math.radians(15)
    near_shift: float = 0.1
    near_lift: float = 0.06


@dataclass(frozen=True)
class FieldBank:
    """invalid: (M, N, 3) X, or for a multi-frame field the window (M, T, N, 3) ending in
    it; valid: (M, N, 3) Y (N = 23 pose points + the field's markers); rows: (M,) which
    motion (object)."""

    invalid: torch.Tensor
    valid: torch.Tensor
    rows: torch.Tensor


def valid_poses(shard: InteractionShard, rows=None, chunk: int = 512, markers: int = 0) -> torch.Tensor:
    """(R, 23 + markers, 3) the simplified last pose of each motion in ``rows`` (default all) in
    its object's canonical frame. Read ``chunk`` motions at a time (the root path is
    integrated over every frame, so whole motions are needed; a mapped dataset must not
    be read at once)."""
    rows = np.arange(len(shard)) if rows is None else np.asarray(rows, dtype=np.int64)
    out = []
    for start in range(0, len(rows), chunk):
        r = rows[start:start + chunk]
        states = torch.from_numpy(np.asarray(shard.states[r])).double()
        pose = simplified_last_pose(states, torch.from_numpy(shard.offsets[r]).double(), shard.fps, markers)
        out.append(to_object_frame(pose, torch.from_numpy(shard.object_pose[r]).double()).float())
    return torch.cat(out) if out else torch.zeros(0, POSE_POINTS + markers, 3)


def distinct_poses(poses: torch.Tensor, tolerance: float = 1e-3) -> torch.Tensor:
    """(N, 23, 3) -> (M, 23, 3) without repeats (every point within ``tolerance``
    metres), in first-seen order: the synthetic datasets end thousands of motions in the
    same few anchor poses."""
    keep, left = [], torch.ones(len(poses), dtype=torch.bool)
    while bool(left.any()):  # one pass per distinct pose: cheap, there are few
        i = int(left.nonzero()[0])
        keep.append(i)
        near = (poses - poses[i]).norm(dim=-1).amax(dim=-1) <= tolerance
        left &= ~near
    return poses[keep]


def bank_rows(n: int, count: int, seed: int) -> np.ndarray:
    """The motions a bank is built from: all of them, or a seeded sample of ``count``."""
    if count <= 0 or n <= count:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, count, replace=False))


@torch.no_grad()
def build_bank(shard: InteractionShard, denoiser: Denoiser, levels: int, seed: int, batch: int = 64,
               motions: int = 0, markers: int = 0, schedule: NoiseSchedule | None = None,
               frames: int = 1) -> FieldBank:
    """Noise each motion (all, or a seeded sample of ``motions``) to ``levels`` random
    steps, denoise once, keep the last poses (with ``markers`` body-surface markers; with
    ``frames`` > 1 the windows of the last ``frames`` poses).
    ``schedule``: the denoiser's (``core.diffusion.weights.load_schedule``); default the
    cosine schedule over its ``num_train_steps``."""
    g = torch.Generator().manual_seed(seed)
    k_total = denoiser.config.num_train_steps
    schedule = schedule or NoiseSchedule(k_total)
    chosen = torch.from_numpy(bank_rows(len(shard), motions, seed))
    rows = chosen.repeat_interleave(levels)
    valid = valid_poses(shard, chosen.numpy(), markers=markers).repeat_interleave(levels, dim=0)
    invalid = []
    denoiser.eval()
    for start in range(0, len(rows), batch):
        r = rows[start:start + batch]
        x0 = denoiser.normalize(torch.from_numpy(np.asarray(shard.states[r.numpy()])).float())
        k = torch.randint(0, k_total, (len(r),), generator=g)
        x_t = schedule.add_noise(x0, torch.randn(x0.shape, generator=g), k)
        cond = conditions_from_shard(shard, r.numpy())
        states = denoiser.denormalize(denoiser(x_t, k, cond))
        window = window_to_object_frame(simplified_pose_window(states, cond.offsets, shard.fps, markers, frames),
                                        cond.object_pose)
        invalid.append(window if frames > 1 else window[:, 0])
    return FieldBank(torch.cat(invalid), valid, rows)


def random_rigid(pose: torch.Tensor, config: FieldTrainConfig, g: torch.Generator, near: bool = False) -> torch.Tensor:
    """(B, N, 3) -> (B, N, 3): turned about the vertical through the root (point 22),
    shifted; a share of the batch is left as it is. ``near``: the small ranges
    (``near_turn`` ...), every pose moved. A window (B, T, N, 3) moves as one, about its
    last pose's root."""
    if pose.ndim == 4:
        b, t, n, _ = pose.shape
        flat = pose.reshape(b, t * n, 3)
        root = (t - 1) * n + ROOT_POINT
        moved = _rigid(flat, flat[:, root:root + 1], config, g, near)
        return moved.reshape(b, t, n, 3)
    return _rigid(pose, pose[:, ROOT_POINT:ROOT_POINT + 1], config, g, near)


def _rigid(pose: torch.Tensor, root: torch.Tensor, config: FieldTrainConfig, g: torch.Generator,
           near: bool) -> torch.Tensor:
    """(B, N, 3) points turned about the vertical through ``root`` (B, 1, 3) and shifted."""
    b = pose.shape[0]
    turn, across, lift, keep_share = ((config.near_turn, config.near_shift, config.near_lift, 0.0) if near else
                                      (config.max_turn, config.max_shift, config.max_lift, config.untransformed_share))
    angle = (torch.rand(b, generator=g) * 2 - 1) * turn
    shift = torch.cat([(torch.rand(b, 2, generator=g) * 2 - 1) * across,
                       (torch.rand(b, 1, generator=g) * 2 - 1) * lift], dim=1)
    keep = torch.rand(b, generator=g) < keep_share
    angle, shift = torch.where(keep, 0.0, angle), torch.where(keep[:, None], 0.0, shift)
    c, s = angle.cos(), angle.sin()
    rot = torch.zeros(b, 3, 3)
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    pivot = root.clone()
    pivot[..., 2] = 0
    return (pose - pivot) @ rot.transpose(1, 2) + pivot + shift[:, None]


def train_field(
    shard: InteractionShard,
    denoiser: Denoiser,
    field_config: FieldConfig | None,
    config: FieldTrainConfig = FieldTrainConfig(),
    out_dir: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = print,
    dist_info: DistInfo | None = None,
    schedule: NoiseSchedule | None = None,
):
    """Train a field (``field_config=None``: the non-parametric nearest-anchor field) on
    the outputs of ``denoiser`` (noised by its ``schedule``, see ``build_bank``)."""
    if field_config is None:
        return NearestAnchorField(distinct_poses(valid_poses(shard)))
    if field_config.frames > 1 and config.near_share > 0:
        raise ValueError("near_share moves the valid last pose, which has no window: "
                         "a multi-frame field trains with near_share = 0")
    dist_info = dist_info or init_distributed()
    bank = build_bank(shard, denoiser, config.levels, config.train.seed, motions=config.bank_motions,
                      markers=field_config.markers, schedule=schedule, frames=field_config.frames)
    torch.manual_seed(config.train.seed)
    field = InteractionField(field_config)
    # the field sees only its first points (config.points; local_points with local
    # features): gather those per batch
    seen = max(field_config.points, field_config.local_points if field_config.local else 0)
    table = torch.from_numpy(np.ascontiguousarray(shard.object_points[:, :seen])).float()
    object_of = torch.from_numpy(shard.object_index)
    dev = training_device(config.train)
    m = len(bank.rows)

    def loss_for_step(model, step: int, part: slice) -> torch.Tensor:
        g = torch.Generator().manual_seed(config.train.seed * 104729 + step)
        b = config.train.batch_size
        idx = torch.randint(0, m, (b,), generator=g)
        x = random_rigid(bank.invalid[idx], config, g)
        if config.near_share > 0:
            near = torch.rand(b, generator=g) < config.near_share
            x = torch.where(near[:, None, None], random_rigid(bank.valid[idx], config, g, near=True), x)
        target = bank.valid[idx] - last_pose(x)
        points = table[object_of[bank.rows[idx]]]
        # a world scaled about the object's floor origin is still a valid interaction (a
        # taller person on a taller seat): it teaches the field to read the object's
        # size instead of memorising the few training seats
        scale = 1 + (torch.rand(b, 1, 1, generator=g) * 2 - 1) * config.max_scale
        x = x * (scale[:, None] if x.ndim == 4 else scale)
        target, points = target * scale, points * scale
        x, target, points = x[part], target[part], points[part]
        return model(x.to(dev), target.to(dev), points.to(dev))  # forward = the L1 loss (DDP-friendly)

    run_training(field, loss_for_step, config.train, out_dir, dist_info, log)
    return field.cpu().eval()


def field_errors(field, bank: FieldBank, shard: InteractionShard) -> dict[str, float]:
    """Mean error of X + F(X) against Y on a bank (metres, per pose point)."""
    points = torch.from_numpy(shard.object_points[shard.object_index[bank.rows.numpy()]]).float()
    with torch.no_grad():
        pred = field.predict(bank.invalid, points)
    gap = bank.valid - last_pose(bank.invalid)
    if pred.ndim == 1:
        err = (pred - gap.flatten(1).norm(dim=-1)).abs().mean()
        return {"distance_l1": float(err)}
    return {"before_m": float(gap.norm(dim=-1).mean()), "after_m": float((gap - pred).norm(dim=-1).mean())}
