"""The HuMoR-style reverse-time CVAE: shapes, learning, FK feedback, the interface,
determinism and the weights round trip. Tiny configs, one thread."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from core.errors import WeightsError
from core.motion.motion import Motion
from core.factory.prior.base import PoseHistory, TrajectoryGoal
from core.factory.prior.humor.config import HumorConfig, HumorTrainConfig
from core.factory.prior.humor.data import ReversedClips, contact_labels, first_pair_states
from core.factory.prior.humor.frames import frame_of, to_local, to_world
from core.factory.prior.humor.model import HumorVAE
from core.factory.prior.humor.reverse_model import HumorReverseModel
from core.factory.prior.humor.rollout import sample_rollout
from core.factory.prior.humor.training import feedback_probability, kl_weight_at, train_humor
from core.factory.prior.humor.weights import load_humor, save_humor
from core.rotations import matrix_from_axis_angle, quat_from_matrix
from core.skeleton import PARENTS, Skeleton, forward_kinematics

TINY = HumorConfig(latent=8, hidden=64, layers=2)
TINY_TRAIN = HumorTrainConfig(steps=30, batch_size=16, seq_len=4, lr=3e-3, kl_anneal_fraction=0.0,
                              teacher_fraction=1.0, ramp_end_fraction=1.0, log_every=10, checkpoint_every=1000)


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def synthetic_walk(frames: int = 90) -> Motion:
    """A stick figure walking +Y at 1 m/s, legs and arms swinging (no mocap needed)."""
    t = np.arange(frames) / 30.0
    aa = np.zeros((frames, 22, 3))
    swing = 0.4 * np.sin(2 * np.pi * t)
    aa[:, 1, 0], aa[:, 2, 0] = swing, -swing          # hips about X
    aa[:, 4, 0], aa[:, 5, 0] = 0.3 + 0.3 * np.sin(2 * np.pi * t + 1), 0.3 - 0.3 * np.sin(2 * np.pi * t + 1)
    aa[:, 16, 1], aa[:, 17, 1] = -1.2, 1.2              # arms down
    rot = quat_from_matrix(matrix_from_axis_angle(aa))
    skel = Skeleton.template()
    root = np.stack([np.zeros(frames), t * 1.0, np.full(frames, skel.pelvis_height())], -1)
    return Motion(rot, root, skel, 30.0)


@pytest.fixture(scope="module")
def clips(request):
    """Two real clips when the shared mocap is there, else a synthetic walk."""
    try:
        ds = request.getfixturevalue("cmu_dataset")
        motions = [ds.by_category("locomotion")[0].motion, ds.by_category("sit")[0].motion]
        motions = [m.slice(0, min(m.num_frames, 240)) for m in motions]
    except pytest.skip.Exception:
        motions = [synthetic_walk()]
    return ReversedClips(motions)


@pytest.fixture(scope="module")
def trained(clips):
    torch.set_num_threads(1)
    vae, losses, history = train_humor(clips, TINY, TINY_TRAIN, None, log=None)
    return vae, losses, history


def _history(clips: ReversedClips, at: int = 40) -> PoseHistory:
    # reversed frames at, at - 1 = real frames in time order (earliest first)
    rot = torch.stack([clips.rot[at], clips.rot[at - 1]])[None]
    root = torch.stack([clips.root[at], clips.root[at - 1]])[None]
    return PoseHistory(rot, root, clips.offsets[0])


def test_frames_round_trip_and_face_plus_y(clips):
    w = clips.sample(torch.Generator().manual_seed(0), 4, 2)
    yaw, origin = frame_of(w.rot[:, 1], w.root[:, 1], w.offsets)
    rot_l, root_l = to_local(w.rot, w.root, yaw, origin)
    rot_w, root_w = to_world(rot_l, root_l, yaw, origin)
    assert torch.allclose(rot_w, w.rot, atol=1e-5) and torch.allclose(root_w, w.root, atol=1e-5)
    yaw_l, origin_l = frame_of(rot_l[:, 1], root_l[:, 1], w.offsets)
    assert torch.allclose(yaw_l, torch.zeros(4), atol=1e-5) and torch.allclose(origin_l, torch.zeros(4, 2), atol=1e-5)


def test_shapes_and_contacts(clips):
    w = clips.sample(torch.Generator().manual_seed(1), 5, 3)
    assert w.rot.shape == (5, 5, 22, 3, 3) and w.root.shape == (5, 5, 3) and w.contacts.shape == (5, 5, 4)
    x, y = first_pair_states(w, 30.0)
    vae = HumorVAE(TINY)
    mu, lv = vae.prior(vae.normalize(x))
    mq, lq = vae.posterior(vae.normalize(x), vae.normalize(y))
    yn, logits = vae.decode(vae.normalize(x), mu)
    assert mu.shape == lv.shape == mq.shape == lq.shape == (5, 8)
    assert yn.shape == (5, 336) and logits.shape == (5, 4)
    # a foot on the floor standing still is in contact; one in the air is not
    joints = torch.zeros(1, 2, 22, 3)
    joints[..., 10, 2] = 0.02
    joints[..., 11, 2] = 0.3
    c = contact_labels(joints)
    assert c[0, :, 2].tolist() == [1.0, 1.0] and c[0, :, 3].tolist() == [0.0, 0.0]


def test_schedules():
    cfg = HumorTrainConfig(steps=100, teacher_fraction=0.2, ramp_end_fraction=0.6, kl_anneal_fraction=0.1)
    assert feedback_probability(0, cfg) == 0.0 and feedback_probability(19, cfg) == 0.0
    assert feedback_probability(40, cfg) == pytest.approx(0.5) and feedback_probability(60, cfg) == 1.0
    assert kl_weight_at(0, cfg) == 0.0 and kl_weight_at(5, cfg) == pytest.approx(cfg.kl_weight / 2)


def test_loss_decreases(trained):
    _, losses, history = trained
    assert len(losses) == TINY_TRAIN.steps and np.isfinite(losses).all()
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5])
    assert {"recon", "kl", "contact", "joints", "velocity"} <= set(history[0])


def test_scheduled_sampling_runs(clips):
    cfg = replace(TINY_TRAIN, steps=4, teacher_fraction=0.0, ramp_end_fraction=0.0)
    _, losses, history = train_humor(clips, TINY, cfg, None, log=None)
    assert np.isfinite(losses).all() and history[-1]["feedback_p"] == 1.0


def test_rollouts_keep_bone_lengths_exactly(clips):
    torch.manual_seed(0)
    vae = HumorVAE(TINY)
    with torch.no_grad():                      # a random decoder: the rollout moves a lot
        vae.decoder_net[-1].weight.normal_(0.0, 0.05)
    h = _history(clips)
    off = h.offsets.expand(3, -1, -1)
    rep = lambda t: t.expand(3, *t.shape[1:])  # noqa: E731
    rot, root, logp, contacts = sample_rollout(vae, rep(h.rotations[:, 1]), rep(h.root[:, 1]), rep(h.rotations[:, 0]),
                                               rep(h.root[:, 0]), off, 20, torch.Generator().manual_seed(0))
    assert rot.shape == (3, 20, 22, 3, 3) and root.shape == (3, 20, 3) and logp.shape == (3,)
    assert contacts.shape == (3, 20, 4)
    joints, _ = forward_kinematics(rot.double(), root.double(), h.offsets.double())
    bones = (joints[..., 1:, :] - joints[..., list(PARENTS[1:]), :]).norm(dim=-1)
    expected = h.offsets[1:].double().norm(dim=-1)
    assert float((bones - expected).abs().max()) < 1e-6
    assert float((root[:, -1] - root[:, 0]).norm(dim=-1).max()) > 1e-3   # it did move


def test_propose_previous_shapes_order_and_continuity(trained, clips):
    vae, _, _ = trained
    model = HumorReverseModel(vae)
    h = _history(clips)
    h2 = PoseHistory(h.rotations.repeat(2, 1, 1, 1, 1), h.root.repeat(2, 1, 1), h.offsets)
    p = model.propose_previous(h2, None, torch.Generator().manual_seed(0), 3)
    assert p.rotations.shape == (6, 30, 22, 3, 3) and p.root.shape == (6, 30, 3) and p.cost.shape == (6,)
    assert torch.isfinite(p.rotations).all() and torch.isfinite(p.root).all() and torch.isfinite(p.cost).all()
    j, _ = forward_kinematics(p.rotations, p.root, h.offsets)
    j0, _ = forward_kinematics(h.rotations[:, 0], h.root[:, 0], h.offsets)
    # time order: the last proposed frame is the one just before history frame 0
    assert float((j[:, -1] - j0).norm(dim=-1).max()) < 0.2   # one frame of motion (< 6 m/s)
    step = (j[:, 1:] - j[:, :-1]).norm(dim=-1).max()
    assert float(step) < 0.3
    goal = TrajectoryGoal(torch.tensor([[3.0, 0.0], [-3.0, 0.0]]), torch.zeros(2))
    g = model.propose_previous(h2, goal, torch.Generator().manual_seed(0), 2)
    assert g.rotations.shape == (4, 30, 22, 3, 3) and torch.isfinite(g.root).all()


def test_same_seed_same_bytes(trained, clips):
    vae, _, _ = trained
    model = HumorReverseModel(vae)
    h = _history(clips)
    a = model.propose_previous(h, None, torch.Generator().manual_seed(7), 2)
    b = model.propose_previous(h, None, torch.Generator().manual_seed(7), 2)
    c = model.propose_previous(h, None, torch.Generator().manual_seed(8), 2)
    assert a.rotations.numpy().tobytes() == b.rotations.numpy().tobytes()
    assert a.root.numpy().tobytes() == b.root.numpy().tobytes()
    assert not torch.equal(a.root, c.root)
    v2, l2, _ = train_humor(clips, TINY, replace(TINY_TRAIN, steps=3), None, log=None)
    v3, l3, _ = train_humor(clips, TINY, replace(TINY_TRAIN, steps=3), None, log=None)
    assert l2 == l3 and all(torch.equal(x, y) for x, y in zip(v2.state_dict().values(), v3.state_dict().values()))


def test_save_load_round_trip_and_hash_check(trained, tmp_path):
    vae, _, _ = trained
    save_humor(tmp_path, vae)
    meta = json.loads((tmp_path / "humor.json").read_text())
    assert meta["component"] == "humor_vae" and meta["config"]["hidden"] == TINY.hidden
    back = load_humor(tmp_path)
    assert back.config == TINY
    for k, v in vae.state_dict().items():
        assert torch.equal(v, back.state_dict()[k]), k
    raw = bytearray((tmp_path / "humor.pt").read_bytes())
    raw[-10] ^= 0xFF
    (tmp_path / "humor.pt").write_bytes(bytes(raw))
    with pytest.raises(WeightsError, match="sha256"):
        load_humor(tmp_path)


def test_training_resumes_from_checkpoint(clips, tmp_path):
    cfg = replace(TINY_TRAIN, steps=4, checkpoint_every=2)
    _, full, _ = train_humor(clips, TINY, cfg, tmp_path / "a", log=None)
    train_humor(clips, TINY, replace(cfg, steps=2), tmp_path / "b", log=None)
    _, resumed, _ = train_humor(clips, TINY, cfg, tmp_path / "b", log=None)
    assert resumed == pytest.approx(full, rel=1e-5)
    assert (tmp_path / "b" / "humor.pt").exists() and (tmp_path / "b" / "losses.csv").exists()


def test_rollout_evaluation_is_seeded_and_keeps_bones(trained):
    from types import SimpleNamespace

    from core.factory.prior.humor.anchor_rollouts import evaluate_rollouts

    walk = synthetic_walk(200)
    dataset = SimpleNamespace(clips=[SimpleNamespace(info=SimpleNamespace(clip="walk"), motion=walk)])
    rows = [SimpleNamespace(clip="walk", frame=170), SimpleNamespace(clip="walk", frame=160)]
    first = evaluate_rollouts(trained[0], dataset, rows, goal_distance=3.0)
    again = evaluate_rollouts(trained[0], dataset, rows, goal_distance=3.0)
    s = first["summary"]
    assert s["rollouts"] == 2 and s["goal_m"] == 3.0
    assert first["rollouts"] == again["rollouts"]   # seeded: the same numbers, every field
    assert all("travel_m" in r for r in first["rollouts"])  # finite rollouts
    assert s["bone_drift_max_m"] < 1e-4               # FK of predicted rotations: lengths cannot drift
