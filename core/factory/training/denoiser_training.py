"""Training the object-conditioned denoiser M_theta (the paper's L2 loss on x0, object
dropout for classifier-free guidance) with the shared loop (``loop.py``)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from core.factory.data.shard import InteractionShard
from core.diffusion.conditions import conditions_from_shard
from core.diffusion.denoiser import Denoiser, DenoiserConfig, denoiser_loss
from core.diffusion.schedule import NoiseSchedule
from core.motion.normalization import NormalizationStats
from core.factory.training.loop import DistInfo, TrainConfig, init_distributed, run_training, training_device

NORMALIZATION_SAMPLE = 4096  # motions; more than that adds nothing to the statistics


def normalization_for(shard, seed: int = 0) -> NormalizationStats:
    """Per-channel statistics of the training motions: all of them for a small dataset,
    a seeded sample of ``NORMALIZATION_SAMPLE`` motions for a large (mapped) one."""
    n = len(shard)
    if n <= NORMALIZATION_SAMPLE:
        return NormalizationStats.from_states(shard.states[np.arange(n)])
    rows = np.sort(np.random.default_rng(seed).choice(n, NORMALIZATION_SAMPLE, replace=False))
    return NormalizationStats.from_states(shard.states[rows])


def train_denoiser(
    shard: InteractionShard,
    model_config: DenoiserConfig,
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = print,
    dist_info: DistInfo | None = None,
) -> tuple[Denoiser, list[float]]:
    """Train M_theta on a dataset (the paper's L2, object dropout for CFG)."""
    dist_info = dist_info or init_distributed()
    torch.manual_seed(config.seed)  # the same initial weights on every rank
    stats = normalization_for(shard, config.seed)
    model = Denoiser(model_config, stats.mean, stats.std)
    schedule = NoiseSchedule(model_config.num_train_steps)
    n = len(shard)
    state_shape = tuple(shard.states.shape[1:])
    dev = training_device(config)

    def loss_for_step(m: nn.Module, step: int, part: slice) -> torch.Tensor:
        g = torch.Generator().manual_seed(config.seed * 7919 + step)
        b = config.batch_size
        rows = torch.randint(0, n, (b,), generator=g)
        k = torch.randint(0, model_config.num_train_steps, (b,), generator=g)
        noise = torch.randn((b,) + state_shape, generator=g)
        drop = torch.rand(b, generator=g) < model_config.cond_dropout
        rows, k, noise, drop = rows[part], k[part], noise[part], drop[part]
        cond = conditions_from_shard(shard, rows.numpy()).on(dev)
        # rows are read (and normalised) per batch: a memory-mapped dataset never loads whole
        x0 = model.normalize(torch.from_numpy(shard.states[rows.numpy()]).float().to(dev))
        return denoiser_loss(m, x0, k.to(dev), noise.to(dev), schedule, cond, drop.to(dev))

    losses = run_training(model, loss_for_step, config, out_dir, dist_info, log)
    model.cpu()  # weights are saved and used on the CPU
    if out_dir is not None and dist_info.is_main:
        with open(Path(out_dir) / "train_denoiser.json", "w") as f:
            json.dump({"model": asdict(model_config), "train": asdict(config), "samples": n,
                       "final_loss": float(np.mean(losses[-50:])) if losses else None}, f, indent=2)
    return model.eval(), losses
