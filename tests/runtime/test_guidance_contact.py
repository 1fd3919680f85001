"""The ranking's contact penalty (core.guidance.contact): the body-object gap in the last
frame, the penalty, and a guidance ranked by it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from core.body.skinning import skin
from core.body.template import DEFAULT_SHAPE, load_body_shape
from core.diffusion.conditions import Conditions
from core.guidance import ContactConfig, ContactRanked, GuidanceConfig, interaction_guidance
from core.guidance.contact import contact_penalty, last_frame_gaps
from core.motion.pose_state import LAYOUT, motion_from_pose_state, pose_state_from_motion
from core.rotations import matrix_from_axis_angle
from core.skeleton import Skeleton


def standing_states(frames: int = 12, turn_deg: float = 20.0) -> tuple[torch.Tensor, Skeleton]:
    """(1, F, 336) a person standing still, turned about Z, pelvis 0.95 m up."""
    sk = Skeleton.template()
    rot = torch.eye(3, dtype=torch.float64).repeat(frames, 22, 1, 1)
    rot[:, 0] = matrix_from_axis_angle(torch.tensor([0.0, 0.0, np.radians(turn_deg)], dtype=torch.float64))
    root = torch.tensor([0.3, -0.2, 0.95], dtype=torch.float64).repeat(frames, 1)
    return pose_state_from_motion(rot, root, sk.offsets, 30.0)[None].float(), sk


def last_vertices(states: torch.Tensor, sk: Skeleton) -> np.ndarray:
    rot, root = motion_from_pose_state(states.double(), 30.0, torch.tensor(sk.offsets))
    body = load_body_shape(DEFAULT_SHAPE, sk)
    return skin(*body.tensors, rot[0, -1], root[0, -1])[0].numpy()


def conditions_with(points: np.ndarray, sk: Skeleton, object_pose: np.ndarray | None = None, count: int = 1) -> Conditions:
    pose = np.eye(4) if object_pose is None else object_pose
    return Conditions(torch.tensor(points, dtype=torch.float32)[None].expand(count, -1, -1),
                      torch.tensor(pose, dtype=torch.float32)[None].expand(count, -1, -1),
                      torch.tensor(sk.offsets, dtype=torch.float32)[None].expand(count, -1, -1),
                      torch.zeros(count, 336))


def test_the_gap_is_the_body_surface_distance_to_the_nearest_object_point():
    states, sk = standing_states()
    v = last_vertices(states, sk)
    sole = v[np.argmin(v[:, 2])]
    # one point 3 cm under the lowest vertex: no other vertex can be nearer to it
    below = sole - [0.0, 0.0, 0.03]
    far = sole + [2.0, 0.0, 0.0]
    gaps = last_frame_gaps(states, conditions_with(np.stack([below, far]), sk))
    assert gaps.shape == (1,)
    assert gaps[0] == pytest.approx(0.03, abs=2e-6)


def test_the_gap_is_measured_in_the_object_frame():
    # the same point, given in an object frame turned 90 degrees and shifted: same gap
    states, sk = standing_states()
    v = last_vertices(states, sk)
    sole = v[np.argmin(v[:, 2])] - [0.0, 0.0, 0.05]
    obj_to_person = np.eye(4)
    obj_to_person[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    obj_to_person[:3, 3] = [1.0, 2.0, 0.0]
    in_object = (sole - obj_to_person[:3, 3]) @ obj_to_person[:3, :3]
    gaps = last_frame_gaps(states, conditions_with(in_object[None], sk, obj_to_person))
    assert gaps[0] == pytest.approx(0.05, abs=2e-6)


def test_the_penalty_is_zero_within_the_tolerance_and_quadratic_beyond():
    config = ContactConfig(weight=1000.0, tolerance=0.01)
    np.testing.assert_allclose(contact_penalty(np.array([0.0, 0.01, 0.03, 0.11]), config),
                               [0.0, 0.0, 0.4, 10.0], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="contact weight"):
        ContactConfig(weight=-1.0)
    with pytest.raises(ValueError, match="tolerance"):
        ContactConfig(tolerance=float("nan"))


class EndpointGuidance:
    """A toy inner guidance: G = the last root's distance from x = 0, squared."""

    config = GuidanceConfig(alpha=1.0)

    def prepare(self, conditions):
        return None

    def objective(self, states, conditions, prepared):
        from core.motion.pose_state import root_path_from_pose_state

        return root_path_from_pose_state(states, 30.0)[:, -1, 0].pow(2)

    def score(self, states, conditions, prepared):
        with torch.no_grad():
            return self.objective(states, conditions, prepared)


def test_a_touching_candidate_outranks_a_hovering_one_with_lower_energy():
    # candidate 0 stands on the object's points; candidate 1 hovers 5 cm above them
    # but has the lower inner energy: by the energy alone it wins, with contact it loses
    states, sk = standing_states()
    v = last_vertices(states, sk)
    floor = v[v[:, 2] < v[:, 2].min() + 0.02] - [0.0, 0.0, 0.005]  # points just under the soles
    lifted = states.clone()
    lifted[..., LAYOUT.root.start + 2] += 0.05          # the root height of every frame: up 5 cm
    both = torch.cat([states, lifted])
    cond = conditions_with(floor, sk, count=2)
    inner = EndpointGuidance()
    energy = torch.tensor([0.02, 0.01])
    inner.score = lambda s, c, p: energy
    ranked = ContactRanked(inner, ContactConfig(weight=1000.0, tolerance=0.01))
    assert ranked.config is inner.config
    gaps = last_frame_gaps(both, cond)
    assert gaps[0] < 0.01 and 0.03 < gaps[1] < 0.06
    scores = ranked.score(both, cond, ranked.prepare(cond))
    assert int(torch.argmin(energy)) == 1 and int(torch.argmin(scores)) == 0
    # the descent is the inner guidance's, untouched
    torch.testing.assert_close(ranked.objective(both, cond, None), inner.objective(both, cond, None))


def test_interaction_guidance_ranks_with_contact_only_when_asked():
    field = object()
    assert not isinstance(interaction_guidance(field, GuidanceConfig()), ContactRanked)
    ranked = interaction_guidance(field, GuidanceConfig(), contact=ContactConfig(weight=10.0))
    assert isinstance(ranked, ContactRanked) and ranked.contact.weight == 10.0


@pytest.mark.parametrize("action", ["sit", "lift"])
def test_the_shipped_models_rank_with_contact(action):
    from core.generate import load_models

    models = load_models(action)
    assert models.settings.contact_weight > 0
    assert isinstance(models.guidance(), ContactRanked)
