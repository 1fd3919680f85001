"""``python -m core benchmark`` (issue 19) on tiny weights and two scenes: every table of
the report, the charts, results.json; the retraining ablations scripted end to end."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
import torch

from core.factory.evaluation.retrain import anchor_subset
from core.weights_store import save_component

from tiny_models import FRAMES, tiny_denoiser, tiny_shard

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    from core.factory.baselines.cvae import CondVAE, CondVAEConfig
    from core.factory.baselines.weights import save_cvae
    from core.factory.training.start_pose_medoid import start_pose_from_shard
    from core.field.model import FieldConfig, InteractionField
    from core.rotations import quat_from_matrix
    from core.weights_store import sha256_file

    folder = tmp_path_factory.mktemp("weights")
    shard = tiny_shard()
    model = tiny_denoiser(shard=shard)
    save_component(folder, "denoiser", model, "denoiser", model.config)
    torch.manual_seed(0)
    field = InteractionField(FieldConfig(d_model=32, layers=1))
    save_component(folder, "field", field, "field", field.config)
    save_component(folder, "start_pose", start_pose_from_shard(shard), "start_pose", None)
    torch.manual_seed(0)
    save_cvae(folder, CondVAE(CondVAEConfig(frames=FRAMES, patch=5, d_model=32, layers=1, heads=2, latent=8)))
    # two anchors: a standing pose on the seat's front edge, and one 10 cm higher
    rot = np.tile(np.eye(3), (2, 22, 1, 1))
    root = np.array([[0.0, 0.3, 0.95], [0.0, 0.3, 1.05]])
    np.savez(folder / "anchors.npz", rotations=quat_from_matrix(rot), root_translation=root,
             offsets=shard.offsets[0].astype(np.float64))
    hashes = json.loads((folder / "hashes.json").read_text())
    hashes["anchors.npz"] = sha256_file(folder / "anchors.npz")
    (folder / "hashes.json").write_text(json.dumps(hashes))
    return folder


def test_benchmark_writes_every_table(weights, tmp_path):
    from core.cli import main as cli_main

    out = tmp_path / "bench"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["benchmark", "--actions", "sit", "--scenes", "2", "--samples", "2", "--weights", str(weights),
                         "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    sit = results["actions"]["sit"]
    assert {"NIFTY", "Cond. VAE", "Cond. MDM"} <= set(sit["rows"]) and sit["scenes"] == 2 and sit["anchors"] == 2
    assert set(sit["samples"]) == {"1", "2"}
    assert sit["samples"]["1"]["pct_d2o_within_2cm"] == sit["rows"]["NIFTY, first candidate"]["pct_d2o_within_2cm"]
    assert sit["rows"]["NIFTY"]["skeleton_distance_sum_m"] is not None
    assert sit["curves"]["NIFTY"]["n_a"][-1] == 150 and "learned field (NIFTY)" in sit["ablations"]
    curve = sit["curves"]["NIFTY"]
    assert curve["num_reaching"] == sit["rows"]["NIFTY"]["num_reaching"]
    if curve["num_reaching"]:  # the curve's point at the action's N_A is the table's column
        at = curve["n_a"].index(sit["n_a"])
        assert curve["pct_within_2cm"][at] == pytest.approx(sit["rows"]["NIFTY"]["pct_penetration_sum_within_2cm"])
    assert set(sit["hashes"]) >= {"denoiser.pt", "cvae.pt", "anchors.npz"}
    report = (out / "report.md").read_text()
    for text in ("Table 1", "NIFTY (paper)", "Cond. VAE (ours)", "Number of samples", "Per object kind",
                 "Penetration against N_A", "Where we differ from the paper", "python -m core benchmark"):
        assert text in report, text
    for png in ("penetration_vs_na_sit.png", "per_object_pct_d2o_within_2cm_sit.png", "samples_sit.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({png})" in report
    # the retraining ablations added to that report afterwards
    from dataclasses import replace

    (tmp_path / "data_sit").mkdir()
    replace(tiny_shard(n=8), anchor_id=np.arange(8) % 4).save(tmp_path / "data_sit" / "shard-00000.npz")
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["benchmark", "--actions", "sit", "--retrain-only", "--retrain-data", str(tmp_path / "data"),
                         "--retrain-steps", "2", "--retrain-scenes", "1", "--samples", "2", "--weights", str(weights),
                         "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "anchors 10%" in report and "person's frame" in report and "Table 1" in report


def test_anchor_subsets_are_seeded_nested_fractions():
    ids = np.repeat(np.arange(40), 3)
    assert len(anchor_subset(ids, 0.10, 0)) == 4 and len(anchor_subset(ids, 1.0, 0)) == 40
    assert np.array_equal(anchor_subset(ids, 0.25, 0), anchor_subset(ids, 0.25, 0))
    assert not np.array_equal(anchor_subset(ids, 0.25, 0), anchor_subset(ids, 0.25, 1))
    assert len(anchor_subset(np.array([5, 5]), 0.1, 0)) == 1


def test_retrain_runs_every_variant(weights, tmp_path):
    from core.factory.evaluation.retrain import RetrainConfig, run_retrain

    shard = tiny_shard(n=8)
    from dataclasses import replace

    shard = replace(shard, anchor_id=np.arange(8) % 4)
    (tmp_path / "data_sit").mkdir()
    shard.save(tmp_path / "data_sit" / "shard-00000.npz")
    res = run_retrain(RetrainConfig(actions=("sit",), data=str(tmp_path / "data"), steps=2, batch=4, bank_motions=4,
                                    scenes=1, samples=2, fractions=(0.5, 1.0), frames=(1, 3), weights=str(weights)))
    notes = res["actions"]["sit"]["notes"]
    assert list(notes) == ["anchors 50%", "anchors 100%", "no nearest-surface vectors (local=False)",
                           "person's frame (frame=person)", "input frames 3"]
    assert notes["input frames 3"]["frames"] == 3 and notes["anchors 100%"]["frames"] == 1
    assert notes["anchors 50%"]["anchors"] == 2 and notes["anchors 100%"]["anchors"] == 4
    assert "anchors 50%" in res["markdown"]


def test_the_retraining_variants_are_reported_in_their_order():
    from core.factory.evaluation.retrain import variant_order

    labels = ["input frames 10", "anchors 100%", "person's frame (frame=person)", "anchors 10%", "input frames 5",
              "no nearest-surface vectors (local=False)", "anchors 25%"]
    assert sorted(labels, key=variant_order) == [
        "anchors 10%", "anchors 25%", "anchors 100%", "no nearest-surface vectors (local=False)",
        "person's frame (frame=person)", "input frames 5", "input frames 10"]
