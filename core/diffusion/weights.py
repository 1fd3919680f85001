"""The denoiser's weights and its noise schedule, read from a weights folder.

``denoiser.json`` holds the denoiser's config and the noise schedule it was trained on
(``"schedule"``); sampling reads the schedule from there, so a model trained on another
schedule samples on its own. Folders written before the schedule was saved get the
cosine schedule over the config's ``num_train_steps`` (what training used then).
"""

from __future__ import annotations

import os
from dataclasses import asdict

from core.diffusion.denoiser import Denoiser, DenoiserConfig
from core.diffusion.schedule import NoiseSchedule
from core.errors import WeightsError
from core.weights_store import load_module, read_metadata, recorded_sha256, save_component, sha256_file

#: the distilled denoiser's name in a weights folder (``python -m core train distill``)
DISTILLED = "denoiser_distilled"


def save_denoiser(directory: str | os.PathLike, model: Denoiser, schedule: NoiseSchedule, name: str = "denoiser"):
    """Write the denoiser (``name``.pt/.json) with its noise schedule."""
    if schedule.num_train_steps != model.config.num_train_steps:
        raise ValueError(f"the schedule has {schedule.num_train_steps} steps, the denoiser {model.config.num_train_steps}")
    return save_component(directory, name, model, "denoiser", model.config, extra={"schedule": asdict(schedule)})


def save_distilled_denoiser(directory: str | os.PathLike, model: Denoiser, schedule: NoiseSchedule, config,
                            teacher_folder: str | os.PathLike, name: str = DISTILLED):
    """Write a distilled denoiser with the timesteps it was distilled for (its sampling
    plan: it is only trained at those) and the teacher it copies (its hash and plan)."""
    teacher = {"sha256": sha256_file(os.path.join(teacher_folder, "denoiser.pt")),
               "timesteps": list(config.teacher_timesteps)}
    return save_component(directory, name, model, "denoiser", model.config,
                          extra={"schedule": asdict(schedule), "timesteps": list(config.student_timesteps),
                                 "distilled_from": teacher, "distill": asdict(config.train)})


def load_denoiser(directory: str | os.PathLike, name: str = "denoiser") -> Denoiser:
    return load_module(directory, name, "denoiser", "a denoiser", lambda config: Denoiser(DenoiserConfig(**config)))


def load_distilled_timesteps(directory: str | os.PathLike, name: str = DISTILLED,
                             teacher: str = "denoiser") -> tuple[int, ...]:
    """The timesteps a distilled denoiser was distilled for (descending): its sampling plan.
    WeightsError where it was distilled from another denoiser than the folder's ``teacher``
    (a retrained teacher needs its student distilled again)."""
    meta = read_metadata(directory, name)
    source = (meta.get("distilled_from") or {}).get("sha256")
    recorded = recorded_sha256(directory, f"{teacher}.pt")   # None: the folder holds the student alone
    if source is not None and recorded is not None and source != recorded:
        raise WeightsError(f"{name} in {directory} was distilled from another {teacher}.pt than the one there: "
                           f"distil it again (python -m core train distill --teacher {directory} ...) or set "
                           "\"distilled\": false in its defaults.json")
    try:
        ts = tuple(int(t) for t in meta["timesteps"])
        num = int(meta["config"]["num_train_steps"])
    except (TypeError, ValueError, KeyError) as exc:
        raise WeightsError(f"{name} in {directory} has no readable distilled timesteps: {exc}") from exc
    if not ts or any(a <= b for a, b in zip(ts, ts[1:])) or ts[-1] < 0 or ts[0] >= num:
        raise WeightsError(f"{name} in {directory}: its timesteps {list(ts)} are not descending steps in 0..{num - 1}")
    return ts


def load_distilled_teacher_timesteps(directory: str | os.PathLike, name: str = DISTILLED) -> tuple[int, ...]:
    """The teacher's plan a distilled denoiser halves (empty where its file does not say)."""
    try:
        return tuple(int(t) for t in (read_metadata(directory, name).get("distilled_from") or {}).get("timesteps", ()))
    except (TypeError, ValueError) as exc:
        raise WeightsError(f"{name} in {directory}: its teacher's timesteps are unreadable: {exc}") from exc


def load_schedule(directory: str | os.PathLike, name: str = "denoiser") -> NoiseSchedule:
    """The noise schedule saved beside the denoiser ``name``."""
    meta = read_metadata(directory, name)
    try:
        if "schedule" in meta:
            return NoiseSchedule(**meta["schedule"])
        return NoiseSchedule(num_train_steps=int(meta["config"]["num_train_steps"]))
    except (TypeError, ValueError, KeyError) as exc:
        raise WeightsError(f"the noise schedule of {name} in {directory} is unreadable: {exc}") from exc
