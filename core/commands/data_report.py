"""``python -m core data-report DIR [--json] [--plots DOCS_DIR]``: what a synthetic
dataset holds and how good it is (see ``core.factory.rollout.report``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("data-report", help="counts, prune reasons, distances, foot skating, penetration of a dataset")
    p.add_argument("dir", type=Path)
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--plots", type=Path, default=None, help="write data_<action>_tree.png, data_<action>_examples.png and data_<action>_starts.png here")
    p.add_argument("--sample", type=int, default=600, help="sequences sampled for the per-motion metrics")
    p.add_argument("--surface-sample", type=int, default=120,
                   help="of those, sequences scored on the body surface (approach penetration, last-frame D2O)")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from core.errors import InputError
    from core.factory.rollout.report import _shard_files, _unit_files, data_report, plot_starts, plot_stick_figures, plot_tree

    if not _unit_files(args.dir):
        raise InputError(f"no dataset units under {str(args.dir)!r} (expected train/ and val/ with shard-*.json)")
    report = data_report(args.dir, sample=args.sample, surface_sample=args.surface_sample)
    if args.plots is not None and _shard_files(args.dir):  # an all-empty dataset has no tree to draw
        args.plots.mkdir(parents=True, exist_ok=True)
        files = _shard_files(args.dir)
        biggest = max(files, key=lambda p: json.loads(p.with_suffix(".json").read_text())["sequences"])
        action = json.loads((args.dir / "manifest.json").read_text())["action"]
        plot_tree(biggest, args.plots / f"data_{action}_tree.png")
        plot_stick_figures(biggest, args.plots / f"data_{action}_examples.png")
        plot_starts(args.dir, args.plots / f"data_{action}_starts.png")
        report["plots"] = [str(args.plots / f"data_{action}_{name}.png") for name in ("tree", "examples", "starts")]
    if args.json:
        print(json.dumps(report))
    else:
        for k, v in report.items():
            print(f"{k}: {json.dumps(v)}")
    return 0
