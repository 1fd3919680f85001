"""Training the reverse-time CVAE, and its command line.

    python -m core prior-train --out RUN_DIR [--mocap DIR] [--steps N]
        [--threads T] [--device cuda] [--batch B] [--seq-len L]

The loop is ``core.factory.training.denoiser_training.run_training`` (AdamW, gradient clipping,
resumable ``checkpoint.pt`` every ``checkpoint_every`` steps, DDP under torchrun): run
the same command again with the same RUN_DIR to resume. Each step draws its batch of
reversed windows, its scheduled-sampling choices and its reparameterisation noise from
a generator seeded by (seed, step), so a resumed run continues exactly.

Schedules (fractions of ``steps``, HuMoR's recipe): the KL weight ramps from 0 over the
first ``kl_anneal_fraction``; the probability of feeding the model its own previous
prediction is 0 (teacher forcing) until ``teacher_fraction``, rises linearly to 1 at
``ramp_end_fraction`` and stays 1.

RUN_DIR ends up holding ``humor.pt`` / ``humor.json`` / ``hashes.json`` (load with
``core.factory.prior.humor.weights.load_humor``), ``normalization.npz`` (also inside the
weights as buffers), ``train_humor.json`` (both configs, final losses) and
``losses.csv`` (loss parts every ``log_every`` steps).

Sizing (measured on the 2-core machine with one thread while two other training jobs
held the cores): the default model (hidden 512, latent 48, 3 hidden layers per net,
2.56 M parameters) at batch 64 x 10 steps took 0.30-0.34 s a step (1600 steps in 473 s); the
default 12,000 steps (the shipped ``core/weights/humor``) took 5,265 s = 88 min with the cores shared
with field training and evaluation (a second thread on an idle machine can only make it faster). A step is many small ops (two 22-joint FK
passes per rollout step, each a Python loop over the joints), so on a GPU (--device
cuda) the step time should barely grow with the batch: use --batch 1024 or more with the same
number of steps (16x the windows per step) and --lr 3e-4; not measured on a GPU yet.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from core.factory.training.loop import DistInfo, TrainConfig, init_distributed, rank_slice, run_training, training_device
from core.factory.prior.humor.config import HumorConfig, HumorTrainConfig
from core.factory.prior.humor.data import ReversedClips, Window, normalization_for
from core.factory.prior.humor.model import HumorVAE
from core.factory.prior.humor.rollout import training_rollout
from core.factory.prior.humor.weights import save_humor

PARTS = ("recon", "kl", "contact", "joints", "velocity")


def feedback_probability(step: int, config: HumorTrainConfig) -> float:
    """Scheduled sampling: the chance a step is fed the model's own prediction."""
    f = step / max(1, config.steps)
    if f < config.teacher_fraction:
        return 0.0
    if f >= config.ramp_end_fraction:
        return 1.0
    return (f - config.teacher_fraction) / max(1e-9, config.ramp_end_fraction - config.teacher_fraction)


def kl_weight_at(step: int, config: HumorTrainConfig) -> float:
    ramp = config.kl_anneal_fraction * config.steps
    return config.kl_weight if ramp <= 0 else config.kl_weight * min(1.0, step / ramp)


class HumorObjective(nn.Module):
    """The module ``run_training`` drives (and DDP wraps): one forward = one window batch."""

    def __init__(self, vae: HumorVAE, config: HumorTrainConfig):
        super().__init__()
        self.vae = vae
        self.config = config

    def forward(self, window, feed, eps, kl_weight: float):
        return training_rollout(self.vae, window, feed, eps, self.config, kl_weight)


def _loop_config(config: HumorTrainConfig) -> TrainConfig:
    return TrainConfig(steps=config.steps, batch_size=config.batch_size, lr=config.lr,
                       weight_decay=config.weight_decay, grad_clip=config.grad_clip, seed=config.seed,
                       checkpoint_every=config.checkpoint_every, log_every=config.log_every,
                       threads=config.threads, device=config.device)


def train_humor(clips: ReversedClips, model_config: HumorConfig, config: HumorTrainConfig,
                out_dir: str | os.PathLike | None = None, log=print,
                dist_info: DistInfo | None = None) -> tuple[HumorVAE, list[float], list[dict]]:
    """Train the CVAE on reversed clips. Returns the model (CPU, eval), the total loss
    per step and the loss parts per step (of this run; a resumed run logs from where it
    resumed)."""
    dist_info = dist_info or init_distributed()
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)  # the same initial weights on every rank
    stats = normalization_for(clips, config.seed)
    vae = HumorVAE(model_config, stats.mean, stats.std)
    objective = HumorObjective(vae, config)
    history: list[dict] = []
    logged = [0]   # rows of ``history`` already in losses.csv
    out = Path(out_dir) if out_dir is not None else None
    if out is not None and dist_info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        stats.save(out / "normalization.npz")

    def loss_for_step(m: nn.Module, step: int, part: slice) -> torch.Tensor:
        g = torch.Generator().manual_seed(config.seed * 7919 + step)
        b, steps = config.batch_size, config.seq_len
        window = clips.sample(g, b, steps)
        feed = torch.rand(b, steps, generator=g) < feedback_probability(step, config)
        eps = torch.randn(b, steps, model_config.latent, generator=g)
        dev = training_device(_loop_config(config))
        sl = lambda t: t[part].to(dev)  # noqa: E731
        window = Window(sl(window.rot), sl(window.root), sl(window.offsets), sl(window.contacts))
        total, parts = m(window, sl(feed), sl(eps), kl_weight_at(step, config))
        row = {"step": step + 1, "total": float(total.detach())}
        row.update({k: float(v.detach()) for k, v in parts.items()})
        row["feedback_p"] = feedback_probability(step, config)
        history.append(row)
        if out is not None and dist_info.is_main and ((step + 1) % config.log_every == 0 or step + 1 == config.steps):
            _append_csv(out / "losses.csv", history[logged[0]:])
            logged[0] = len(history)
        return total

    losses = run_training(objective, loss_for_step, _loop_config(config), out_dir, dist_info, log)
    vae.cpu()
    if out is not None and dist_info.is_main:
        save_humor(out, vae)
        tail = history[-config.log_every:] or [{}]
        with open(out / "train_humor.json", "w") as f:
            json.dump({"model": asdict(model_config), "train": asdict(config), "frames": clips.frames,
                       "final": {k: float(np.mean([r[k] for r in tail])) for k in tail[0] if k != "step"}},
                      f, indent=2)
    vae.requires_grad_(False)
    return vae.eval(), losses, history


def _append_csv(path: Path, rows: list[dict]) -> None:
    """Mean of the rows as one line (step = the last one's)."""
    keys = ["step", "total", *PARTS, "feedback_p"]
    new = not path.exists()
    with open(path, "a") as f:
        if new:
            f.write(",".join(keys) + "\n")
        mean = {k: np.mean([r[k] for r in rows]) for k in keys[1:]}
        f.write(",".join([str(rows[-1]["step"])] + [f"{mean[k]:.6g}" for k in keys[1:]]) + "\n")
