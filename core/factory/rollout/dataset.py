"""Interaction datasets from tree rollouts: sharded, deterministic, resumable.

One work unit = one tree = one shard: anchor ``a`` (with a fresh fitted object variant
for CMU anchors) and tree number ``t``; unit k = a * trees_per_anchor + t. A dataset
folder holds

    manifest.json          the configuration, the anchor names and their split
    anchors.json           the anchors (the anchor file format) in anchor-id order
    train/shard-00012.npz  InteractionShard of unit 12 (core.factory.data.shard)
    train/shard-00012.json its statistics (prune reasons, leaves, time), written first
    val/...                units of the validation anchors

``--shard I/N`` processes the units with k % N == I; a unit whose .npz exists is done
(written atomically), so a killed job resumes where it stopped, and the same seed gives
byte-identical shards. The split is by anchor: an anchor and its mirror image go to the
same side (``val_fraction`` of the anchors, chosen by a hash of their names).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from core.factory.anchors.anchor import AnchorPose, refit_anchor, save_anchor_file
from core.factory.data.shard import InteractionShard
from core.errors import InputError
from core.motion.pose_state import pose_state_from_motion
from core.objects.point_cloud import DEFAULT_POINT_COUNT, sample_surface_points
from core.factory.rollout.sdf import GridSDF
from core.factory.rollout.tree import RolloutConfig, grow_tree
from core.skeleton import JOINT_INDEX

_LH, _RH = JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]


@dataclass(frozen=True)
class DatasetConfig:
    action: str
    seed: int = 0
    trees_per_anchor: int = 3
    val_fraction: float = 0.1
    rollout: RolloutConfig = field(default_factory=RolloutConfig)


def rollout_config(action: str) -> RolloutConfig:
    """The default tree settings of an action's dataset: sit trees detour round the
    seat to reach starts behind it (``core.factory.rollout.tree``), lift trees do not."""
    return RolloutConfig(detour_depths=2) if action == "sit" else RolloutConfig()


def unit_seed(seed: int, unit: int) -> int:
    return int.from_bytes(hashlib.sha256(f"nifty-data-{seed}-{unit}".encode()).digest()[:7], "little")


def is_validation(anchor_name: str, fraction: float) -> bool:
    base = anchor_name.split("~")[0]
    h = int.from_bytes(hashlib.sha256(base.encode()).digest()[:4], "little")
    return (h % 1000) < fraction * 1000


def object_sdf(anchor: AnchorPose) -> GridSDF:
    v, f = anchor.object.mesh()
    if anchor.object.kind == "mesh":
        return GridSDF.from_mesh(v, f, spacing=0.03)
    spec = anchor.object.rollout_spec()
    v = np.concatenate([v] + [np.stack(b) for b in spec.support_boxes()])   # the grid covers a raised box's table
    return GridSDF.from_function(spec.box_signed_distance, v.min(0), v.max(0))


def canonical_samples(rot: torch.Tensor, root: torch.Tensor, joints: torch.Tensor, offsets) -> tuple[torch.Tensor, torch.Tensor]:
    """Paths in the object frame -> (P, F, 336) pose states in each path's person
    canonical frame of its first pose, and (P, 4, 4) R_o (object -> person canonical)."""
    j0 = joints[:, 0].double()
    across = j0[:, _LH] - j0[:, _RH]
    yaw = torch.atan2(-across[:, 1], -across[:, 0])                  # facing yaw, 0 = +Y
    c, s = torch.cos(-yaw), torch.sin(-yaw)
    rz = torch.zeros(len(yaw), 3, 3, dtype=torch.float64)
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
    pelvis = torch.cat([j0[:, 0, :2], torch.zeros(len(yaw), 1, dtype=torch.float64)], -1)
    t = -(rz @ pelvis[..., None])[..., 0]
    r_o = torch.eye(4, dtype=torch.float64).repeat(len(yaw), 1, 1)
    r_o[:, :3, :3] = rz
    r_o[:, :3, 3] = t
    rot = rot.double().clone()
    rot[:, :, 0] = rz[:, None] @ rot[:, :, 0]
    root = (rz[:, None] @ root.double()[..., None])[..., 0] + t[:, None]
    states = pose_state_from_motion(rot, root, torch.tensor(np.array(offsets, dtype=np.float64)), 30.0)
    return states.float(), r_o.float()


def object_points(anchor: AnchorPose, seed: int) -> np.ndarray:
    v, f = anchor.object.mesh()
    return sample_surface_points(v, f, DEFAULT_POINT_COUNT, seed=seed)


def generate_unit(unit: int, anchors: list[AnchorPose], model, config: DatasetConfig):
    """Grow the tree of one unit -> (InteractionShard or None, statistics dict)."""
    a_id = unit // config.trees_per_anchor
    seed = unit_seed(config.seed, unit)
    anchor = refit_anchor(anchors[a_id], np.random.default_rng(seed))
    sdf = object_sdf(anchor)
    gen = torch.Generator().manual_seed(seed)
    start = time.perf_counter()
    result = grow_tree(torch.from_numpy(anchor.rotations), torch.from_numpy(anchor.root), anchor.offsets, model,
                       sdf, gen, config.rollout, exclude_hands=anchor.action == "lift")
    n = result.root.shape[0]
    stats = {"unit": unit, "anchor_id": a_id, "anchor": anchor.name, "object": anchor.object.to_json(),
             "sequences": n, "leaves": result.leaves, "nodes": result.nodes, "pruned": result.pruned,
             "seconds": round(time.perf_counter() - start, 3)}
    if n == 0:
        return None, stats
    states, r_o = canonical_samples(result.rotations, result.root, result.joints, anchor.offsets)
    # the last frame is the anchor: how far (mm) does the stored state land from it?
    anchor_j = torch.from_numpy(anchor.joints()).double()

    last = states[:, -1, :66].double().reshape(n, 22, 3)
    target = torch.einsum("nij,kj->nki", r_o[:, :3, :3].double(), anchor_j) + r_o[:, None, :3, 3].double()
    stats["max_anchor_error_m"] = float((last - target).norm(dim=-1).max())
    shard = InteractionShard(
        states.numpy(), np.repeat(anchor.offsets[None].astype(np.float32), n, 0), np.zeros(n, np.int64),
        r_o.numpy(), np.full(n, a_id, np.int64), object_points(anchor, seed)[None],
        np.array([anchor.object.kind]), anchor.action)
    return shard, stats


def _write_json(path: Path, data) -> None:
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def prepare_dataset_dir(out: Path, anchors: list[AnchorPose], config: DatasetConfig, model_name: str = "matching") -> dict:
    out.mkdir(parents=True, exist_ok=True)
    (out / "train").mkdir(exist_ok=True)
    (out / "val").mkdir(exist_ok=True)
    manifest = {"format": "nifty-interaction-dataset", "version": 1, "action": config.action, "seed": config.seed,
                "trees_per_anchor": config.trees_per_anchor, "units": len(anchors) * config.trees_per_anchor,
                "model": model_name,
                "rollout": asdict(config.rollout),
                "anchors": [{"id": i, "name": a.name, "split": "val" if is_validation(a.name, config.val_fraction) else "train"}
                            for i, a in enumerate(anchors)]}
    path = out / "manifest.json"
    if path.exists():
        old = json.loads(path.read_text())
        keep = {k: old.get(k) for k in ("action", "seed", "trees_per_anchor", "anchors")}
        keep["model"] = old.get("model", "matching")  # datasets from before the CVAE were all matching
        if keep != {k: manifest[k] for k in keep}:
            raise InputError(f"{os.fspath(out)!r} holds a dataset made with other settings (action, seed, "
                             "trees, anchors or motion model): use another --out folder or delete it")
    else:
        _write_json(path, manifest)
        save_anchor_file(out / "anchors.json", anchors)
    return manifest


def shard_path(out: Path, manifest: dict, unit: int) -> Path:
    a_id = unit // manifest["trees_per_anchor"]
    return out / manifest["anchors"][a_id]["split"] / f"shard-{unit:05d}.npz"


def run_units(out: Path, anchors: list[AnchorPose], model, config: DatasetConfig, shard: tuple[int, int] = (0, 1),
              progress=None, started=None) -> dict:
    """Generate every unit of this process's share that is not yet on disk.
    ``started(pending)``: told how many units are left to grow, before the first;
    ``progress(unit, stats)``: after each."""
    manifest = prepare_dataset_dir(out, anchors, config, getattr(model, "name", "matching"))
    index, count = shard
    done = skipped = sequences = 0
    start = time.perf_counter()
    pending = []
    for unit in range(index, manifest["units"], count):
        path = shard_path(out, manifest, unit)
        if path.exists() or path.with_suffix(".empty").exists():
            skipped += 1
        else:
            pending.append((unit, path))
    if started is not None:
        started(len(pending))
    for unit, path in pending:
        data, stats = generate_unit(unit, anchors, model, config)
        _write_json(path.with_suffix(".json"), stats)
        if data is not None:
            data.save(path)
        else:  # an empty tree: a marker says the unit is done
            path.with_suffix(".empty").write_text("")
        done += 1
        sequences += stats["sequences"]
        if progress is not None:
            progress(unit, stats)
    return {"units_done": done, "units_skipped": skipped, "sequences": sequences,
            "seconds": time.perf_counter() - start}


def merge(out: Path) -> dict:
    """Check that every unit is done and write the dataset's summary (``summary.json``)."""
    manifest = json.loads((out / "manifest.json").read_text())
    missing, counts, anchors = [], {"train": 0, "val": 0}, {"train": set(), "val": set()}
    for unit in range(manifest["units"]):
        path = shard_path(out, manifest, unit)
        stats_path = path.with_suffix(".json")
        if not (path.exists() or path.with_suffix(".empty").exists()) or not stats_path.exists():
            missing.append(unit)
            continue
        st = json.loads(stats_path.read_text())
        split = path.parent.name
        counts[split] += st["sequences"]
        anchors[split].add(st["anchor_id"])
    summary = {"complete": not missing, "missing_units": missing, "sequences": counts,
               "anchors": {k: sorted(v) for k, v in anchors.items()}}
    _write_json(out / "summary.json", summary)
    return summary
