"""The evaluation protocol: every test scene goes through the generation path the
add-on runs (``core.generate``: the same request, the same seed, the same candidates),
the kept (and the first) candidate is moved into the object's true frame and scored
with the paper's metrics (``core.factory.metrics``: body surface against the object mesh).

Rows of ``python -m core eval``: guided best-of-N (NIFTY), guided first candidate (do
ten beat one?), the same candidates ranked by the field's energy alone, unguided
(alpha = 0, the same weights: "Cond. MDM"), and a row per field ablation.
``evaluate_scenes`` returns the per-scene metrics; ``summary_row`` turns them into the
paper's columns.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from core.factory.evaluation.scenes import TestScene
from core.factory.metrics.evaluate import MotionMetrics, compute_metrics, summarize
from core.factory.metrics.object_geometry import object_geometry
from core.generate import GenerationResult, InteractionModels, generate_interaction
from core.motion.motion import Motion
from core.motion.recovery import move_motion
from core.objects.front import front_is_right

FRONT_MODES = ("given", "auto")


@dataclass(frozen=True)
class EvalRun:
    """How the scenes are run: candidates per scene, the base seed (scene i uses
    ``seed + i``), the front mode (``scenes.py``), the penetration method; the contact
    IoU's tolerance (a vertex within it of the object's surface is in contact: a pose
    resting on a seat has no vertex strictly inside it); penetration_profile: keep every
    frame's summed penetration (the penetration-against-N_A curves); best_of: also score
    the best of the first n candidates for each n (the number-of-samples table);
    score_field_best: also score the candidate the field's energy alone would keep."""

    samples: int = 10
    seed: int = 0
    front: str = "given"
    penetration_method: str = "pseudonormal"
    contact_iou_tolerance: float = 0.02
    penetration_profile: bool = False
    best_of: tuple = ()
    score_field_best: bool = True


@dataclass(frozen=True)
class SceneResult:
    """Metrics of the kept candidate(s) of one scene; seconds = its generation time;
    field_best: where the ranking adds the contact penalty, the candidate the field's G
    alone would have kept (None otherwise); front_right: the kept candidate assumed the
    object's true front (always True with the front given)."""

    best: dict
    first: dict
    score_best: float
    score_first: float
    seconds: float
    field_best: dict | None = None
    front_right: bool | None = True   # None: the kind has no front to score (front_is_right)
    kind: str = ""
    best_of: dict | None = None


def motion_in_object_frame(motion: Motion, world_from_object: np.ndarray) -> Motion:
    """A world-frame motion seen from the object's canonical frame."""
    return move_motion(motion, np.linalg.inv(np.asarray(world_from_object, dtype=np.float64)))


def seat_gap(motion: Motion, vertices: np.ndarray, faces: np.ndarray) -> float | None:
    """A sit's last frame: how far (m) the buttocks rest over the seat's top surface under
    them (``core.generate.seat``; negative: sunk into it), None when no seat is under them."""
    from core.body.skinning import skin
    from core.generate.seat import buttock_points, seat_offsets, up_facing_points

    rest, weights, joints = buttock_points(motion.skeleton)
    points, _ = skin(rest, weights, joints, motion.rotation_matrices()[-1], motion.root_translation[-1])
    offset = seat_offsets(points.numpy(), up_facing_points(vertices, faces))
    return None if not np.isfinite(offset) else -offset


def _metrics(motion: Motion, scene: TestScene, action: str, run: EvalRun, obj, anchors=None) -> dict:
    local = motion_in_object_frame(motion, scene.world_from_object(run.front))
    out = compute_metrics(local, action=action, anchors=anchors, obj=obj, penetration_method=run.penetration_method,
                          contact_tolerance=run.contact_iou_tolerance,
                          penetration_profile=run.penetration_profile).as_dict()
    if action == "sit":
        out["seat_gap_m"] = seat_gap(local, scene.vertices, scene.faces)
    return out


def run_scene(models: InteractionModels, scene: TestScene, action: str, run: EvalRun, index: int) -> GenerationResult:
    """Scene ``index`` through the generation path, exactly as the add-on would run it."""
    return generate_interaction(scene.request(action, run.seed + index, run.samples, run.front), models=models)


def evaluate_scenes(models: InteractionModels, scenes: list[TestScene], action: str, run: EvalRun,
                    log=None, anchors=None) -> list[SceneResult]:
    """Generate every scene (``run.samples`` candidates) and score the kept ones;
    ``anchors`` (an ``AnchorSet`` in the object's frame, e.g. the weights' shipped
    ``anchors.npz``): the skeleton distance and contact IoU, None leaves them out."""
    if run.front not in FRONT_MODES:
        raise ValueError(f"front must be one of {FRONT_MODES}, got {run.front!r}")
    from core.factory.progress import Progress

    ranked = models.settings.contact_weight > 0 and models.settings.guidance > 0 and run.score_field_best
    out = []
    with Progress(len(scenes), f"eval {action}", unit="scene") as bar:
        for i, scene in enumerate(scenes):
            t0 = time.perf_counter()
            res = run_scene(models, scene, action, run, i)
            seconds = time.perf_counter() - t0
            obj = object_geometry(scene.vertices, scene.faces)
            computed = {}

            def metrics_of(c: int, light: bool = False) -> dict:
                # light: without the per-frame penetration profile (the best-of-n table's extra picks)
                if c not in computed:
                    computed[c] = _metrics(res.motions[c], scene, action,
                                           replace(run, penetration_profile=False) if light else run, obj, anchors)
                return computed[c]

            field_best = metrics_of(int(np.argmin(res.energies))) if ranked else None
            front_right = True if run.front == "given" else front_is_right(
                scene.kind, scene.vertices, res.world_from_objects[res.best][:2, 1])
            best, first = metrics_of(res.best), metrics_of(0)  # (before the light picks: with the profile)
            best_of = {n: metrics_of(int(np.argmin(res.scores[:n])), light=True) for n in run.best_of
                       if n <= len(res.scores)} or None
            out.append(SceneResult(best, first, float(res.scores[res.best]), float(res.scores[0]),
                                   seconds, field_best, front_right, scene.kind, best_of))
            if log and ((i + 1) % 10 == 0 or i + 1 == len(scenes)):
                if bar.enabled:
                    bar.write(f"  {i + 1}/{len(scenes)} scenes")
                else:
                    log(f"  {i + 1}/{len(scenes)} scenes")
            bar.update(1)
    return out


def summary_row(results: list[SceneResult], which: str = "best") -> dict:
    """The paper's columns over the scenes for the kept ("best"), the "first" or the
    field-alone ("field_best") candidate, or (an int n) the best of the first n."""
    metrics, gaps = [], []
    for r in results:
        d = dict(getattr(r, which) if isinstance(which, str) else r.best_of[which])
        gap = d.pop("seat_gap_m", None)
        if gap is not None:
            gaps.append(gap)
        d = {k: (math.nan if v is None else v) for k, v in d.items()}
        metrics.append(MotionMetrics(**d))
    s = summarize(metrics)
    row = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(s).items()}
    # a sit's buttocks over the seat's top in the last frame, cm (5th, 50th, 95th pct)
    for q, name in ((5, "seat_gap_cm_p5"), (50, "seat_gap_cm_median"), (95, "seat_gap_cm_p95")):
        row[name] = 100.0 * float(np.percentile(gaps, q)) if gaps else None
    # the ranking score of the kept candidate (G, plus the contact penalty where ranked so)
    row["G"] = None if which not in ("best", "first") else float(np.mean([r.score_best if which == "best" else
                                                                          r.score_first for r in results]))
    # over the kinds that have a front to find (a stool's "front" is whichever way the person came)
    fronted = [r.front_right for r in results if r.front_right is not None]
    row["pct_front_right"] = 100.0 * float(np.mean(fronted)) if which == "best" and fronted else None
    row["seconds_per_scene"] = float(np.mean([r.seconds for r in results]))
    return row


def per_kind_rows(results: list[SceneResult], which: str = "best") -> dict[str, dict]:
    """``summary_row`` per object kind (the paper's per-object table), kinds sorted."""
    kinds = sorted({r.kind for r in results})
    return {k: {"n": sum(r.kind == k for r in results), **summary_row([r for r in results if r.kind == k], which)}
            for k in kinds}
