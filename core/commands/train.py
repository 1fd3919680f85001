"""``python -m core train denoiser|field ...``: train the diffusion model or the field.

    python -m core train denoiser --action sit --data DATASET_DIR --out RUN_DIR --steps 3000
    python -m core train field --action sit --data DATASET_DIR --denoiser RUN_DIR --out RUN_DIR
    torchrun --nproc_per_node 2 -m core.commands.train denoiser ...      (DDP, gloo on CPU)

    python -m core train distill --action sit --data DATASET_DIR --teacher core/weights/sit --out RUN_DIR

``--data standin`` builds the CMU stand-in dataset (``core.factory.data.standin``)
instead of reading issue 4's shards. The run folder gets ``checkpoint.pt`` (resumable:
run the same command again), then the weights (``denoiser.pt``/``field.pt`` + config
JSON + ``hashes.json``). ``--weights-dir`` also writes them there (e.g. core/weights/sit).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the denoiser or the interaction field")
    _configure(p)
    p.set_defaults(handler=_run)


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("component", choices=("denoiser", "field", "cvae", "distill"),
                   help="cvae: the Cond. VAE baseline (core.factory.baselines; --d-model/--layers/--patch apply); "
                        "distill: a denoiser taking half the teacher's steps (--teacher)")
    p.add_argument("--action", choices=("sit", "lift"), required=True)
    p.add_argument("--data", default="standin", help="dataset folder of shard-*.npz, or 'standin' (CMU stand-in)")
    p.add_argument("--out", type=Path, required=True, help="run folder (checkpoint, weights)")
    p.add_argument("--weights-dir", type=Path, default=None, help="also save the final weights here")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--lr", type=float, default=None, help="denoiser: 1e-4 (AdamW); field: one-cycle peak 5e-5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=0, help="torch threads per process (0: torch's default)")
    p.add_argument("--checkpoint-every", type=int, default=100)
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu",
                   help="cuda: train on the GPU (under torchrun: one GPU per process, NCCL)")
    # denoiser size
    p.add_argument("--d-model", type=int, default=192)
    p.add_argument("--layers", type=int, default=4)
    p.add_argument("--patch", type=int, default=5)
    p.add_argument("--dropout", type=float, default=0.1)
    p.add_argument("--heads", type=int, default=4)
    # field
    p.add_argument("--denoiser", type=Path, default=None, help="field: folder with the trained denoiser weights")
    p.add_argument("--kind", choices=("offset", "distance", "nearest_anchor"), default="offset")
    p.add_argument("--bank-motions", type=int, default=None,
                   help="field: training motions the bank is built from (0 = all; default 4000)")
    p.add_argument("--scale-jitter", type=float, default=None,
                   help="field: scale the pose and the object together by 1 +- this (default 0)")
    p.add_argument("--near-share", type=float, default=None,
                   help="field: share of each batch that is a valid pose moved a little (default 0)")
    p.add_argument("--markers", type=int, default=0,
                   help="field: body-surface markers added to the pose points (default 0: the paper's joints)")
    p.add_argument("--frames", type=int, default=1,
                   help="field: input frames, the last pose (default 1: the paper's field) or the last N poses")
    p.add_argument("--frame", choices=("object", "person"), default="object",
                   help="field: the frame it reads the pose in (default the object's canonical frame, the paper's)")
    p.add_argument("--local", action="store_true",
                   help="field: each pose point also sees the vector to its nearest object point")
    p.add_argument("--teacher", type=Path, default=None,
                   help="distill: the weights folder whose denoiser and defaults.json steps are the teacher")
    p.add_argument("--teacher-steps", type=int, default=None,
                   help="distill: the teacher's DDIM steps (default: its folder's defaults.json steps)")
    p.add_argument("--latent", type=int, default=64, help="cvae: latent size")
    p.add_argument("--kl-weight", type=float, default=1e-3, help="cvae: weight of the KL term")
    p.add_argument("--name", default=None, help="weights name (default: denoiser / field / field_<kind>)")


def load_training_data(action: str, data: str):
    """The dataset a command names: a shard folder, or the CMU stand-in."""
    from core.errors import InputError

    if data == "standin":
        from core.factory.data.standin import build_standin_shard

        return build_standin_shard(action)
    from core.factory.data.mapped import open_dataset_dir
    from core.objects.point_cloud import MODEL_POINT_COUNT

    # memory-mapped: a full synthetic split is several GB; the sampler sees MODEL_POINT_COUNT points
    shard = open_dataset_dir(data, max_points=MODEL_POINT_COUNT)
    if shard.action != action:
        raise InputError(f"{data} holds {shard.action!r} motions, not {action!r}")
    return shard


def _run(args: argparse.Namespace) -> int:
    from core.factory.training.loop import close_distributed, init_distributed

    init_distributed()
    try:
        return _train(args)
    finally:
        close_distributed()


def _train(args: argparse.Namespace) -> int:
    from core.factory.training.loop import TrainConfig, init_distributed

    dist_info = init_distributed()  # joined already by _run: this returns the same group
    shard = load_training_data(args.action, args.data)
    if dist_info.is_main:
        print(f"{len(shard)} {args.action} motions from {args.data}", file=sys.stderr)
    if args.component == "cvae":
        return _train_cvae(args, shard, dist_info)
    if args.component == "distill":
        return _distill(args, shard, dist_info)
    if args.component == "denoiser":
        from core.diffusion.denoiser import DenoiserConfig
        from core.factory.training.denoiser_training import train_denoiser
        from core.diffusion.schedule import NoiseSchedule
        from core.diffusion.weights import save_denoiser
        from core.factory.training.start_pose_medoid import start_pose_from_shard
        from core.weights_store import save_component

        model_config = DenoiserConfig(
            frames=shard.states.shape[1], d_model=args.d_model, layers=args.layers, heads=args.heads,
            patch=args.patch, dropout=args.dropout,
        )
        config = TrainConfig(steps=args.steps, batch_size=args.batch, lr=args.lr or 1e-4, seed=args.seed,
                             checkpoint_every=args.checkpoint_every, threads=args.threads, device=args.device)
        model, _ = train_denoiser(shard, model_config, config, args.out, dist_info=dist_info)
        if dist_info.is_main:
            start = start_pose_from_shard(shard)
            for folder in filter(None, (args.out, args.weights_dir)):
                save_denoiser(folder, model, NoiseSchedule(model_config.num_train_steps), args.name or "denoiser")
                save_component(folder, "start_pose", start, "start_pose", None)
        return 0
    from core.diffusion.weights import load_denoiser, load_schedule
    from core.weights_store import save_component
    from core.errors import InputError
    from core.field.model import FieldConfig
    from core.factory.training.field_training import FieldTrainConfig, train_field

    if args.denoiser is None:
        raise InputError("training a field needs --denoiser (the folder of the trained denoiser)")
    denoiser = load_denoiser(args.denoiser)
    name = args.name or ("field" if args.kind == "offset" else f"field_{args.kind}")
    config = FieldTrainConfig(
        train=TrainConfig(steps=args.steps, batch_size=args.batch, lr=args.lr or 5e-5, one_cycle=True, seed=args.seed,
                          checkpoint_every=args.checkpoint_every, threads=args.threads, weight_decay=0.0,
                          device=args.device),
        **{name: value for name, value in (("bank_motions", args.bank_motions), ("max_scale", args.scale_jitter),
                                           ("near_share", args.near_share))
           if value is not None},
    )
    field = train_field(shard, denoiser, None if args.kind == "nearest_anchor" else FieldConfig(kind=args.kind, local=args.local, markers=args.markers,
                                                                                               frames=args.frames, frame=args.frame),
                        config, args.out / name, dist_info=dist_info, schedule=load_schedule(args.denoiser))
    if dist_info.is_main:
        component = "nearest_anchor_field" if args.kind == "nearest_anchor" else "field"
        for folder in filter(None, (args.out, args.weights_dir)):
            save_component(folder, name, field, component, field.config)
    return 0


def _train_cvae(args: argparse.Namespace, shard, dist_info) -> int:
    """The Cond. VAE baseline: trained on the dataset, saved as ``cvae`` (+ its config)."""
    from core.factory.baselines.cvae import CondVAEConfig
    from core.factory.baselines.training import train_cvae
    from core.factory.baselines.weights import save_cvae
    from core.factory.training.loop import TrainConfig

    model_config = CondVAEConfig(frames=shard.states.shape[1], d_model=args.d_model, layers=args.layers,
                                 heads=args.heads, patch=args.patch, dropout=args.dropout, latent=args.latent,
                                 kl_weight=args.kl_weight)
    config = TrainConfig(steps=args.steps, batch_size=args.batch, lr=args.lr or 2e-4, seed=args.seed,
                         checkpoint_every=args.checkpoint_every, threads=args.threads, device=args.device)
    model, _ = train_cvae(shard, model_config, config, args.out, dist_info=dist_info)
    if dist_info.is_main:
        for folder in filter(None, (args.out, args.weights_dir)):
            save_cvae(folder, model, args.name or "cvae")
    return 0


def _distill(args: argparse.Namespace, shard, dist_info) -> int:
    """The teacher folder's denoiser distilled to half its plan's steps, saved as
    ``denoiser_distilled`` with the student's timesteps (its sampling plan)."""
    from core.diffusion.weights import DISTILLED, load_denoiser, load_schedule, save_distilled_denoiser
    from core.errors import InputError
    from core.factory.training.distillation import DistillConfig, distill_denoiser
    from core.factory.training.loop import TrainConfig

    if args.teacher is None:
        raise InputError("distilling needs --teacher (a weights folder with denoiser.pt and defaults.json)")
    teacher, schedule = load_denoiser(args.teacher), load_schedule(args.teacher)
    config = DistillConfig(
        _teacher_plan(args.teacher, schedule, args.teacher_steps),
        TrainConfig(steps=args.steps, batch_size=args.batch, lr=args.lr or 5e-5, seed=args.seed,
                    checkpoint_every=args.checkpoint_every, threads=args.threads, device=args.device))
    if dist_info.is_main:
        print(f"teacher {args.teacher}: steps {config.teacher_timesteps} -> student {config.student_timesteps}",
              file=sys.stderr)
    student, _ = distill_denoiser(shard, teacher, schedule, config, args.out, dist_info=dist_info)
    if dist_info.is_main:
        for folder in filter(None, (args.out, args.weights_dir)):
            save_distilled_denoiser(folder, student, schedule, config, args.teacher, args.name or DISTILLED)
    return 0


def _teacher_plan(folder, schedule, steps: int | None) -> tuple[int, ...]:
    """The teacher's DDIM plan a distillation halves: ``steps`` evenly spaced where given;
    else, for a folder that already samples a distilled plan, the teacher's plan its
    student recorded (its ``defaults.json`` steps then count the distilled plan's); else
    its ``defaults.json`` steps."""
    from core.diffusion.schedule import SamplingPlan
    from core.diffusion.weights import DISTILLED, load_distilled_teacher_timesteps
    from core.generate.settings import GenerationSettings

    if steps:
        return SamplingPlan.ddim(schedule, steps=steps).timesteps
    settings = GenerationSettings.read(folder)
    if settings.distilled and (Path(folder) / f"{DISTILLED}.json").exists():
        recorded = load_distilled_teacher_timesteps(folder, DISTILLED)
        if recorded:
            return recorded
    return SamplingPlan.ddim(schedule, steps=settings.steps).timesteps
