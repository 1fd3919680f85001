"""The guidance's descent on the entries its local model reads (core/diffusion/on_entries.py,
``FieldGuidance.local_objective_on_entries``) is the descent on the whole motion: the
same G', the same gradient, the same steps (to float32 rounding)."""

from __future__ import annotations

import numpy as np
import torch

from core.diffusion.on_entries import OnEntries
from core.field.pose import LastPoseEntries
from core.generate import GenerationRequest, load_models
from core.generate.scene import prepare_scene
from core.guidance.step import descend_x0
from core.objects.library import make_object


def _setting():
    torch.manual_seed(0)
    models = load_models("sit")
    obj = make_object("chair", 1)
    request = GenerationRequest("sit", obj.vertices, obj.faces, start_xy=(0.5, 2.6), num_samples=6, seed=3)
    cond = prepare_scene(request, models).conditions.expand(6).to(torch.float32)
    guidance = models.guidance(models.settings)
    prepared = guidance.prepare(cond)
    den = models.denoiser
    start = den.normalize(cond.start_pose)[:, None]
    x0 = 0.7 * torch.randn(6, den.config.frames, den.config.state_size)

    def with_start(x):
        return den.denormalize(torch.cat([start, x[:, 1:]], dim=1))

    return models, guidance, cond, prepared, den, x0, with_start


def test_packed_entries_round_trip():
    x = torch.randn(3, 150, 336)
    entries = LastPoseEntries(150, 336)
    packed = entries.pack(x)
    assert packed.shape == (3, 336 + 2 * 149)
    back = entries.unpack(torch.zeros_like(x), packed)
    changed = back != 0
    assert changed[:, -1].all() and changed[:, 1:, 333:335].all()
    assert not changed[:, :-1, :333].any() and not changed[:, :-1, 335:].any() and not changed[:, 0].any()
    torch.testing.assert_close(entries.pack(back), packed, rtol=0, atol=0)


def test_the_descent_on_entries_is_the_descent_on_the_whole_motion():
    models, guidance, cond, prepared, den, x0, with_start = _setting()
    config = guidance.config
    assert config.field_gradient == "offset"

    def whole(x):
        model_at = guidance.local_objective(with_start(x), cond, prepared)
        return lambda s: model_at(with_start(s))

    def on_entries(x):
        local = guidance.local_objective_on_entries(with_start(x), cond, prepared)
        mean, std = (local.entries.pack(v.expand(1, *x.shape[1:])) for v in (den.state_mean, den.state_std))
        return OnEntries(local.entries.pack, local.entries.unpack,
                         lambda packed: local.objective(torch.addcmul(mean, packed, std)))

    # the same objective value at x0
    local = on_entries(x0)
    torch.testing.assert_close(local.objective(local.pack(x0)), whole(x0)(x0), rtol=1e-5, atol=1e-5)
    a = descend_x0(x0, None, config, whole)
    b = descend_x0(x0, None, config, on_entries)
    assert not torch.equal(a, x0)                        # it moved
    torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
    moved = (b != x0).any(0).numpy()
    assert not moved[:-1, :333].any() and not moved[0].any()   # only the entries the last pose reads
    assert np.isfinite(b.numpy()).all()
