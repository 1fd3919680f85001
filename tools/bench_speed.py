"""Live speed (issue 18): wall time of the generation path, in-process, for the shipped
defaults against the settings before issue 18 and the paper's protocol, on the same
scenes in the same run (interleaved, medians), and where the time goes.

    .venv/bin/python tools/bench_speed.py [--action sit] [--scenes 5] [--repeats 3]
        [--threads auto|N] [--paper] [--profile] [--set NAME=K=V,K=V ...] [--json]
        [--weights DIR] [--reference-steps 4]

Every figure is one ``generate_interaction`` call (10 candidates, 150 frames, the
library scenes ``python -m core eval`` uses, front auto) plus reading the best motion
(finished: what the add-on keys). ``--paper`` adds the paper's protocol (1000 ancestral
steps, gradient through the denoiser; ~50 s a scene) on the first scene only, and the
ratio. ``--profile`` prints where the time goes per configuration (the path's parts,
timed by wrapping them: scene, denoiser forward, field forward, autograd backward, the
pose's forward kinematics in the surrogate, the sampler's ranking, recovery, smoothing,
the approach's collisions, jumps, finishing). ``--set``
adds a configuration: ``--set fewer=steps=4,guidance_iterations=2``. Where the weights
sample with a distilled denoiser (``defaults.json`` ``distilled``), a row "reference
sampler" runs the teacher on ``--reference-steps`` DDIM steps with the same settings (the
sampler the distilled one replaced). ``--weights DIR``: a folder holding sit/ and lift/
weights folders instead of the shipped ones.

It prints the machine's load (``os.getloadavg``) before and after: on a shared machine
say what else ran.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: the shipped settings before issue 18 (core/weights/<action>/defaults.json then)
BEFORE = dict(steps=10, guidance_iterations=5, guidance_max_step=1000, field_gradient="exact")


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def parse_set(spec: str) -> tuple[str, dict]:
    name, _, rest = spec.partition("=")
    values = {}
    for item in filter(None, rest.split(",")):
        k, _, v = item.partition("=")
        values[k] = _value(v)
    return name, values


class Profile:
    """Seconds spent in wrapped functions (exclusive of nothing: nested parts are
    reported on their own lines, see the module docstring)."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self.calls = defaultdict(int)
        self._patches = []

    def wrap(self, owner, attr: str, label: str):
        original = getattr(owner, attr)

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return original(*a, **k)
            finally:
                self.seconds[label] += time.perf_counter() - t0
                self.calls[label] += 1

        setattr(owner, attr, timed)
        self._patches.append((owner, attr, original))

    def undo(self):
        for owner, attr, original in reversed(self._patches):
            setattr(owner, attr, original)
        self._patches.clear()


@contextmanager
def profiled(profile: Profile):
    import torch

    import core.generate.path as path
    from core.diffusion.denoiser import Denoiser
    from core.field import model as field_model
    from core.guidance import FieldGuidance
    from core.guidance.contact import ContactRanked

    profile.wrap(path, "prepare_scene", "scene (front, points, conditions)")
    profile.wrap(Denoiser, "forward_encoded", "denoiser forward")
    profile.wrap(Denoiser, "encode_conditions", "denoiser condition encoding")
    profile.wrap(field_model.InteractionField, "predict", "field forward")
    profile.wrap(torch.autograd, "grad", "guidance backward (field and/or FK)")
    profile.wrap(FieldGuidance, "pose", "pose forward kinematics (guidance)")
    profile.wrap(ContactRanked, "rank", "sampler's ranking (energy, contact)")
    profile.wrap(path, "motions_from_states", "recovery (states -> motions)")
    profile.wrap(path, "smooth_motions", "smoothing in time")
    profile.wrap(path, "collision_penalty", "ranking: the approach's collisions")
    profile.wrap(path, "jump_penalty", "ranking: jumps")
    profile.wrap(path, "finish_motion", "finishing (seat, feet, legs, hands)")
    try:
        yield profile
    finally:
        profile.undo()


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--scenes", type=int, default=5)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", default="auto", help="'auto': core.threads' policy; N: torch.set_num_threads(N)")
    p.add_argument("--paper", action="store_true", help="also the paper's protocol on the first scene")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--no-before", action="store_true")
    p.add_argument("--set", action="append", default=[], metavar="NAME=K=V,K=V")
    p.add_argument("--json", action="store_true")
    p.add_argument("--weights", type=Path, default=None, help="a folder holding sit/ and lift/ weights folders")
    p.add_argument("--reference-steps", type=int, default=4,
                   help="the reference sampler's DDIM steps (the teacher's), where the weights are distilled")
    args = p.parse_args(argv)

    load_start = os.getloadavg()
    from core import threads

    threads.prefer_passive_waiting()  # before torch loads, as python -m core and the add-on do
    t_import = time.perf_counter()
    import numpy as np
    import torch

    from core.commands.eval import make_scenes
    from core.factory.evaluation.protocol import EvalRun
    from core.generate import generate_interaction, load_models
    from core.generate.settings import GenerationSettings

    t_import = time.perf_counter() - t_import
    used = threads.apply_policy() if args.threads == "auto" else threads.apply_policy(int(args.threads))
    models = load_models(args.action, str(args.weights / args.action) if args.weights else None)
    shipped = models.settings
    configs = {"shipped defaults": shipped}
    if shipped.distilled:
        configs["reference sampler"] = replace(shipped, distilled=False, steps=args.reference_steps)
    if not args.no_before:
        configs["before issue 18"] = replace(shipped, **BEFORE)
    for spec in args.set:
        name, values = parse_set(spec)
        configs[name] = replace(shipped, **values)
    scenes = make_scenes(args.action, args.scenes, 0, None, models)
    run = EvalRun(samples=10, front="auto")

    def one(settings, i) -> float:
        m = replace(models, settings=settings)
        t0 = time.perf_counter()
        result = generate_interaction(scenes[i].request(args.action, run.seed + i, run.samples, run.front), models=m)
        result.best_motion  # noqa: B018 - the kept candidate, finished
        return time.perf_counter() - t0

    for settings in configs.values():  # warm-up (first calls allocate, caches fill)
        one(settings, 0)
    walls = {name: [] for name in configs}
    profiles = {name: Profile() for name in configs}
    for _ in range(args.repeats):
        for i in range(len(scenes)):
            for name, settings in configs.items():  # interleaved: the same load for every row
                if args.profile:
                    with profiled(profiles[name]):
                        walls[name].append(one(settings, i))
                else:
                    walls[name].append(one(settings, i))
    out = {"action": args.action, "threads": used, "scenes": len(scenes), "repeats": args.repeats,
           "load_before": [round(x, 2) for x in load_start], "import_s": round(t_import, 2), "rows": {}}
    for name, w in walls.items():
        s = configs[name]
        out["rows"][name] = {"median_s": float(np.median(w)), "min_s": float(np.min(w)), "max_s": float(np.max(w)),
                             "runs": len(w), "steps": s.steps, "iterations": s.guidance_iterations,
                             "guidance_max_step": s.guidance_max_step, "field_gradient": s.field_gradient}
    if args.paper:
        paper = GenerationSettings.reference(shipped)
        t = one(paper, 0)
        out["rows"]["paper protocol (1 scene)"] = {"median_s": t, "min_s": t, "max_s": t, "runs": 1,
                                                   "steps": 1000, "iterations": 1, "guidance_max_step": 1000,
                                                   "field_gradient": "exact (through the denoiser)"}
        base = out["rows"]["shipped defaults"]["median_s"]
        out["paper_over_shipped"] = t / base
    if args.profile:
        out["profile_ms_per_call"] = {
            name: {label: 1000 * sec / len(walls[name]) for label, sec in sorted(prof.seconds.items(), key=lambda kv: -kv[1])}
            for name, prof in profiles.items()}
    out["load_after"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.action}: {len(scenes)} library scenes x {args.repeats}, 10 candidates, front auto, "
          f"torch threads {used}; load before {out['load_before']}, after {out['load_after']}")
    print(f"{'configuration':34}{'median s':>10}{'min':>8}{'max':>8}  steps iters max_step field_gradient")
    for name, r in out["rows"].items():
        print(f"{name:34}{r['median_s']:10.3f}{r['min_s']:8.3f}{r['max_s']:8.3f}  {r['steps']:5} {r['iterations']:5} "
              f"{r['guidance_max_step']:8} {r['field_gradient']}")
    if "paper_over_shipped" in out:
        print(f"paper protocol / shipped defaults: {out['paper_over_shipped']:.0f}x")
    if args.profile:
        for name, parts in out["profile_ms_per_call"].items():
            print(f"\nwhere the time goes, {name} (ms per generation; nested parts overlap: the backward "
                  f"includes the FK's backward, FK forward is inside the field and surrogate passes)")
            for label, ms in parts.items():
                print(f"  {label:44}{ms:8.1f}")
            print(f"  {'total wall (median)':44}{1000 * out['rows'][name]['median_s']:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
