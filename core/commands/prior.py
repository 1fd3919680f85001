"""``python -m core prior-train`` and ``python -m core prior-eval``: the HuMoR-style
reverse-time CVAE (``core.factory.prior.humor``), one of the two motion models behind
the synthetic data's tree rollouts.

    python -m core prior-train --out RUN_DIR [--mocap DIR] [--steps N]   # resumable
    python -m core prior-eval --weights RUN_DIR [--mocap DIR] [--rollouts 20] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path


def _default_mocap() -> str | None:
    from core.factory.mocap.cached_set import default_mocap_dir

    d = default_mocap_dir()
    return os.fspath(d) if d is not None else None


def add_parser(sub) -> None:
    from core.factory.prior.humor.config import HumorConfig, HumorTrainConfig

    defaults, mdefaults = HumorTrainConfig(), HumorConfig()
    p = sub.add_parser("prior-train", help="train the reverse-time CVAE (HuMoR-style) on the CMU clips")
    p.add_argument("--mocap", default=None, help="folder of CMU BVH clips (default ../shared/mocap/cmu)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, weights); the same folder resumes")
    p.add_argument("--steps", type=int, default=defaults.steps)
    p.add_argument("--batch", type=int, default=defaults.batch_size)
    p.add_argument("--seq-len", type=int, default=defaults.seq_len)
    p.add_argument("--lr", type=float, default=defaults.lr)
    p.add_argument("--kl-weight", type=float, default=defaults.kl_weight)
    p.add_argument("--hidden", type=int, default=mdefaults.hidden)
    p.add_argument("--latent", type=int, default=mdefaults.latent)
    p.add_argument("--max-clips", type=int, default=0)
    p.add_argument("--log-every", type=int, default=defaults.log_every)
    p.add_argument("--checkpoint-every", type=int, default=defaults.checkpoint_every)
    p.add_argument("--seed", type=int, default=defaults.seed)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    p.set_defaults(handler=_run_train)

    e = sub.add_parser("prior-eval", help="roll the reverse-time CVAE out from the sitting anchors and score it")
    e.add_argument("--weights", type=Path, required=True, help="folder of humor.pt (a run or core/weights/humor)")
    e.add_argument("--mocap", type=Path, default=None, help="folder of CMU BVH clips (default ../shared/mocap/cmu)")
    e.add_argument("--rollouts", type=int, default=20)
    e.add_argument("--goal", action="store_true", help="a trajectory goal 3 m in front of each anchor")
    e.add_argument("--threads", type=int, default=1)
    e.add_argument("--json", action="store_true")
    e.set_defaults(handler=_run_eval)


def _run_train(a: argparse.Namespace) -> int:
    from core.errors import InputError
    from core.factory.mocap.cached_set import load_mocap_dataset
    from core.factory.prior.humor.config import HumorConfig, HumorTrainConfig
    from core.factory.prior.humor.data import ReversedClips
    from core.factory.prior.humor.training import train_humor

    mocap = a.mocap or _default_mocap()
    if mocap is None:
        raise InputError("no --mocap folder given and ../shared/mocap/cmu not found")
    config = replace(HumorTrainConfig(), steps=a.steps, batch_size=a.batch, seq_len=a.seq_len, lr=a.lr,
                     kl_weight=a.kl_weight, max_clips=a.max_clips, log_every=a.log_every,
                     checkpoint_every=a.checkpoint_every, seed=a.seed, threads=a.threads, device=a.device)
    model_config = replace(HumorConfig(), hidden=a.hidden, latent=a.latent)
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    clips = ReversedClips.from_mocap(load_mocap_dataset(mocap), config.categories, mirror=config.mirror,
                                     max_clips=config.max_clips)
    print(f"{clips.frames} reversed frames ({len(clips.lengths)} clips with mirrors)")
    train_humor(clips, model_config, config, a.out)
    return 0


def _run_eval(args: argparse.Namespace) -> int:
    from core.factory.anchors.detect import read_anchor_list
    from core.factory.mocap.cached_set import load_mocap_dataset
    from core.factory.prior.humor.anchor_rollouts import evaluate_rollouts
    from core.factory.prior.humor.weights import load_humor

    import torch

    torch.set_num_threads(args.threads)
    dataset = load_mocap_dataset(args.mocap)
    clips = {c.info.clip for c in dataset.clips}
    rows = [r for r in read_anchor_list() if r.action == "sit" and r.clip in clips][: args.rollouts]
    report = evaluate_rollouts(load_humor(args.weights), dataset, rows, 3.0 if args.goal else None)
    print(json.dumps(report) if args.json else json.dumps(report["summary"], indent=1))
    return 0
