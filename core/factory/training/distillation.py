"""Progressive distillation of the denoiser (Salimans & Ho 2022): a student that takes
one DDIM step where its teacher takes two.

The teacher's plan visits the training steps t_0 > t_1 > ... > t_{n-1} (the weights'
``defaults.json`` steps, e.g. 999, 666, 333, 0) and then the clean motion. The student
visits every other one (999, 333): from z_t at a student step t it must land, in one
DDIM update, where the teacher lands after two (t -> t' -> s). Its target is the clean
estimate that makes one update do that (the paper's eq. 8, written for the x0 model):

    z_s      = sqrt(abar_s) x~ + sqrt(1 - abar_s) (z_t - sqrt(abar_t) x~) / sqrt(1 - abar_t)
    =>  x~   = (z_s - c z_t) / (sqrt(abar_s) - c sqrt(abar_t)),   c = sqrt((1 - abar_s) / (1 - abar_t))

and, when the teacher's second step ends the plan (s = clean), x~ is the teacher's last
clean estimate. The student starts as the teacher's copy; z_t is a training motion
noised to t (the paper's recipe), the first pose known and kept as the sampler keeps it,
the object dropped on the same 10% of rows for both (so classifier-free guidance still
works on the student). Guidance is not part of the target: it runs on the student's
clean estimates when it samples, as on the teacher's.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from core.diffusion.conditions import conditions_from_shard
from core.diffusion.denoiser import Denoiser, EncodedConditions
from core.diffusion.schedule import NoiseSchedule, SamplingPlan
from core.factory.training.loop import DistInfo, TrainConfig, init_distributed, run_training, training_device


@dataclass(frozen=True)
class DistillConfig:
    """teacher_timesteps: the teacher's plan, descending (the student gets every other)."""

    teacher_timesteps: tuple[int, ...]
    train: TrainConfig = TrainConfig(steps=2400, batch_size=32, lr=5e-5)

    def __post_init__(self):
        ts = tuple(int(t) for t in self.teacher_timesteps)
        if len(ts) < 2 or any(a <= b for a, b in zip(ts, ts[1:])) or ts[-1] < 0:
            raise ValueError(f"the teacher's timesteps must be at least two, descending, >= 0; got {ts}")
        object.__setattr__(self, "teacher_timesteps", ts)

    @property
    def student_timesteps(self) -> tuple[int, ...]:
        return self.teacher_timesteps[::2]

    def teacher_pairs(self) -> list[tuple[int, int, int]]:
        """(t, t', s) for every student step: the teacher's two updates t -> t' -> s
        (t' = -1 when the teacher's plan ends at t; s = -1: the clean motion)."""
        ts = list(self.teacher_timesteps) + [-1, -1]
        return [(ts[i], ts[i + 1], ts[i + 2]) for i in range(0, len(self.teacher_timesteps), 2)]


def _abar(schedule: NoiseSchedule, t: int) -> float:
    return 1.0 if t < 0 else float(schedule.alphas_cumprod()[t])


def student_target(z_t: torch.Tensor, z_s: torch.Tensor, t: int, s: int, schedule: NoiseSchedule) -> torch.Tensor:
    """The clean estimate x~ that takes one DDIM update from z_t at t to z_s at s (>= 0).

    z_t, z_s: (B, F, D). The inverse of ``SamplingPlan.step`` with eta 0 (tested)."""
    a_t, a_s = _abar(schedule, t), _abar(schedule, s)
    c = math.sqrt((1 - a_s) / (1 - a_t))
    return (z_s - c * z_t) / (math.sqrt(a_s) - c * math.sqrt(a_t))


def teacher_two_steps(teacher: Denoiser, z_t: torch.Tensor, t: int, t_mid: int, s: int, encoded, drop,
                      start: torch.Tensor, plan: SamplingPlan) -> torch.Tensor:
    """The student's target at t: the teacher's two DDIM updates from z_t, as its sampler
    makes them (the first pose replaced by the known start after every prediction).

    z_t: (B, F, D) normalised; start: (B, 1, D) normalised first poses. Returns (B, F, D)."""

    def predict(x, k):
        steps = torch.full((x.shape[0],), k, dtype=torch.long, device=x.device)
        out = teacher.forward_encoded(x, steps, encoded, drop)
        return torch.cat([start, out[:, 1:]], dim=1)

    x0 = predict(z_t, t)
    if t_mid < 0:
        return x0
    z_mid = plan.step(x0, z_t, t, t_mid, None)
    x0_mid = predict(z_mid, t_mid)
    if s < 0:
        return x0_mid
    z_s = plan.step(x0_mid, z_mid, t_mid, s, None)
    return torch.cat([start, student_target(z_t, z_s, t, s, plan.schedule)[:, 1:]], dim=1)


def distill_denoiser(
    shard,
    teacher: Denoiser,
    schedule: NoiseSchedule,
    config: DistillConfig,
    out_dir: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = print,
    dist_info: DistInfo | None = None,
) -> tuple[Denoiser, list[float]]:
    """Train a student (a copy of ``teacher``, the same normalisation) on the teacher's
    two-step targets; returns it (eval mode, on the CPU) and the loss history."""
    dist_info = dist_info or init_distributed()
    dev = training_device(config.train)
    teacher = teacher.to(dev).eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    student = Denoiser(teacher.config, teacher.state_mean.cpu(), teacher.state_std.cpu())
    student.load_state_dict({k: v.detach().cpu() for k, v in teacher.state_dict().items()})
    plan = SamplingPlan(config.teacher_timesteps, 0.0, schedule)
    pairs = config.teacher_pairs()
    n = len(shard)
    state_shape = tuple(shard.states.shape[1:])
    cfg = config.train

    def loss_for_step(m: nn.Module, step: int, part: slice) -> torch.Tensor:
        g = torch.Generator().manual_seed(cfg.seed * 7919 + step)
        b = cfg.batch_size
        rows = torch.randint(0, n, (b,), generator=g)
        which = torch.randint(0, len(pairs), (b,), generator=g)
        noise = torch.randn((b,) + state_shape, generator=g)
        drop = torch.rand(b, generator=g) < teacher.config.cond_dropout
        rows, which, noise, drop = rows[part], which[part], noise[part], drop[part]
        cond = conditions_from_shard(shard, rows.numpy()).on(dev)
        x0 = teacher.normalize(torch.from_numpy(shard.states[rows.numpy()]).float().to(dev))
        noise, drop = noise.to(dev), drop.to(dev)
        start = x0[:, :1]
        losses = []
        with torch.no_grad():
            encoded_all = teacher.encode_conditions(cond)
        for j, (t, t_mid, s) in enumerate(pairs):
            sel = (which == j).to(dev)
            if not bool(sel.any()):
                continue
            idx = sel.nonzero()[:, 0]
            k = torch.full((len(idx),), t, dtype=torch.long, device=dev)
            z_t = schedule.add_noise(x0[idx], noise[idx], k)
            encoded = EncodedConditions(encoded_all.object[idx], encoded_all.character[idx])
            with torch.no_grad():
                target = teacher_two_steps(teacher, z_t, t, t_mid, s, encoded, drop[idx], start[idx], plan)
            out = m(z_t, k, cond.index(idx.cpu()).on(dev), drop[idx])
            # frame 0 is the known start pose, replaced after every step: not learned
            losses.append((out[:, 1:] - target[:, 1:]).pow(2).sum())
        return torch.stack(losses).sum() / (len(rows) * (state_shape[0] - 1) * state_shape[1])

    losses = run_training(student, loss_for_step, cfg, out_dir, dist_info, log)
    student.cpu()
    if out_dir is not None and dist_info.is_main:
        with open(Path(out_dir) / "distill_denoiser.json", "w") as f:
            json.dump({"teacher_timesteps": list(config.teacher_timesteps),
                       "student_timesteps": list(config.student_timesteps),
                       "train": asdict(cfg), "samples": n,
                       "final_loss": float(np.mean(losses[-50:])) if losses else None}, f, indent=2)
    return student.eval(), losses
