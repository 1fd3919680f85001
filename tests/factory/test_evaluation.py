"""Evaluation scenes: seeded, 1-5 m away, objects facing the person; a scene's request
places object and person as the scene says in both front modes; the object-frame
motion matches forward kinematics moved by R_o^-1."""

from __future__ import annotations

import json

import numpy as np
import torch

import pytest

from core.factory.evaluation.protocol import motion_in_object_frame
from core.motion.recovery import motions_from_states
from core.skeleton import Skeleton
from core.factory.evaluation.scenes import scenes_from_dataset, scenes_from_library
from core.field.pose import to_object_frame
from core.motion.pose_state import motion_from_pose_state
from core.skeleton import forward_kinematics

from tiny_models import tiny_shard


def test_library_scenes_are_seeded_and_placed_in_front():
    shard = tiny_shard(2)
    a = scenes_from_library("sit", 6, shard.states[0, 0], shard.offsets[0], seed=3)
    b = scenes_from_library("sit", 6, shard.states[0, 0], shard.offsets[0], seed=3)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.object_pose, y.object_pose)
        np.testing.assert_array_equal(x.vertices, y.vertices)
    for s in a:
        assert 1.0 <= s.start_distance <= 5.0
        where = s.object_pose[:2, 3]
        assert where[1] > 0 and abs(np.degrees(np.arctan2(-where[0], where[1]))) <= 45.0 + 1e-6
        front = s.object_pose[:2, :2] @ np.array([0.0, 1.0])          # object +Y in the person frame
        to_person = -where / np.linalg.norm(where)
        assert np.degrees(np.arccos(np.clip(front @ to_person, -1, 1))) <= 60.0 + 1e-6
        assert s.vertices.shape[1] == 3
    lifts = scenes_from_library("lift", 4, shard.states[0, 0], shard.offsets[0], seed=0)
    assert all(s.kind != "chair" for s in lifts)


def test_dataset_scenes_rebuild_the_fitted_object(tmp_path):
    shard = tiny_shard(4)
    shard.save(tmp_path / "shard-00000.npz")
    spec = {"kind": "box", "params": {"width": 0.4, "depth": 0.3, "height": 0.5}}
    (tmp_path / "shard-00000.json").write_text(json.dumps({"object": spec}))
    scenes = scenes_from_dataset(tmp_path, 5, seed=1)
    assert len(scenes) == 5 and all(s.kind == "box" for s in scenes)
    for s in scenes:
        np.testing.assert_allclose(s.vertices.max(0) - s.vertices.min(0), [0.4, 0.3, 0.5], atol=1e-9)
        assert 1.0 - 1e-9 <= s.start_distance <= 5.0 + 1e-9
    again = scenes_from_dataset(tmp_path, 5, seed=1)
    assert all(np.array_equal(x.object_pose, y.object_pose) for x, y in zip(scenes, again))


def test_motion_in_object_frame_matches_fk():
    shard = tiny_shard(2)
    scene = scenes_from_library("sit", 1, shard.states[0, 0], shard.offsets[0], seed=0)[0]
    states = torch.from_numpy(shard.states[1])
    (person,) = motions_from_states(states[None], Skeleton(shard.offsets[1].astype(np.float64)))
    motion = motion_in_object_frame(person, scene.object_pose)  # the person frame is the "given" world
    rot, root = motion_from_pose_state(states.double()[None], 30.0)
    joints, _ = forward_kinematics(rot[0], root[0], torch.from_numpy(shard.offsets[1]).double())
    expect = to_object_frame(joints.reshape(1, -1, 3), torch.from_numpy(scene.object_pose)[None]).reshape(joints.shape)
    np.testing.assert_allclose(motion.joints(), expect.numpy(), atol=1e-6)


@pytest.mark.parametrize("front", ["given", "auto"])
def test_a_scene_request_places_object_and_person_as_the_scene_says(front):
    from core.generate import load_models, prepare_scene

    shard = tiny_shard(2)
    scene = scenes_from_library("sit", 2, shard.states[0, 0], shard.offsets[0], seed=4)[1]
    request = scene.request("sit", seed=3, num_samples=4, front=front)
    prepared = prepare_scene(request, load_models("sit"))
    person_from_world = prepared.world_from_person.inverse().matrix()
    true = person_from_world @ scene.world_from_object(front)  # the object's true frame, seen by the person
    np.testing.assert_allclose(true, scene.object_pose, atol=1e-9)
    np.testing.assert_allclose(prepared.conditions.start_pose[0].numpy(), scene.start_pose, atol=1e-6)
    np.testing.assert_allclose(prepared.conditions.offsets[0].numpy(), scene.offsets, atol=1e-6)
    poses = prepared.conditions.object_pose.double().numpy()
    if front == "given":
        assert prepared.fronts == ("given",) * 4
        np.testing.assert_allclose(poses[0], scene.object_pose, atol=1e-5)
    else:  # the front read from the mesh (core.objects.front): one frame, at the object
        assert len(set(prepared.fronts)) == 1
        np.testing.assert_allclose(poses[:, :3, 3], np.repeat(scene.object_pose[None, :3, 3], 4, 0), atol=0.05)
