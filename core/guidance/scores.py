"""What a guidance says of the final candidates."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class CandidateScores:
    """energy: (N,) the guidance objective G of each final candidate; score: (N,) what
    ranks them (G plus any ranking penalty, e.g. contact), lower is better."""

    energy: torch.Tensor
    score: torch.Tensor
