"""The recipe that produces the shipped default weights (core/weights/<action>/) from a
synthetic dataset (``python -m core data``), resumable step by step.

    .venv/bin/python tools/train_defaults.py --action sit --data DATA_DIR --run RUN_DIR \
        [--steps 8000] [--field-steps 4000] [--threads 1] [--install]

DATA_DIR is what ``python -m core data --out DATA_DIR`` wrote (``train/`` and ``val/``).

1. the denoiser on DATA_DIR/train (AdamW 1e-4, batch 32; resumable: run again to
   continue, ``--steps N`` stops at / exports step N);
2. the offset field and the single-distance ablation (one-cycle, bank from a seeded
   sample of the training motions denoised once by the trained model), and the
   nearest-anchor ablation (the distinct last poses);
3. ``python -m core eval`` on 100 scenes from DATA_DIR/val, written to RUN_DIR/eval.json;
4. with ``--distill-steps N``: the denoiser distilled to half of ``--teacher-steps`` DDIM
   steps (``python -m core train distill``, its run in RUN_DIR/distill), saved into
   RUN_DIR as ``denoiser_distilled`` (sampled with where ``defaults.json`` says
   ``"distilled": true`` and ``steps`` is half the teacher's);
5. with ``--install``: the weights copied into core/weights/<action>/ (hashes.json
   rewritten by ``save_component``).

GPU: add ``--device cuda`` (and ``--batch 256``, more steps); under
``torchrun --nproc_per_node N`` each train step runs DDP over N GPUs (NCCL).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIELDS = (("offset", "field"), ("distance", "field_distance"), ("nearest_anchor", "field_nearest_anchor"))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--action", choices=("sit", "lift"), required=True)
    p.add_argument("--data", type=Path, required=True, help="dataset folder with train/ and val/")
    p.add_argument("--run", type=Path, required=True, help="run folder (checkpoints, weights, eval.json)")
    p.add_argument("--steps", type=int, default=8000)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--field-steps", type=int, default=4000)
    p.add_argument("--distance-steps", type=int, default=None, help="the single-distance ablation (default: --field-steps)")
    p.add_argument("--field-lr", type=float, default=5e-4)
    p.add_argument("--local", action="store_true",
                   help="learned fields also see each pose point's vector to its nearest object point "
                        "(an experiment; the shipped fields do not)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    p.add_argument("--scenes", type=int, default=100)
    p.add_argument("--skip-eval", action="store_true")
    p.add_argument("--install", action="store_true", help="copy the weights into core/weights/<action>/")
    p.add_argument("--distill-steps", type=int, default=0,
                   help="also distil the denoiser to half the teacher's steps, this many steps (0: not)")
    p.add_argument("--teacher-steps", type=int, default=4, help="the teacher's DDIM steps the distillation halves")
    args = p.parse_args(argv)
    py = [sys.executable, "-m", "core"]
    common = ["--action", args.action, "--data", str(args.data / "train"), "--threads", str(args.threads),
              "--device", args.device]
    run = args.run
    subprocess.run(py + ["train", "denoiser", *common, "--out", str(run), "--steps", str(args.steps),
                         "--batch", str(args.batch)], check=True, cwd=REPO)
    for kind, name in FIELDS:
        if (run / f"{name}.pt").exists():
            continue  # finished earlier (a field's own checkpoint resumes an unfinished one)
        steps = args.distance_steps if kind == "distance" and args.distance_steps else args.field_steps
        subprocess.run(py + ["train", "field", *common, "--out", str(run), "--denoiser", str(run), "--kind", kind,
                             "--steps", str(steps), "--batch", "64", "--lr", str(args.field_lr),
                             *(["--local"] if args.local and kind != "nearest_anchor" else [])],
                       check=True, cwd=REPO)
    if args.distill_steps:
        subprocess.run(py + ["train", "distill", *common, "--teacher", str(run), "--teacher-steps",
                             str(args.teacher_steps), "--out", str(run / "distill"), "--weights-dir", str(run),
                             "--steps", str(args.distill_steps), "--batch", str(args.batch), "--lr", "5e-5"],
                       check=True, cwd=REPO)
    if not args.skip_eval:
        with open(run / "eval.json", "w") as out:
            subprocess.run(py + ["eval", "--action", args.action, "--scenes", str(args.scenes), "--data",
                                 str(args.data / "val"), "--weights", str(run), "--ablations", "--json",
                                 "--threads", str(max(1, args.threads))], check=True, cwd=REPO, stdout=out)
    if args.install:
        install(run, REPO / "core" / "weights" / args.action)
    return 0


def install(run: Path, weights: Path) -> None:
    """Copy a run's weights (every component in its hashes.json) into ``weights``."""
    import json

    hashes = json.loads((run / "hashes.json").read_text())
    weights.mkdir(parents=True, exist_ok=True)
    for file in hashes:
        name = file.removesuffix(".pt")
        for suffix in (".pt", ".json"):
            if (run / f"{name}{suffix}").exists():
                shutil.copy2(run / f"{name}{suffix}", weights / f"{name}{suffix}")
    current = json.loads((weights / "hashes.json").read_text()) if (weights / "hashes.json").exists() else {}
    current.update(hashes)
    (weights / "hashes.json").write_text(json.dumps(current, indent=2, sort_keys=True) + "\n")


if __name__ == "__main__":
    sys.exit(main())
