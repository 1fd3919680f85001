"""Classifier-free guidance as an object of its own (as diffusers' guiders are).

    x0_hat = M(x_t, k) + s (M(x_t, k, C) - M(x_t, k))

with M(x_t, k) the denoiser with its object condition dropped (the 10% dropout it was
trained with). The conditional and the unconditional passes run as one batch of 2N.
s = 1 is the plain conditional model (one pass of N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from core.diffusion.denoiser import Denoiser, EncodedConditions


@dataclass(frozen=True)
class PreparedCFG:
    """What stays fixed over the loop: the encoded conditions (doubled for 2N when the
    unconditional pass runs) and the (2N,) object-dropout mask."""

    encoded: EncodedConditions
    drop_object: torch.Tensor | None
    num_samples: int


@dataclass(frozen=True)
class ClassifierFreeGuidance:
    scale: float = 1.0

    def __post_init__(self):
        if not math.isfinite(self.scale):
            raise ValueError(f"the classifier-free guidance scale must be a finite number, got {self.scale}")

    @property
    def active(self) -> bool:
        return self.scale != 1.0

    def prepare(self, encoded: EncodedConditions, num_samples: int) -> PreparedCFG:
        if not self.active:
            return PreparedCFG(encoded, None, num_samples)
        doubled = EncodedConditions(torch.cat([encoded.object, encoded.object]),
                                    torch.cat([encoded.character, encoded.character]))
        drop = torch.cat([torch.zeros(num_samples, dtype=torch.bool), torch.ones(num_samples, dtype=torch.bool)])
        return PreparedCFG(doubled, drop, num_samples)

    def predict(self, model: Denoiser, x_t: torch.Tensor, k: torch.Tensor, prepared: PreparedCFG) -> torch.Tensor:
        """(N, F, D) noisy motions, (N,) steps -> (N, F, D) the guided clean estimate."""
        if not self.active:
            return model.forward_encoded(x_t, k, prepared.encoded)
        n = prepared.num_samples
        both = model.forward_encoded(torch.cat([x_t, x_t]), torch.cat([k, k]), prepared.encoded, prepared.drop_object)
        cond_out, uncond_out = both[:n], both[n:]
        return uncond_out + self.scale * (cond_out - uncond_out)
