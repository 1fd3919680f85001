"""The ranges every caller's settings must lie in, checked at the door (issue 17): the
command line (argparse types, exit 2), the batch runner and the add-on (the request's
check, a clear InputError), before any work and before anything is written."""

from __future__ import annotations

import argparse
import math

import numpy as np

from core.errors import InputError

MAX_SAMPLES = 64              # candidates per generation (each costs memory and time)
MAX_STEPS = 1000              # the noise schedule's steps
GUIDANCE_RANGE = (0.0, 100.0)  # alpha, Polyak-scaled: 2 is a full step, far more only overshoots
CFG_RANGE = (0.0, 10.0)       # classifier-free guidance scale (1 = off)
MAX_SEED = 2**63 - 1


def _in_range(name: str, value, lo, hi) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"{name} must be a finite number between {lo} and {hi}, got {value}")
    if not lo <= value <= hi:
        raise InputError(f"{name} must be between {lo} and {hi}, got {value}")


def check_request(request) -> None:
    """Raise InputError, saying the allowed range, for any setting of a
    ``GenerationRequest`` outside it."""
    if request.action not in ("sit", "lift"):
        raise InputError(f"action must be 'sit' or 'lift', got {request.action!r}")
    check_settings(request.num_samples, request.seed, request.steps, request.guidance, request.cfg)
    if request.facing_deg is not None and not math.isfinite(float(request.facing_deg)):
        raise InputError(f"the facing must be a finite angle in degrees, got {request.facing_deg}")
    if request.start_xy is not None and not np.isfinite(np.asarray(request.start_xy, dtype=np.float64)).all():
        raise InputError(f"the start must be a finite (x, y) in metres, got {request.start_xy}")


def check_settings(num_samples, seed, steps=None, guidance=None, cfg=None) -> None:
    """The sampling settings' ranges (None: the weights' default), InputError naming the
    range: the request's check, and the add-on's at its door (whatever generator runs)."""
    if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)):
        raise InputError(f"the number of candidates must be a whole number, got {num_samples!r}")
    _in_range("the number of candidates", int(num_samples), 1, MAX_SAMPLES)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"the seed must be a whole number, got {seed!r}")
    _in_range("the seed", int(seed), 0, MAX_SEED)
    if steps is not None:
        _in_range("the number of steps", int(steps), 1, MAX_STEPS)
    if guidance is not None:
        _in_range("the guidance strength", float(guidance), *GUIDANCE_RANGE)
    if cfg is not None:
        _in_range("the classifier-free guidance scale", float(cfg), *CFG_RANGE)


def int_in(lo: int, hi: int):
    """An argparse type: a whole number in [lo, hi] (else a usage error naming the range)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is outside {lo}..{hi}")
        return value

    parse.__name__ = f"whole number in {lo}..{hi}"
    return parse


def float_in(lo: float, hi: float):
    """An argparse type: a finite number in [lo, hi] (NaN and inf refused)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text} is outside {lo}..{hi}")
        return value

    parse.__name__ = f"number in {lo}..{hi}"
    return parse


def finite_float(text: str) -> float:
    """An argparse type: any finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value
