"""The evaluation protocol: sample every test scene, keep the best (and the first)
candidate, score them with the paper's metrics (``core.factory.metrics``: body surface against
the object mesh).

Rows of ``python -m core eval``: guided best-of-N (NIFTY), guided first candidate (do
ten beat one?), unguided (alpha = 0, the same weights: "Cond. MDM"), and a row per field
ablation. ``evaluate_scenes`` returns the per-scene metrics; ``summary_row`` turns them
into the paper's columns.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from core.factory.evaluation.scenes import TestScene, scene_tensors


@dataclass(frozen=True)
class EvalSettings:
    samples: int = 10            # candidates per scene
    seed: int = 0
    steps: int = 10              # DDIM steps (ignored when ancestral)
    alpha: float = 0.5           # guidance strength (0 = unguided)
    cfg: float = 1.0
    gradient: str = "x0"         # "x0" (cheap) or "input" (the paper: through the denoiser)
    iterations: int = 1          # guidance gradient steps per sampler step ("x0")
    ancestral: bool = False      # the paper's 1000-step ancestral sampling
    scenes_per_batch: int = 10   # sampled together (memory)
    penetration_method: str = "pseudonormal"
    anchor_weight: float = 0.0   # nearest-anchor field's energy added to the field's (needs anchor_field)
    contact_weight: float = 0.0  # ranking's contact penalty (core.guidance.contact; 0: the field's G alone)
    contact_tolerance: float = 0.01

    @classmethod
    def from_defaults(cls, defaults, **overrides) -> "EvalSettings":
        """The settings a weights folder's ``SamplingDefaults`` ask for, with overrides."""
        base = dict(steps=defaults.steps, alpha=defaults.guidance, cfg=defaults.cfg,
                    iterations=defaults.guidance_iterations, anchor_weight=defaults.anchor_weight,
                    contact_weight=defaults.contact_weight, contact_tolerance=defaults.contact_tolerance)
        return cls(**{**base, **overrides})


@dataclass(frozen=True)
class SceneResult:
    """Metrics of the kept candidate(s) of one scene; seconds = its share of sampling;
    field_best: where the ranking adds the contact penalty, the candidate the field's G
    alone would have kept (None otherwise)."""

    best: dict
    first: dict
    score_best: float
    score_first: float
    seconds: float
    field_best: dict | None = None


def motion_in_object_frame(states: torch.Tensor, object_pose: np.ndarray, offsets: np.ndarray, fps: float = 30.0):
    """(F, 336) pose states (person canonical frame), R_o (4, 4) object -> person, the
    skeleton's (22, 3) offsets -> ``Motion`` in the object's frame."""
    from core.motion.motion import Motion
    from core.motion.pose_state import motion_from_pose_state
    from core.skeleton import Skeleton

    rot, root = motion_from_pose_state(states.double()[None], fps, torch.as_tensor(np.asarray(offsets, np.float64)))
    rot, root = rot[0].numpy().copy(), root[0].numpy()
    inv = np.linalg.inv(np.asarray(object_pose, dtype=np.float64))
    rot[:, 0] = inv[:3, :3] @ rot[:, 0]
    root = root @ inv[:3, :3].T + inv[:3, 3]
    return Motion.from_matrices(rot, root, Skeleton(np.asarray(offsets, dtype=np.float64)), fps)


def _metrics(states: torch.Tensor, scene: TestScene, action: str, settings: EvalSettings) -> dict:
    from core.factory.metrics.evaluate import compute_metrics
    from core.factory.metrics.object_geometry import object_geometry

    obj = object_geometry(scene.vertices, scene.faces)
    m = compute_metrics(motion_in_object_frame(states, scene.object_pose, scene.offsets), action=action, obj=obj,
                        penetration_method=settings.penetration_method)
    return m.as_dict()


def evaluate_scenes(denoiser, field, scenes: list[TestScene], action: str, settings: EvalSettings,
                    log=None, anchor_field=None) -> list[SceneResult]:
    """Sample every scene (``settings.samples`` candidates) and score the kept ones."""
    from core.diffusion.conditions import Conditions
    from core.diffusion.sampler import sample_guided
    from core.diffusion.schedule import SamplingPlan
    from core.guidance import ContactConfig, ContactRanked, GuidanceConfig, interaction_guidance

    plan = SamplingPlan.ancestral() if settings.ancestral else SamplingPlan.ddim(steps=settings.steps)
    guidance = interaction_guidance(field, GuidanceConfig(alpha=settings.alpha, gradient=settings.gradient,
                                                          iterations=settings.iterations),
                                    anchor_field, settings.anchor_weight,
                                    contact=ContactConfig(settings.contact_weight, settings.contact_tolerance))
    ranked = isinstance(guidance, ContactRanked) and settings.alpha > 0
    n = settings.samples
    out = []
    for b, start in enumerate(range(0, len(scenes), settings.scenes_per_batch)):
        batch = scenes[start:start + settings.scenes_per_batch]
        points, pose, offsets, start_pose = (t.repeat_interleave(n, dim=0) for t in scene_tensors(batch))
        cond = Conditions(points, pose, offsets, start_pose)
        t0 = time.perf_counter()
        res = sample_guided(denoiser, cond, plan, guidance, settings.cfg, len(batch) * n,
                            torch.Generator().manual_seed(settings.seed * 1_000_003 + b))
        seconds = (time.perf_counter() - t0) / len(batch)
        scores = res.scores.reshape(len(batch), n)
        field_scores = None
        if ranked:  # the same candidates as the field's G alone would rank them
            field_scores = guidance.guidance.score(res.states, cond, guidance.prepare(cond)).reshape(len(batch), n)
        for i, scene in enumerate(batch):
            computed = {}

            def metrics_of(c: int) -> dict:
                if c not in computed:
                    computed[c] = _metrics(res.states[i * n + c], scene, action, settings)
                return computed[c]

            best = int(scores[i].argmin())
            field_best = None if field_scores is None else metrics_of(int(field_scores[i].argmin()))
            out.append(SceneResult(metrics_of(best), metrics_of(0), float(scores[i, best]), float(scores[i, 0]),
                                   seconds, field_best))
        if log:
            log(f"  {start + len(batch)}/{len(scenes)} scenes")
    return out


def summary_row(results: list[SceneResult], which: str = "best") -> dict:
    """The paper's columns over the scenes for the kept ("best"), the "first" or the
    field-alone ("field_best") candidate."""
    from core.factory.metrics.evaluate import MotionMetrics, summarize

    metrics = []
    for r in results:
        d = dict(getattr(r, which))
        d = {k: (math.nan if v is None else v) for k, v in d.items()}
        metrics.append(MotionMetrics(**d))
    s = summarize(metrics)
    row = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(s).items()}
    # the ranking score of the kept candidate (G, plus the contact penalty where ranked so)
    row["G"] = None if which == "field_best" else float(np.mean([r.score_best if which == "best" else r.score_first
                                                                 for r in results]))
    row["seconds_per_scene"] = float(np.mean([r.seconds for r in results]))
    return row
