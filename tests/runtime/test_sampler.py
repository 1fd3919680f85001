"""The one sampler loop: determinism, stepping, cancel, NaN check, CFG, guidance."""

from __future__ import annotations

import pytest
import torch

from core.diffusion.conditions import conditions_from_shard
from core.diffusion.sampler import SamplerError, sample_guided, sample_guided_steps
from core.diffusion.schedule import SamplingPlan
from core.errors import CancelledError
from core.diffusion.cfg import ClassifierFreeGuidance
from core.guidance import FieldGuidance, GuidanceConfig
from core.guidance.scores import CandidateScores
from core.guidance.step import GuidanceStepPolicy

from tiny_models import tiny_denoiser, tiny_shard

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup():
    shard = tiny_shard()
    return tiny_denoiser(shard=shard), conditions_from_shard(shard, [0])


class RootTargetGuidance:
    """A toy objective: the last frame's root should reach (0, 2) on the floor."""

    def __init__(self, alpha, gradient="x0"):
        self.config = GuidanceConfig(alpha=alpha, gradient=gradient)

    def prepare(self, conditions):
        return None

    def objective(self, states, conditions, prepared):
        from core.motion.pose_state import root_path_from_pose_state

        end = root_path_from_pose_state(states, 30.0)[:, -1, :2]
        return (end - torch.tensor([0.0, 2.0])).pow(2).sum(-1)

    @property
    def policy(self):
        return GuidanceStepPolicy(self.config)

    def rank(self, states, conditions, prepared):
        with torch.no_grad():
            g = self.objective(states, conditions, prepared)
        return CandidateScores(g, g)


def _run(model, cond, seed=0, **kw):
    args = dict(plan=SamplingPlan.ddim(steps=5), guidance=None, cfg_scale=1.0, num_samples=3)
    args.update(kw)
    args["cfg"] = ClassifierFreeGuidance(args.pop("cfg_scale"))
    return sample_guided(model, cond, generator=torch.Generator().manual_seed(seed), **args)


def test_same_seed_same_bytes_and_other_seed_differs(setup):
    model, cond = setup
    a, b, c = _run(model, cond, 0, cfg_scale=2.0), _run(model, cond, 0, cfg_scale=2.0), _run(model, cond, 1, cfg_scale=2.0)
    assert a.states.numpy().tobytes() == b.states.numpy().tobytes()
    assert not torch.equal(a.states, c.states)
    assert a.states.shape == (3, 30, 336)


def test_ancestral_plan_runs_and_is_seeded(setup):
    model, cond = setup
    plan = SamplingPlan(tuple(range(49, -1, -1)), 1.0)  # 50 consecutive ancestral steps
    a = _run(model, cond, 3, plan=plan, num_samples=2)
    b = _run(model, cond, 3, plan=plan, num_samples=2)
    assert torch.equal(a.states, b.states)


def test_stepping_generator_yields_every_step(setup):
    model, cond = setup
    loop = sample_guided_steps(model, cond, SamplingPlan.ddim(steps=4), None, ClassifierFreeGuidance(1.0), 2, torch.Generator().manual_seed(0))
    steps = []
    while True:
        try:
            steps.append(next(loop))
        except StopIteration as stop:
            result = stop.value
            break
    assert [s.index for s in steps] == [1, 2, 3, 4] and steps[0].total == 4
    assert torch.equal(result.states, _run(model, cond, 0, plan=SamplingPlan.ddim(steps=4), num_samples=2).states)


def test_progress_callback_cancels(setup):
    model, cond = setup
    calls = []

    def progress(done, total):
        calls.append(done)
        return done < 2

    with pytest.raises(CancelledError):
        _run(model, cond, progress=progress)
    assert calls == [1, 2]
    assert model.training is False


def test_nan_is_caught_with_a_clear_error(setup):
    model, cond = setup
    broken = tiny_denoiser(seed=1)
    with torch.no_grad():
        broken.pose_out.bias.fill_(float("nan"))
    with pytest.raises(SamplerError, match="NaN or inf"):
        _run(broken, cond)


class EchoDenoiser(torch.nn.Module):
    """A stand-in for a trained model whose clean estimate follows its input (an
    untrained net barely depends on x_t, so a gradient through it says little)."""

    def __init__(self, inner):
        super().__init__()
        self.inner = inner
        self.config = inner.config
        self.scale = torch.nn.Parameter(torch.tensor(0.8))

    def encode_conditions(self, c):
        return self.inner.encode_conditions(c)

    def forward_encoded(self, x_t, k, encoded, drop_object=None):
        return self.scale * x_t + 0.1 * self.inner.forward_encoded(x_t, k, encoded, drop_object)

    def normalize(self, s):
        return self.inner.normalize(s)

    def denormalize(self, x):
        return self.inner.denormalize(x)


@pytest.mark.parametrize("gradient", ["x0", "input"])
def test_guidance_lowers_the_objective_and_ranks_candidates(setup, gradient):
    model, cond = setup
    model = EchoDenoiser(model).eval()
    alpha = 1.0  # Polyak-scaled: half the step to a zero objective along the gradient
    plain = _run(model, cond, 0, guidance=RootTargetGuidance(0.0), num_samples=4)
    guided = _run(model, cond, 0, guidance=RootTargetGuidance(alpha, gradient), num_samples=4)
    assert guided.scores.mean() < 0.5 * plain.scores.mean()
    assert guided.best == int(torch.argmin(guided.scores))
    fixed = RootTargetGuidance(100.0, gradient)
    fixed.config = GuidanceConfig(alpha=100.0, gradient=gradient, step="fixed")
    assert _run(model, cond, 0, guidance=fixed, num_samples=4).scores.mean() < 0.5 * plain.scores.mean()


def test_backtracking_never_raises_the_objective(setup):
    from core.guidance.step import descend_x0

    model, cond = setup
    target = torch.tensor([0.0, 2.0])

    def objective(x):
        return (x[:, -1, :2] - target).pow(2).sum(-1) * 1e4  # steep: a big step overshoots

    x0 = torch.randn(4, 30, 336, generator=torch.Generator().manual_seed(0))
    before = objective(x0)
    for config in (GuidanceConfig(alpha=50.0, step="fixed", iterations=4), GuidanceConfig(alpha=1.0, iterations=4)):
        after = objective(descend_x0(x0, objective, config))
        assert bool((after <= before).all())
    out = descend_x0(x0, objective, GuidanceConfig(alpha=1.0, iterations=6))
    # alpha 1 halves the residual of a quadratic each step: G shrinks 4^6 = 4096x
    torch.testing.assert_close(objective(out), before / 4**6, rtol=1e-3, atol=1e-6)
    with pytest.raises(ValueError):
        GuidanceConfig(step="newton")
    with pytest.raises(ValueError):
        GuidanceConfig(iterations=0)


def test_field_guidance_objective_is_differentiable(setup):
    from core.field.model import NearestAnchorField

    model, cond = setup
    anchors = torch.randn(5, 23, 3)
    g = FieldGuidance(NearestAnchorField(anchors), GuidanceConfig(alpha=0.1))
    res = _run(model, cond, 0, guidance=g, num_samples=2)
    assert res.scores.shape == (2,) and torch.isfinite(res.scores).all()


def test_sum_guidance_adds_the_anchor_term_and_ranks_by_the_sum(setup):
    from core.field.model import NearestAnchorField
    from core.guidance import SumGuidance, interaction_guidance

    model, cond = setup
    torch.manual_seed(0)
    a, b = NearestAnchorField(torch.randn(5, 23, 3)), NearestAnchorField(torch.randn(4, 23, 3))
    config = GuidanceConfig(alpha=0.1)
    states = torch.randn(1, 30, 336, dtype=torch.float64) * 0.1
    c2 = cond
    ga, gb = FieldGuidance(a, config), FieldGuidance(b, config)
    total = interaction_guidance(a, config, b, 0.5)
    assert isinstance(total, SumGuidance)
    want = ga.objective(states, c2, ga.prepare(c2)) + 0.5 * gb.objective(states, c2, gb.prepare(c2))
    torch.testing.assert_close(total.objective(states, c2, total.prepare(c2)), want)
    assert isinstance(interaction_guidance(a, config), FieldGuidance)
    with pytest.raises(ValueError):
        interaction_guidance(a, config, b, -1.0)
    with pytest.raises(ValueError):
        interaction_guidance(a, config, None, 1.0)
    res = _run(model, cond, 0, guidance=total, num_samples=2)
    final = torch.cat([total.objective(res.states[i:i + 1].double(), c2, total.prepare(c2)) for i in range(2)])
    torch.testing.assert_close(res.scores.double(), final, rtol=1e-4, atol=1e-6)
    assert int(res.best) == int(final.argmin())


def test_guidance_config_validates():
    with pytest.raises(ValueError):
        GuidanceConfig(gradient="bogus")
    with pytest.raises(ValueError):
        GuidanceConfig(alpha=-1)


def test_first_pose_is_the_start_pose(setup):
    model, cond = setup
    res = _run(model, cond, 0, cfg_scale=2.0)
    torch.testing.assert_close(res.states[:, 0], cond.start_pose.expand(3, -1), atol=1e-4, rtol=1e-4)
