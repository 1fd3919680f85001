"""The typed conditions of the object-conditioned denoiser (no string-keyed dicts)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch


@dataclass(frozen=True)
class Conditions:
    """What one batch of motions is conditioned on; every field has batch size B.

    object_points: (B, P, 3) object surface points in the object's canonical frame.
    object_pose:   (B, 4, 4) R_o, object canonical frame -> person canonical frame.
    offsets:       (B, 22, 3) the skeleton's rest offsets (body shape = bone lengths).
    start_pose:    (B, 336) the first pose state X_0, in the person canonical frame
                   (not normalised).
    """

    object_points: torch.Tensor
    object_pose: torch.Tensor
    offsets: torch.Tensor
    start_pose: torch.Tensor

    def __post_init__(self):
        b = self.object_points.shape[0]
        shapes = {
            "object_points": (self.object_points, 3, (b, None, 3)),
            "object_pose": (self.object_pose, 3, (b, 4, 4)),
            "offsets": (self.offsets, 3, (b, 22, 3)),
            "start_pose": (self.start_pose, 2, (b, 336)),
        }
        for name, (t, ndim, shape) in shapes.items():
            if t.ndim != ndim or any(s is not None and s != d for s, d in zip(shape, t.shape)):
                raise ValueError(f"{name} must be {shape}, got {tuple(t.shape)}")

    @property
    def batch_size(self) -> int:
        return self.object_points.shape[0]

    @property
    def bone_lengths(self) -> torch.Tensor:
        """(B, 21) the body-shape condition."""
        return self.offsets[:, 1:].norm(dim=-1)

    def expand(self, n: int) -> "Conditions":
        """Repeat a batch of 1 n times; a batch of n is returned as it is."""
        if self.batch_size == n:
            return self
        if self.batch_size != 1:
            raise ValueError(f"cannot expand conditions of batch {self.batch_size} to {n}")
        return Conditions(*(t.expand((n,) + t.shape[1:]) for t in self.tensors()))

    def index(self, idx) -> "Conditions":
        return Conditions(*(t[idx] for t in self.tensors()))

    def to(self, dtype: torch.dtype) -> "Conditions":
        return Conditions(*(t.to(dtype) for t in self.tensors()))

    def on(self, device: torch.device | str) -> "Conditions":
        """The same conditions on another device."""
        return Conditions(*(t.to(device) for t in self.tensors()))

    def with_object_pose(self, object_pose: torch.Tensor) -> "Conditions":
        return replace(self, object_pose=object_pose)

    def tensors(self) -> tuple[torch.Tensor, ...]:
        return (self.object_points, self.object_pose, self.offsets, self.start_pose)


def distinct_rows(*tensors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Rows (dim 0) that are the same in every tensor: (G,) the first row of each of the
    G distinct ones, and (B,) which of them each row is. The candidates of one request
    share their object (or a few fronts of it): what is computed from the conditions
    alone (the object's encodings) is then computed once per distinct row."""
    key = torch.cat([t.reshape(t.shape[0], -1).to(torch.float64) for t in tensors], dim=1)
    b = key.shape[0]
    if b <= 1 or bool((key == key[:1]).all()):
        return torch.zeros(1, dtype=torch.long), torch.zeros(b, dtype=torch.long)
    _, inverse = torch.unique(key, dim=0, return_inverse=True)
    order = torch.full((int(inverse.max()) + 1,), b, dtype=torch.long)
    order = order.scatter_reduce(0, inverse, torch.arange(b), reduce="amin")
    # renumber the groups by first appearance (stable, independent of unique's sorting)
    rank = torch.empty_like(order)
    rank[torch.argsort(order)] = torch.arange(len(order))
    return torch.sort(order).values, rank[inverse]


def conditions_from_shard(shard, rows) -> Conditions:
    """Conditions of rows of an InteractionShard (``core.factory.data.shard``)."""
    import numpy as np

    rows = np.asarray(rows)
    return Conditions(
        torch.from_numpy(shard.object_points[shard.object_index[rows]]).float(),
        torch.from_numpy(shard.object_pose[rows]).float(),
        torch.from_numpy(shard.offsets[rows]).float(),
        torch.from_numpy(shard.states[rows, 0]).float(),
    )
