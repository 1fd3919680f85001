"""The interaction field: the simplified pose, frames, the fields and their training."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from core.factory.training.loop import TrainConfig
from core.field.model import FieldConfig, InteractionField, NearestAnchorField
from core.field.pose import from_object_frame, simplified_last_pose, to_object_frame
from core.factory.training.field_training import FieldTrainConfig, build_bank, field_errors, random_rigid, train_field, valid_poses

from tiny_models import tiny_denoiser, tiny_shard

torch.set_num_threads(1)


def test_simplified_pose_matches_fk_and_moves_the_whole_path():
    shard = tiny_shard(n=2)
    states = torch.from_numpy(shard.states).double().requires_grad_(True)
    pose = simplified_last_pose(states, torch.from_numpy(shard.offsets).double())
    assert pose.shape == (2, 23, 3)
    # on clean data the FK joints equal the stored position channel
    torch.testing.assert_close(pose[:, :22].detach(), states[:, -1, :66].reshape(2, 22, 3).detach(), atol=1e-4, rtol=0)
    pose[:, -1, 1].sum().backward()
    assert states.grad[:, 5, 334].abs().min() > 0  # root velocity of an early frame


def test_object_frame_roundtrip():
    shard = tiny_shard(n=3)
    pose = torch.from_numpy(shard.object_pose)
    pts = torch.randn(3, 7, 3)
    torch.testing.assert_close(from_object_frame(to_object_frame(pts, pose), pose), pts, atol=1e-5, rtol=0)


def test_random_rigid_is_rigid():
    pose = torch.randn(16, 23, 3)
    out = random_rigid(pose, FieldTrainConfig(untransformed_share=0.0), torch.Generator().manual_seed(0))
    torch.testing.assert_close(torch.cdist(out, out), torch.cdist(pose, pose), atol=1e-4, rtol=0)
    assert not torch.allclose(out, pose)


def test_near_moves_are_small_rigid_and_never_none():
    pose = torch.randn(64, 23, 3)
    config = FieldTrainConfig(untransformed_share=1.0)     # the near moves ignore it
    out = random_rigid(pose, config, torch.Generator().manual_seed(0), near=True)
    torch.testing.assert_close(torch.cdist(out, out), torch.cdist(pose, pose), atol=1e-4, rtol=0)
    root = out[:, -1] - pose[:, -1]
    assert (root[:, :2].abs() <= config.near_shift + 1e-6).all() and (root[:, 2].abs() <= config.near_lift + 1e-6).all()
    assert (root.norm(dim=-1) > 0).all()
    spread = (out - out[:, -1:]) - (pose - pose[:, -1:])      # the turn about the root
    assert float(spread.norm(dim=-1).amax()) <= 2 * math.sin(config.near_turn / 2) * float((pose - pose[:, -1:]).norm(dim=-1).amax()) + 1e-4


def test_fields_shapes_and_energy():
    pose, pts = torch.randn(4, 23, 3), torch.randn(4, 50, 3)
    off = InteractionField(FieldConfig(d_model=32, layers=1))
    assert off.predict(pose, pts).shape == (4, 23, 3) and off.energy(pose, pts).shape == (4,)
    dist = InteractionField(FieldConfig(kind="distance", d_model=32, layers=1))
    assert dist.predict(pose, pts).shape == (4,) and (dist.energy(pose, pts) >= 0).all()
    anchors = torch.randn(6, 23, 3)
    nn_field = NearestAnchorField(anchors)
    assert torch.allclose(nn_field.energy(anchors, pts[:1].expand(6, -1, -1)), torch.zeros(6))
    x = (anchors[2] + 0.01).requires_grad_(True)
    e = nn_field.energy(x[None])
    e.sum().backward()
    assert abs(float(e.detach()) - 0.01**2 * 69) < 1e-6 and x.grad.abs().sum() > 0


def test_field_training_reduces_error():
    shard = tiny_shard(n=6)
    den = tiny_denoiser(shard=shard)
    cfg = FieldTrainConfig(train=TrainConfig(steps=80, batch_size=16, lr=3e-3, one_cycle=True, weight_decay=0.0,
                                             log_every=1000, checkpoint_every=1000), levels=2)
    bank = build_bank(shard, den, cfg.levels, 0)
    field = train_field(shard, den, FieldConfig(d_model=32, layers=1), cfg, log=None)
    err = field_errors(field, bank, shard)
    assert err["after_m"] < 0.5 * err["before_m"]
    assert valid_poses(shard).shape == (6, 23, 3)
    assert isinstance(train_field(shard, den, None, cfg), NearestAnchorField)


def test_a_field_with_markers_and_near_moves_trains_and_guides():
    from core.diffusion.conditions import conditions_from_shard
    from core.guidance import FieldGuidance

    shard = tiny_shard(n=6)
    den = tiny_denoiser(shard=shard)
    cfg = FieldTrainConfig(train=TrainConfig(steps=60, batch_size=16, lr=3e-3, one_cycle=True, weight_decay=0.0,
                                             log_every=1000, checkpoint_every=1000), levels=2, near_share=0.5)
    config = FieldConfig(d_model=32, layers=1, local=True, local_points=64, markers=8)
    field = train_field(shard, den, config, cfg, log=None)
    bank = build_bank(shard, den, cfg.levels, 0, markers=8)
    assert bank.valid.shape[1:] == (31, 3)
    err = field_errors(field, bank, shard)
    assert err["after_m"] < 0.5 * err["before_m"]
    rows = np.arange(len(shard))
    cond = conditions_from_shard(shard, rows)
    g = FieldGuidance(field)
    energy = g.objective(torch.from_numpy(np.asarray(shard.states[rows])).float(), cond, g.prepare(cond))
    assert energy.shape == (6,) and torch.isfinite(energy).all()


def test_nearest_surface_vector_points_at_the_nearest_object_point():
    from core.field.model import nearest_surface_vector

    pts = torch.tensor([[[0.0, 0.0, 0.45], [1.0, 0.0, 0.45], [0.0, 1.0, 0.0]]])
    pose = torch.tensor([[[0.1, 0.0, 0.55], [0.1, 0.9, 0.1], [0.9, 0.2, 0.5]]], requires_grad=True)
    v = nearest_surface_vector(pose, pts)
    expect = torch.tensor([[[-0.1, 0.0, -0.1], [-0.1, 0.1, -0.1], [0.1, -0.2, -0.05]]])
    assert torch.allclose(v, expect, atol=1e-6)
    v.sum().backward()                       # the nearest point held fixed: d(v)/d(pose) = -1
    assert torch.allclose(pose.grad, -torch.ones_like(pose))


def test_a_local_field_sees_where_the_object_is():
    torch.manual_seed(0)
    field = InteractionField(FieldConfig(d_model=32, layers=1, local=True, points=8, local_points=50))
    pose, pts = torch.randn(2, 23, 3), torch.randn(2, 50, 3)
    token = field.encode_object(pts)
    moved = pts.clone()
    moved[:, 8:] += 0.3                      # outside what the PointNet sees: only the local vectors change
    assert torch.equal(token, field.encode_object(moved))
    assert not torch.allclose(field.predict(pose, pts, token), field.predict(pose, moved, token))
    assert FieldConfig(local=True).local and not FieldConfig().local


# --- multi-frame fields (the paper's ablation of the field's input frames) -------------


def test_a_pose_window_ends_in_the_last_pose_and_each_frame_is_that_frame_s_pose():
    from core.field.pose import simplified_pose_window

    shard = tiny_shard(n=2)
    states = torch.from_numpy(shard.states).double()
    offsets = torch.from_numpy(shard.offsets).double()
    window = simplified_pose_window(states, offsets, frames=4)
    assert window.shape == (2, 4, 23, 3)
    torch.testing.assert_close(window[:, -1], simplified_last_pose(states, offsets), atol=1e-12, rtol=0)
    f = states.shape[1]
    for i in range(4):  # frame f - 4 + i is the last pose of the motion cut after it
        torch.testing.assert_close(window[:, i], simplified_last_pose(states[:, :f - 3 + i], offsets),
                                   atol=1e-12, rtol=0)
    with pytest.raises(ValueError):
        simplified_pose_window(states, offsets, frames=f + 1)


def test_a_multi_frame_field_reads_the_window_and_predicts_the_last_pose_offset():
    field = InteractionField(FieldConfig(d_model=32, layers=1, frames=3))
    window, pts = torch.randn(4, 3, 23, 3), torch.randn(4, 50, 3)
    assert field.predict(window, pts).shape == (4, 23, 3) and field.energy(window, pts).shape == (4,)
    # the earlier frames matter: the same last pose after another motion gives another offset
    other = window.clone()
    other[:, 0] += 0.3
    assert not torch.allclose(field.predict(window, pts), field.predict(other, pts))
    with pytest.raises(ValueError):
        field.predict(window[:, 1:], pts)          # a 2-frame window for a 3-frame field
    with pytest.raises(ValueError):
        FieldConfig(frames=0)


def test_a_window_moves_as_one_about_its_last_root():
    window = torch.randn(8, 5, 23, 3)
    out = random_rigid(window, FieldTrainConfig(untransformed_share=0.0), torch.Generator().manual_seed(0))
    def pairwise(points):  # (exact; cdist's matmul form loses ~4 mm over 115 float points)
        flat = points.reshape(8, -1, 3)
        return (flat[:, :, None] - flat[:, None]).norm(dim=-1)

    torch.testing.assert_close(pairwise(out), pairwise(window), atol=1e-4, rtol=0)
    # the same draws as a single pose: the last pose moves exactly as it would alone
    alone = random_rigid(window[:, -1], FieldTrainConfig(untransformed_share=0.0), torch.Generator().manual_seed(0))
    torch.testing.assert_close(out[:, -1], alone, atol=1e-5, rtol=0)


def test_a_multi_frame_field_trains_and_guides():
    from core.diffusion.conditions import conditions_from_shard
    from core.guidance import FieldGuidance

    shard = tiny_shard(n=6)
    den = tiny_denoiser(shard=shard)
    cfg = FieldTrainConfig(train=TrainConfig(steps=80, batch_size=16, lr=3e-3, one_cycle=True, weight_decay=0.0,
                                             log_every=1000, checkpoint_every=1000), levels=2)
    field = train_field(shard, den, FieldConfig(d_model=32, layers=1, frames=5), cfg, log=None)
    bank = build_bank(shard, den, cfg.levels, 0, frames=5)
    assert bank.invalid.shape[1:] == (5, 23, 3) and bank.valid.shape[1:] == (23, 3)
    err = field_errors(field, bank, shard)
    assert err["after_m"] < 0.5 * err["before_m"]
    rows = np.arange(len(shard))
    cond = conditions_from_shard(shard, rows)
    g = FieldGuidance(field)
    states = torch.from_numpy(np.asarray(shard.states[rows])).float()
    prepared = g.prepare(cond)
    assert g.pose(states, cond).shape == (6, 5, 23, 3)
    energy = g.objective(states, cond, prepared)
    # the offset surrogate equals G where it is built
    torch.testing.assert_close(g.local_objective(states, cond, prepared)(states), energy, atol=1e-4, rtol=1e-4)
    with pytest.raises(ValueError):
        train_field(shard, den, FieldConfig(d_model=32, layers=1, frames=5), FieldTrainConfig(near_share=0.5), log=None)


def test_the_person_frame_faces_the_way_the_hips_do_and_the_field_is_turn_invariant():
    from core.field.model import person_frame

    shard = tiny_shard(n=2)
    pose = simplified_last_pose(torch.from_numpy(shard.states).double(), torch.from_numpy(shard.offsets).double())
    origin, turn = person_frame(pose)
    torch.testing.assert_close(turn.transpose(1, 2) @ turn, torch.eye(3, dtype=turn.dtype).expand(2, 3, 3),
                               atol=1e-9, rtol=0)
    assert torch.allclose(origin[:, 2], torch.zeros(2, dtype=origin.dtype))
    # a person-frame field predicts the same offset (turned with it) for the pose and its
    # object turned together about the vertical
    field = InteractionField(FieldConfig(d_model=32, layers=1, frame="person")).double()
    pts = torch.randn(2, 50, 3, dtype=torch.float64)
    angle = 0.7
    c, s = math.cos(angle), math.sin(angle)
    rz = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    a = field.predict(pose, pts)
    b = field.predict(pose @ rz.T, pts @ rz.T)
    torch.testing.assert_close(b, a @ rz.T, atol=1e-6, rtol=0)
    # the object-frame field is not (it reads the body in the object's frame)
    plain = InteractionField(FieldConfig(d_model=32, layers=1)).double()
    assert not torch.allclose(plain.predict(pose @ rz.T, pts @ rz.T), plain.predict(pose, pts) @ rz.T, atol=1e-4)
    with pytest.raises(ValueError):
        FieldConfig(frame="world")
