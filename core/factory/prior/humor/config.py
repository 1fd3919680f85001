"""Frozen configs of the HuMoR-style reverse-time CVAE and of its training run."""

from __future__ import annotations

from dataclasses import dataclass

from core.motion.pose_state import STATE_SIZE


@dataclass(frozen=True)
class HumorConfig:
    """Model sizes. HuMoR uses hidden 1024 and latent 48; we halve the width for CPUs."""

    state_size: int = STATE_SIZE
    latent: int = 48
    hidden: int = 512
    layers: int = 3            # hidden layers of each of prior, encoder and decoder
    contacts: int = 4          # left/right ankle, left/right toe (core.skeleton.FOOT_JOINTS)
    fps: float = 30.0


@dataclass(frozen=True)
class HumorTrainConfig:
    steps: int = 12000         # the shipped default: 88 min on the 2-core CPU, cores shared (training.py docstring)
    batch_size: int = 64       # windows per step (global batch)
    seq_len: int = 10          # predicted steps per window (HuMoR: 10)
    lr: float = 1e-4
    weight_decay: float = 0.0
    grad_clip: float = 5.0
    # loss weights (HuMoR's terms where they apply)
    # on KL(q || p) summed over the latent (recon is a per-dimension mean); 1e-2 left the
    # latent nearly unused (KL 0.07 nats a step), 2e-3 gives ~5 nats
    kl_weight: float = 2e-3
    kl_anneal_fraction: float = 0.1   # KL weight ramps 0 -> kl_weight over this share of the steps
    contact_weight: float = 0.1
    joint_consistency_weight: float = 10.0     # positions channel vs FK of predicted rotations, m^2
    velocity_consistency_weight: float = 10.0  # velocity channels vs finite differences, (m/frame)^2
    # scheduled sampling (HuMoR): teacher forcing, then a linear ramp of the probability
    # of feeding back the model's own prediction, then always the model's own prediction
    teacher_fraction: float = 0.2
    ramp_end_fraction: float = 0.6
    detach_feedback: bool = True      # do not back-propagate through fed-back predictions
    # data
    categories: tuple[str, ...] = ("sit", "lift", "locomotion", "idle")
    mirror: bool = True
    max_clips: int = 0                # 0 = every clip of the categories (tests use a few)
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 50
    threads: int = 0
    device: str = "cpu"
