"""The generation path gives the motions it gave before the restructuring (issue 14):
twelve fixed scenes (six library objects per action, turned, moved, fronts auto and
given, starts and facings given or default), four candidates each, against golden
values (``data/generation_golden.json``: every candidate's ranking score, the kept
index, the fronts, sums of the joint positions and the kept motion's last pelvis
position). The scenes with a front given keep the values recorded on the code before
the move; those with ``front="auto"`` were recorded again when auto began reading the
front from the geometry (issue 15, ``core.objects.front``; marked in the file). The
feet are not finished here (``finish_feet=False``): the values are the sampler's. Bit for bit on the machine that recorded them;
the tolerance leaves room for another CPU's float rounding."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from core.generate import GenerationRequest, generate_interaction
from core.objects.library import kinds_for, make_object

GOLDEN = json.loads((Path(__file__).parent / "data" / "generation_golden.json").read_text())


def fixed_scenes():
    out = []
    for action in ("sit", "lift"):
        kinds = kinds_for(action)
        for j in range(6):
            kind = kinds[(j * 3) % len(kinds)]
            obj = make_object(kind, 100 + j)
            yaw = math.radians([0, 90, 180, 270, 0, 90][j])
            c, s = math.cos(yaw), math.sin(yaw)
            turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
            vertices = np.asarray(obj.vertices, np.float64) @ turn.T + np.array([0.3 * j, -0.2 * j, 0.0])
            request = GenerationRequest(
                action=action, vertices=vertices, faces=np.asarray(obj.faces), num_samples=4, seed=j,
                start_xy=[None, (2.0, -1.5), None, (-1.0, 2.5), (3.0, 0.5), (0.0, 3.0)][j],
                facing_deg=[None, None, 30.0, None, None, 200.0][j],
                front=["auto", "+y", "auto", "-x", "+x", "auto"][j], finish_feet=False)
            out.append((f"{action}-{kind}-{j}", request))
    return out


@pytest.mark.parametrize("name, request_", fixed_scenes(), ids=lambda v: v if isinstance(v, str) else "")
def test_the_same_motions_as_before_the_restructuring(name, request_):
    torch.set_num_threads(1)
    want = GOLDEN[name]
    got = generate_interaction(request_)
    assert got.best == want["best"] and list(got.fronts) == want["fronts"]
    np.testing.assert_allclose(got.scores, want["scores"], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose([m.joints().astype(np.float64).sum() for m in got.motions], want["joint_sums"],
                               rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose([np.abs(m.joints().astype(np.float64)).sum() for m in got.motions], want["joint_abs"],
                               rtol=1e-5)
    np.testing.assert_allclose(got.best_motion.joints()[-1, 0], want["last_pelvis"], atol=1e-4)
