"""Bad input at the command line's door (issue 17): every case ends in one message that
says what is wrong (argparse's usage errors exit 2, the project's errors exit 1), and
nothing is written or changed: no output file, the input mesh byte for byte as it was."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from core.cli import main as cli_main
from core.objects.library import make_object

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def files(tmp_path):
    chair = make_object("chair", 0)
    mesh = tmp_path / "chair.obj"
    trimesh.Trimesh(chair.vertices, chair.faces, process=False).export(mesh)
    for name, scale in (("big.obj", 100.0), ("tiny.obj", 0.01)):
        trimesh.Trimesh(chair.vertices * scale, chair.faces, process=False).export(tmp_path / name)
    for name, dz in (("floating.obj", 0.5), ("sunk.obj", -0.2)):
        trimesh.Trimesh(np.asarray(chair.vertices) + [0.0, 0.0, dz], chair.faces, process=False).export(tmp_path / name)
    v = np.asarray(chair.vertices)  # a glTF written Z up by mistake: read as Y up, it lies on its back
    trimesh.Trimesh(v, chair.faces, process=False).export(tmp_path / "z_up.glb")
    (tmp_path / "garbage.obj").write_text("this is not a mesh\n\x00\x01")
    (tmp_path / "empty.obj").write_text("")
    v = np.asarray(chair.vertices).copy()
    v[3] = np.nan
    (tmp_path / "nan.obj").write_text("".join(f"v {a} {b} {c}\n" for a, b, c in v) +
                                      "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in chair.faces))
    (tmp_path / "folder").mkdir()
    weights = REPO / "core" / "weights" / "sit"
    for name, change in (("w_truncated", "truncate"), ("w_nan_defaults", "nan"), ("w_unknown_key", "key")):
        d = tmp_path / name
        shutil.copytree(weights, d)
        if change == "truncate":
            data = (d / "denoiser.pt").read_bytes()
            (d / "denoiser.pt").write_bytes(data[: len(data) // 3])
        elif change == "nan":
            (d / "defaults.json").write_text('{"steps": 10, "guidance": NaN}')
        else:
            (d / "defaults.json").write_text(json.dumps({"steps": 10, "guidence": 1.0}))
    return tmp_path


S = ["sample", "--action", "sit", "--mesh", "{mesh}", "--out", "{out}"]
CASES = [
    # (id, extra args or replacements, exit code, message part)
    ("samples-huge", ["--samples", "100000"], 2, "outside 1..64"),
    ("samples-zero", ["--samples", "0"], 2, "outside 1..64"),
    ("samples-negative", ["--samples", "-5"], 2, "outside 1..64"),
    ("samples-text", ["--samples", "ten"], 2, "not a whole number"),
    ("steps-zero", ["--steps", "0"], 2, "outside 1..1000"),
    ("steps-negative", ["--steps", "-5"], 2, "outside 1..1000"),
    ("steps-huge", ["--steps", "5000"], 2, "outside 1..1000"),
    ("guidance-negative", ["--guidance", "-1"], 2, "outside 0.0..100.0"),
    ("guidance-nan", ["--guidance", "nan"], 2, "outside 0.0..100.0"),
    ("guidance-inf", ["--guidance", "inf"], 2, "outside 0.0..100.0"),
    ("guidance-huge", ["--guidance", "1e9"], 2, "outside 0.0..100.0"),
    ("cfg-negative", ["--cfg", "-50"], 2, "outside 0.0..10.0"),
    ("cfg-nan", ["--cfg", "nan"], 2, "outside 0.0..10.0"),
    ("seed-negative", ["--seed", "-1"], 2, "outside 0.."),
    ("seed-float", ["--seed", "1e23"], 2, "not a whole number"),
    ("seed-huge", ["--seed", str(2**64)], 2, "outside 0.."),
    ("facing-nan", ["--facing", "nan"], 2, "not a finite number"),
    ("start-nan", ["--start", "nan", "0"], 2, "not a finite number"),
    ("start-inf", ["--start", "0", "inf"], 2, "not a finite number"),
    ("action-unknown", ["--action", "jump"], 2, "invalid choice"),
    ("front-unknown", ["--front", "diagonal"], 2, "invalid choice"),
    ("gradient-unknown", ["--gradient", "sideways"], 2, "invalid choice"),
    ("out-is-mesh", {"out": "{mesh}"}, 2, "would overwrite it"),
    ("out-missing-folder", {"out": "{tmp}/nowhere/m.npz"}, 2, "does not exist"),
    ("out-is-folder", {"out": "{tmp}/folder"}, 2, "is a folder"),
    ("bvh-missing-folder", ["--bvh", "{tmp}/nowhere/m.bvh"], 2, "does not exist"),
    ("bvh-is-out", ["--bvh", "{out}"], 2, "the same file"),
    ("bvh-is-mesh", ["--bvh", "{mesh}"], 2, "would overwrite it"),
    ("mesh-missing", {"mesh": "{tmp}/missing.obj"}, 1, "no mesh file"),
    ("mesh-garbage", {"mesh": "{tmp}/garbage.obj"}, 1, "holds no triangles"),
    ("mesh-empty", {"mesh": "{tmp}/empty.obj"}, 1, "holds no triangles"),
    ("mesh-nan", {"mesh": "{tmp}/nan.obj"}, 1, "NaN"),
    ("mesh-centimetres", {"mesh": "{tmp}/big.obj"}, 1, "centimetres"),
    ("mesh-tiny", {"mesh": "{tmp}/tiny.obj"}, 1, "smaller"),
    ("mesh-floating", {"mesh": "{tmp}/floating.obj"}, 1, "50 cm above the floor"),
    ("mesh-sunk", {"mesh": "{tmp}/sunk.obj"}, 1, "20 cm below the floor"),
    ("mesh-glb-written-z-up", {"mesh": "{tmp}/z_up.glb"}, 1, "below the floor"),
    ("mesh-is-folder", {"mesh": "{tmp}/folder"}, 1, "is a folder"),
    ("start-too-far", ["--start", "30", "0"], 1, "at most 5 m"),
    ("weights-missing", ["--weights", "{tmp}/no_weights"], 1, "no weights"),
    ("weights-truncated", ["--weights", "{tmp}/w_truncated"], 1, "sha256"),
    ("defaults-nan", ["--weights", "{tmp}/w_nan_defaults"], 1, "finite"),
    ("defaults-unknown-key", ["--weights", "{tmp}/w_unknown_key"], 1, "unknown settings"),
]
EVAL_CASES = [
    ("eval-scenes-zero", ["eval", "--action", "sit", "--scenes", "0"], 2, "outside 1.."),
    ("eval-samples-huge", ["eval", "--action", "sit", "--samples", "1000"], 2, "outside 1..64"),
    ("eval-guidance-nan", ["eval", "--action", "sit", "--guidance", "nan"], 2, "outside 0.0..100.0"),
    ("eval-steps-zero", ["eval", "--action", "sit", "--steps", "0"], 2, "outside 1..1000"),
    ("eval-front-unknown", ["eval", "--action", "sit", "--front", "+x"], 2, "invalid choice"),
    ("eval-data-missing", ["eval", "--action", "sit", "--scenes", "1", "--data", "{tmp}/no_data"], 1, ""),
]


def _run(argv, capsys) -> tuple[int, str]:
    try:
        code = cli_main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = int(exc.code)
    captured = capsys.readouterr()
    return code, captured.out + captured.err


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_sample_refuses_bad_input_and_writes_nothing(case, files, capsys):
    _, change, code, message = case
    fill = {"mesh": str(files / "chair.obj"), "out": str(files / "m.npz"), "tmp": str(files)}
    if isinstance(change, dict):
        fill.update({k: v.format(**fill) for k, v in change.items()})
        argv = [a.format(**fill) for a in S]
    else:
        argv = [a.format(**fill) for a in S]
        extra = [a.format(**fill) for a in change]
        if extra[0] == "--action":  # replaces the required one
            argv[2] = extra[1]
        else:
            argv += extra
    mesh_before = {p.name: p.read_bytes() for p in files.glob("*.[og][bl][jb]")}
    got, text = _run(argv, capsys)
    assert got == code, text[-1500:]
    assert message in text, text[-1500:]
    assert "Traceback" not in text
    assert not (files / "m.npz").exists() and not list(files.glob("*.tmp*"))
    assert {p.name: p.read_bytes() for p in files.glob("*.[og][bl][jb]")} == mesh_before
    assert not (files / "nowhere").exists() and list((files / "folder").iterdir()) == []


@pytest.mark.parametrize("case", EVAL_CASES, ids=[c[0] for c in EVAL_CASES])
def test_eval_refuses_bad_input(case, files, capsys):
    _, argv, code, message = case
    got, text = _run([a.format(tmp=str(files)) for a in argv], capsys)
    assert got == code, text[-1500:]
    assert message in text and "Traceback" not in text


@pytest.fixture
def bvh_files(tmp_path, cmu_dir):
    text = (cmu_dir / "sit" / "13_01.bvh").read_text()
    good = tmp_path / "13_01.bvh"
    good.write_text(text)
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.strip().lower().startswith("frame time"))
    slow = tmp_path / "slow.bvh"
    slow.write_text("\n".join(lines[:at] + ["Frame Time: 1e9"] + lines[at + 1:]) + "\n")
    (tmp_path / "out").mkdir()
    return tmp_path


MOCAP_CASES = [
    ("convert-out-missing-folder", ["{tmp}/13_01.bvh", "{tmp}/nowhere/m.npz"], 2, "does not exist"),
    ("convert-out-is-input", ["{tmp}/13_01.bvh", "{tmp}/13_01.bvh"], 2, "would overwrite it"),
    ("convert-out-is-folder", ["{tmp}/13_01.bvh", "{tmp}/out"], 2, "is a folder"),
    ("convert-input-missing", ["{tmp}/missing.bvh", "{tmp}/m.npz"], 1, "missing.bvh"),
    ("convert-frame-time-huge", ["{tmp}/slow.bvh", "{tmp}/m.npz"], 1, "Frame Time"),
]


@pytest.mark.parametrize("case", MOCAP_CASES, ids=[c[0] for c in MOCAP_CASES])
def test_mocap_convert_refuses_bad_input_and_writes_nothing(case, bvh_files, capsys):
    _, (source, out), code, message = case
    before = {p.name: p.read_bytes() for p in bvh_files.glob("*.bvh")}
    got, text = _run(["mocap", "--convert", source.format(tmp=bvh_files), "--out", out.format(tmp=bvh_files)],
                     capsys)
    assert got == code, text[-1500:]
    assert message in text and "Traceback" not in text, text[-1500:]
    assert not (bvh_files / "m.npz").exists() and list((bvh_files / "out").iterdir()) == []
    assert {p.name: p.read_bytes() for p in bvh_files.glob("*.bvh")} == before


@pytest.fixture
def motion_files(files):
    from core.generate import GenerationRequest, generate_interaction
    from core.motion.motion import save_motion_npz

    chair = make_object("chair", 0)
    res = generate_interaction(GenerationRequest("sit", np.asarray(chair.vertices) + [0.0, 2.0, 0.0], chair.faces,
                                                 num_samples=1, steps=2, finish_feet=False))
    save_motion_npz(files / "m_ok.npz", res.best_motion)
    d = dict(np.load(files / "m_ok.npz"))
    bad = {
        "offsets_shape": {"offsets": d["offsets"][:10]},
        "offsets_nan": {"offsets": d["offsets"] * np.nan},
        "no_frames": {"joints": d["joints"][:0], "rotations": d["rotations"][:0], "root_translation": d["root_translation"][:0]},
        "zero_quaternions": {"rotations": d["rotations"] * 0},
        "fps_nan": {"fps": np.float64("nan")},
        "too_long": {k: np.concatenate([d[k]] * 121) for k in ("joints", "rotations", "root_translation")},
    }
    for name, change in bad.items():
        np.savez(files / f"m_{name}.npz", **{**d, **change})
    (files / "m_garbage.npz").write_bytes(b"PK\x03\x04 not really a zip")
    return files


METRICS_CASES = [
    ("offsets_shape", "offsets must be (22, 3)"),
    ("offsets_nan", "offsets must be (22, 3) finite"),
    ("no_frames", "frames >= 1"),
    ("zero_quaternions", "all-zero quaternions"),
    ("fps_nan", "fps must be"),
    ("garbage", "cannot read motion file"),
    ("too_long", "has 18,150 frames (10.1 min at 30 fps): the metrics score one interaction motion"),
]


@pytest.mark.parametrize("name, message", METRICS_CASES, ids=[c[0] for c in METRICS_CASES])
def test_metrics_refuses_a_bad_motion_file(name, message, motion_files, capsys):
    path = motion_files / f"m_{name}.npz"
    before = path.read_bytes()
    got, text = _run(["metrics", "--motion", str(path), "--mesh", str(motion_files / "chair.obj"), "--action", "sit"],
                     capsys)
    assert got == 1 and message in text and "Traceback" not in text, text[-1500:]
    assert path.read_bytes() == before


def test_data_merge_on_a_missing_folder_says_so(files, capsys):
    got, text = _run(["data", "--merge", "--out", str(files / "no_dataset")], capsys)
    assert got == 1 and "no such dataset folder" in text and not (files / "no_dataset").exists(), text[-1000:]
