"""The generation path gives the motions it gave before the restructuring (issue 14):
twelve fixed scenes (six library objects per action, turned, moved, fronts auto and
given, starts and facings given or default), four candidates each, against golden
values (``data/generation_golden.json``: every candidate's ranking score, the kept
index, the fronts, sums of the joint positions and the kept motion's last pelvis
position). The scenes with a front given keep the values recorded on the code before
the move; those with ``front="auto"`` were recorded again when auto began reading the
front from the geometry (issue 15, ``core.objects.front``; marked in the file). The
feet are not finished here (``finish_feet=False``): the values are the sampler's. Bit for bit on the machine that recorded them;
the tolerance leaves room for another CPU's float rounding.

Since issue 18's distilled sampler became the default these scenes ask for 4 steps: the
reference sampler (the teacher alone), which is what the defaults were when the values
were recorded. The default path itself, the distilled plan, has its own goldens
(``data/generation_golden_distilled.json``, recorded when it shipped; ``--record`` below
rewrites them: ``python tests/runtime/test_generation_golden.py --record``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from core.generate import GenerationRequest, generate_interaction
from core.objects.library import kinds_for, make_object

DATA = Path(__file__).parent / "data"
GOLDEN = json.loads((DATA / "generation_golden.json").read_text())
DISTILLED_FILE = DATA / "generation_golden_distilled.json"


def fixed_scenes(steps: int | None = 4):
    """(name, request) of the twelve scenes; ``steps`` None: the weights' defaults."""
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
                front=["auto", "+y", "auto", "-x", "+x", "auto"][j], finish_feet=False, steps=steps)
            out.append((f"{action}-{kind}-{j}", request))
    return out


@pytest.mark.parametrize("name, request_", fixed_scenes(), ids=lambda v: v if isinstance(v, str) else "")
def test_the_same_motions_as_before_the_restructuring(name, request_):
    _check(GOLDEN[name], request_)


@pytest.mark.parametrize("name, request_", fixed_scenes(None), ids=lambda v: v if isinstance(v, str) else "")
def test_the_default_distilled_sampler_gives_its_recorded_motions(name, request_):
    _check(json.loads(DISTILLED_FILE.read_text())[name], request_)


def _values(got) -> dict:
    return {"best": got.best, "fronts": list(got.fronts), "scores": [float(x) for x in got.scores],
            "joint_sums": [float(m.joints().astype(np.float64).sum()) for m in got.motions],
            "joint_abs": [float(np.abs(m.joints().astype(np.float64)).sum()) for m in got.motions],
            "last_pelvis": [float(x) for x in got.best_motion.joints()[-1, 0]]}


def _check(want: dict, request_) -> None:
    torch.set_num_threads(1)
    got = generate_interaction(request_)
    assert got.best == want["best"] and list(got.fronts) == want["fronts"]
    np.testing.assert_allclose(got.scores, want["scores"], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose([m.joints().astype(np.float64).sum() for m in got.motions], want["joint_sums"],
                               rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose([np.abs(m.joints().astype(np.float64)).sum() for m in got.motions], want["joint_abs"],
                               rtol=1e-5)
    np.testing.assert_allclose(got.best_motion.joints()[-1, 0], want["last_pelvis"], atol=1e-4)


if __name__ == "__main__":
    import sys

    if "--record" in sys.argv:
        torch.set_num_threads(1)
        values = {name: _values(generate_interaction(req)) for name, req in fixed_scenes(None)}
        DISTILLED_FILE.write_text(json.dumps(values, indent=1) + "\n")
        print(f"wrote {DISTILLED_FILE}")
