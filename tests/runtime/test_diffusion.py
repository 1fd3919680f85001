"""The noise schedule, the sampling plans and the denoiser."""

from __future__ import annotations

import math

import pytest
import torch

from core.diffusion.conditions import Conditions, conditions_from_shard
from core.diffusion.denoiser import Denoiser, DenoiserConfig, denoiser_loss, fourier_features
from core.diffusion.schedule import NoiseSchedule, SamplingPlan

from tiny_models import FRAMES, tiny_config, tiny_denoiser, tiny_shard

torch.set_num_threads(1)


def test_cosine_schedule_is_monotone_and_spans_noise_levels():
    abar = NoiseSchedule().alphas_cumprod()
    assert abar.shape == (1000,)
    assert (abar[1:] < abar[:-1]).all()
    assert abar[0] > 0.999 and abar[-1] < 1e-4


def test_plans():
    ancestral = SamplingPlan.ancestral()
    assert ancestral.timesteps == tuple(range(999, -1, -1)) and ancestral.eta == 1.0
    ddim = SamplingPlan.ddim(steps=10)
    assert len(ddim) == 10 and ddim.timesteps[0] == 999 and ddim.timesteps[-1] == 0 and ddim.eta == 0.0
    assert ddim.pairs()[-1] == (0, -1)
    with pytest.raises(ValueError):
        SamplingPlan.ddim(steps=0)


def test_ancestral_step_is_the_ddpm_posterior():
    """For consecutive steps and eta = 1 the update is DDPM's posterior sample."""
    plan = SamplingPlan.ancestral()
    abar = NoiseSchedule().alphas_cumprod()
    t, s = 500, 499
    x0, x_t, z = (torch.randn(4, 6, generator=torch.Generator().manual_seed(i), dtype=torch.float64) for i in range(3))
    out = plan.step(x0, x_t, t, s, z)
    beta = 1 - abar[t] / abar[s]
    mean = (abar[s].sqrt() * beta / (1 - abar[t])) * x0 + ((1 - beta).sqrt() * (1 - abar[s]) / (1 - abar[t])) * x_t
    var = beta * (1 - abar[s]) / (1 - abar[t])
    torch.testing.assert_close(out, mean + var.sqrt() * z)


def test_ddim_step_is_deterministic_and_exact_for_a_perfect_model():
    """If x0 is right, DDIM moves x_t exactly onto x_s = add_noise(x0, same eps, s)."""
    sched = NoiseSchedule()
    plan = SamplingPlan.ddim(sched, steps=5)
    x0 = torch.randn(3, 4, dtype=torch.float64)
    eps = torch.randn(3, 4, dtype=torch.float64)
    x_t = sched.add_noise(x0, eps, torch.tensor([700] * 3))
    x_s = plan.step(x0, x_t, 700, 300, None)
    torch.testing.assert_close(x_s, sched.add_noise(x0, eps, torch.tensor([300] * 3)))
    assert torch.equal(plan.step(x0, x_t, 700, -1, None), x0)


def test_golden_sum_of_a_seeded_loop_with_a_dummy_model():
    """diffusers-style: a deterministic dummy model, a full seeded ancestral loop."""
    plan = SamplingPlan.ancestral()
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 8, generator=g, dtype=torch.float64)
    for t, s in plan.pairs():
        x0 = 0.5 * x  # dummy "model"
        noise = torch.randn(x.shape, generator=g, dtype=torch.float64) if s >= 0 else None
        x = plan.step(x0, x, t, s, noise)
    assert torch.isfinite(x).all()
    # recorded from this implementation; a change in the schedule or the update shows here
    assert abs(float(x.abs().sum()) - GOLDEN_ANCESTRAL_SUM) < 1e-9


GOLDEN_ANCESTRAL_SUM = 0.1841722120655338  # recorded once from this implementation


def test_fourier_features():
    f = fourier_features(torch.tensor([0.0, 0.5, 1.0]), 4)
    assert f.shape == (3, 8)
    assert torch.allclose(f[0, 4:], torch.ones(4))


def test_config_json_roundtrip(tmp_path):
    cfg = DenoiserConfig(d_model=64, layers=2)
    cfg.save(tmp_path / "c.json")
    assert DenoiserConfig.load(tmp_path / "c.json") == cfg
    with pytest.raises(ValueError):
        DenoiserConfig(frames=150, patch=7)


def test_denoiser_shapes_dropout_and_encoded_path():
    shard = tiny_shard()
    model = tiny_denoiser(shard=shard)
    cond = conditions_from_shard(shard, [0, 1, 2])
    x = torch.randn(3, FRAMES, 336)
    k = torch.tensor([0, 500, 999])
    out = model(x, k, cond)
    assert out.shape == (3, FRAMES, 336)
    dropped = model(x, k, cond, torch.tensor([True, False, True]))
    torch.testing.assert_close(dropped[1], out[1])
    assert not torch.allclose(dropped[0], out[0])
    torch.testing.assert_close(model.forward_encoded(x, k, model.encode_conditions(cond)), out)


def test_conditions_validate_and_expand():
    shard = tiny_shard()
    cond = conditions_from_shard(shard, [0])
    assert cond.expand(4).batch_size == 4 and cond.bone_lengths.shape == (1, 21)
    with pytest.raises(ValueError):
        Conditions(cond.object_points, cond.object_pose[:, :3], cond.offsets, cond.start_pose)


def test_loss_decreases_when_overfitting_a_tiny_set():
    shard = tiny_shard(n=4)
    model = tiny_denoiser(shard=shard).train()
    schedule = NoiseSchedule()
    x0 = model.normalize(torch.from_numpy(shard.states))
    cond = conditions_from_shard(shard, range(4))
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(60):
        k = torch.randint(0, 1000, (4,), generator=g)
        loss = denoiser_loss(model, x0, k, torch.randn(x0.shape, generator=g), schedule, cond, torch.zeros(4, dtype=torch.bool))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert sum(losses[-10:]) / 10 < 0.6 * sum(losses[:10]) / 10
