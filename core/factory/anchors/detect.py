"""Finding anchor poses in the CMU clips, and the reviewed list file.

Sitting (category ``sit``): the pelvis has come down and settled. A frame is *seated*
when the pelvis is below ``SEATED_FRACTION`` of the rest pelvis height (and above
``FLOOR_SIT_M``: sitting on the floor is not sitting on an object); it is *settled*
when the pelvis and the torso move slower than ``SETTLED_SPEED`` for ``SETTLED_FRAMES``
frames. The anchor is the first settled frame of every seated stretch.

Lifting (category ``lift``): the first contact, hands at the object before it rises.
Candidates are frames with both wrists low (below ``LIFT_WRIST_MAX_M``) and a plausible
gap between them (an object between the hands); at each local minimum of the mean wrist
height that is followed by a rise of at least ``LIFT_RISE_M`` within two seconds, the
anchor is the first frame that came within ``CONTACT_BAND_M`` of that minimum.

``anchors.csv`` (next to this file) lists one anchor per row: clip, frame, action,
notes. Lines starting with ``#`` are comments; delete or fix rows to correct the list.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InputError
from core.skeleton import JOINT_INDEX

SEATED_FRACTION = 0.89
FLOOR_SIT_M = 0.2
SETTLED_SPEED = 0.12       # m/s, pelvis and spine
SETTLED_FRAMES = 15
MIN_SEATED_FRAMES = 30
LIFT_WRIST_MAX_M = 0.7
LIFT_GAP_M = (0.12, 0.8)
LIFT_RISE_M = 0.2
CONTACT_BAND_M = 0.03
DEFAULT_LIST = Path(__file__).resolve().parent / "anchors.csv"
_LW, _RW = JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"]


@dataclass(frozen=True)
class AnchorRow:
    clip: str
    frame: int
    action: str
    notes: str = ""


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the True runs."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]))


def detect_sit_anchors(joints: np.ndarray, rest_pelvis_height: float, fps: float = 30.0) -> list[tuple[int, str]]:
    """(F, 22, 3) -> [(frame, note)]."""
    h = joints[:, 0, 2]
    seated = (h < SEATED_FRACTION * rest_pelvis_height) & (h > FLOOR_SIT_M)
    torso = joints[:, [0, JOINT_INDEX["spine2"], JOINT_INDEX["neck"]]]
    speed = np.zeros(len(h))
    speed[1:] = np.linalg.norm(np.diff(torso, axis=0), axis=-1).max(-1) * fps
    out = []
    for start, stop in _runs(seated):
        if stop - start < MIN_SEATED_FRAMES:
            continue
        slow = speed[start:stop] < SETTLED_SPEED
        for s, e in _runs(slow):
            if e - s >= SETTLED_FRAMES:
                frame = start + s
                came_down = start > 0 and h[:start].max() > SEATED_FRACTION * rest_pelvis_height
                note = f"pelvis {h[frame]:.2f} m; " + ("sat down" if came_down else "clip starts seated")
                out.append((int(frame), note))
                break
    return out


def detect_lift_anchors(joints: np.ndarray, fps: float = 30.0) -> list[tuple[int, str]]:
    """(F, 22, 3) -> [(frame, note)]."""
    wl, wr = joints[:, _LW], joints[:, _RW]
    mean_h = (wl[:, 2] + wr[:, 2]) / 2
    gap = np.linalg.norm((wl - wr)[:, :2], axis=-1)
    low = (np.maximum(wl[:, 2], wr[:, 2]) < LIFT_WRIST_MAX_M) & (gap > LIFT_GAP_M[0]) & (gap < LIFT_GAP_M[1])
    n = len(mean_h)
    out, last = [], -10**9
    window = int(0.5 * fps)
    for t in np.nonzero(low)[0]:
        lo, hi = max(0, t - window), min(n, t + window + 1)
        if mean_h[t] > mean_h[lo:hi].min() + 1e-9:
            continue
        after = mean_h[t:min(n, t + int(2 * fps))]
        if after.max() - mean_h[t] < LIFT_RISE_M:
            continue
        first = t
        while first > 0 and low[first - 1] and mean_h[first - 1] < mean_h[t] + CONTACT_BAND_M:
            first -= 1
        if first - last < 2 * fps:
            continue
        last = first
        out.append((int(first), f"wrists {mean_h[first]:.2f} m high, {gap[first]:.2f} m apart"))
    return out


def detect_anchors(dataset) -> list[AnchorRow]:
    """Every anchor in a MocapDataset's sit and lift clips."""
    rows = []
    for clip in dataset.by_category("sit", "lift"):
        joints = clip.motion.joints()
        if clip.info.category == "sit":
            found = detect_sit_anchors(joints, clip.motion.skeleton.pelvis_height(), clip.motion.fps)
        else:
            found = detect_lift_anchors(joints, clip.motion.fps)
        rows += [AnchorRow(clip.info.clip, f, clip.info.category, note) for f, note in found]
    return rows


def write_anchor_list(path: str | os.PathLike, rows: list[AnchorRow], header: str = "") -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        for line in header.splitlines():
            fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(["clip", "frame", "action", "notes"])
        for r in rows:
            w.writerow([r.clip, r.frame, r.action, r.notes])
    os.replace(tmp, path)


def read_anchor_list(path: str | os.PathLike = DEFAULT_LIST) -> list[AnchorRow]:
    rows = []
    with open(path, newline="") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    for i, rec in enumerate(csv.DictReader(lines)):
        try:
            row = AnchorRow(rec["clip"].strip(), int(rec["frame"]), rec["action"].strip(), (rec.get("notes") or "").strip())
        except (KeyError, ValueError, AttributeError) as exc:
            raise InputError(f"{os.fspath(path)}: row {i + 1} needs clip, frame (an integer) and action: {exc}") from exc
        if row.action not in ("sit", "lift"):
            raise InputError(f"{os.fspath(path)}: row {i + 1}: action must be sit or lift, got {row.action!r}")
        rows.append(row)
    return rows
