import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=REPO, capture_output=True, text=True, timeout=600, **kw)


def test_help_lists_subcommands():
    out = run("--help")
    assert out.returncode == 0
    assert "mocap" in out.stdout and "demo" in out.stdout
    for command in ("prior-train", "prior-eval", "data", "data-report", "train", "sample", "eval", "metrics"):
        assert command in out.stdout, command
    assert "--approach-durations" in run("mocap", "--help").stdout
    assert "--front" in run("eval", "--help").stdout


def test_mocap_report(cmu_dir, cmu_dataset):
    from tests.conftest import _cache_dir

    out = run("mocap", "--mocap-dir", str(cmu_dir), "--cache-dir", str(_cache_dir()))
    assert out.returncode == 0, out.stderr
    assert "sit" in out.stdout and "total" in out.stdout and "rejected:" in out.stdout


def test_convert_one_file(cmu_dir, tmp_path):
    out_file = tmp_path / "m.npz"
    out = run("mocap", "--convert", str(cmu_dir / "sit" / "13_01.bvh"), "--out", str(out_file))
    assert out.returncode == 0, out.stderr
    with np.load(out_file) as d:
        assert d["joints"].dtype == np.float32 and d["joints"].shape[1:] == (22, 3)
        assert float(d["fps"]) == 30.0 and d["rotations"].shape[1:] == (22, 4)
        assert d["root_translation"].shape == (d["joints"].shape[0], 3)
        assert list(d["parents"][:3]) == [-1, 0, 0]


def test_convert_error_is_clear(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_bytes(b"\x00\xff garbage")
    out = run("mocap", "--convert", str(bad), "--out", str(tmp_path / "o.npz"))
    assert out.returncode == 1
    assert out.stderr.startswith("error:") and "Traceback" not in out.stderr
    assert not (tmp_path / "o.npz").exists()


def test_a_command_that_loads_torch_ends_fast_with_its_output_flushed_and_its_files_whole(tmp_path):
    """``python -m core`` ends with ``os._exit`` after a command that loaded torch (its
    teardown is 0.4 s): the message printed to a pipe, the motion file complete, the exit
    code kept, an error's message too."""
    import trimesh

    from core.motion.motion import load_motion_npz

    box = trimesh.creation.box(extents=(0.45, 0.45, 0.45))
    box.apply_translation([0.0, 0.0, 0.225])
    box.export(tmp_path / "stool.obj")
    # stdout to a pipe is block-buffered unless PYTHONUNBUFFERED says otherwise: without it,
    # an exit that skipped the flush would lose the message
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    out = run("sample", "--action", "sit", "--mesh", str(tmp_path / "stool.obj"), "--samples", "2",
              "--out", str(tmp_path / "m.npz"), "--bvh", str(tmp_path / "m.bvh"), env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("wrote ") and out.stdout.endswith("s\n")
    motion, extra = load_motion_npz(tmp_path / "m.npz")
    assert motion.num_frames == 150 and extra["scores"].shape == (2,)
    assert (tmp_path / "m.bvh").read_text().rstrip().splitlines()[-1].strip()      # the BVH's last frame written
    big = tmp_path / "big.obj"
    (box.copy().apply_scale(100.0)).export(big)
    out = run("sample", "--action", "sit", "--mesh", str(big), "--out", str(tmp_path / "n.npz"), env=env)
    assert out.returncode == 1 and out.stderr.startswith("error:") and not (tmp_path / "n.npz").exists()
