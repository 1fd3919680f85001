"""Thread policy measurement (issue 18): 10-candidate generations (the shipped defaults)
in a fresh process per setting -- torch's own default (one thread per core, OpenMP
spinning), 1 thread, 2 threads with OpenMP told not to spin, and core.threads' policy --
each on the machine as it is and with a competing CPU-bound process (a busy loop per
``--competitors``) started beside it.

    .venv/bin/python tools/bench_threads.py [--runs 5] [--competitors 1] [--action sit]

Prints the median seconds per generation and the slowdown with competition. The load
average is printed too: on a shared machine the "quiet" row is only as quiet as that.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, os, sys, time
sys.path.insert(0, {repo!r})
mode = {mode!r}
if mode == "policy":
    from core import threads
    threads.prefer_passive_waiting()
import torch
if mode == "policy":
    n = threads.apply_policy()
elif mode.startswith("t"):
    torch.set_num_threads(int(mode[1:].split("-")[0]))
from core.generate import GenerationRequest, generate_interaction
from core.objects.library import make_object
obj = make_object("chair" if {action!r} == "sit" else "box", 1)
import numpy as np
v, f = np.asarray(obj.vertices, np.float64) + [0.0, 2.0, 0.0], np.asarray(obj.faces)
generate_interaction(GenerationRequest({action!r}, v, f, num_samples=10, seed=0)).best_motion
ts = []
for s in range({runs}):
    t0 = time.perf_counter()
    generate_interaction(GenerationRequest({action!r}, v, f, num_samples=10, seed=s + 1)).best_motion
    ts.append(time.perf_counter() - t0)
print(json.dumps({{"threads": torch.get_num_threads(), "walls": ts}}))
"""

MODES = {
    "torch default (all cores, OpenMP spinning)": ("default", {}),
    "2 threads, OMP_WAIT_POLICY=PASSIVE": ("t2", {"OMP_WAIT_POLICY": "PASSIVE"}),
    "1 thread": ("t1", {}),
    "core.threads policy": ("policy", {}),
}


def run_child(mode: str, env_extra: dict, runs: int, action: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY", "NIFTY_THREADS")}
    env.update(env_extra)
    code = CHILD.format(repo=str(REPO), mode=mode, runs=runs, action=action)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=1200)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    import numpy as np

    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--competitors", type=int, default=1)
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rows = {}
    for label, (mode, env) in MODES.items():
        for busy in (False, True):
            procs = []
            if busy:
                procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.competitors)]
                time.sleep(0.5)
            load = os.getloadavg()[0]
            try:
                r = run_child(mode, env, args.runs, args.action)
            finally:
                for pr in procs:
                    pr.kill()
                    pr.wait()
            rows.setdefault(label, {})["busy" if busy else "as is"] = {
                "median_s": float(np.median(r["walls"])), "threads": r["threads"], "load1": round(load, 2)}
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{args.action}, 10 candidates, shipped defaults, median of {args.runs}; "
          f"'+busy' = {args.competitors} extra busy-loop process(es) beside it")
    print(f"{'setting':46}{'threads':>8}{'as is s':>10}{'load':>6}{'+busy s':>10}{'load':>6}{'slowdown':>10}")
    for label, r in rows.items():
        a, b = r["as is"], r["busy"]
        print(f"{label:46}{a['threads']:8}{a['median_s']:10.3f}{a['load1']:6.1f}{b['median_s']:10.3f}{b['load1']:6.1f}"
              f"{b['median_s'] / a['median_s']:9.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
