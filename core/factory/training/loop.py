"""The training loop every model of the factory shares (the denoiser, the interaction
field, the reverse-time CVAE).

It runs in one process or under ``torchrun`` (DDP; gloo on CPU, NCCL on GPU). The
global batch of every step is drawn from a generator seeded by (seed, step) and each
rank takes its slice, so N processes with batch B/N reproduce one process with batch B
(DDP averages the gradients of equal slices = the gradient of the global mean).

Checkpoints (``checkpoint.pt``: model, optimiser, scheduler, step, loss history) are
written atomically every ``checkpoint_every`` steps and at the end, each with the loss
curve beside it (``loss.png``); a run started again with the same output folder resumes
from it. On a terminal a progress bar with an ETA and the recent loss is drawn
(``core.factory.progress``; nothing when stderr is a file or a pipe).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn


LOSS_PICTURE = "loss.png"  # the loss curve, written beside the checkpoint with it


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 2000
    batch_size: int = 32              # global batch (all ranks together)
    lr: float = 1e-4
    weight_decay: float = 0.01
    one_cycle: bool = False           # one-cycle schedule peaking at lr (the field's recipe)
    grad_clip: float = 1.0
    seed: int = 0
    checkpoint_every: int = 200
    log_every: int = 50
    threads: int = 0                  # torch.set_num_threads per process; 0 = leave as is
    device: str = "cpu"               # "cpu" or "cuda" (under torchrun: each rank its LOCAL_RANK GPU)


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed() -> DistInfo:
    """Join the torchrun process group when launched by torchrun, else one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return DistInfo(dist.get_rank(), dist.get_world_size())


def close_distributed() -> None:
    """Leave the process group (if any): its threads must stop before the interpreter
    exits, else a rank can abort at exit ("terminate called without an active exception")."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def rank_slice(n: int, dist_info: DistInfo) -> slice:
    if n % dist_info.world:
        raise ValueError(f"the batch ({n}) must divide evenly over {dist_info.world} processes")
    per = n // dist_info.world
    return slice(dist_info.rank * per, (dist_info.rank + 1) * per)


def run_training(
    module: nn.Module,
    loss_for_step: Callable[[nn.Module, int, slice], torch.Tensor],
    config: TrainConfig,
    out_dir: str | os.PathLike | None,
    dist_info: DistInfo,
    log: Callable[[str], None] | None = print,
    extra_state: dict | None = None,
) -> list[float]:
    """The loop shared by every model: AdamW, optional one-cycle, clip, checkpoints.

    loss_for_step(model, step, rank_slice) returns this rank's mean loss. Returns the
    loss history (global mean per step).
    """
    if config.threads:
        torch.set_num_threads(config.threads)
    device = training_device(config)
    module.to(device)
    model: nn.Module = module
    if dist_info.world > 1:
        ids = [device.index] if device.type == "cuda" else None
        model = nn.parallel.DistributedDataParallel(module, device_ids=ids)
    opt = torch.optim.AdamW(module.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = (
        torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=config.steps)
        if config.one_cycle else None
    )
    start, losses = 0, []
    ckpt = Path(out_dir) / "checkpoint.pt" if out_dir is not None else None
    if ckpt is not None and ckpt.exists():
        state = torch.load(ckpt, map_location=device, weights_only=True)
        module.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        if sched is not None and "scheduler" in state:
            sched.load_state_dict(state["scheduler"])
        start, losses = int(state["step"]), [float(x) for x in state["losses"]]
        if log and dist_info.is_main:
            log(f"resumed from {ckpt} at step {start}")

    def save(step: int) -> None:
        if ckpt is None or not dist_info.is_main:
            return
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        state = {"model": module.state_dict(), "optimizer": opt.state_dict(), "step": step,
                 "losses": torch.tensor(losses, dtype=torch.float64)}
        if sched is not None:
            state["scheduler"] = sched.state_dict()
        tmp = ckpt.with_name(ckpt.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, ckpt)
        from core.factory.pictures.loss_plot import plot_loss

        plot_loss(losses, ckpt.with_name(LOSS_PICTURE))

    from core.factory.progress import Progress

    t0 = time.perf_counter()
    module.train()
    with Progress(config.steps - start, f"train {type(module).__name__}", unit="step",
                  enabled=None if dist_info.is_main else False) as bar:
        for step in range(start, config.steps):
            # dropout etc. draw from the global RNG: seed it per step for reproducible runs
            torch.manual_seed(config.seed * 1_000_003 + step)
            part = rank_slice(config.batch_size, dist_info)
            loss = loss_for_step(model, step, part)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip:
                nn.utils.clip_grad_norm_(module.parameters(), config.grad_clip)
            opt.step()
            if sched is not None:
                sched.step()
            value = loss.detach()
            if dist_info.world > 1:
                import torch.distributed as dist

                dist.all_reduce(value)
                value = value / dist_info.world
            losses.append(float(value))
            done = step + 1
            bar.update(1, postfix=f"loss {np.mean(losses[-config.log_every:]):.5f}")
            if log and dist_info.is_main and (done % config.log_every == 0 or done == config.steps):
                recent = np.mean(losses[-config.log_every:])
                line = f"step {done}/{config.steps} loss {recent:.5f} ({time.perf_counter() - t0:.0f} s)"
                if bar.enabled:
                    bar.write(line)  # above the bar
                else:
                    log(line)
            if done % config.checkpoint_every == 0 or done == config.steps:
                save(done)
    return losses


def training_device(config: TrainConfig) -> torch.device:
    """The device of this process: the CPU, or under torchrun the GPU of LOCAL_RANK."""
    if config.device == "cpu":
        return torch.device("cpu")
    if config.device != "cuda":
        raise ValueError(f"device must be 'cpu' or 'cuda', got {config.device!r}")
    if not torch.cuda.is_available():
        from core.errors import InputError

        raise InputError("--device cuda asked for, but this torch build sees no CUDA GPU")
    index = int(os.environ.get("LOCAL_RANK", "0"))
    torch.cuda.set_device(index)
    return torch.device("cuda", index)
