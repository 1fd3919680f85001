"""Smoothing a generated motion in time, its first and last poses kept exactly.

The denoiser predicts ``patch`` (5) consecutive poses per token, and with a few sampler
steps the patches do not meet: measured on library scenes (10 per action, 2026-12-18),
the mean joint moves 6.4-6.9 cm over a frame that crosses a patch boundary against
2.4-3.8 cm over the others, a 6 Hz stutter the animator sees on every limb and that
makes a planted foot flicker between planted and sliding. Human motion has little above
3-4 Hz, so a Gaussian of ``sigma_s`` (default 0.05 s, 1.5 frames at 30 fps: 6 Hz kept at
17%, 1.5 Hz at 90%) takes the stutter out and keeps the movement.

The first pose is where the character stands and the last is the contact the guidance
aimed for (the seat, the grasp): both are kept exactly. What the smoothing moved them by
is put back as a displacement that fades in over ``end_s`` from each end (smoothstep),
so the ends are exact and the motion into them stays smooth.

Rotations are filtered as sign-aligned unit quaternions per joint (normalised after the
filter: for the small angles between neighbouring frames this is the rotation average),
the root path as positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.motion.motion import Motion
from core.rotations import axis_angle_from_quat, quat_from_axis_angle, quat_multiply


@dataclass(frozen=True)
class SmoothingConfig:
    sigma_s: float = 0.05   # Gaussian standard deviation, seconds (0: off)
    end_s: float = 0.3      # the ends' displacement fades over this long, seconds


def gaussian_filter_time(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    """(F, ...) -> (F, ...) a Gaussian filter along axis 0, edges padded with the end
    values (kernel cut at 3 sigma)."""
    if sigma_frames <= 0 or len(x) < 2:
        return np.array(x, dtype=np.float64)
    radius = max(1, int(np.ceil(3.0 * sigma_frames)))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma_frames) ** 2)
    k /= k.sum()
    pad = [(radius, radius)] + [(0, 0)] * (x.ndim - 1)
    padded = np.pad(np.asarray(x, dtype=np.float64), pad, mode="edge")
    out = np.zeros(x.shape, dtype=np.float64)
    for i, w in enumerate(k):
        out += w * padded[i:i + len(x)]
    return out


def _end_weights(frames: int, ramp: int) -> tuple[np.ndarray, np.ndarray]:
    """(F,) weights of the first and of the last pose's displacement: 1 at that end,
    falling to 0 over ``ramp`` frames (smoothstep)."""
    t = np.arange(frames, dtype=np.float64)
    u = np.clip(1.0 - t / max(ramp, 1), 0.0, 1.0)
    first = u * u * (3.0 - 2.0 * u)
    return first, first[::-1].copy()


def _aligned(quat: np.ndarray) -> np.ndarray:
    """(..., F, J, 4) -> the same rotations, each frame's sign flipped to lie on its
    predecessor's side (q and -q are one rotation; the filter needs them continuous)."""
    q = np.array(quat, dtype=np.float64)
    if q.shape[-3] < 2:
        return q
    # frame t's sign is its predecessor's times the sign of their dot product (the same
    # flips as turning each frame in turn, all frames at once)
    turn = np.where(np.sum(q[..., 1:, :, :] * q[..., :-1, :, :], axis=-1) < 0, -1.0, 1.0)
    q[..., 1:, :, :] *= np.cumprod(turn, axis=-2)[..., None]
    return q


def _conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def smooth_arrays(rotations: np.ndarray, root: np.ndarray, fps: float,
                  config: SmoothingConfig = SmoothingConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Batched core of :func:`smooth_motion`: (B, F, J, 4) quaternions and (B, F, 3) root
    paths -> the same, smoothed, first and last frames kept exactly (float64)."""
    frames = rotations.shape[1]
    sigma = config.sigma_s * fps
    quat = _aligned(rotations)
    root = np.asarray(root, dtype=np.float64)
    if sigma <= 0 or frames < 3:
        return quat, root.copy()
    smooth = np.moveaxis(gaussian_filter_time(np.moveaxis(quat, 1, 0), sigma), 0, 1)
    smooth /= np.linalg.norm(smooth, axis=-1, keepdims=True)
    smooth_root = np.moveaxis(gaussian_filter_time(np.moveaxis(root, 1, 0), sigma), 0, 1)
    first_w, last_w = _end_weights(frames, int(round(config.end_s * fps)))
    for end, weight in ((0, first_w), (-1, last_w)):
        # the rotation that takes the smoothed end pose back to the original, per joint,
        # applied where its weight is not 0 (elsewhere it is the identity: the same values)
        delta = axis_angle_from_quat(quat_multiply(quat[:, end], _conjugate(smooth[:, end])))       # (B, J, 3)
        near = np.flatnonzero(weight > 0)
        correction = quat_from_axis_angle(weight[near][None, :, None, None] * delta[:, None])      # (B, n, J, 4)
        smooth[:, near] = quat_multiply(correction, smooth[:, near])
        smooth_root = smooth_root + weight[None, :, None] * (root[:, end] - smooth_root[:, end])[:, None]
    smooth /= np.linalg.norm(smooth, axis=-1, keepdims=True)
    # the ends exactly as they were (the corrections above agree to rounding)
    smooth[:, 0], smooth[:, -1] = rotations[:, 0], rotations[:, -1]
    smooth_root[:, 0], smooth_root[:, -1] = root[:, 0], root[:, -1]
    return smooth, smooth_root


def smooth_motions(motions, config: SmoothingConfig = SmoothingConfig()) -> tuple[Motion, ...]:
    """:func:`smooth_motion` of several motions of one skeleton, frame count and rate at
    once (the generation path's candidates)."""
    motions = tuple(motions)
    if not motions or config.sigma_s <= 0 or motions[0].num_frames < 3:
        return motions
    first = motions[0]
    rot, root = smooth_arrays(np.stack([m.rotations for m in motions]), np.stack([m.root_translation for m in motions]),
                              first.fps, config)
    return tuple(Motion(rot[i].astype(m.rotations.dtype), root[i].astype(np.asarray(m.root_translation).dtype),
                        m.skeleton, m.fps) for i, m in enumerate(motions))


def smooth_motion(motion: Motion, config: SmoothingConfig = SmoothingConfig()) -> Motion:
    """The motion filtered in time (see the module docstring); first and last poses and
    root positions unchanged. Any frame rate (sigma and ramps are in seconds)."""
    if config.sigma_s * motion.fps <= 0 or motion.num_frames < 3:
        return motion
    return smooth_motions((motion,), config)[0]
