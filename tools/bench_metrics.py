"""Time ``core.factory.metrics`` on 500 motions of 150 frames (the paper's test-set size).

    .venv/bin/python tools/bench_metrics.py [--motions 500] [--method winding|pseudonormal|both]

The motions are made here, seeded, to look like the task's: a person walks up to a
library object from 1.5-3 m away (legs swinging, so the feet skate a little), turns,
and then sits down on it (sit: chairs, stools, benches) or squats to reach it (lift:
boxes, suitcases) in the last second, ending a few centimetres off the ideal pose so
that some motions penetrate the object and some stop short. Half are sit, half lift;
each object kind gets its own anchors (the ideal end poses) in its canonical frame.

It prints the time for all metrics per motion and in total, and the summary rows.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.body import load_body_template  # noqa: E402
from core.factory.metrics import AnchorSet, compute_metrics, object_geometry, summarize  # noqa: E402
from core.motion.motion import Motion  # noqa: E402
from core.objects.library import make_object  # noqa: E402
from core.rotations import matrix_from_axis_angle, quat_from_matrix  # noqa: E402
from core.skeleton import FOOT_JOINTS, JOINT_INDEX, NUM_JOINTS, forward_kinematics  # noqa: E402

FRAMES, FPS = 150, 30.0
WALK_END, TURN_END = 95, 120  # walking, then turning to face +Y, then the interaction
SIT_KINDS = ("chair", "stool_low_round", "bench", "armchair")
LIFT_KINDS = ("box", "suitcase")


def rx(angle):
    """Rotation(s) about X: angle () or (N,) -> (3, 3) or (N, 3, 3)."""
    a = np.asarray(angle, dtype=np.float64)
    return matrix_from_axis_angle(np.stack([a, np.zeros_like(a), np.zeros_like(a)], axis=-1))


def rz(angle):
    a = np.asarray(angle, dtype=np.float64)
    return matrix_from_axis_angle(np.stack([np.zeros_like(a), np.zeros_like(a), a], axis=-1))


def end_pose(action: str) -> np.ndarray:
    """(22, 3, 3) local rotations of the interaction pose."""
    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    hip, knee, lean = (np.pi / 2, -np.pi / 2, 0.1) if action == "sit" else (1.9, -2.1, 0.5)
    for side, sign in (("left", -1.0), ("right", 1.0)):
        rot[JOINT_INDEX[f"{side}_hip"]] = rx(hip)
        rot[JOINT_INDEX[f"{side}_knee"]] = rx(knee)
        # Arms down from the T-pose (and forward to reach for a lift).
        rot[JOINT_INDEX[f"{side}_shoulder"]] = matrix_from_axis_angle(np.array([0.0, sign * 1.3, 0.0]))
        if action == "lift":
            rot[JOINT_INDEX[f"{side}_shoulder"]] = rot[JOINT_INDEX[f"{side}_shoulder"]] @ matrix_from_axis_angle(np.array([0.0, 0.0, -sign * 1.2]))
    rot[JOINT_INDEX["spine1"]] = rx(lean)
    return rot


def feet_on_floor(rot: np.ndarray, root_xy: np.ndarray, offsets: np.ndarray, floor: float) -> np.ndarray:
    """Root translations (F, 3) putting the lowest foot joint at ``floor``."""
    trans = np.concatenate([root_xy, np.zeros((len(root_xy), 1))], axis=1)
    joints, _ = forward_kinematics(torch.from_numpy(rot), torch.from_numpy(trans), offsets)
    trans[:, 2] = floor - joints.numpy()[:, list(FOOT_JOINTS), 2].min(axis=1)
    return trans


def make_motion(rng: np.random.Generator, action: str, obj, skeleton, floor: float):
    """One approach-and-interact motion towards ``obj`` (canonical frame = world)."""
    front_y = obj.vertices[:, 1].max()
    stand = np.array([0.0, front_y + 0.25])
    distance, angle = rng.uniform(1.5, 3.0), rng.uniform(-1.0, 1.0)
    start = stand + distance * np.array([np.sin(angle), np.cos(angle)])
    t = np.arange(FRAMES)
    s = np.clip(t / WALK_END, 0.0, 1.0)
    s = s * s * (3 - 2 * s)  # ease in and out
    root_xy = start + s[:, None] * (stand - start)
    walk_heading = np.arctan2(-(stand - start)[0], (stand - start)[1])  # facing the object
    turn = np.clip((t - WALK_END) / (TURN_END - WALK_END), 0.0, 1.0)
    final_heading = 0.0 if action == "sit" else np.pi  # sit: back to the seat; lift: face it
    heading = walk_heading + turn * (np.angle(np.exp(1j * (final_heading - walk_heading))))
    rot = np.tile(np.eye(3), (FRAMES, NUM_JOINTS, 1, 1))
    phase = 2 * np.pi * t / 32.0
    swing = np.where(t < WALK_END, 0.45, 0.0)
    for side, shift in (("left", 0.0), ("right", np.pi)):
        rot[:, JOINT_INDEX[f"{side}_hip"]] = rx(swing * np.sin(phase + shift))
        rot[:, JOINT_INDEX[f"{side}_knee"]] = rx(-swing * 1.4 * np.maximum(np.sin(phase + shift + 1.2), 0.0))
    rot[:, 0] = rz(heading)
    # The interaction: blend from standing into the end pose, slightly off the ideal.
    target = end_pose(action) @ matrix_from_axis_angle(rng.normal(0.0, 0.05, (NUM_JOINTS, 3)))
    k = np.clip((t - TURN_END) / (FRAMES - 1 - TURN_END), 0.0, 1.0)
    for f in np.flatnonzero(k > 0):
        blend = matrix_from_axis_angle(k[f] * axis_angle(target[1:]))
        rot[f, 1:] = blend
    trans = feet_on_floor(rot, root_xy, skeleton.offsets, floor)
    if action == "sit" and obj.seat is not None:
        seated = np.array([obj.seat.centre[0], obj.seat.centre[1] - 0.05, obj.seat.height + 0.11]) + rng.normal(0, 0.03, 3)
        trans[TURN_END:] = trans[TURN_END] + k[TURN_END:, None] * (seated - trans[TURN_END])
    else:  # lift: squat in front of the object, hands above it
        reach = np.array([0.0, front_y + 0.45 + rng.normal(0, 0.05), 0.0])
        trans[TURN_END:, :2] = trans[TURN_END, :2] + k[TURN_END:, None] * (reach[:2] - trans[TURN_END, :2])
    return Motion(quat_from_matrix(rot), trans, skeleton, FPS), (rot[-1], trans[-1])


def axis_angle(matrices):
    from core.rotations import axis_angle_from_matrix

    return axis_angle_from_matrix(matrices)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--motions", type=int, default=500)
    parser.add_argument("--method", choices=("winding", "pseudonormal", "both"), default="both")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    body = load_body_template().shape("average_male")
    skeleton, floor = body.skeleton, 0.0
    rng = np.random.default_rng(args.seed)
    jobs = []
    t0 = time.perf_counter()
    for i in range(args.motions):
        action = "sit" if i % 2 == 0 else "lift"
        kinds = SIT_KINDS if action == "sit" else LIFT_KINDS
        kind = kinds[(i // 2) % len(kinds)]
        obj = make_object(kind, seed=(i // 2) % 5)
        motion, _ = make_motion(rng, action, obj, skeleton, floor)
        jobs.append((action, kind, obj, motion))
    # Anchors: each kind's ideal end pose (no noise), in the object's frame (= world here).
    anchors = {}
    for action, kind, obj, _ in jobs:
        if kind not in anchors:
            _, (rot, trans) = make_motion(np.random.default_rng(1), action, obj, skeleton, floor)
            joints, _ = forward_kinematics(torch.from_numpy(rot), torch.from_numpy(trans), skeleton.offsets)
            anchors[kind] = AnchorSet(joints.numpy()[None], rot[None], trans[None], skeleton.offsets)
    print(f"made {len(jobs)} motions of {FRAMES} frames in {time.perf_counter() - t0:.1f} s "
          f"(torch threads: {torch.get_num_threads()})")

    # Index each object once (the metrics' own cache holds 8; the benchmark uses 30).
    geometries = {}
    for _, kind, obj, _ in jobs:
        key = (kind, obj.seed)
        if key not in geometries:
            geometries[key] = object_geometry(obj.vertices, obj.faces)
    print(f"indexed {len(geometries)} objects; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    methods = ("winding", "pseudonormal") if args.method == "both" else (args.method,)
    for method in methods:
        results = {"sit": [], "lift": []}
        exact_frames = 0
        t0 = time.perf_counter()
        for action, kind, obj, motion in jobs:
            m = compute_metrics(motion, action=action, anchors=anchors[kind], obj=geometries[(kind, obj.seed)],
                                penetration_method=method)
            results[action].append(m)
            exact_frames += m.exact_penetration_frames
        total = time.perf_counter() - t0
        print(f"\n[{method}] all metrics for {len(jobs)} motions: {total:.1f} s "
              f"({1000 * total / len(jobs):.0f} ms per motion; {exact_frames / len(jobs):.1f} frames per motion "
              f"needed an exact penetration query)")
        for action, rows in results.items():
            if rows:
                s = summarize(rows)
                print(f"  {action}: foot skate {s.foot_skate:.3f} | %D2O<=2cm {s.pct_d2o_within_2cm:.1f} | "
                      f"D2O p95 {s.d2o_p95_m:.3f} m | skel. dist {s.skeleton_distance_m:.3f} m | "
                      f"contact IoU {s.contact_iou:.2f} | %pen<=2cm {s.pct_penetration_within_2cm:.1f} "
                      f"(of {s.num_reaching})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
