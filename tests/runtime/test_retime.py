"""The Duration control (issue 17): a motion made to last the requested duration, the
approach time-stretched, the interaction at the end at its own speed."""

import numpy as np
import pytest

from core.errors import InputError
from core.motion import Motion
from core.motion.resample import resample
from core.motion.retime import DURATION_RANGE, KEPT_END_S, check_duration, retime, time_warp
from core.rotations import quat_from_axis_angle
from core.skeleton import NUM_JOINTS, Skeleton


def walk(frames=150, seed=0) -> Motion:
    """A seeded motion: the root walks 3 m along +Y at constant speed, the joints turn."""
    g = np.random.default_rng(seed)
    aa = 0.3 * g.normal(size=(frames, NUM_JOINTS, 3)).cumsum(0) / np.sqrt(frames)
    trans = np.stack([np.zeros(frames), np.linspace(0.0, 3.0, frames), np.full(frames, 0.9)], 1)
    return Motion(quat_from_axis_angle(aa), trans, Skeleton.template(), 30.0)


@pytest.mark.parametrize("seconds, fps", [(3.0, 30.0), (4.0, 24.0), (6.5, 30.0), (8.0, 60.0)])
def test_the_motion_lasts_the_duration_and_keeps_its_first_and_last_pose(seconds, fps):
    m = walk()
    out = retime(m, seconds, fps)
    assert out.num_frames == round(seconds * fps) and out.fps == fps
    np.testing.assert_allclose(out.rotations[0], m.rotations[0], atol=1e-12)
    np.testing.assert_allclose(out.rotations[-1], m.rotations[-1], atol=1e-12)
    np.testing.assert_allclose(out.root_translation[[0, -1]], m.root_translation[[0, -1]], atol=1e-12)
    # time is warped, not space: the root only ever visits the source's path, forwards
    y = out.root_translation[:, 1]
    assert (np.diff(y) >= -1e-12).all() and np.allclose(out.root_translation[:, 0], 0.0)


def test_a_longer_duration_slows_the_approach_and_keeps_the_end_at_its_speed():
    m = walk()
    speeds = {}
    for seconds in (3.0, 5.0, 8.0):
        out = retime(m, seconds, 30.0)
        v = np.diff(out.root_translation[:, 1]) * 30.0  # m/s
        speeds[seconds] = (v[:30].mean(), v[-15:].mean())
    source_speed = 3.0 / m.duration
    # the approach: faster for 3 s, slower for 8 s
    assert speeds[3.0][0] > 1.5 * source_speed and speeds[8.0][0] < 0.7 * source_speed
    # the last half second: the source's own speed, whatever the duration
    for seconds, (_, end) in speeds.items():
        assert end == pytest.approx(source_speed, rel=1e-3), seconds


def test_the_natural_length_is_a_plain_resampling_pose_for_pose():
    m = walk()
    assert retime(m, 5.0, 30.0) is m
    r24 = retime(m, 5.0, 24.0)
    np.testing.assert_array_equal(r24.rotations, resample(m, 24.0).rotations)


def test_the_warp_is_increasing_and_ends_where_asked():
    for target in (1.0, 3.0, 5.0, 8.0):
        u, t = time_warp(4.9667, target)
        assert (np.diff(t) > 0).all() and t[-1] == pytest.approx(target) and u[-1] == pytest.approx(4.9667)
        if target >= 3.0:  # the kept end advances one for one
            tail = u >= u[-1] - KEPT_END_S
            np.testing.assert_allclose(np.diff(t[tail]), np.diff(u[tail]), rtol=1e-9)


@pytest.mark.parametrize("bad", [2.9, 8.5, -1.0, float("nan"), float("inf"), "long", None])
def test_a_duration_outside_the_range_is_refused_with_the_range(bad):
    with pytest.raises(InputError, match="between 3 and 8"):
        check_duration(bad)
    assert check_duration(DURATION_RANGE[0]) == 3.0
