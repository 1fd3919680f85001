"""A local model of the guidance objective that reads only some entries of the motion.

The sampler hands the guidance's step policy a local model of G near the clean estimate
(``core.guidance.step.descend_x0``). Where the guidance says which entries of the state
that model reads (``FieldGuidance.local_objective_on_entries``: the last frame and the
root's floor-plane velocity), the sampler wraps it as an ``OnEntries``: the descent then
moves those K numbers instead of all F x D (its gradient is zero on the others).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class OnEntries:
    """A local model that reads only some entries of x: ``objective`` maps ``pack(x)``
    (N, K) to (N,); ``unpack(x, packed)`` writes them back into (a copy of) x. Its
    gradient is zero on every other entry, so descending the packed entries is the same
    descent on K numbers instead of F x D."""

    pack: Callable[[torch.Tensor], torch.Tensor]
    unpack: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
    objective: Callable[[torch.Tensor], torch.Tensor]
