"""The command line's wall time (issue 18): ``python -m core sample`` end to end, run
after run, alternated in each round with a bare ``import torch`` (ended the same way,
``os._exit``, so neither pays the interpreter's teardown of torch).

    .venv/bin/python tools/bench_cli.py [--runs 10] [--action sit] [--mesh FILE]
        [--tree DIR ...] [--no-bytecode-cache]

Prints, per tree (default: this checkout), the median, fastest and slowest wall of the
command, and "own": each run less its round's torch import, the part of the wall that is
the command's own (its imports, loading the weights, generating, writing; the bare import
runs with the garbage collector on, the command's without, so "own" credits the command
with that 0.1-0.2 s too). On the development machine torch's import alone swings from 1.3
to 3.4 s within minutes, so only rows from the same run compare. ``--tree`` runs other checkouts (each its own ``core``, this
interpreter) in the same rounds: before-and-after tables. The mesh defaults to a
45 cm stool written to a temporary folder. The load average is printed before and after.

Python's bytecode cache: by default the command runs as it does on a user's machine from
its second run on, with core's compiled modules cached (a first, untimed run per tree
writes them to the tree's ``__pycache__`` folders, even where ``PYTHONDONTWRITEBYTECODE``
is set, as on the development machine). ``--no-bytecode-cache`` runs a copy of each
tree's ``core`` with nothing cached and nothing written: every run compiles core's
modules from source (0.07 s more on the development machine), as every run there did
before this option (``PYTHONDONTWRITEBYTECODE=1`` is set in its environment).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TORCH_ONLY = "import torch, os; os._exit(0)"


def write_stool(folder: Path) -> Path:
    """A 45 cm cube standing on the floor, as an OBJ."""
    import trimesh

    box = trimesh.creation.box(extents=(0.45, 0.45, 0.45))
    box.apply_translation([0.0, 0.0, 0.225])
    path = folder / "stool.obj"
    box.export(path)
    return path


def timed(cmd: list[str], cwd: Path, env: dict) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} in {cwd} failed ({done.returncode}):\n{done.stderr}")
    return wall


def _prepared(tree: Path, scratch: Path, no_cache: bool) -> tuple[Path, dict]:
    """(the folder to run in, the environment) for a tree: the tree itself, its bytecode
    written; or, with ``no_cache``, a fresh copy of its core that nothing is written to."""
    env = dict(os.environ)
    if not no_cache:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPATH"] = str(tree)
        return tree, env
    shutil.copytree(tree / "core", scratch / "core", ignore=shutil.ignore_patterns("__pycache__"))
    env.update(PYTHONDONTWRITEBYTECODE="1", PYTHONPATH=str(scratch))
    return scratch, env


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--mesh", type=Path, default=None, help="default: a 45 cm stool")
    p.add_argument("--tree", type=Path, action="append", default=[], help="a checkout to run (default: this one)")
    p.add_argument("--no-bytecode-cache", action="store_true",
                   help="compile core's modules on every run (a fresh copy of core, nothing written)")
    args = p.parse_args(argv)
    if args.runs < 1:
        p.error("--runs must be at least 1")
    trees = list(dict.fromkeys(t.resolve() for t in args.tree)) or [REPO]   # each tree once, in order
    print(f"load before {os.getloadavg()[0]:.2f}; {args.runs} rounds, each: "
          + ", ".join([str(t) for t in trees] + ["import torch"])
          + ("; core compiled on every run" if args.no_bytecode_cache else "; core's bytecode cached"))
    walls = {t: [] for t in trees}
    own = {t: [] for t in trees}
    torch_walls = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        mesh = args.mesh.resolve() if args.mesh else write_stool(tmp)
        runs_in = {tree: _prepared(tree, tmp / f"tree{i}", args.no_bytecode_cache) for i, tree in enumerate(trees)}
        cmd = [sys.executable, "-m", "core", "sample", "--action", args.action, "--mesh", str(mesh),
               "--samples", "10", "--seed", "0", "--out", str(tmp / "motion.npz")]
        for round_ in range(-1, args.runs):   # round -1 is untimed: it writes any bytecode cache, warms the disk's
            # the order turns each round, so that no tree always runs right after torch alone
            order = [None] + trees
            order = order[round_ % len(order):] + order[:round_ % len(order)]
            wall = {}
            for tree in order:
                wall[tree] = (timed([sys.executable, "-c", TORCH_ONLY], tmp, dict(os.environ)) if tree is None
                              else timed(cmd, runs_in[tree][0], runs_in[tree][1]))
            if round_ >= 0:
                torch_walls.append(wall[None])
                for tree in trees:
                    walls[tree].append(wall[tree])
                    own[tree].append(wall[tree] - wall[None])
    print(f"load after {os.getloadavg()[0]:.2f}")
    print(f"{'':40s}{'median':>8s}{'fastest':>9s}{'slowest':>9s}{'own (median)':>14s}")
    label = {t: str(t) if [u.name for u in trees].count(t.name) > 1 else t.name for t in trees}
    for tree in trees:
        w = walls[tree]
        print(f"{'python -m core sample ' + label[tree]:40s}{statistics.median(w):8.2f}{min(w):9.2f}{max(w):9.2f}"
              f"{statistics.median(own[tree]):14.2f}")
    print(f"{'import torch alone':40s}{statistics.median(torch_walls):8.2f}{min(torch_walls):9.2f}"
          f"{max(torch_walls):9.2f}")
    for tree in trees:
        print(f"  {label[tree]}: " + " ".join(f"{x:.2f}" for x in walls[tree]))
    print("  import torch: " + " ".join(f"{x:.2f}" for x in torch_walls))
    return 0


if __name__ == "__main__":
    sys.exit(main())
