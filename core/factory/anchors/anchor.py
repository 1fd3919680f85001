"""Anchor poses and the anchor file format.

An :class:`AnchorPose` is a pose (local rotations, root, skeleton) in the canonical
frame of its object (origin at the bottom centre of the object's bounding box, Z up,
+Y out of its front), the object (:class:`~core.factory.anchors.objects.ObjectSpec`) and the
action. Rollouts put the object at the world origin and grow motions that end in it.

Anchor file (``.json``), which people and the add-on can write::

    {"format": "nifty-anchors", "version": 1,
     "anchors": [{
        "name": "my_chair_pose", "action": "sit",
        "offsets": [[x, y, z] x 22],              # skeleton rest offsets, metres
        "rotations_wxyz": [[w, x, y, z] x 22],    # local joint rotations
        "root_translation": [x, y, z],            # pelvis, object canonical frame
        "object": {"kind": "chair", "params": {...}}    # or {"kind": "mesh", "params": {"path": "chair.obj"}}
     }]}

``refit``: false for user anchors (their object stays as given); CMU anchors set it
true so each tree may fit a fresh random object variant under the pose.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from core.factory.anchors.detect import AnchorRow, read_anchor_list
from core.factory.anchors.fit import fit_object, settle_seat_on_body
from core.factory.anchors.objects import ObjectSpec
from core.errors import InputError
from core.motion.canonical import to_canonical_transform
from core.rotations import matrix_from_quat, quat_from_matrix
from core.skeleton import MIRROR_INDEX, NUM_JOINTS, Skeleton, forward_kinematics


@dataclass(frozen=True, eq=False)
class AnchorPose:
    name: str
    action: str
    rotations: np.ndarray      # (22, 3, 3) float64, local
    root: np.ndarray           # (3,) pelvis in the object canonical frame
    offsets: np.ndarray        # (22, 3)
    object: ObjectSpec
    refit: bool = False

    def joints(self) -> np.ndarray:
        pos, _ = forward_kinematics(torch.from_numpy(self.rotations), torch.from_numpy(self.root), self.offsets)
        return pos.numpy()

    def to_json(self) -> dict:
        return {"name": self.name, "action": self.action, "offsets": self.offsets.tolist(),
                "rotations_wxyz": quat_from_matrix(self.rotations).tolist(), "root_translation": self.root.tolist(),
                "object": self.object.to_json(), "refit": self.refit}

    @classmethod
    def from_json(cls, d: dict, base: Path | None = None) -> "AnchorPose":
        try:
            rot = matrix_from_quat(np.asarray(d["rotations_wxyz"], np.float64))
            root = np.asarray(d["root_translation"], np.float64)
            offsets = np.asarray(d["offsets"], np.float64)
            obj = ObjectSpec.from_json(d["object"])
            action = str(d["action"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"anchor {d.get('name', '?')!r}: missing or malformed field: {exc}") from exc
        if rot.shape != (NUM_JOINTS, 3, 3) or root.shape != (3,) or offsets.shape != (NUM_JOINTS, 3):
            raise InputError(f"anchor {d.get('name', '?')!r}: needs 22 rotations, 22 offsets and a 3-vector root")
        if action not in ("sit", "lift"):
            raise InputError(f"anchor {d.get('name', '?')!r}: action must be sit or lift")
        if obj.kind == "mesh" and base is not None and not Path(obj.params["path"]).is_absolute():
            obj = ObjectSpec("mesh", dict(obj.params, path=str(base / obj.params["path"])))
        return cls(str(d.get("name", "anchor")), action, rot, root, offsets, obj, bool(d.get("refit", False)))


def save_anchor_file(path: str | os.PathLike, anchors: list[AnchorPose]) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps({"format": "nifty-anchors", "version": 1, "anchors": [a.to_json() for a in anchors]}, indent=1))
    os.replace(tmp, path)


def load_anchor_file(path: str | os.PathLike) -> list[AnchorPose]:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read anchor file {os.fspath(path)!r}: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != "nifty-anchors":
        raise InputError(f"{os.fspath(path)!r} is not a nifty-anchors file (expected format: nifty-anchors)")
    return [AnchorPose.from_json(d, path.parent) for d in data.get("anchors", [])]


def person_frame_pose(rotations: np.ndarray, root: np.ndarray, offsets) -> tuple[np.ndarray, np.ndarray]:
    """Move one pose into its own person canonical frame (pelvis over the origin, +Y facing)."""
    pos, _ = forward_kinematics(torch.from_numpy(rotations), torch.from_numpy(root), offsets)
    t = to_canonical_transform(pos.numpy())
    m = t.matrix()
    rot = rotations.copy()
    rot[0] = m[:3, :3] @ rot[0]
    return rot, m[:3, :3] @ root + m[:3, 3]


def in_object_frame(rotations, root, object_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pose given in the person frame, re-expressed in the frame of an object whose
    canonical frame sits at ``object_pose`` (4, 4) in the person frame."""
    r = object_pose[:3, :3].T
    rot = rotations.copy()
    rot[0] = r @ rot[0]
    return rot, r @ (root - object_pose[:3, 3])


def posed_surface(rotations: np.ndarray, root: np.ndarray, offsets) -> np.ndarray:
    """(V, 3) the default body template's surface in a pose ((22, 3, 3), (3,)), fitted to
    the skeleton's bone lengths: what the metrics measure contacts with."""
    from core.body.skinning import skin
    from core.body.template import DEFAULT_SHAPE, load_body_shape

    body = load_body_shape(DEFAULT_SHAPE, Skeleton(np.asarray(offsets, np.float64)))
    vertices, _ = skin(*body.tensors, torch.from_numpy(np.asarray(rotations, np.float64)),
                       torch.from_numpy(np.asarray(root, np.float64)))
    return vertices.numpy()


def anchor_with_fitted_object(name: str, action: str, rotations, root, offsets, rng: np.random.Generator,
                              kind: str | None = None, refit: bool = True) -> AnchorPose:
    """Fit an object under a pose (any frame) and return the anchor in its frame."""
    rot_p, root_p = person_frame_pose(np.asarray(rotations, np.float64), np.asarray(root, np.float64), offsets)
    pos, _ = forward_kinematics(torch.from_numpy(rot_p), torch.from_numpy(root_p), offsets)
    spec, pose = fit_object(action, pos.numpy(), offsets, rng, kind)
    if action == "sit":
        spec = settle_seat_on_body(spec, pose, posed_surface(rot_p, root_p, offsets))
    rot_o, root_o = in_object_frame(rot_p, root_p, pose)
    return AnchorPose(name, action, rot_o, root_o, np.asarray(offsets, np.float64), spec, refit)


def refit_anchor(anchor: AnchorPose, rng: np.random.Generator) -> AnchorPose:
    """A fresh random object variant under a refittable anchor (others are returned as
    is); a variant that cannot be fitted falls back to a stool, then to the anchor."""
    from core.errors import NiftyError

    if not anchor.refit:
        return anchor
    for kind in (None, "stool"):
        try:
            return anchor_with_fitted_object(anchor.name, anchor.action, anchor.rotations, anchor.root,
                                             anchor.offsets, rng, kind=kind if anchor.action == "sit" else None)
        except NiftyError:
            continue
    return anchor


def mirrored(anchor: AnchorPose, rng: np.random.Generator) -> AnchorPose:
    """The left-right mirror image of a (refittable) anchor, with an object fitted anew."""
    q = quat_from_matrix(anchor.rotations)[list(MIRROR_INDEX)] * np.array([1.0, 1.0, -1.0, -1.0])
    root = anchor.root * np.array([-1.0, 1.0, 1.0])
    offsets = Skeleton(anchor.offsets).mirrored().offsets
    return anchor_with_fitted_object(anchor.name + "~m", anchor.action, matrix_from_quat(q), root, offsets, rng,
                                     refit=anchor.refit)


def anchors_from_list(dataset, rows: list[AnchorRow] | None = None, *, action: str | None = None,
                      mirror: bool = True, seed: int = 0) -> list[AnchorPose]:
    """The listed CMU anchors (default: the shipped anchors.csv) with fitted objects,
    each followed by its mirror image. Rows whose object cannot be fitted are skipped."""
    from core.errors import NiftyError

    rows = read_anchor_list() if rows is None else rows
    clips = {c.info.clip: c for c in dataset.clips}
    out = []
    for i, row in enumerate(rows):
        if action is not None and row.action != action:
            continue
        clip = clips.get(row.clip)
        if clip is None or not 0 <= row.frame < clip.motion.num_frames:
            raise InputError(f"anchor list: clip {row.clip!r} frame {row.frame} is not in the loaded mocap set")
        m = clip.motion
        rng = np.random.default_rng([seed, i])
        for kind in (None, "stool"):
            try:
                a = anchor_with_fitted_object(f"{row.clip}:{row.frame}", row.action, m.rotation_matrices()[row.frame],
                                              m.root_translation[row.frame], m.skeleton.offsets, rng,
                                              kind=kind if row.action == "sit" else None)
            except NiftyError:
                continue
            out.append(a)
            if mirror:
                try:
                    out.append(mirrored(a, rng))
                except NiftyError:
                    pass
            break
    return out
