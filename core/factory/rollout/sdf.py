"""A sampled signed distance field of an object, for fast batched queries in torch.

The field is sampled on a regular grid over the object's bounding box grown by
``margin``; between samples it is trilinear, outside the grid it is the value at the
nearest grid point plus the distance to the grid (a lower bound on the true distance
that is exact far away, which is all pruning needs there). Positive outside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True, eq=False)
class GridSDF:
    lo: torch.Tensor        # (3,)
    hi: torch.Tensor        # (3,)
    values: torch.Tensor    # (1, 1, Z, Y, X) float32

    @classmethod
    def from_function(cls, fn, lo, hi, *, margin: float = 0.4, spacing: float = 0.02) -> "GridSDF":
        """``fn``: (N, 3) numpy -> (N,) signed distance; lo/hi: the object's bounds."""
        lo = np.asarray(lo, float) - margin
        hi = np.asarray(hi, float) + margin
        counts = np.maximum(np.ceil((hi - lo) / spacing).astype(int) + 1, 2)
        hi = lo + (counts - 1) * spacing
        axes = [np.linspace(lo[i], hi[i], counts[i]) for i in range(3)]
        zz, yy, xx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        pts = np.stack([xx, yy, zz], -1).reshape(-1, 3)
        vals = np.asarray(fn(pts), np.float32).reshape(counts[2], counts[1], counts[0])
        return cls(torch.tensor(lo, dtype=torch.float32), torch.tensor(hi, dtype=torch.float32),
                   torch.from_numpy(vals)[None, None].contiguous())

    @classmethod
    def from_mesh(cls, vertices, faces, **kw) -> "GridSDF":
        from core.geometry.mesh_distance import MeshQuery

        q = MeshQuery(vertices, faces)
        v = np.asarray(vertices, float)
        return cls.from_function(q.signed_distance, v.min(0), v.max(0), **kw)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) -> (...) signed distance."""
        shape = points.shape[:-1]
        p = points.reshape(-1, 3).float()
        clamped = torch.maximum(torch.minimum(p, self.hi), self.lo)
        outside = (p - clamped).norm(dim=-1)
        grid = (clamped - self.lo) / (self.hi - self.lo) * 2 - 1          # x, y, z in [-1, 1]
        sampled = F.grid_sample(self.values, grid.view(1, 1, 1, -1, 3), mode="bilinear",
                                padding_mode="border", align_corners=True).view(-1)
        return (sampled + outside).reshape(shape)
