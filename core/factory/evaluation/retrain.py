"""The ablations that need retraining, scripted (``python -m core benchmark --retrain``):

* **anchors available** (the paper's 10 / 25 / 50 / 100%): a seeded subset of the
  dataset's anchors (``numpy.random.default_rng(seed)``, at least one), the training
  motions grown from them, an interaction field trained on those with the shipped
  denoiser (the shipped field's config), NIFTY evaluated with it;
* **the field's frame** (the paper's): the same field trained on every anchor in the
  person's own frame (``FieldConfig.frame="person"``: the pose and the object moved into
  the frame of the person's hips) against the object's canonical frame (the shipped);
* **our nearest-surface features**: the same field without them (``local=False``; the
  shipped fields use ``FieldConfig.local``: each pose point also sees the vector to its
  nearest object point);
* **the field's input frames** (the paper's 1 / 5 / 10 / 15): the field trained on every
  anchor reading the last T poses of the motion (``FieldConfig.frames``; the guidance
  gives it the window, ``core.guidance.FieldGuidance.pose``); T = 1 is the "anchors 100%"
  row.

Every variant gets the same number of training steps (``steps``: small on the CPU, say
so in the report) and the same seeded library scenes; the rows are the benchmark's
columns (``core.factory.evaluation.protocol``).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

ANCHOR_FRACTIONS = (0.10, 0.25, 0.50, 1.00)
INPUT_FRAMES = (1, 5, 10, 15)
VARIANTS = ("anchors", "local", "person", "frames")   # the groups of variants, in the report's order


@dataclass(frozen=True)
class RetrainConfig:
    """actions; data: datasets as ``{data}_{action}`` (their ``train`` split is used when
    it exists); steps / batch: per field; bank_motions: the field's bank; scenes: eval
    scenes per variant; samples: NIFTY's candidates; weights: None = the shipped."""

    actions: tuple = ("sit", "lift")
    data: str = ""
    steps: int = 300
    batch: int = 32
    bank_motions: int = 1000
    scenes: int = 20
    samples: int = 10
    seed: int = 0
    fractions: tuple = ANCHOR_FRACTIONS
    frames: tuple = INPUT_FRAMES      # the field's input frames (1 = the "anchors 100%" field)
    variants: tuple = VARIANTS        # which groups to run
    weights: str | None = None


def anchor_subset(anchor_ids: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """The anchors kept: a seeded random ``fraction`` of the distinct ``anchor_ids`` (at
    least one), sorted."""
    distinct = np.unique(np.asarray(anchor_ids))
    keep = max(1, int(round(fraction * len(distinct))))
    return np.sort(np.random.default_rng(seed).choice(distinct, keep, replace=False))


def _dataset_dir(data: str, action: str) -> Path:
    base = Path(f"{data}_{action}")
    return base / "train" if (base / "train").is_dir() else base


def run_retrain(config: RetrainConfig, out_dir=None, log=None) -> dict:
    """Train and evaluate every variant; returns the rows and a markdown section."""
    from core.diffusion.weights import load_denoiser, load_schedule
    from core.factory.data.mapped import open_dataset_dir
    from core.factory.evaluation.anchors import load_weights_anchors
    from core.factory.evaluation.protocol import EvalRun, evaluate_scenes, summary_row
    from core.factory.evaluation.scenes import scenes_from_library
    from core.factory.training.field_training import FieldTrainConfig, train_field
    from core.factory.training.loop import TrainConfig
    from core.field.model import FieldConfig
    from core.generate import load_models
    from core.generate.models import weights_folder
    from core.objects.point_cloud import MODEL_POINT_COUNT
    from core.skeleton import Skeleton
    from core.weights_store import read_metadata

    t_start = time.perf_counter()
    result = {"config": asdict(config), "actions": {}}
    for action in config.actions:
        folder = Path(weights_folder(action, config.weights))
        models = load_models(action, config.weights)
        models = replace(models, settings=replace(models.settings, anchor_weight=0.0))
        denoiser, schedule = load_denoiser(folder), load_schedule(folder)
        shipped = FieldConfig(**read_metadata(folder, "field")["config"])
        data = open_dataset_dir(_dataset_dir(config.data, action), max_points=MODEL_POINT_COUNT)
        skeleton = Skeleton.template()
        scenes = scenes_from_library(action, config.scenes, models.start_pose.state(skeleton).numpy(),
                                     skeleton.offsets, config.seed)
        anchors = load_weights_anchors(folder)
        run = EvalRun(samples=config.samples, seed=config.seed, score_field_best=False)
        train = FieldTrainConfig(train=TrainConfig(steps=config.steps, batch_size=config.batch, lr=5e-5,
                                                   one_cycle=True, weight_decay=0.0, seed=config.seed,
                                                   checkpoint_every=max(config.steps, 1), log_every=100),
                                 bank_motions=config.bank_motions)
        unknown = set(config.variants) - set(VARIANTS)
        if unknown:
            raise ValueError(f"unknown retraining variants {sorted(unknown)} (known: {VARIANTS})")
        groups = {
            "anchors": [(f"anchors {round(100 * f)}%", f, shipped) for f in config.fractions],
            "local": [("no nearest-surface vectors (local=False)", 1.0, replace(shipped, local=False))],
            "person": [("person's frame (frame=person)", 1.0, replace(shipped, frame="person"))],
            "frames": [(f"input frames {t}", 1.0, replace(shipped, frames=t)) for t in config.frames if t != 1],
        }
        variants = [v for group in VARIANTS if group in config.variants for v in groups[group]]
        rows, notes = {}, {}
        for label, fraction, field_config in variants:
            t0 = time.perf_counter()
            kept = anchor_subset(data.anchor_id, fraction, config.seed)
            subset = np.flatnonzero(np.isin(data.anchor_id, kept))
            shard = data.materialize(subset)
            field = train_field(shard, denoiser, field_config, train, None, log=None, schedule=schedule)
            trained = time.perf_counter() - t0
            res = evaluate_scenes(replace(models, field=field), scenes, action, run, None, anchors)
            rows[label] = summary_row(res, "best")
            notes[label] = {"anchors": int(len(kept)), "of": int(len(np.unique(data.anchor_id))),
                            "motions": int(len(subset)), "train_s": round(trained, 1),
                            "eval_s": round(time.perf_counter() - t0 - trained, 1), "local": field_config.local,
                            "frames": field_config.frames, "frame": field_config.frame}
            if log:
                log(f"retrain {action} {label}: {notes[label]}")
        result["actions"][action] = {"rows": rows, "notes": notes, "scenes": len(scenes)}
    result["seconds"] = round(time.perf_counter() - t_start, 1)
    from core.factory.evaluation.benchmark import clean

    result = clean(result)
    result["markdown"] = markdown(result)
    return result


def markdown(result: dict) -> str:
    from core.factory.evaluation.report import MAIN_COLUMNS, SOLE_SKATE_COLUMN, table

    cfg = result["config"]
    lines = [f"Small scale on the CPU: every variant's field trained {cfg['steps']} steps (batch {cfg['batch']}, a "
             f"bank of {cfg['bank_motions']} motions) with the shipped denoiser, from `{cfg['data']}_<action>`, and "
             f"evaluated on {cfg['scenes']} library scenes with {cfg['samples']} candidates (the shipped fields "
             "trained 3,000 steps: these rows compare the variants with each other, not with the shipped NIFTY). "
             "Anchor subsets drawn with `numpy.random.default_rng(seed)`. \"input frames T\": the field reads the "
             "last T poses of the motion (the paper's 1/5/10/15; T = 1 is the \"anchors 100%\" row). \"person's "
             "frame\": the field reads the pose and the object in the person's own frame (the paper's local "
             "human frame) instead of the object's canonical frame. \"no nearest-surface vectors\": our "
             "features off (the shipped fields have them).", ""]
    order = [a for a in cfg.get("actions", ()) if a in result["actions"]] + [
        a for a in result["actions"] if a not in cfg.get("actions", ())]       # (results.json sorts its keys)
    for action in order:
        res = result["actions"][action]
        lines += [f"{action}:", ""]
        rows = {f"{k} ({v['anchors']}/{v['of']} anchors, {v['motions']} motions)": res["rows"][k]
                for k, v in sorted(res["notes"].items(), key=lambda item: variant_order(item[0]))}
        lines += table(rows, MAIN_COLUMNS + (SOLE_SKATE_COLUMN,)) + [""]
        lines += [reading(res), ""]
    if result.get("note"):
        lines += [result["note"], ""]
    return "\n".join(lines)


def variant_order(label: str) -> tuple:
    """The report's order of the variants (results.json sorts its keys): the anchor
    subsets by size, our features off, the person's frame, the input frames by count."""
    number = "".join(c for c in label if c.isdigit())
    for rank, prefix in enumerate(("anchors", "no nearest-surface", "person's frame", "input frames")):
        if label.startswith(prefix):
            return rank, int(number) if number else 0
    return len(VARIANTS), 0


READ_COLUMNS = (("%D2O <= 2 cm", "pct_d2o_within_2cm", 1), ("%pen <= 2 cm (paper's)", "pct_penetration_sum_within_2cm", 1),
                ("skel. dist, sum (m)", "skeleton_distance_sum_m", 2), ("contact IoU", "contact_iou", 2))


def reading(res: dict) -> str:
    """One line per action: how far apart the variants are on the paper's claims, against
    what one motion of the scenes weighs (a share's step)."""
    parts = []
    for label, key, digits in READ_COLUMNS:
        values = [row.get(key) for row in res["rows"].values() if row.get(key) is not None]
        if values:
            parts.append(f"{label} {min(values):.{digits}f}-{max(values):.{digits}f}")
    step = 100.0 / max(1, res.get("scenes", 1))
    return (f"Across the variants: {'; '.join(parts)}. One motion is {step:.0f} points of a share here: "
            "a difference of one step in a share is one motion.")
