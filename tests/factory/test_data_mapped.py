"""The memory-mapped dataset: the same rows as the in-memory loader, the same training,
clear errors for shards it cannot map."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
import torch

from core.factory.data.mapped import map_npz_member, open_dataset_dir
from core.factory.data.shard import load_dataset_dir
from core.factory.training.denoiser_training import train_denoiser
from core.factory.training.loop import TrainConfig
from core.errors import MotionFormatError
from core.factory.training.field_training import distinct_poses, valid_poses

from tiny_models import tiny_config, tiny_shard

torch.set_num_threads(1)


@pytest.fixture()
def two_shards(tmp_path):
    tiny_shard(5, seed=1).save(tmp_path / "shard-00000.npz")
    tiny_shard(4, seed=2).save(tmp_path / "shard-00001.npz")
    return tmp_path


def test_rows_match_the_in_memory_loader(two_shards):
    mapped, loaded = open_dataset_dir(two_shards), load_dataset_dir(two_shards)
    assert len(mapped) == len(loaded) == 9 and mapped.states.shape == loaded.states.shape
    rows = np.array([7, 0, 5, 4, 8, 5])
    np.testing.assert_array_equal(mapped.states[rows], loaded.states[rows])
    np.testing.assert_array_equal(mapped.states[rows, 0], loaded.states[rows, 0])
    np.testing.assert_array_equal(mapped.states[rows, -1], loaded.states[rows, -1])
    np.testing.assert_array_equal(mapped.states[3], loaded.states[3])
    for name in ("offsets", "object_index", "object_pose", "anchor_id", "object_points", "object_kind"):
        np.testing.assert_array_equal(getattr(mapped, name), getattr(loaded, name))
    assert mapped.action == loaded.action and mapped.fps == loaded.fps
    back = mapped.materialize(rows)
    np.testing.assert_array_equal(back.states, loaded.states[rows])
    np.testing.assert_array_equal(back.object_points[back.object_index], loaded.object_points[loaded.object_index[rows]])
    with pytest.raises(IndexError):
        mapped.states[np.array([9])]


def test_max_points_keeps_the_first_points(two_shards):
    mapped = open_dataset_dir(two_shards, max_points=16)
    np.testing.assert_array_equal(mapped.object_points, load_dataset_dir(two_shards).object_points[:, :16])


def test_training_on_the_mapped_dataset_is_the_same_run(two_shards):
    cfg = TrainConfig(steps=3, batch_size=4, log_every=1000, checkpoint_every=1000)
    _, a = train_denoiser(open_dataset_dir(two_shards), tiny_config(), cfg, None, log=None)
    _, b = train_denoiser(load_dataset_dir(two_shards), tiny_config(), cfg, None, log=None)
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_valid_poses_in_chunks_and_distinct(two_shards):
    mapped = open_dataset_dir(two_shards)
    whole = valid_poses(load_dataset_dir(two_shards))
    np.testing.assert_allclose(valid_poses(mapped, chunk=2).numpy(), whole.numpy(), atol=1e-6)
    moved = whole.clone()
    moved[1] += 0.05
    distinct = distinct_poses(torch.cat([moved, moved + 1e-5]))
    assert 2 <= len(distinct) <= len(whole)
    torch.testing.assert_close(distinct[:2], moved[:2])  # first seen kept, in order
    assert len(distinct_poses(torch.cat([moved, moved + 1e-5]), tolerance=0.0)) == 2 * len(whole)


def test_compressed_or_broken_shards_are_clear_errors(tmp_path):
    shard = tiny_shard(2)
    np.savez_compressed(tmp_path / "shard-00000.npz", states=shard.states)
    with pytest.raises(MotionFormatError, match="compressed"):
        map_npz_member(tmp_path / "shard-00000.npz", "states")
    (tmp_path / "shard-00000.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionFormatError, match="cannot map"):
        open_dataset_dir(tmp_path)
    with zipfile.ZipFile(tmp_path / "other.npz", "w") as z:
        z.writestr("offsets.npy", b"")
    with pytest.raises(MotionFormatError, match="states"):
        map_npz_member(tmp_path / "other.npz", "states")
    with pytest.raises(MotionFormatError, match="no dataset shards"):
        open_dataset_dir(tmp_path / "empty")
