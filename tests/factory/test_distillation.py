"""Progressive distillation (issue 18): the student's target inverts one DDIM update, one
student update lands where two teacher updates do, training closes the gap and resumes,
and a weights folder with a distilled denoiser samples with it on its own timesteps."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from core.diffusion.cfg import ClassifierFreeGuidance
from core.diffusion.conditions import conditions_from_shard
from core.diffusion.schedule import NoiseSchedule, SamplingPlan
from core.diffusion.weights import load_distilled_timesteps, save_distilled_denoiser
from core.errors import WeightsError
from core.factory.training.distillation import DistillConfig, distill_denoiser, student_target, teacher_two_steps
from core.factory.training.loop import TrainConfig
from core.generate.settings import GenerationSettings
from core.weights_store import save_component

from tiny_models import tiny_denoiser, tiny_shard

torch.set_num_threads(1)
SCHEDULE = NoiseSchedule()
TEACHER_PLAN = (999, 666, 333, 0)


def test_the_student_gets_every_other_teacher_step():
    config = DistillConfig(TEACHER_PLAN)
    assert config.student_timesteps == (999, 333)
    assert config.teacher_pairs() == [(999, 666, 333), (333, 0, -1)]
    odd = DistillConfig((999, 499, 0))
    assert odd.student_timesteps == (999, 0) and odd.teacher_pairs() == [(999, 499, 0), (0, -1, -1)]
    for bad in ((999,), (333, 666), (999, -1)):
        with pytest.raises(ValueError, match="descending"):
            DistillConfig(bad)


@pytest.mark.parametrize("t,s", [(999, 333), (666, 0), (333, 332)])
def test_the_student_target_is_the_clean_estimate_of_one_ddim_update(t, s):
    g = torch.Generator().manual_seed(0)
    x0, z_t = torch.randn(2, 3, 5, 4, generator=g, dtype=torch.float64)
    plan = SamplingPlan((t, s), 0.0, SCHEDULE)
    z_s = plan.step(x0, z_t, t, s, None)
    torch.testing.assert_close(student_target(z_t, z_s, t, s, SCHEDULE), x0, rtol=1e-9, atol=1e-9)


def _tiny_batch(n=4, seed=0):
    shard = tiny_shard()
    teacher = tiny_denoiser(shard=shard)
    cond = conditions_from_shard(shard, np.arange(n))
    x0 = teacher.normalize(torch.from_numpy(shard.states[:n]).float())
    g = torch.Generator().manual_seed(seed)
    return shard, teacher, cond, x0, torch.randn(x0.shape, generator=g)


def test_one_student_update_from_the_target_lands_where_the_teacher_lands_after_two():
    _, teacher, cond, x0, noise = _tiny_batch()
    plan = SamplingPlan(TEACHER_PLAN, 0.0, SCHEDULE)
    start = x0[:, :1]
    encoded = teacher.encode_conditions(cond)
    k = torch.full((len(x0),), 999, dtype=torch.long)
    z_t = SCHEDULE.add_noise(x0, noise, k)
    with torch.no_grad():
        target = teacher_two_steps(teacher, z_t, 999, 666, 333, encoded, None, start, plan)

        # the teacher's own sampler updates, written out
        def predict(x, step):
            out = teacher.forward_encoded(x, torch.full((len(x),), step, dtype=torch.long), encoded)
            return torch.cat([start, out[:, 1:]], dim=1)

        z_mid = plan.step(predict(z_t, 999), z_t, 999, 666, None)
        z_s = plan.step(predict(z_mid, 666), z_mid, 666, 333, None)
        student_step = plan.step(target, z_t, 999, 333, None)
        # the last pair ends the plan: the target is the teacher's last clean estimate
        last = teacher_two_steps(teacher, z_s, 333, 0, -1, encoded, None, start, plan)
        z_0 = plan.step(predict(z_s, 333), z_s, 333, 0, None)
    torch.testing.assert_close(student_step[:, 1:], z_s[:, 1:], rtol=1e-4, atol=1e-4)
    assert torch.equal(target[:, :1], start)  # the known first pose, as the sampler keeps it
    torch.testing.assert_close(last, predict(z_0, 0))


def _distill(steps, out=None, lr=1e-3):
    shard = tiny_shard()
    teacher = tiny_denoiser(shard=shard)
    config = DistillConfig(TEACHER_PLAN, TrainConfig(steps=steps, batch_size=8, lr=lr, log_every=1000,
                                                     checkpoint_every=2))
    return teacher, distill_denoiser(shard, teacher, SCHEDULE, config, out, log=None)


def test_distillation_closes_the_gap_to_the_teacher_and_resumes(tmp_path):
    teacher, (student, losses) = _distill(30)
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])
    # the student started as the teacher's copy, and the teacher is left as it was
    assert any(not torch.equal(a, b) for a, b in zip(student.state_dict().values(), teacher.state_dict().values()))
    assert torch.equal(tiny_denoiser().state_dict()["pose_out.weight"], teacher.state_dict()["pose_out.weight"])
    _distill(4, tmp_path)
    _, (_, resumed) = _distill(6, tmp_path)
    _, (_, straight) = _distill(6)
    np.testing.assert_allclose(resumed, straight, rtol=1e-5)


@pytest.fixture()
def distilled_dir(tmp_path):
    from core.factory.training.start_pose_medoid import start_pose_from_shard
    from core.field.model import FieldConfig, InteractionField

    shard = tiny_shard()
    teacher = tiny_denoiser(shard=shard)
    save_component(tmp_path, "denoiser", teacher, "denoiser", teacher.config)
    torch.manual_seed(0)
    field = InteractionField(FieldConfig(d_model=32, layers=1))
    save_component(tmp_path, "field", field, "field", field.config)
    save_component(tmp_path, "start_pose", start_pose_from_shard(shard), "start_pose", None)
    _, (student, _) = _distill(4)
    save_distilled_denoiser(tmp_path, student, SCHEDULE, DistillConfig(TEACHER_PLAN), tmp_path)
    (tmp_path / "defaults.json").write_text(json.dumps({"steps": 2, "distilled": True, "guidance": 0.5}))
    return tmp_path


def test_a_folder_with_a_distilled_denoiser_samples_with_it_on_its_timesteps(distilled_dir):
    from dataclasses import replace

    from core.factory.data.standin import Box, box_mesh
    from core.generate import GenerationRequest, generate_interaction_steps
    from core.generate.models import load_models

    models = load_models("sit", str(distilled_dir))
    assert load_distilled_timesteps(distilled_dir) == (999, 333)
    meta = json.loads((distilled_dir / "denoiser_distilled.json").read_text())
    assert meta["distilled_from"]["timesteps"] == list(TEACHER_PLAN)
    denoiser, plan = models.sampler()
    assert denoiser is models.distilled and plan.timesteps == (999, 333) and plan.eta == 0
    # any other step count, the ancestral plan or the paper's reference: the teacher
    for settings in (replace(models.settings, steps=4), replace(models.settings, ancestral=True),
                     GenerationSettings.reference(models.settings), replace(models.settings, distilled=False)):
        denoiser, plan = models.sampler(settings)
        assert denoiser is models.denoiser
    assert models.sampler(replace(models.settings, steps=4))[1].timesteps == TEACHER_PLAN

    v, f = box_mesh([Box((1.0, 2.0, 0.25), (0.45, 0.45, 0.5))])
    for steps, total in ((None, 2), (2, 2), (3, 3)):
        req = GenerationRequest("sit", v, f, start_xy=(1.0, -1.0), num_samples=2, steps=steps,
                                weights_dir=str(distilled_dir))
        seen = list(generate_interaction_steps(req))
        assert [s.total for s in seen] == [total] * total
        if total == 2:
            assert [s.timestep for s in seen] == [999, 333]


def test_a_distilled_setting_without_its_weights_or_with_bad_timesteps_is_a_clear_error(distilled_dir):
    from core.generate.models import load_models

    meta_path = distilled_dir / "denoiser_distilled.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps(dict(meta, timesteps=[333, 999])))
    with pytest.raises(WeightsError, match="not descending"):
        load_models("sit", str(distilled_dir))
    meta_path.write_text(json.dumps({k: v for k, v in meta.items() if k != "timesteps"}))
    with pytest.raises(WeightsError, match="distilled timesteps"):
        load_models("sit", str(distilled_dir))
    meta_path.write_text(json.dumps(dict(meta, distilled_from=dict(meta["distilled_from"], sha256="0" * 64))))
    with pytest.raises(WeightsError, match="distilled from another denoiser.pt"):
        load_models("sit", str(distilled_dir))
    (distilled_dir / "denoiser_distilled.pt").unlink()
    with pytest.raises(WeightsError, match="no weights"):
        load_models("sit", str(distilled_dir))


def test_the_distill_command_writes_a_student_beside_its_teacher(distilled_dir, tmp_path):
    from core.cli import main

    data = tmp_path / "data" / "train"
    data.mkdir(parents=True)
    tiny_shard().save(data / "shard-00000.npz")
    (distilled_dir / "defaults.json").write_text(json.dumps({"steps": 4}))
    run = tmp_path / "run"
    code = main(["train", "distill", "--action", "sit", "--data", str(data), "--teacher", str(distilled_dir),
                 "--out", str(run), "--steps", "2", "--batch", "4", "--threads", "1", "--weights-dir",
                 str(tmp_path / "installed")])
    assert code == 0
    for folder in (run, tmp_path / "installed"):
        assert load_distilled_timesteps(folder) == (999, 333)
        assert (folder / "hashes.json").exists()
    report = json.loads((run / "distill_denoiser.json").read_text())
    assert report["teacher_timesteps"] == list(TEACHER_PLAN) and report["train"]["steps"] == 2
    # the teacher's step count can be given where its folder has no defaults.json
    code = main(["train", "distill", "--action", "sit", "--data", str(data), "--teacher", str(distilled_dir),
                 "--teacher-steps", "3", "--out", str(tmp_path / "run3"), "--steps", "1", "--batch", "4"])
    assert code == 0 and load_distilled_timesteps(tmp_path / "run3") == (999, 0)


def test_a_plan_can_start_with_the_student_and_end_with_its_teacher(distilled_dir):
    from dataclasses import replace

    from core.diffusion.sampler import sample_guided
    from core.diffusion.stepwise import StepwiseDenoiser
    from core.generate.models import load_models

    models = load_models("sit", str(distilled_dir))
    settings = replace(models.settings, distilled_steps=1, steps=3)
    model, plan = models.sampler(settings)
    assert isinstance(model, StepwiseDenoiser) and plan.timesteps == (999, 333, 0)
    assert model.by_step == {999: 0, 333: 1, 0: 1}
    # the stepwise sample is the student's first update, then the teacher's two, by hand
    shard = tiny_shard()
    cond = conditions_from_shard(shard, [0])
    got = sample_guided(model, cond, plan, num_samples=2, generator=torch.Generator().manual_seed(3)).states
    x = torch.randn((2, *shard.states.shape[1:]), generator=torch.Generator().manual_seed(3))
    start = models.denoiser.normalize(cond.expand(2).start_pose)[:, None]
    with torch.no_grad():
        for m, t, s in ((models.distilled, 999, 333), (models.denoiser, 333, 0), (models.denoiser, 0, -1)):
            out = m(x, torch.full((2,), t, dtype=torch.long), cond.expand(2))
            x = plan.step(torch.cat([start, out[:, 1:]], 1), x, t, s, None)
    torch.testing.assert_close(got, models.denoiser.denormalize(x), rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="not in this plan"):
        model(x, torch.full((2,), 666, dtype=torch.long), cond.expand(2))
    # a step count that is not the mixed plan's: the teacher
    assert models.sampler(replace(settings, steps=2))[0] is models.denoiser


def test_explicit_timesteps_run_the_denoiser_alone_on_them(distilled_dir):
    from dataclasses import replace

    from core.generate.models import load_models

    (distilled_dir / "defaults.json").write_text(json.dumps({"steps": 3, "timesteps": [999, 333, 0]}))
    models = load_models("sit", str(distilled_dir))
    denoiser, plan = models.sampler()
    assert denoiser is models.denoiser and plan.timesteps == (999, 333, 0) and models.distilled is None
    assert models.sampler(replace(models.settings, steps=4))[1].timesteps == TEACHER_PLAN
    for bad in ([333, 999], [1000, 0], ["a"]):
        (distilled_dir / "defaults.json").write_text(json.dumps({"steps": 2, "timesteps": bad}))
        with pytest.raises(WeightsError, match="timesteps"):
            GenerationSettings.read(distilled_dir)


def test_the_stepwise_plan_runs_with_classifier_free_guidance(distilled_dir):
    from dataclasses import replace

    from core.diffusion.sampler import sample_guided
    from core.generate.models import load_models

    models = load_models("sit", str(distilled_dir))
    model, plan = models.sampler(replace(models.settings, distilled_steps=1, steps=3))
    cond = conditions_from_shard(tiny_shard(), [1])
    run = [sample_guided(model, cond, plan, cfg=ClassifierFreeGuidance(2.0), num_samples=2,
                         generator=torch.Generator().manual_seed(5)).states for _ in range(2)]
    assert torch.isfinite(run[0]).all() and torch.equal(run[0], run[1])
    plain = sample_guided(model, cond, plan, num_samples=2, generator=torch.Generator().manual_seed(5)).states
    assert not torch.allclose(run[0], plain)  # the unconditional pass took part


def test_distilling_again_from_a_folder_on_its_distilled_plan_halves_the_teachers_own_plan(distilled_dir, tmp_path):
    from core.cli import main

    data = tmp_path / "data" / "train"
    data.mkdir(parents=True)
    tiny_shard().save(data / "shard-00000.npz")
    # as shipped: defaults.json counts the distilled plan's 3 steps, not the teacher's 4
    (distilled_dir / "defaults.json").write_text(json.dumps({"steps": 3, "distilled": True, "distilled_steps": 1}))
    code = main(["train", "distill", "--action", "sit", "--data", str(data), "--teacher", str(distilled_dir),
                 "--out", str(tmp_path / "again"), "--steps", "1", "--batch", "4"])
    assert code == 0
    assert json.loads((tmp_path / "again" / "distill_denoiser.json").read_text())["teacher_timesteps"] == list(TEACHER_PLAN)
    assert load_distilled_timesteps(tmp_path / "again") == (999, 333)
