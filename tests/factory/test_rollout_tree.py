"""Tree rollouts, pruning and datasets with a tiny stand-in motion model (fast, no mocap)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from core.factory.anchors.anchor import AnchorPose, load_anchor_file, save_anchor_file
from core.factory.anchors.objects import ObjectSpec
from core.errors import InputError
from core.factory.data.shard import load_dataset_dir
from core.factory.prior.base import NODE_FRAMES, PoseHistory, Proposal
from core.factory.body_proxies import sphere_points
from core.factory.rollout.dataset import DatasetConfig, merge, object_sdf, run_units
from core.factory.rollout.prune import REASONS, PruneConfig
from core.factory.rollout.sdf import GridSDF
from core.factory.rollout.tree import RolloutConfig, grow_tree, steering_point
from core.skeleton import JOINT_INDEX, Skeleton

# the stand-in model glides the whole pose, feet and all: it skates by construction
SMALL = RolloutConfig(branches=(3, 2, 1, 1, 1), max_tries=4, prune=PruneConfig(max_foot_skate=float("inf")))


class GlideBack:
    """Stand-in model: the previous 30 frames are the current pose glided backwards
    towards the goal at ``speed`` (plus a per-proposal random heading jitter), with an
    optional constant height offset (to make floating or sinking rollouts)."""

    name = "glide"

    def __init__(self, speed=1.2, lift=0.0, jitter=0.6):
        self.speed, self.lift, self.jitter = speed, lift, jitter

    def propose_previous(self, history: PoseHistory, goal, generator, count):
        b = history.batch
        rot0 = history.rotations[:, 0].repeat_interleave(count, 0)
        root0 = history.root[:, 0].repeat_interleave(count, 0)
        target = goal.start_point.repeat_interleave(count, 0)
        d = target - root0[:, :2]
        ang = torch.atan2(d[:, 1], d[:, 0]) + (torch.rand(b * count, generator=generator) * 2 - 1) * self.jitter
        u = torch.stack([torch.cos(ang), torch.sin(ang)], -1)
        k = torch.arange(NODE_FRAMES, 0, -1, dtype=torch.float32)            # frames before the junction
        xy = root0[:, None, :2] + u[:, None] * (self.speed * k[None, :, None] / 30.0)
        z = root0[:, None, 2:].expand(-1, NODE_FRAMES, 1) + self.lift * (k[None, :, None] / NODE_FRAMES)
        root = torch.cat([xy, z], -1)
        rot = rot0[:, None].expand(-1, NODE_FRAMES, -1, -1, -1).clone()
        return Proposal(rot, root, torch.zeros(b * count), None)


def standing_anchor(action="lift", y=-0.8):
    skel = Skeleton.template()
    rot = np.tile(np.eye(3), (22, 1, 1))
    root = np.array([0.0, y, skel.pelvis_height()])
    obj = ObjectSpec("box", dict(width=0.4, depth=0.3, height=0.3))
    return AnchorPose("test", action, rot, root, skel.offsets, obj)


def _grow(model, anchor, config=SMALL, seed=0, sdf=None):
    sdf = object_sdf(anchor) if sdf is None else sdf
    return grow_tree(torch.from_numpy(anchor.rotations), torch.from_numpy(anchor.root), anchor.offsets, model, sdf,
                     torch.Generator().manual_seed(seed), config)


def test_paths_end_exactly_in_the_anchor_and_start_away():
    a = standing_anchor()
    r = _grow(GlideBack(), a)
    assert r.rotations.shape[1:] == (150, 22, 3, 3) and len(r.root) > 0
    err = (r.joints[:, -1] - torch.from_numpy(a.joints()).float()).norm(dim=-1).max()
    assert float(err) < 1e-3
    assert (r.root[:, 0, :2].norm(dim=-1) >= 1.0).all()
    assert len(r.root) <= 3 * 2


def test_floating_and_sinking_rollouts_are_cut():
    a = standing_anchor()
    r = _grow(GlideBack(lift=0.5), a)          # the past rises into the air
    assert len(r.root) == 0 and r.pruned["floating"] > 0
    r = _grow(GlideBack(lift=-0.5), a)         # the past sinks through the floor
    assert len(r.root) == 0 and r.pruned["floor"] > 0


def test_stationary_rollouts_are_cut():
    r = _grow(GlideBack(speed=0.0), standing_anchor())
    assert len(r.root) == 0 and r.pruned["stationary"] > 0


def test_no_surviving_path_goes_through_an_object_in_the_way():
    a = standing_anchor()
    wall = ObjectSpec("box", dict(width=3.0, depth=0.2, height=2.0))
    # the box the person lifts at the origin, and a wall 1.5 m behind the person
    def sdf_np(p):
        q = p.copy()
        q[..., 1] += 2.3
        return np.minimum(a.object.box_signed_distance(p), wall.box_signed_distance(q))
    sdf = GridSDF.from_function(sdf_np, np.array([-2, -3, 0.0]), np.array([2, 1, 2.0]), margin=0.3, spacing=0.03)
    cfg = RolloutConfig(branches=(6, 2, 1, 1, 1), max_tries=6, prune=SMALL.prune)
    r = _grow(GlideBack(jitter=1.6), a, cfg, sdf=sdf)
    assert r.pruned["collision"] > 0 and len(r.root) > 0
    pts, radii = sphere_points(r.joints[:, :-30])
    q = pts.numpy().astype(np.float64)
    q[..., 1] += 2.3
    assert (wall.box_signed_distance(q) - radii.numpy() > -0.01).all()


def test_rollouts_are_deterministic():
    a = standing_anchor()
    r1, r2 = _grow(GlideBack(), a, seed=3), _grow(GlideBack(), a, seed=3)
    assert torch.equal(r1.root, r2.root) and r1.pruned == r2.pruned


def _dataset(out: Path, units=None, model=None):
    anchors = [standing_anchor(), standing_anchor(y=-0.7)]
    cfg = DatasetConfig("lift", seed=5, trees_per_anchor=2, val_fraction=0.0, rollout=SMALL)
    res = run_units(out, anchors, model or GlideBack(), cfg)
    return res


def test_dataset_is_deterministic_resumable_and_loads(tmp_path):
    _dataset(tmp_path / "a")
    _dataset(tmp_path / "b")
    files_a = sorted((tmp_path / "a").glob("*/shard-*.npz"))
    assert len(files_a) == 4
    for f in files_a:
        assert f.read_bytes() == (tmp_path / "b" / f.parent.name / f.name).read_bytes()
    # a killed job: one shard missing, a stray temp file left behind
    files_a[1].unlink()
    (files_a[1].parent / (files_a[1].name + ".tmp.npz")).write_bytes(b"garbage")
    res = _dataset(tmp_path / "a")
    assert res["units_done"] == 1 and res["units_skipped"] == 3
    assert files_a[1].read_bytes() == (tmp_path / "b" / files_a[1].parent.name / files_a[1].name).read_bytes()
    summary = merge(tmp_path / "a")
    assert summary["complete"]
    data = load_dataset_dir(tmp_path / "a" / "train")
    assert data.states.shape[1:] == (150, 336) and data.action == "lift"
    assert data.object_points.shape == (4, 5000, 3)
    # the first pose is at the canonical origin, facing +Y
    assert np.abs(data.states[:, 0, 330:332]).max() < 1e-5
    # a folder made with one motion model is not continued with another
    other = GlideBack()
    other.name = "other"
    with pytest.raises(InputError, match="motion model"):
        _dataset(tmp_path / "a", model=other)


def test_data_report_counts_empty_trees_and_why(tmp_path):
    """Trees pruned to nothing still count as units, with their prune reasons; a dataset
    of only empty trees gets a report, not an error."""
    from core.cli import main as cli_main
    from core.factory.rollout.report import data_report

    _dataset(tmp_path / "mixed")
    report = data_report(tmp_path / "mixed", sample=8, surface_sample=0, real_skate=0.05)
    assert report["counts"]["units"] == 4 and report["counts"]["empty_units"] == 0
    _dataset(tmp_path / "empty", model=GlideBack(speed=0.0))      # every branch stationary
    report = data_report(tmp_path / "empty", sample=8, surface_sample=0, real_skate=0.05)
    assert report["counts"]["units"] == 4 and report["counts"]["empty_units"] == 4
    assert report["counts"]["sequences"] == {"train": 0, "val": 0} and report["prune_reasons"]["stationary"] > 0
    from core.factory.mocap.cached_set import default_mocap_dir

    if default_mocap_dir() is not None:   # the command compares with real CMU walking
        assert cli_main(["data-report", str(tmp_path / "empty"), "--json", "--plots", str(tmp_path / "plots")]) == 0
        assert not (tmp_path / "plots").exists() or not list((tmp_path / "plots").iterdir())


def test_data_report_scores_the_body_surface(tmp_path):
    from core.factory.rollout.report import data_report

    _dataset(tmp_path)
    report = data_report(tmp_path, sample=8, surface_sample=4, real_skate=0.05)
    surface = report["body_surface"]
    assert surface["sampled"] == 4
    # the anchors stand 0.7-0.8 m behind the box and the paths glide away from it: the
    # body never enters the box and ends far from it
    assert surface["approach_penetration_share_at_most_2cm"] == 1.0
    assert surface["last_frame_d2o_share_at_most_2cm"] == 0.0 and surface["last_frame_d2o_p95_m"] > 0.3


def test_anchor_file_round_trip(tmp_path):
    a = standing_anchor("sit")
    save_anchor_file(tmp_path / "a.json", [a])
    (b,) = load_anchor_file(tmp_path / "a.json")
    assert b.action == "sit" and b.object == a.object
    assert np.allclose(b.joints(), a.joints(), atol=1e-9)


def test_prune_reason_names_are_stable():
    assert REASONS == ("floor", "floating", "collision", "unnatural", "unlikely", "stationary", "skating")


def _landing_node(anchor, away: float):
    """(1, 30, 22, 3) the anchor's joints, the k-th frame before it ``away * k`` metres
    further from the object (-y), the frame that follows, its rotations."""
    joints = torch.from_numpy(anchor.joints()).float()
    k = torch.arange(NODE_FRAMES, 0, -1, dtype=torch.float32)
    node = joints[None] - torch.tensor([0.0, 1.0, 0.0])[None, None] * (away * k)[:, None, None]
    rot = torch.eye(3).expand(1, NODE_FRAMES, 22, 3, 3)
    return rot, node[None], joints[None]


def test_the_landing_node_is_forgiven_what_the_anchor_itself_sinks_in():
    from core.factory.body_proxies import capsule_points
    from core.factory.rollout.prune import prune_check

    a = standing_anchor(y=-0.12)             # the fitted box reaches into the capsule body
    sdf = object_sdf(a)
    joints = torch.from_numpy(a.joints()).float()
    cp, cr = capsule_points(joints, a.offsets)
    allowance = (cr - sdf(cp)).clamp_min(0.0)
    assert 0.05 < float(allowance.max()) < 0.3
    cost = torch.zeros(1)
    collision = REASONS.index("collision")
    rot, node, nxt = _landing_node(a, 0.001)   # backs off 1 mm a frame: still deep in
    check = lambda allow: int(prune_check(rot, node, nxt, cost, sdf, a.offsets, landing=True, exclude_hands=False,
                                          landing_allowance=allow)[0])
    assert check(None) == collision
    assert check(allowance) == -1
    rot, node, nxt = _landing_node(a, -0.004)  # comes from inside the box: deeper than the anchor
    assert check(allowance) == collision


def test_the_allowance_is_only_forgiven_where_the_anchor_sinks():
    """The same sink 8 cm to the side of the anchor (the body on its way past the seat)
    is a collision."""
    from core.factory.body_proxies import capsule_points
    from core.factory.rollout.prune import prune_check

    a = standing_anchor(y=-0.12)
    sdf = object_sdf(a)
    joints = torch.from_numpy(a.joints()).float()
    cp, cr = capsule_points(joints, a.offsets)
    allowance = (cr - sdf(cp)).clamp_min(0.0)
    cost = torch.zeros(1)
    rot, node, nxt = _landing_node(a, 0.001)
    side = node + torch.tensor([0.08, 0.0, 0.0])
    check = lambda n, points: int(prune_check(rot, n, nxt, cost, sdf, a.offsets, landing=True, exclude_hands=False,
                                              landing_allowance=allowance, landing_points=points)[0])
    assert check(node, cp) == -1
    assert check(side, None) == -1
    assert check(side, cp) == REASONS.index("collision")


def test_the_capsule_body_is_checked_away_from_the_anchor():
    """An obstacle between the joint spheres but inside a capsule (a seat edge inside a
    thigh) cuts a node that is not the landing one."""
    from core.factory.body_proxies import capsule_points
    from core.factory.rollout.prune import prune_check

    a = standing_anchor()
    joints = torch.from_numpy(a.joints()).float()
    cp, cr = capsule_points(joints, a.offsets)
    sp, sr = sphere_points(joints)
    directions = torch.tensor([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
    candidates = cp[:, None] + directions[None] * (cr[:, None, None] - 0.03)        # 3 cm inside each capsule
    clear = ((candidates[:, :, None] - sp[None, None]).norm(dim=-1) - sr).amin(-1)  # outside every sphere by
    i, d = divmod(int(clear.argmax()), len(directions))
    assert float(clear[i, d]) > 0.01
    obstacle, radius = candidates[i, d], 0.005
    sdf = lambda p: (p - obstacle.to(p.dtype)).norm(dim=-1) - radius
    node = joints.expand(1, NODE_FRAMES, 22, 3).clone()
    rot = torch.eye(3).expand(1, NODE_FRAMES, 22, 3, 3)
    check = lambda config: int(prune_check(rot, node, joints[None], torch.zeros(1), sdf, a.offsets, landing=False,
                                           exclude_hands=False, config=config)[0])
    assert check(PruneConfig()) == REASONS.index("collision")
    assert check(PruneConfig(approach_tolerance=float("inf"))) == REASONS.index("stationary")


def test_a_sliding_foot_is_cut_and_node_skating_is_the_metric():
    from core.factory.metrics.foot_skate import foot_skating
    from core.factory.rollout.prune import node_foot_skate, prune_check

    a = standing_anchor(y=-0.8)
    sdf = object_sdf(a)
    rot, node, nxt = _landing_node(a, 0.01)             # glides 1 cm a frame, feet on the floor
    whole = torch.cat([node, nxt[:, None]], 1)
    toes = whole[:, :, [JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]]]
    skate = node_foot_skate(toes)
    assert float(skate[0, 1]) == pytest.approx(foot_skating(whole[0].double().numpy()), rel=1e-5)
    assert float(skate.max()) > 0.5
    check = lambda config: int(prune_check(rot, node, nxt, torch.zeros(1), sdf, a.offsets, landing=False,
                                           exclude_hands=False, config=config)[0])
    assert check(PruneConfig()) == REASONS.index("skating")
    assert check(PruneConfig(max_foot_skate=float("inf"))) == -1


def test_goals_behind_the_object_steer_round_it_first():
    cfg = RolloutConfig(detour_depths=2)
    goals = torch.tensor([[0.0, 4.0], [3.0, 3.0], [0.5, -4.0], [-2.0, -3.0]])   # front, 45 deg, behind x2
    near = steering_point(goals, 1, cfg)
    assert torch.equal(near[:2], goals[:2])                      # in front: straight at the goal
    assert torch.allclose(near[2:], torch.tensor([[1.5, 0.0], [-1.5, 0.0]]), atol=1e-6)   # beside, goal's side
    assert torch.equal(steering_point(goals, 3, cfg), goals)     # deeper nodes: the goal itself
    assert torch.equal(steering_point(goals, 1, RolloutConfig()), goals)   # off by default


def test_the_detour_brings_starts_from_behind_a_tall_object():
    skel = Skeleton.template()
    # the person stands 0.5 m in front of a 1 m high box (front +Y); behind it the straight way is blocked
    a = AnchorPose("test", "lift", np.tile(np.eye(3), (22, 1, 1)), np.array([0.0, 0.55, skel.pelvis_height()]),
                   skel.offsets, ObjectSpec("box", dict(width=0.8, depth=0.4, height=1.0)))

    def behind(cfg):
        r = _grow(GlideBack(jitter=0.2), a, cfg, seed=3)
        bearing = torch.rad2deg(torch.atan2(r.root[:, 0, 0], r.root[:, 0, 1])).abs()
        return int((bearing > 135).sum()), r.pruned["collision"]

    base = RolloutConfig(branches=(24, 1, 1, 1, 1), max_tries=3, prune=SMALL.prune)
    without, cut0 = behind(base)
    with_detour, cut1 = behind(RolloutConfig(branches=base.branches, max_tries=3, prune=SMALL.prune, detour_depths=2))
    assert with_detour > without and cut1 < cut0      # more starts from behind, fewer branches into the box


def test_the_starts_plot_draws_every_start_where_it_is(tmp_path):
    """The dataset-wide bird's-eye plot: a dot at each motion's start, in its object's frame."""
    from core.factory.data.shard import InteractionShard
    from core.factory.rollout.report import plot_starts

    _dataset(tmp_path)
    data = [InteractionShard.load(p) for p in sorted(tmp_path.glob("*/shard-*.npz"))]
    img = plot_starts(tmp_path, tmp_path / "starts.png", extent=6.5)
    assert img.shape == (700, 700, 3) and (tmp_path / "starts.png").stat().st_size > 0
    for sh in data:
        r_o = sh.object_pose.astype(np.float64)
        xy = np.einsum("nji,nj->ni", r_o[:, :3, :3], -r_o[:, :3, 3])[:, :2]
        for x, y in xy:
            col, row = int((x + 6.5) / 13 * 699), int((6.5 - y) / 13 * 699)
            patch = img[max(0, row - 2):row + 3, max(0, col - 2):col + 3, :3].astype(int)
            assert (patch.sum(-1) < 600).any()        # something coloured there, not the white background
