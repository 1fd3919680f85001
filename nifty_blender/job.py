"""The generation job, the one runner that Generate (the modal operator), the preview's
live regeneration and the batch runner all use.

:func:`new_job` reads everything a generation needs from the scene up front
(:func:`gather_inputs`: no bpy after that) and makes a :class:`GenerationJob`;
:meth:`GenerationJob.step_for` advances it for a time budget (one timer tick: the
Pose Library's rule, long work in timer ticks, never a thread that touches bpy);
:meth:`GenerationJob.apply` keys the chosen candidate at the end. Nothing writes to the
scene before that, so a cancelled or failed job leaves the file untouched.

Which generator produces the motions is the job's ``generator``: a function
``generator(inputs) -> iterator`` that yields steps (``.index``, ``.total``) and returns
a result (``.motions``, ``.scores``, ``.best``, ``.fronts``), like core's sampler.
``None`` is the product's, :func:`nifty_steps` (core's guided diffusion sampler). The
add-on's tests inject their stand-in through ``runtime.state().generator`` (read by
:func:`new_job`) or the ``generator`` argument.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import runtime
from .apply import apply_motion
from .character import Character, bone_map_choice, character
from .core_access import core, input_error
from .preferences import get_preferences
from .scene_read import (check_target, default_armature, default_target, front_to_world, mesh_world_arrays,
                         scene_fps, start_from_armature, start_from_empty)

ACTIONS = ("sit", "lift")
# Seconds of sampler work per timer tick: short enough to keep the UI responsive.
TICK_BUDGET_S = 0.08
TICK_INTERVAL_S = 0.02


@dataclass
class Inputs:
    """Everything a generation needs, read from Blender up front (no bpy after this)."""

    action: str
    target_name: str
    armature_name: str
    vertices: np.ndarray
    faces: np.ndarray
    start_xy: tuple[float, float]
    facing_deg: float
    front: str
    num_samples: int
    seed: int
    steps: int | None             # None: the weights folder's own plan (the panel at DEFAULT_STEPS)
    guidance: float
    cfg: float
    duration_s: float
    frame_start: int
    scene_fps: float
    push_to_nla: bool
    bone_lengths: np.ndarray
    device: str = "CPU"
    threads: int = 0
    weights_dir: str | None = None
    character: Character | None = field(default=None, repr=False)
    clean_up_feet: bool = True


#: the panel's Steps default: each weights folder's own plan (``defaults.json``: the
#: distilled plan of the shipped sit and lift, 3 steps; the table lift's 4 DDIM steps)
DEFAULT_STEPS = 3


def panel_steps(steps) -> int | None:
    """The request's steps for the panel's Steps: None (the weights' own plan) at its
    default, else that many steps of the reference denoiser."""
    return None if int(steps) == DEFAULT_STEPS else int(steps)


def gather_inputs(context, settings, action: str, *, target=None, armature=None, prefs=None) -> Inputs:
    """Validate the panel's settings against the scene; raise NiftyError/RetargetError."""
    if action not in ACTIONS:
        raise input_error(f"action must be one of {ACTIONS}, got {action!r}")
    target = target if target is not None else default_target(context, settings)
    armature = armature if armature is not None else default_armature(context, settings)
    if target is None or armature is None:
        check_target(target, action)  # no target: its message first
        raise input_error("no character: add one (NIFTY panel > Add NIFTY Character) or pick an armature")
    check_target(target, action, armature, context.evaluated_depsgraph_get())
    char = character(armature, bone_map_choice(armature, context.scene))
    vertices, faces = mesh_world_arrays(target, context.evaluated_depsgraph_get())
    core("generate").check_mesh(vertices, faces, action)
    core("retime").check_duration(settings.duration)
    core("limits").check_settings(int(settings.candidates), int(settings.seed), int(settings.steps),
                                  float(settings.guidance), float(settings.cfg))
    if getattr(settings, "start_mode", "CHARACTER") == "EMPTY":
        if settings.start_empty is None:
            raise input_error("Start is set to an Empty but none is picked: pick one or set Start to Character")
        start_xy, facing = start_from_empty(settings.start_empty)
    else:
        start_xy, facing = start_from_armature(armature, char.rig)
    prefs = prefs or {}
    return Inputs(
        action=action, target_name=target.name, armature_name=armature.name,
        vertices=vertices, faces=faces, start_xy=start_xy, facing_deg=facing,
        front=front_to_world(target, settings.object_front),
        num_samples=int(settings.candidates), seed=int(settings.seed), steps=panel_steps(settings.steps),
        guidance=float(settings.guidance), cfg=float(settings.cfg), duration_s=float(settings.duration),
        frame_start=int(context.scene.frame_current), scene_fps=scene_fps(context.scene),
        push_to_nla=bool(settings.push_to_nla), bone_lengths=char.bone_lengths,
        device=prefs.get("device", "CPU"), threads=int(prefs.get("threads", 0)),
        weights_dir=prefs.get("weights_dir") or None, character=char,
        clean_up_feet=bool(getattr(settings, "clean_up_feet", True)),
    )


def new_job(context, action: str, *, target=None, armature=None, settings=None, generator=None) -> "GenerationJob":
    """A GenerationJob for ``action`` with the panel's settings (``settings``: default the
    scene's) and the preferences; ``target``/``armature``: default the panel's. The
    generator: ``generator``, else the registered runtime's (tests), else the product's."""
    prefs = get_preferences(context)
    settings = settings if settings is not None else context.scene.nifty
    inputs = gather_inputs(context, settings, action, target=target, armature=armature, prefs=prefs.as_dict())
    if generator is None:
        state = runtime.state()
        generator = state.generator if state is not None else None
    return GenerationJob(inputs, generator)


# --------------------------------------------------------------------------------------
# The product's generator


def configure_torch(device: str, threads: int) -> str:
    """Apply the preferences to torch; returns the device actually used (and why not).
    Threads: the preference when > 0, else core's thread policy (``core.threads``:
    physical cores less one for Blender, at most 4; OpenMP not spinning where torch is
    not loaded yet)."""
    policy = core("threads")
    policy.prefer_passive_waiting()
    import torch

    policy.apply_policy(int(threads) if threads and threads > 0 else None)
    if device == "CUDA" and torch.cuda.is_available():
        return "cuda"
    if device == "MPS" and getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        return "mps"
    return "cpu"


def _weights_for(weights_dir: str | None, action: str, raised: bool = False) -> str | None:
    """The Weights preference's folder for an action (its ``lift_raised/`` for an object on
    a table, when it has one); None: the shipped weights (core picks ``lift_raised``)."""
    if not weights_dir:
        return None
    for name in ((f"{action}_raised",) if raised else ()) + (action,):
        if os.path.isdir(os.path.join(weights_dir, name)):
            return os.path.join(weights_dir, name)
    return None


def nifty_steps(i: Inputs):
    """The product's generator: core's guided sampler, one step per ``next``."""
    configure_torch(i.device, i.threads)
    gen = core("generate")
    request = gen.GenerationRequest(
        action=i.action, vertices=i.vertices, faces=i.faces, start_xy=tuple(i.start_xy),
        facing_deg=float(i.facing_deg), bone_lengths=tuple(float(x) for x in i.bone_lengths),
        num_samples=i.num_samples, seed=i.seed, steps=i.steps, guidance=i.guidance, cfg=i.cfg,
        front=i.front, weights_dir=_weights_for(i.weights_dir, i.action, gen.is_raised(i.vertices)),
        finish_feet=False,  # Clean Up Feet is applied when a candidate is keyed (apply.py): it can be toggled after
    )
    return gen.generate_interaction_steps(request)


nifty_steps.generator_name = "nifty"


def frames_note(scene, action, end_before: int) -> str | None:
    """What the animator should know about where ``action``'s keys landed: before the
    scene's frame range (they would never play), or past its end (the end was moved to
    show them); None when they lie inside it."""
    first, last = (int(round(x)) for x in action.frame_range)
    notes = []
    if first < scene.frame_start:
        notes.append(f"the keys start at frame {first}, before the scene's start frame {scene.frame_start} "
                     f"(they start at the current frame): frames {first}..{min(last, scene.frame_start - 1)} "
                     "will not play; set the current frame inside the frame range and generate again, or move "
                     "the Action in the NLA or Dope Sheet")
    if last > end_before:
        notes.append(f"the scene's end frame was moved from {end_before} to {scene.frame_end} to show the keys "
                     f"(frames {first}..{last})")
    return "; ".join(notes) or None


# --------------------------------------------------------------------------------------
# The job


class GenerationJob:
    """A generation split into steps (one sampler step per :meth:`step`), then
    :meth:`apply` keys the chosen candidate. Pure Python and core: :meth:`step` never
    touches bpy. ``generator``: see the module docstring (None: :func:`nifty_steps`)."""

    def __init__(self, inputs: Inputs, generator=None):
        self.inputs = inputs
        self.done = 0
        self.total = max(1, inputs.steps or DEFAULT_STEPS)  # the sampler's own count once it yields
        self.result = None
        self.cancelled = False
        self.seconds = 0.0
        self._loop = None
        self._generator = generator if generator is not None else nifty_steps
        #: after apply: a warning about where the keys landed (outside the frame range), or None
        self.frames_note: str | None = None
        #: the generator's name ("nifty" for the product's), for reports
        self.generator = str(getattr(self._generator, "generator_name", getattr(self._generator, "__name__", "?")))

    def step(self) -> bool:
        """Advance one sampler step; True while more remain."""
        if self.result is not None:
            return False
        t0 = time.perf_counter()
        try:
            if self._loop is None:
                self._loop = self._generator(self.inputs)
            try:
                s = next(self._loop)
                self.done, self.total = int(s.index), int(s.total)
                return True
            except StopIteration as stop:
                self.result = stop.value
                self.done = self.total
                return False
        finally:
            self.seconds += time.perf_counter() - t0

    def step_for(self, budget_s: float = TICK_BUDGET_S) -> bool:
        """Step until ``budget_s`` seconds have passed (one timer tick);
        True while more remain."""
        deadline = time.perf_counter() + budget_s
        more = True
        while more and time.perf_counter() < deadline:
            more = self.step()
        return more

    def run(self, progress=None) -> None:
        while self.step():
            if progress is not None:
                progress(self.done, self.total)

    @property
    def fraction(self) -> float:
        return min(1.0, self.done / max(1, self.total))

    def cancel(self) -> None:
        self.cancelled = True
        if self._loop is not None:
            self._loop.close()
        self._loop = None

    def apply(self, context, candidate: int | None = None):
        """Key the best (or the given) candidate onto the character; returns (Action, kept)."""
        if self.result is None:
            raise input_error("the generation has not finished")
        index = self.result.best if candidate is None else int(candidate)
        motion = self.result.motions[index]
        i = self.inputs
        obj = bpy.data.objects.get(i.armature_name)
        if obj is None:
            raise input_error(f"the character '{i.armature_name}' was deleted during the generation")
        name = f"NIFTY {i.action.capitalize()} {i.target_name}"
        scene = context.scene
        end_before = scene.frame_end
        action, kept = apply_motion(context, obj, motion, name, i.frame_start, i.push_to_nla, i.character,
                                    clean_up_feet=i.clean_up_feet, finishing=(i.action, i.vertices, i.faces),
                                    duration_s=i.duration_s)
        self.frames_note = frames_note(scene, action, end_before)
        return action, kept
