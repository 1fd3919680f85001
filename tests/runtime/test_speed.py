"""Issue 18's pieces, seeded and deterministic (no timing here: tools/bench_speed.py,
bench_threads.py and bench_addon.py print the figures): the field's offset as a local
model of its energy, condition rows encoded once, the exact bounded contact gap,
candidates finished on access, the reference settings, the thread policy and the lazy
front door."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.spatial
import torch

from core import threads
from core.diffusion.conditions import distinct_rows
from core.field.model import NearestAnchorField
from core.guidance import FieldGuidance, GuidanceConfig
from core.guidance.contact import nearest_gap, nearest_gaps
from core.guidance.step import descend_x0

REPO = Path(__file__).resolve().parents[2]


def test_distinct_rows_first_of_each_and_which():
    a = torch.tensor([[3.0], [1.0], [3.0], [2.0], [1.0]])
    first, which = distinct_rows(a)
    assert first.tolist() == [0, 1, 3] and which.tolist() == [0, 1, 0, 2, 1]
    first, which = distinct_rows(torch.ones(4, 2), torch.zeros(4, 3, 3))
    assert first.tolist() == [0] and which.tolist() == [0, 0, 0, 0]
    # a row differing in the second tensor only is its own
    first, which = distinct_rows(torch.ones(3, 2), torch.tensor([[0.0], [1.0], [0.0]]))
    assert first.tolist() == [0, 1] and which.tolist() == [0, 1, 0]


def _scene():
    from core.diffusion.conditions import Conditions
    from core.motion.pose_state import STATE_SIZE
    from core.skeleton import Skeleton

    g = torch.Generator().manual_seed(3)
    b = 3
    offsets = torch.tensor(Skeleton.template().offsets, dtype=torch.float64)[None].expand(b, -1, -1)
    cond = Conditions(torch.rand(b, 64, 3, generator=g, dtype=torch.float64), torch.eye(4, dtype=torch.float64)[None].expand(b, -1, -1),
                      offsets, torch.zeros(b, STATE_SIZE, dtype=torch.float64))
    states = 0.01 * torch.randn(b, 30, STATE_SIZE, generator=g, dtype=torch.float64)
    from core.motion.pose_state import LAYOUT

    eye6 = torch.tensor([1.0, 0, 0, 0, 1.0, 0], dtype=torch.float64)
    rot = states[..., LAYOUT.rotations].reshape(b, 30, 22, 6)
    rot += eye6
    states[..., LAYOUT.rotations] = rot.reshape(b, 30, -1)
    anchors = torch.rand(5, 23, 3, generator=g, dtype=torch.float64) + torch.tensor([0.0, 0.0, 0.5], dtype=torch.float64)
    return FieldGuidance(NearestAnchorField(anchors).double(), GuidanceConfig(alpha=1.0)), cond, states


def test_offset_model_equals_the_energy_and_its_gradient_for_an_offset_field():
    # The nearest-anchor field's offset is A - P with A piecewise constant: dF/dP = -I, so
    # the field's offset held as the target is exact to first order: same value, same gradient.
    guidance, cond, states = _scene()
    prepared = guidance.prepare(cond)
    local = guidance.local_objective(states, cond, prepared)
    x = states.clone().requires_grad_(True)
    g_exact = guidance.objective(x, cond, prepared)
    (grad_exact,) = torch.autograd.grad(g_exact.sum(), x)
    y = states.clone().requires_grad_(True)
    g_local = local(y)
    (grad_local,) = torch.autograd.grad(g_local.sum(), y)
    torch.testing.assert_close(g_local, g_exact)
    torch.testing.assert_close(grad_local, grad_exact)


def test_offset_mode_descends_the_local_model_with_one_field_pass():
    calls = {"objective": 0, "model": 0}

    def objective(x):
        calls["objective"] += 1
        return (x - 1.0).pow(2).flatten(1).sum(-1)

    def local_model(x0):
        calls["model"] += 1
        return lambda x: (x - 1.0).pow(2).flatten(1).sum(-1)

    x0 = torch.zeros(2, 4, 3)
    exact = descend_x0(x0, objective, GuidanceConfig(alpha=1.0, iterations=3), local_model)
    assert calls == {"objective": 4, "model": 0}  # at x0, then each trial
    calls.update(objective=0)
    cheap = descend_x0(x0, objective, GuidanceConfig(alpha=1.0, iterations=3, field_gradient="offset"), local_model)
    assert calls == {"objective": 0, "model": 1}
    torch.testing.assert_close(cheap, exact)
    with pytest.raises(ValueError, match="field_gradient"):
        GuidanceConfig(field_gradient="bogus")


def test_nearest_gap_is_the_exact_minimum():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (500, 3))
    tree = scipy.spatial.cKDTree(points)
    for shift in (0.0, 0.3, 3.0):
        body = rng.normal(size=(2000, 3)) * 0.3 + shift
        want = scipy.spatial.distance.cdist(body, points).min()
        assert nearest_gap(tree, body) == pytest.approx(want, abs=1e-12)
        assert nearest_gap(tree, body) == tree.query(body, k=1)[0].min()


def test_nearest_gaps_of_several_bodies_are_each_ones_exact_minimum():
    """One query for all: a far body's large bound must not change a near one's gap."""
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (500, 3))
    tree = scipy.spatial.cKDTree(points)
    bodies = np.stack([rng.normal(size=(800, 3)) * 0.3 + shift for shift in (0.0, 0.8, 4.0, 1.5)])
    got = nearest_gaps(tree, bodies)
    want = [scipy.spatial.distance.cdist(b, points).min() for b in bodies]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert list(got) == [tree.query(b, k=1)[0].min() for b in bodies]


def test_reference_settings_are_the_papers_protocol():
    from core.generate.settings import GenerationSettings

    shipped = GenerationSettings.read(REPO / "core" / "weights" / "sit")
    ref = GenerationSettings.reference(shipped)
    assert ref.ancestral and ref.gradient == "input" and ref.guidance_max_step == 1000 and ref.field_gradient == "exact"
    assert ref.guidance == shipped.guidance and ref.contact_weight == shipped.contact_weight
    cfg = shipped.guidance_config()
    assert cfg.field_gradient == shipped.field_gradient and cfg.max_step == shipped.guidance_max_step


def test_candidates_are_finished_when_first_read():
    from core.generate.path import FinishedOnAccess

    finished = []

    def finish(m):
        finished.append(m)
        return ("finished", m)

    motions = FinishedOnAccess(("a", "b", "c"), finish)
    assert len(motions) == 3 and finished == [] and motions.raw(1) == "b"
    assert motions[1] == ("finished", "b") and motions[-2] is motions[1] and finished == ["b"]
    assert list(motions) == [("finished", "a"), ("finished", "b"), ("finished", "c")]
    assert finished == ["b", "a", "c"] and motions.finished_count == 3
    with pytest.raises(IndexError):
        motions[3]


def test_thread_policy(monkeypatch):
    assert [threads.policy_threads(n, passive=False) for n in (1, 2, 3, 4, 8, 64)] == [1, 1, 2, 3, 4, 4]
    assert [threads.policy_threads(n, passive=True) for n in (1, 2, 3, 4, 8, 64)] == [1, 2, 3, 4, 4, 4]
    monkeypatch.setenv("OMP_WAIT_POLICY", "passive")
    assert threads.passive_waiting() and threads.policy_threads(2) == 2
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    assert not threads.prefer_passive_waiting()  # torch is loaded here: nothing can change
    assert threads.policy_threads(2) == 1
    monkeypatch.delenv(threads.ENV, raising=False)
    assert threads.chosen_threads(3) == 3
    assert threads.chosen_threads() == threads.policy_threads()
    monkeypatch.setenv(threads.ENV, "2")
    assert threads.chosen_threads() == 2 and threads.chosen_threads(1) == 1
    monkeypatch.setenv(threads.ENV, "junk")
    assert threads.chosen_threads() == threads.policy_threads()
    assert 1 <= threads.physical_cores() <= threads.logical_cores()


def test_the_front_door_imports_only_what_the_command_needs():
    from core.cli import command_module

    assert command_module(["sample", "--action", "sit"]) == "sample"
    assert command_module(["data-report", "x"]) == "data_report"
    assert command_module(["prior-train"]) == "prior"
    assert command_module(["--help"]) is None and command_module([]) is None and command_module(["bogus"]) is None
    code = ("import sys, runpy\n"
            "sys.argv = ['core', 'sample', '--help']\n"
            "try:\n    runpy.run_module('core', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "print('TORCH' if 'torch' in sys.modules else 'NO-TORCH', 'core.factory' in sys.modules)\n")
    assert fresh_python(code)[-1] == "NO-TORCH False"


def fresh_python(code: str, timeout: float = 120) -> list[str]:
    """The stdout lines of ``code`` run in a new interpreter in the repository (OpenMP's
    wait policy left to core, as on a user's machine); its failure fails the test."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, env=env,
                         timeout=timeout)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()


def test_quiet_start_up_keeps_the_collector_off_until_done_and_hands_back_what_it_froze():
    from core.collector import QuietStartUp

    assert gc.isenabled() and gc.get_freeze_count() == 0
    with QuietStartUp() as start_up:
        assert not gc.isenabled()
        kept = [[i] for i in range(1000)]  # long-lived objects the "imports" create
        start_up.done()
        assert gc.isenabled() and gc.get_freeze_count() >= len(kept)
        start_up.done()  # a second call changes nothing
        assert gc.isenabled()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.disable()
    try:  # a caller that runs without the collector keeps running without it
        with QuietStartUp() as start_up:
            start_up.done()
            assert not gc.isenabled()
        assert not gc.isenabled() and gc.get_freeze_count() == 0
    finally:
        gc.enable()
    with pytest.raises(KeyError):  # an error inside leaves the collector as it was too
        with QuietStartUp():
            raise KeyError("x")
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.disable()
    try:  # ... and so does work that turns it on
        with QuietStartUp():
            gc.enable()
        assert not gc.isenabled()
    finally:
        gc.enable()
    # The freeze count moves a little as frozen objects die; the 1000 lists are the signal.
    with QuietStartUp() as outer:  # nested: the inner block neither freezes nor thaws the outer's
        outer.done()
        frozen = gc.get_freeze_count()
        with QuietStartUp() as inner:
            inner_lists = [[i] for i in range(1000)]
            inner.done()
            assert gc.isenabled() and abs(gc.get_freeze_count() - frozen) < 500
        assert gc.isenabled() and abs(gc.get_freeze_count() - frozen) < 500
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:  # someone else's frozen objects: nothing more is frozen, nothing of theirs thawed
        theirs = gc.get_freeze_count()
        with QuietStartUp() as start_up:
            more_lists = [[i] for i in range(1000)]
            start_up.done()
            assert gc.isenabled() and abs(gc.get_freeze_count() - theirs) < 500
        assert abs(gc.get_freeze_count() - theirs) < 500
    finally:
        gc.unfreeze()


def test_the_sample_command_imports_without_collector_passes(tmp_path):
    """``python -m core sample``: no full collection from the moment torch starts loading
    until the imports are done (the 0.2 s issue 18 measured), and the collector back on,
    over a frozen start-up, for the generation."""
    import trimesh

    box = trimesh.creation.box(extents=(0.45, 0.45, 0.45))
    box.apply_translation([0.0, 0.0, 0.225])
    box.export(tmp_path / "stool.obj")
    code = ("import gc, sys, runpy\n"
            "full = []\n"
            "gc.callbacks.append(lambda phase, info: phase == 'stop' and info['generation'] == 2 and "
            "'torch' in sys.modules and gc.get_freeze_count() == 0 and full.append(1))\n"
            "from core.collector import QuietStartUp\n"
            "original = QuietStartUp.done\n"
            "def done(self):\n"
            "    original(self)\n"
            "    print('ON' if gc.isenabled() else 'OFF', 'FROZEN' if gc.get_freeze_count() > 100000 else 'THAWED',\n"
            "          'torch' in sys.modules and 'core.generate.path' in sys.modules)\n"
            "QuietStartUp.done = done\n"
            f"sys.argv = ['core', 'sample', '--action', 'sit', '--mesh', {str(tmp_path / 'stool.obj')!r}, "
            f"'--samples', '2', '--out', {str(tmp_path / 'm.npz')!r}]\n"
            "import core.cli\n"
            "code = core.cli.main()\n"
            "print('FULL', len(full), code)\n")
    lines = fresh_python(code, timeout=300)
    assert "ON FROZEN True" in lines, lines
    assert lines[-1] == "FULL 0 0", lines


def test_the_cli_benchmarks_stool_is_a_closed_45_cm_cube_on_the_floor(tmp_path):
    import trimesh

    sys.path.insert(0, str(REPO / "tools"))
    try:
        from bench_cli import write_stool
    finally:
        sys.path.remove(str(REPO / "tools"))
    from core.commands.sample import load_mesh

    vertices, faces = load_mesh(write_stool(tmp_path))
    assert vertices.shape == (8, 3) and faces.shape == (12, 3)
    np.testing.assert_allclose(vertices.min(0), [-0.225, -0.225, 0.0])
    np.testing.assert_allclose(vertices.max(0), [0.225, 0.225, 0.45])
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.volume == pytest.approx(0.45 ** 3)   # outward-facing
