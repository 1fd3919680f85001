"""``python -m core data``: synthetic interaction datasets from tree rollouts.

    python -m core data --action sit --out DIR [--anchors FILE] [--shard I/N] [--seed S]
                        [--trees-per-anchor T] [--model matching]
    python -m core data --merge --out DIR

``--anchors``: a reviewed list (.csv: clip, frame, action, notes; default: the shipped
core/factory/anchors/anchors.csv, each row also mirrored) or an anchor file (.json, the format
in core/factory/anchors/anchor.py). Reruns skip finished shards; ``--shard I/N`` lets N
processes split the work (run them on the same --out), and ``--merge`` checks that all
are done and writes DIR/summary.json. Read a split with
``core.factory.data.shard.load_dataset_dir(DIR / "train")`` (or ``"val"``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("data", help="generate a synthetic sit/lift dataset by tree rollouts")
    p.add_argument("--action", choices=("sit", "lift"))
    p.add_argument("--out", type=Path, required=True, help="dataset folder")
    p.add_argument("--anchors", type=Path, default=None, help="anchor list (.csv) or anchor file (.json)")
    p.add_argument("--shard", default="0/1", help="I/N: this process does units k with k %% N == I")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trees-per-anchor", type=int, default=3)
    p.add_argument("--max-anchors", type=int, default=None, help="use only the first anchors (quick runs)")
    p.add_argument("--model", choices=("matching", "humor"), default="matching",
                   help="time-reversed motion model: reverse motion matching (default) or the HuMoR-style CVAE")
    p.add_argument("--humor-weights", type=Path, default=None,
                   help="--model humor: folder of humor.pt (default: the shipped core/weights/humor)")
    p.add_argument("--merge", action="store_true", help="check completeness and write summary.json")
    p.add_argument("--mocap-dir", type=Path, default=None)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(handler=_run)


def _parse_shard(text: str) -> tuple[int, int]:
    from core.errors import InputError

    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise InputError(f"--shard must look like I/N (e.g. 0/2), got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise InputError(f"--shard I/N needs 0 <= I < N, got {text!r}")
    return i, n


def load_anchors(action: str, anchors_path: Path | None, mocap_dir: Path | None = None, max_anchors: int | None = None):
    from core.factory.anchors.anchor import anchors_from_list, load_anchor_file
    from core.factory.anchors.detect import read_anchor_list

    if anchors_path is not None and anchors_path.suffix.lower() == ".json":
        anchors = [a for a in load_anchor_file(anchors_path) if a.action == action]
    else:
        from core.factory.mocap.cached_set import load_mocap_dataset

        rows = read_anchor_list(anchors_path) if anchors_path is not None else None
        anchors = anchors_from_list(load_mocap_dataset(mocap_dir), rows, action=action)
    return anchors[:max_anchors] if max_anchors else anchors


def build_model(name: str, mocap_dir: Path | None = None, humor_weights: Path | None = None):
    import torch

    torch.set_num_threads(1)
    if name == "humor":
        from core.factory.prior.humor.reverse_model import HumorReverseModel
        from core.factory.prior.humor.weights import load_humor

        folder = humor_weights or Path(__file__).resolve().parents[1] / "weights" / "humor"
        return HumorReverseModel(load_humor(folder))
    from core.factory.mocap.cached_set import load_mocap_dataset
    from core.factory.prior.database import MotionDatabase
    from core.factory.prior.matching import ReverseMotionMatching

    return ReverseMotionMatching(MotionDatabase.from_mocap(load_mocap_dataset(mocap_dir)))


def _run(args: argparse.Namespace) -> int:
    from core.errors import InputError
    from core.factory.rollout.dataset import DatasetConfig, merge, rollout_config, run_units

    if args.merge:
        if not args.out.is_dir():
            raise InputError(f"--merge --out {args.out}: no such dataset folder")
        summary = merge(args.out)
        print(f"{args.out}: {'complete' if summary['complete'] else 'INCOMPLETE'}; sequences {summary['sequences']}; "
              f"missing units {summary['missing_units'][:20]}")
        return 0 if summary["complete"] else 1
    if args.action is None:
        raise InputError("--action sit|lift is needed (or --merge)")
    shard = _parse_shard(args.shard)
    start = time.perf_counter()
    anchors = load_anchors(args.action, args.anchors, args.mocap_dir, args.max_anchors)
    if not anchors:
        raise InputError(f"no {args.action} anchors to grow from")
    model = build_model(args.model, args.mocap_dir, args.humor_weights)
    config = DatasetConfig(args.action, args.seed, args.trees_per_anchor, rollout=rollout_config(args.action))

    from core.factory.progress import Progress

    bar = Progress(0, f"data {args.action}", unit="unit", enabled=False if args.quiet else None)
    grown = [0]

    def started(pending):
        bar.total = pending

    def progress(unit, stats):
        grown[0] += stats["sequences"]
        if not args.quiet:
            bar.write(f"unit {unit}: {stats['anchor']} {stats['sequences']} sequences in {stats['seconds']:.1f} s")
        bar.update(1, postfix=f"{grown[0]} sequences")

    with bar:
        res = run_units(args.out, anchors, model, config, shard, progress, started)
    minutes = (time.perf_counter() - start) / 60
    print(f"{args.out}: {res['units_done']} units done, {res['units_skipped']} already there, "
          f"{res['sequences']} sequences, {res['sequences'] / max(minutes, 1e-9):.0f} sequences/minute "
          f"({minutes:.1f} min incl. setup)")
    return 0
