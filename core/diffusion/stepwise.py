"""One plan, a denoiser per step: a distilled student for its first jumps, then its
teacher for the rest (``GenerationSettings.distilled_steps``). The sampler sees one model:
the conditions are encoded by every denoiser (their tokens side by side, so classifier-
free guidance's doubling and ``encode_once``'s gathering work on them unchanged) and each
call runs the denoiser of its step."""

from __future__ import annotations

import torch
from torch import nn

from core.diffusion.conditions import Conditions
from core.diffusion.denoiser import Denoiser, EncodedConditions

TOKENS = 2  # condition tokens per group (EncodedConditions: object 2, character 2)


class StepwiseDenoiser(nn.Module):
    """denoisers: share config and normalisation (a student and its teacher);
    by_step: training step k -> index into ``denoisers`` (every step of the plan)."""

    def __init__(self, denoisers: list[Denoiser], by_step: dict[int, int]):
        super().__init__()
        first = denoisers[0]
        for other in denoisers[1:]:
            if other.config != first.config or not torch.equal(other.state_std, first.state_std):
                raise ValueError("the denoisers of one plan must share their config and normalisation")
        self.denoisers = nn.ModuleList(denoisers)
        self.by_step = dict(by_step)
        self.config = first.config

    @property
    def state_mean(self) -> torch.Tensor:
        return self.denoisers[0].state_mean

    @property
    def state_std(self) -> torch.Tensor:
        return self.denoisers[0].state_std

    def normalize(self, states: torch.Tensor) -> torch.Tensor:
        return self.denoisers[0].normalize(states)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return self.denoisers[0].denormalize(x)

    def encode_conditions(self, conditions: Conditions) -> EncodedConditions:
        """Every denoiser's tokens, side by side: object and character (B, 2 M, d)."""
        parts = [m.encode_conditions(conditions) for m in self.denoisers]
        return EncodedConditions(torch.cat([p.object for p in parts], 1), torch.cat([p.character for p in parts], 1))

    def forward_encoded(self, x_t: torch.Tensor, k: torch.Tensor, encoded: EncodedConditions,
                        drop_object: torch.Tensor | None = None) -> torch.Tensor:
        """x_t (B, F, D), k (B,) one step for the whole batch (as the sampler calls it)."""
        step = int(k[0])
        if not bool((k == step).all()):
            raise ValueError("a stepwise denoiser runs one step per call")
        if step not in self.by_step:
            raise ValueError(f"step {step} is not in this plan (its steps: {sorted(self.by_step, reverse=True)})")
        i = self.by_step[step]
        own = EncodedConditions(encoded.object[:, TOKENS * i:TOKENS * (i + 1)],
                                encoded.character[:, TOKENS * i:TOKENS * (i + 1)])
        return self.denoisers[i].forward_encoded(x_t, k, own, drop_object)

    def forward(self, x_t, k, conditions: Conditions, drop_object=None):
        return self.forward_encoded(x_t, k, self.encode_conditions(conditions), drop_object)
