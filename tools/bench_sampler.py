"""Wall time and peak memory of the sampler: the defaults (10 guided candidates,
150 frames, DDIM) against the paper's protocol (1000 ancestral steps, gradient through
the denoiser), on a few seeded test scenes, with their metric rows side by side.

    .venv/bin/python tools/bench_sampler.py --action sit [--scenes 3] [--threads 2] [--skip-paper]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    from dataclasses import replace

    from core.factory.evaluation.protocol import EvalRun, evaluate_scenes, summary_row
    from core.generate import GenerationRequest, generate_interaction, load_models
    from core.factory.data.standin import Box, box_mesh

    p = argparse.ArgumentParser()
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--scenes", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--data", type=Path, default=None, help="dataset split for the scenes (default: library objects)")
    p.add_argument("--skip-paper", action="store_true")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    models = load_models(args.action)
    d = models.settings

    # 1. the user-facing call, end to end (mesh -> 10 candidates), per scene
    verts, faces = box_mesh([Box((0.0, 0.0, 0.23), (0.45, 0.45, 0.46))])
    generate_interaction(GenerationRequest(args.action, verts, faces, num_samples=2, steps=2))  # warm-up
    walls = []
    for s in range(args.scenes):
        t0 = time.perf_counter()
        generate_interaction(GenerationRequest(args.action, verts + [s * 0.3, 0.0, 0.0], faces, num_samples=10, seed=s))
        walls.append(time.perf_counter() - t0)
    rss_default = peak_rss_mb()
    out = {"action": args.action, "threads": args.threads, "defaults": {"steps": d.steps, "alpha": d.guidance, "cfg": d.cfg},
           "generate_interaction_10_candidates_s": walls, "peak_rss_mb_after_defaults": rss_default}

    # 2. metric rows on the same scenes: defaults vs the paper's protocol
    from core.commands.eval import make_scenes

    scenes = make_scenes(args.action, args.scenes, 0, args.data, models)
    run = EvalRun(samples=10)
    fast = summary_row(evaluate_scenes(models, scenes, args.action, run))
    out["defaults_row"] = fast
    if not args.skip_paper:
        paper_models = replace(models, settings=type(d).reference(d))
        paper = summary_row(evaluate_scenes(paper_models, scenes, args.action, run))
        out["paper_row"] = paper
        out["paper_over_defaults_time_ratio"] = paper["seconds_per_scene"] / fast["seconds_per_scene"]
    out["peak_rss_mb"] = peak_rss_mb()
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{args.action}: generate_interaction, 10 candidates x 150 frames, {d.steps} DDIM steps, "
              f"{args.threads} threads: " + ", ".join(f"{w:.2f} s" for w in walls) + f"  (median {np.median(walls):.2f} s)")
        print(f"peak RSS after the defaults: {rss_default:.0f} MB; at the end: {out['peak_rss_mb']:.0f} MB")
        from core.commands.eval import format_table

        table = {f"defaults ({args.scenes} scenes)": fast}
        if "paper_row" in out:
            table["paper protocol"] = out["paper_row"]
        print(format_table(table))
        if "paper_row" in out:
            print(f"time ratio paper / defaults: {out['paper_over_defaults_time_ratio']:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
