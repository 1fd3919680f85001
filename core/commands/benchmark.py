"""``python -m core benchmark [--scenes 500] [--out docs/benchmark] [--actions sit lift]
[--no-ablations] [--retrain]``: every table of the paper on our scenes and weights,
written as ``docs/benchmark/report.md`` (our numbers beside the paper's, the commands,
the weights' hashes, the machine and its times), ``results.json`` and PNG charts
(penetration against N_A, per-object bars, the number-of-samples curve).

Rows and tables: ``core.factory.evaluation.benchmark``; the report:
``core.factory.evaluation.report``; the ablations that need retraining (``--retrain``,
small scale on the CPU): ``core.factory.evaluation.retrain``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("benchmark", help="every table of the paper, written as docs/benchmark/report.md")
    p.add_argument("--actions", nargs="+", choices=("sit", "lift"), default=["sit", "lift"])
    p.add_argument("--scenes", type=int, default=500, help="scenes per action (the paper: 500)")
    p.add_argument("--samples", type=int, default=10, help="NIFTY's candidates per scene")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--weights", type=Path, default=None, help="one weights folder for every action (default: shipped)")
    p.add_argument("--out", type=Path, default=Path("docs/benchmark"))
    p.add_argument("--no-ablations", action="store_true", help="skip the field ablations")
    p.add_argument("--retrain", action="store_true",
                   help="also run the ablations that need retraining (anchor subsets, the object-frame field), "
                        "at the small scale --retrain-steps sets")
    p.add_argument("--retrain-only", action="store_true",
                   help="only the retraining ablations, added to the report already in --out (its results.json)")
    p.add_argument("--report-only", action="store_true",
                   help="rewrite report.md and the charts from the results.json already in --out (no runs)")
    p.add_argument("--retrain-data", type=Path, default=None,
                   help="--retrain: a dataset folder per action, as DIR_<action> (e.g. runs/data -> runs/data_sit)")
    p.add_argument("--retrain-steps", type=int, default=300, help="--retrain: field training steps per variant")
    p.add_argument("--retrain-scenes", type=int, default=20, help="--retrain: scenes per variant")
    p.add_argument("--retrain-variants", nargs="+", default=None, choices=("anchors", "local", "person", "frames"),
                   help="--retrain: which groups of variants (default all: anchor subsets, without our "
                        "nearest-surface features, the person's frame, the input frames)")
    p.add_argument("--threads", type=int, default=0)
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from core import threads
    from core.errors import InputError
    from core.factory.evaluation.benchmark import BenchmarkConfig, run_benchmark
    from core.factory.evaluation.report import write_report

    if args.scenes < 1 or args.samples < 1:
        raise InputError("--scenes and --samples must be at least 1")
    threads.apply_policy(args.threads or None)
    config = BenchmarkConfig(actions=tuple(args.actions), scenes=args.scenes, seed=args.seed, samples=args.samples,
                             ablations=not args.no_ablations, weights=str(args.weights) if args.weights else None)
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    command = "python -m core benchmark " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == [
        "benchmark"] else "python -m core benchmark"
    if args.report_only or args.retrain_only:
        import json

        try:
            results = json.loads((args.out / "results.json").read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"--retrain-only needs the results.json of an earlier run in {args.out}: {exc}") from exc
        if args.retrain_only:
            args.retrain = True
            results["retrain_command"] = command.strip()
        command = results.get("command", "python -m core benchmark")
    else:
        results = run_benchmark(config, log)
        results["command"] = command.strip()
    if args.retrain:
        from core.factory.evaluation.retrain import RetrainConfig, run_retrain

        if args.retrain_data is None:
            raise InputError("--retrain needs --retrain-data DIR (DIR_sit, DIR_lift: datasets of `python -m core data`)")
        variants = {} if args.retrain_variants is None else {"variants": tuple(args.retrain_variants)}
        results["retrain"] = run_retrain(RetrainConfig(actions=tuple(args.actions), data=str(args.retrain_data),
                                                       steps=args.retrain_steps, scenes=args.retrain_scenes,
                                                       seed=args.seed, samples=args.samples, weights=config.weights,
                                                       **variants),
                                         args.out, log)
    path = write_report(results, args.out, command.strip())
    print(f"{path}: {results['seconds'] / 60:.1f} min")
    return 0
