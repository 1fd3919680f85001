"""The noise schedule as data, and the one update rule every sampling plan uses.

``NoiseSchedule`` holds the K = 1000 training steps (cosine alpha-bar, Nichol & Dhariwal
2021). A ``SamplingPlan`` says which steps the sampler visits and how much fresh noise
each update injects (``eta``):

* ``SamplingPlan.ancestral(schedule)`` -- the paper's DDPM ancestral sampling over all
  K steps (eta = 1: for consecutive steps the update below *is* the DDPM posterior
  sample, variance beta_tilde).
* ``SamplingPlan.ddim(schedule, n)`` -- n evenly spaced steps, deterministic (eta = 0),
  the CPU default.

The update (Song et al. 2021, eq. 12), for the model's clean estimate x0 at step t:

    eps    = (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t)
    sigma  = eta sqrt((1 - abar_s) / (1 - abar_t)) sqrt(1 - abar_t / abar_s)
    x_s    = sqrt(abar_s) x0 + sqrt(1 - abar_s - sigma^2) eps + sigma z

with s the next step of the plan (s = -1: abar = 1, x_s = x0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch


@functools.lru_cache(maxsize=8)
@functools.lru_cache(maxsize=8)
def _cosine_alphas_cumprod(k: int, s: float, max_beta: float) -> torch.Tensor:
    # kept: every sampler step reads it (1 ms of Python to rebuild); callers must not change it
    def f(t):
        return math.cos((t / k + s) / (1 + s) * math.pi / 2) ** 2

    betas = [min(1 - f(i + 1) / f(i), max_beta) for i in range(k)]
    return torch.cumprod(1 - torch.tensor(betas, dtype=torch.float64), dim=0)


@dataclass(frozen=True)
class NoiseSchedule:
    num_train_steps: int = 1000
    cosine_offset: float = 0.008
    max_beta: float = 0.999

    def alphas_cumprod(self) -> torch.Tensor:
        """(K,) float64 alpha-bar_k for k = 0 .. K-1 (k = 0 is the least noisy)."""
        return _cosine_alphas_cumprod(self.num_train_steps, self.cosine_offset, self.max_beta).clone()

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """The forward process, written once: x_k = sqrt(abar_k) x0 + sqrt(1 - abar_k) noise.

        x0, noise: (B, ...); k: (B,) long steps in [0, K) (on x0's device)."""
        a = self.alphas_cumprod().to(device=x0.device, dtype=x0.dtype)[k].reshape((-1,) + (1,) * (x0.ndim - 1))
        return a.sqrt() * x0 + (1 - a).sqrt() * noise


@dataclass(frozen=True)
class SamplingPlan:
    """Which training steps the sampler visits (descending) and the noise share eta."""

    timesteps: tuple[int, ...]
    eta: float
    schedule: NoiseSchedule = NoiseSchedule()

    @classmethod
    def ancestral(cls, schedule: NoiseSchedule = NoiseSchedule()) -> "SamplingPlan":
        return cls(tuple(range(schedule.num_train_steps - 1, -1, -1)), 1.0, schedule)

    @classmethod
    def ddim(cls, schedule: NoiseSchedule = NoiseSchedule(), steps: int = 10, eta: float = 0.0) -> "SamplingPlan":
        k = schedule.num_train_steps
        if not 1 <= steps <= k:
            raise ValueError(f"steps must be in 1..{k}, got {steps}")
        # evenly spaced, always starting from the noisiest step
        ts = sorted({int(round(x)) for x in torch.linspace(k - 1, 0, steps).tolist()}, reverse=True)
        return cls(tuple(ts), eta, schedule)

    def __len__(self) -> int:
        return len(self.timesteps)

    def pairs(self) -> list[tuple[int, int]]:
        """(t, s) for every update: from step t to the next step s (-1 = clean)."""
        ts = list(self.timesteps)
        return list(zip(ts, ts[1:] + [-1]))

    def step(self, x0: torch.Tensor, x_t: torch.Tensor, t: int, s: int, noise: torch.Tensor | None) -> torch.Tensor:
        """One update x_t -> x_s given the clean estimate x0 (see the module docstring)."""
        abar = _cosine_alphas_cumprod(self.schedule.num_train_steps, self.schedule.cosine_offset, self.schedule.max_beta)
        a_t = float(abar[t])
        a_s = 1.0 if s < 0 else float(abar[s])
        if s < 0:
            return x0
        eps = (x_t - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        sigma = self.eta * math.sqrt((1 - a_s) / (1 - a_t)) * math.sqrt(max(0.0, 1 - a_t / a_s))
        out = math.sqrt(a_s) * x0 + math.sqrt(max(0.0, 1 - a_s - sigma**2)) * eps
        if sigma > 0:
            if noise is None:
                raise ValueError("a stochastic step (eta > 0) needs noise")
            out = out + sigma * noise
        return out
