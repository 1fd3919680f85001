"""The seat search's tops (``core.generate.seat``): the grid that skips points with no top
in reach gives the same offsets as looking at every top."""

from __future__ import annotations

import numpy as np
import scipy.spatial

from core.generate.seat import DOWN_M, NEIGHBOURS, RADIUS_M, UP_M, _may_have_top, _nearest_tops


def _brute_force(points: np.ndarray, tops: np.ndarray) -> np.ndarray:
    """(P, 3) -> (P,) the offset to the nearest-in-height top among the ``NEIGHBOURS``
    horizontally nearest within ``RADIUS_M`` whose height over the point is in range; inf
    where none."""
    out = np.full(len(points), np.inf)
    for i, p in enumerate(points):
        d = np.linalg.norm(tops[:, :2] - p[:2], axis=1)
        near = np.argsort(d, kind="stable")[:NEIGHBOURS]
        near = near[d[near] <= RADIUS_M]
        dz = tops[near, 2] - p[2]
        dz = dz[(dz <= UP_M) & (dz >= -DOWN_M)]
        if len(dz):
            out[i] = dz[np.argmin(np.abs(dz))]
    return out


def test_points_with_no_top_in_reach_are_skipped_and_the_rest_match_every_top():
    rng = np.random.default_rng(0)
    # a seat at 0.45 m and a backrest's top at 0.9 m, sampled about a centimetre apart
    seat = np.column_stack([rng.uniform(-0.2, 0.2, 1500), rng.uniform(-0.2, 0.2, 1500), np.full(1500, 0.45)])
    back = np.column_stack([rng.uniform(-0.2, 0.2, 200), rng.uniform(-0.24, -0.2, 200), np.full(200, 0.9)])
    tops = np.concatenate([seat, back])
    # buttocks from high over the seat down onto it, and beside it, 40 frames of 60 points
    points = np.column_stack([rng.uniform(-0.35, 0.35, 2400), rng.uniform(-0.35, 0.3, 2400),
                              rng.uniform(0.3, 1.2, 2400)]).reshape(40, 60, 3)
    flat = points.reshape(-1, 3)
    expected = _brute_force(flat, tops)
    maybe = _may_have_top(flat, tops)
    assert not np.isfinite(expected[~maybe]).any()          # a skipped point has no top
    assert 0.2 < maybe.mean() < 0.8                          # and the grid skips many
    nearest, chosen = _nearest_tops(points, tops, scipy.spatial.cKDTree(tops[:, :2]))
    np.testing.assert_allclose(nearest.reshape(-1), expected, rtol=0, atol=1e-12)
    found = np.isfinite(expected)
    np.testing.assert_allclose(tops[chosen.reshape(-1)[found], 2] - flat[found, 2], expected[found], atol=1e-12)
    assert (chosen.reshape(-1)[~found] == len(tops)).all()
