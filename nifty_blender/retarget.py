"""Retargeting NIFTY motions onto armatures, and keying them as new Actions.

The motion side comes in as plain numpy arrays, already in Blender's world frame (the
bridge runs forward kinematics in ``core``): for every frame, each of the 22 joints'
world rotation G_j relative to OUR rest pose (the T-pose facing +Y, Z up, the person's
left at -X) and the pelvis position. This module never imports ``core`` or torch.

How a joint rotation becomes a pose-bone rotation
-------------------------------------------------
A rig's rest pose is generally not our T-pose: it may face -Y (Blender's front view),
stand in an A-pose, have arbitrary bone rolls, and its armature object may be scaled,
rotated or parented. :func:`analyze_rig` measures, in the armature's space:

* ``A`` (3x3): the rotation from our T-pose frame to the rig's armature space, from the
  rig's hips (left-right) and spine (up) matched against the motion skeleton's (so a rig
  facing -Y, or lying in a Y-up armature space, is handled too);
* ``R_j`` (3x3, in that body frame): the rig's rest pose as a pose of OUR skeleton: the
  rotation that carries our T-pose bone direction of joint j onto the rig's rest bone
  direction (the smallest swing on top of the parent's), so an A-pose shoulder gets a
  downward swing and a T-pose rig gets the identity.

A bone b mapped to joint j then has, in armature space, the pose orientation

    M_b = W^T  G_j  (A R_j)^T  B_b

with W the armature object's world rotation and B_b the bone's rest orientation
(``Bone.matrix_local``): the bone keeps its rest orientation relative to joint j's frame.
The pose-bone basis follows from Blender's parenting rule,
M_b = M_parent P_parent^-1 B_b basis, walked down the hierarchy (unmapped bones stay at
rest). The root bone also gets a location: its head is put where the motion puts the
pelvis, converted through the armature object's full world matrix (scale included).

Bone maps
---------
``bone_maps/*.json`` (built in) and ``*.json`` in the user's preset folder. Each maps our
joint names to bone names; ``prefixes`` lists name prefixes to try (``mixamorig:``);
``positions`` may name other bones whose heads give the rest joint positions;
``root_bone`` may name a control above the pelvis bone that carries the root motion (the
pelvis joint's world rotation and the location that puts the pelvis where the motion
does; Rigify's ``torso``); ``properties`` (bone -> {custom property: value}) are keyed,
once, into every new Action (Rigify's IK/FK switches set to FK).

Control rigs
------------
In a control rig (Rigify's generated rig) a mapped control's parent is often a
mechanism bone driven by constraints (``MCH-`` bones copying another control's local or
world transform, following the torso's rotation by half, ...). The walk down the
hierarchy therefore evaluates the constraints of the unmapped bones that lie between the
mapped ones (Copy Transforms / Rotation / Location in world, pose or local space, the
Armature constraint, with their current influences), so each control's local rotation is
measured against where its parent really is. Constraints that do not move a bone at rest
for our purposes (Copy Scale, Limit Scale, Maintain Volume) are skipped; other kinds
(IK, Damped Track, Stretch To, ...) are not modelled and are treated as doing nothing.
Constraints on the mapped bones themselves are not compensated.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# The 22 joints (order and parents must equal core.skeleton; a test checks it). Kept here
# as plain data so that detecting a rig while drawing the panel never imports torch.
JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}

# Joints a map must cover: the legs, the arms down to the elbows, and something above
# the pelvis to tell up from down.
REQUIRED_JOINTS = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
)
UPPER_BODY_JOINTS = ("head", "neck", "spine3", "spine2", "spine1")

# The child that defines each joint's rest bone direction (-1: a leaf, which keeps its
# parent's rest alignment). The pelvis and spine3 have several children; the spine's
# continuation is used.
PRIMARY_CHILD: tuple[int, ...] = tuple(
    {0: 3, 9: 12}.get(j, next((c for c in range(22) if PARENTS[c] == j), -1)) for j in range(22)
)

BUILTIN_MAP_DIR = Path(__file__).resolve().parent / "bone_maps"


class RetargetError(Exception):
    """A rig cannot be mapped or keyed; the message says what to do. (The bridge turns
    it into core's InputError, so operators catch one kind of error.)"""


@dataclass(frozen=True)
class BoneMap:
    name: str
    bones: dict  # our joint name -> bone name (without prefix)
    prefixes: tuple = ("",)
    root: str = "pelvis"
    positions: dict = field(default_factory=dict)  # joint -> bone whose head is the rest joint
    description: str = ""
    path: str = ""
    root_bone: str = ""  # a control above the root joint's bone that carries the root motion
    properties: dict = field(default_factory=dict)  # bone -> {custom property: value}, keyed once

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> "BoneMap":
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise RetargetError(f"cannot read the bone map {os.fspath(path)!r}: {exc}") from exc
        return cls.from_dict(data, path=os.fspath(path))

    @classmethod
    def from_dict(cls, data: dict, path: str = "") -> "BoneMap":
        if not isinstance(data, dict) or not isinstance(data.get("bones"), dict):
            raise RetargetError(f"the bone map {path or data!r} needs a 'bones' table (joint name -> bone name)")
        unknown = sorted(set(data["bones"]) - set(JOINT_NAMES))
        if unknown:
            raise RetargetError(
                f"the bone map {data.get('name', path)!r} names unknown joints {unknown}; "
                f"joints are: {', '.join(JOINT_NAMES)}"
            )
        properties = data.get("properties") or {}
        if not isinstance(properties, dict) or not all(
                isinstance(v, dict) and all(isinstance(x, (int, float)) for x in v.values())
                for v in properties.values()):
            raise RetargetError(
                f"the bone map {data.get('name', path)!r} has a bad 'properties' table: it must map "
                "bone names to {custom property: number}")
        return cls(
            name=str(data.get("name") or Path(path).stem),
            bones={k: str(v) for k, v in data["bones"].items() if v},
            prefixes=tuple(data.get("prefixes") or ("",)),
            root=str(data.get("root", "pelvis")),
            positions={k: str(v) for k, v in (data.get("positions") or {}).items()},
            description=str(data.get("description", "")),
            path=path,
            root_bone=str(data.get("root_bone") or ""),
            properties={str(b): {str(k): float(v) for k, v in props.items()} for b, props in properties.items()},
        )

    def to_dict(self) -> dict:
        out = {"name": self.name, "description": self.description, "prefixes": list(self.prefixes),
               "root": self.root, "bones": dict(self.bones), "positions": dict(self.positions)}
        if self.root_bone:
            out["root_bone"] = self.root_bone
        if self.properties:
            out["properties"] = {b: dict(p) for b, p in self.properties.items()}
        return out

    def save_json(self, path: str | os.PathLike) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(self.to_dict(), indent=2), encoding="utf-8")

    def resolve(self, bone_names) -> dict[str, str]:
        """Our joint -> the armature's actual bone name, for the joints found. One prefix
        (the one matching most bones) is used for the whole rig."""
        names = set(bone_names)
        prefix = self.prefix_for(names)
        return {j: prefix + b for j, b in self.bones.items() if prefix + b in names}

    def prefix_for(self, bone_names) -> str:
        """The prefix (of ``prefixes``) that finds the most mapped bones (the first on a tie)."""
        names = set(bone_names)
        best, best_count = self.prefixes[0] if self.prefixes else "", 0
        for prefix in self.prefixes:
            count = sum(prefix + b in names for b in self.bones.values())
            if count > best_count:
                best, best_count = prefix, count
        return best

    def missing(self, bone_names) -> list[str]:
        """Required joints this map cannot find among ``bone_names``."""
        found = self.resolve(bone_names)
        missing = [j for j in REQUIRED_JOINTS if j not in found]
        if not any(j in found for j in UPPER_BODY_JOINTS):
            missing.append("head (or neck/spine)")
        return missing


def user_map_dir() -> Path | None:
    """Where user presets live (set by the add-on from its preferences)."""
    path = os.environ.get("NIFTY_BONE_MAP_DIR") or _USER_MAP_DIR[0]
    return Path(path) if path else None


_USER_MAP_DIR: list[str] = [""]


def set_user_map_dir(path: str) -> None:
    _USER_MAP_DIR[0] = path or ""


def load_bone_maps() -> dict[str, BoneMap]:
    """Built-in maps then user presets (a preset with a built-in's name replaces it)."""
    maps: dict[str, BoneMap] = {}
    folders = [BUILTIN_MAP_DIR]
    user = user_map_dir()
    if user is not None and user.is_dir():
        folders.append(user)
    for folder in folders:
        for path in sorted(folder.glob("*.json")):
            try:
                m = BoneMap.from_json(path)
            except RetargetError:
                if folder == BUILTIN_MAP_DIR:
                    raise
                continue  # a broken user preset is skipped (listed as unreadable by the UI)
            maps[m.name] = m
    return maps


def detect_bone_map(bone_names, maps: dict[str, BoneMap] | None = None) -> BoneMap | None:
    """The map that covers the required joints and finds the most bones, or None."""
    maps = load_bone_maps() if maps is None else maps
    names = list(bone_names)
    best, best_count = None, -1
    for m in maps.values():
        if m.missing(names):
            continue
        count = len(m.resolve(names))
        if count > best_count:
            best, best_count = m, count
    return best


def unmappable_message(armature_name: str, bone_names, maps: dict[str, BoneMap] | None = None) -> str:
    maps = load_bone_maps() if maps is None else maps
    names = list(bone_names)
    closest = min(maps.values(), key=lambda m: len(m.missing(names)))
    shown = ", ".join(names[:8]) + (" ..." if len(names) > 8 else "") if names else "no bones at all"
    return (
        f"Armature '{armature_name}' has no bones NIFTY can map (it has {shown}). "
        f"Known rigs: {', '.join(sorted(maps))}; the closest, {closest.name}, lacks "
        f"{', '.join(closest.missing(names)[:6])}. Rename the bones, or save a bone map "
        f"for this rig as a JSON preset (NIFTY panel > Bone Map > Save Preset) and pick it."
    )


# --------------------------------------------------------------------------------------
# Editing a bone map (the panel's editor: one row per joint)


@dataclass(frozen=True)
class MapCheck:
    """What is wrong with a hand-edited map (joint -> bone rows) for an armature."""

    missing: tuple[str, ...]              # required joints without a bone
    duplicated: dict                      # bone -> the joints that all use it
    unknown: dict                         # joint -> a bone name the armature lacks
    unmapped: tuple[str, ...]             # optional joints left empty (allowed)

    @property
    def ok(self) -> bool:
        return not (self.missing or self.duplicated or self.unknown)

    def problems(self) -> list[str]:
        """One sentence per problem, naming the joints (empty when ok)."""
        out = []
        if self.missing:
            out.append(f"missing required joints: {', '.join(self.missing)}")
        for bone, joints in sorted(self.duplicated.items()):
            out.append(f"bone '{bone}' is used for {len(joints)} joints: {', '.join(joints)}")
        if self.unknown:
            out.append("not bones of this armature: " + ", ".join(f"{j} = '{b}'" for j, b in self.unknown.items()))
        return out

    def message(self) -> str:
        if self.ok:
            if not self.unmapped:
                return "the bone map is complete"
            return (f"the bone map is complete ({len(self.unmapped)} optional joints left empty: "
                    f"{', '.join(self.unmapped)})")
        return "; ".join(self.problems())


def check_bone_rows(rows: dict, bone_names) -> MapCheck:
    """Validate editor rows (our joint -> bone name, '' for none) against the armature's
    bone names: required joints present, no bone used twice, every bone exists."""
    names = set(bone_names)
    used = {j: b for j, b in rows.items() if b}
    missing = [j for j in REQUIRED_JOINTS if j not in used]
    if not any(j in used for j in UPPER_BODY_JOINTS):
        missing.append("head (or neck/spine)")
    by_bone: dict[str, list[str]] = {}
    for j in JOINT_NAMES:
        if j in used:
            by_bone.setdefault(used[j], []).append(j)
    duplicated = {b: tuple(js) for b, js in by_bone.items() if len(js) > 1}
    unknown = {j: used[j] for j in JOINT_NAMES if j in used and used[j] not in names}
    unmapped = tuple(j for j in JOINT_NAMES if j not in used and j not in REQUIRED_JOINTS)
    return MapCheck(tuple(missing), duplicated, unknown, unmapped)


def map_extras(bone_map: BoneMap, bone_names) -> dict:
    """What a map holds besides its joint -> bone rows (the root control, the bones whose
    heads are the rest joints, the custom properties it keys), with this rig's actual
    (prefixed) bone names: the editor keeps them when a map it was filled from is saved
    as a preset. Entries naming bones the rig does not have are left out."""
    names = set(bone_names)
    prefix = bone_map.prefix_for(names)
    full = lambda b: prefix + b if prefix + b in names else (b if b in names else None)  # noqa: E731
    out = {}
    if bone_map.root_bone and full(bone_map.root_bone):
        out["root_bone"] = full(bone_map.root_bone)
    positions = {j: full(b) for j, b in bone_map.positions.items() if full(b)}
    if positions:
        out["positions"] = positions
    properties = {full(b): dict(v) for b, v in bone_map.properties.items() if full(b)}
    if properties:
        out["properties"] = properties
    return out


def map_from_rows(name: str, rows: dict, description: str = "", extras: dict | None = None) -> BoneMap:
    """A BoneMap of the editor's rows (exact bone names, so no prefixes), plus the
    ``map_extras`` of the map the rows were filled from."""
    extras = extras or {}
    return BoneMap(name=name, bones={j: rows[j] for j in JOINT_NAMES if rows.get(j)}, description=description,
                   root_bone=str(extras.get("root_bone", "")), positions=dict(extras.get("positions", {})),
                   properties={b: dict(v) for b, v in extras.get("properties", {}).items()})


# --------------------------------------------------------------------------------------
# Rest-pose analysis (numpy only; the Blender data is read by read_rig_rest)


@dataclass(frozen=True)
class RigRest:
    """What retargeting needs to know about an armature's rest pose.

    bones: the armature's bone names, parents before children; parent[i] indexes bones
    (-1 for a root). rest (B, 4, 4): Bone.matrix_local. inherit_rotation (B,) bool.
    joint_bone: our joint -> index into bones (mapped joints only). joint_rest (22, 3):
    rest joint positions in armature space (NaN where unmapped). world (4, 4): the
    armature object's world matrix. constraints: per bone, its BoneConstraints (empty: no
    constraints anywhere). root_bone: the bone keyed with the root motion (-1: the root
    joint's bone). properties: bone -> {custom property: value} keyed into new Actions.
    """

    bones: tuple[str, ...]
    parent: np.ndarray
    rest: np.ndarray
    inherit_rotation: np.ndarray
    joint_bone: dict
    joint_rest: np.ndarray
    world: np.ndarray
    root_joint: str = "pelvis"
    rotation_modes: tuple[str, ...] = ()
    constraints: tuple = ()
    root_bone: int = -1
    properties: dict = field(default_factory=dict)

    def root_bone_index(self) -> int:
        """The bone that gets the root motion (location keys)."""
        return self.root_bone if self.root_bone >= 0 else self.joint_bone[self.root_joint]


@dataclass(frozen=True)
class BoneConstraint:
    """A pose-bone constraint as the retarget walk models it (see the module docstring).

    kind: Blender's constraint type ("UNSUPPORTED" when it targets something other than
    a bone of this armature). target: index into RigRest.bones (-1: none); targets: the
    Armature constraint's (bone index, weight) pairs. head_tail: the target point's
    distance from the target bone's head along its Y axis (armature units)."""

    kind: str
    name: str = ""
    target: int = -1
    influence: float = 1.0
    owner_space: str = "WORLD"
    target_space: str = "WORLD"
    mix_mode: str = "REPLACE"
    axes: tuple = (True, True, True)
    inverted: bool = False
    use_offset: bool = False
    head_tail: float = 0.0
    targets: tuple = ()

    def target_indices(self) -> tuple[int, ...]:
        return tuple(t for t in (self.target,) + tuple(t for t, _ in self.targets) if t >= 0)


def _normalize(v):
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise RetargetError("the rig's rest pose is degenerate (two mapped bones share a head)")
    return v / n


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a to direction b (3x3)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def world_rotation_and_scale(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a 4x4 world matrix's 3x3 part into a rotation and per-axis scales."""
    m = np.asarray(world, dtype=np.float64)[:3, :3]
    scale = np.linalg.norm(m, axis=0)
    if np.any(scale < 1e-12):
        raise RetargetError("the armature is scaled to zero")
    rot = m / scale
    if np.linalg.det(rot) < 0:
        raise RetargetError(
            "the armature has a negative (mirroring) scale; apply the scale (Ctrl+A > Scale) "
            "or make it positive, then generate again"
        )
    u, _, vt = np.linalg.svd(rot)  # nearest rotation (removes shear from parenting)
    return u @ vt, scale


@dataclass(frozen=True)
class RigAlignment:
    body_frame: np.ndarray      # A (3, 3): our T-pose frame -> the rig's armature space
    rest_align: np.ndarray      # R (22, 3, 3) in the body frame
    joint_rest_canonical: np.ndarray  # (22, 3) rest joints in the body frame, pelvis at 0 (armature units)
    mapped: np.ndarray          # (22,) bool


def align_rest(joint_rest: np.ndarray, template_offsets: np.ndarray) -> RigAlignment:
    """Measure the rig's body frame and rest alignment (see the module docstring).

    joint_rest: (22, 3) armature-space rest joint positions, NaN where unmapped.
    template_offsets: (22, 3) our T-pose offsets (directions matter, not lengths).
    """
    mapped = ~np.isnan(joint_rest[:, 0])
    j = joint_rest
    t_rest = np.zeros((22, 3))
    for k in range(1, 22):
        t_rest[k] = t_rest[PARENTS[k]] + template_offsets[k]
    top = next(JOINT_INDEX[n] for n in UPPER_BODY_JOINTS if mapped[JOINT_INDEX[n]])
    lh, rh = JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]

    def frame(left, up):
        up = _normalize(up)
        left = _normalize(left - np.dot(left, up) * up)
        return np.stack([left, np.cross(up, left), up], axis=1)

    # A maps our template's body directions onto the rig's (identity for our own rig).
    body = frame(j[lh] - j[rh], j[top] - j[0]) @ frame(t_rest[lh] - t_rest[rh], t_rest[top] - t_rest[0]).T
    canon = (j - j[0]) @ body  # rows: body-frame coordinates
    def mapped_descendant(k):
        c = PRIMARY_CHILD[k]
        while c != -1 and not mapped[c]:
            c = PRIMARY_CHILD[c]
        return c

    align = np.zeros((22, 3, 3))
    align[0] = np.eye(3)
    for k in range(1, 22):
        parent_align = align[PARENTS[k]]
        c = mapped_descendant(k)
        if not mapped[k] or c == -1:
            align[k] = parent_align
            continue
        ours = parent_align @ (t_rest[c] - t_rest[k])
        theirs = canon[c] - canon[k]
        if np.linalg.norm(theirs) < 1e-9 or np.linalg.norm(ours) < 1e-12:
            align[k] = parent_align
            continue
        align[k] = rotation_between(ours, theirs) @ parent_align
    return RigAlignment(body, align, canon, mapped)


def rig_bone_lengths(alignment: RigAlignment, template_offsets: np.ndarray, scale: float) -> np.ndarray:
    """(21,) bone lengths of our skeleton measured on the rig, metres (world scale).

    Mapped joint pairs are measured along the chain (so a missing spine2 splits
    spine1->spine3 in the template's proportions); joints the rig lacks get template
    lengths scaled to the rig's overall size."""
    canon = alignment.joint_rest_canonical * scale
    mapped = alignment.mapped
    tmpl_len = np.linalg.norm(template_offsets[1:], axis=-1)
    lengths = np.full(21, np.nan)
    for k in range(1, 22):
        if not mapped[k]:
            continue
        # walk up to the nearest mapped ancestor, sharing the distance in template ratio
        chain = [k]
        a = PARENTS[k]
        while a > 0 and not mapped[a]:
            chain.append(a)
            a = PARENTS[a]
        if a < 0:
            continue
        dist = float(np.linalg.norm(canon[k] - canon[a]))
        total = sum(tmpl_len[c - 1] for c in chain)
        for c in chain:
            lengths[c - 1] = dist * tmpl_len[c - 1] / total
    known = ~np.isnan(lengths)
    ratio = float(np.sum(lengths[known]) / np.sum(tmpl_len[known])) if known.any() else 1.0
    lengths[~known] = tmpl_len[~known] * ratio
    return lengths


def rig_offsets(alignment: RigAlignment, template_offsets: np.ndarray, lengths: np.ndarray, scale: float) -> np.ndarray:
    """(22, 3) skeleton offsets (metres, our T-pose frame) that reproduce the rig's own
    rest geometry when posed like our skeleton: a child's rest offset from a mapped
    parent, with the parent's rest alignment undone. Joints whose parent is unmapped get
    the template direction at the measured length."""
    directions = template_offsets / np.maximum(np.linalg.norm(template_offsets, axis=-1, keepdims=True), 1e-12)
    off = np.zeros((22, 3))
    off[1:] = directions[1:] * lengths[:, None]
    canon = alignment.joint_rest_canonical
    for k in range(1, 22):
        p = PARENTS[k]
        if alignment.mapped[k] and alignment.mapped[p]:
            off[k] = alignment.rest_align[p].T @ (canon[k] - canon[p]) * scale
    return off


# --------------------------------------------------------------------------------------
# From world joint rotations to pose-bone bases


def pose_bases(
    rig: RigRest,
    alignment: RigAlignment,
    joint_world_rot: np.ndarray,
    pelvis_world: np.ndarray,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per mapped bone, its basis rotations (F, 3, 3); and the root bone's basis location (F, 3).

    joint_world_rot: (F, 22, 3, 3) world rotations relative to our T-pose.
    pelvis_world: (F, 3) world pelvis positions (metres).

    The root bone's location puts the root joint's rest point (carried by the root
    joint's bone) at ``pelvis_world``; when the root bone is a control above that bone
    (Rigify's torso, whose children rotate about other pivots) the location is solved for
    by walking the hierarchy again (one correction is exact for rigid chains).
    """
    frames = joint_world_rot.shape[0]
    w_rot, _ = world_rotation_and_scale(rig.world)
    world = np.asarray(rig.world, dtype=np.float64)
    world_inv = np.linalg.inv(world)
    root_bone = rig.root_bone_index()
    root_joint = JOINT_INDEX[rig.root_joint]
    carrier = rig.joint_bone[rig.root_joint]
    bone_joint = {b: JOINT_INDEX[j] for j, b in rig.joint_bone.items()}
    bone_joint.setdefault(root_bone, root_joint)
    relevant = _relevant_bones(rig, list(bone_joint))
    rest = np.asarray(rig.rest, dtype=np.float64)
    # The root joint's rest point in its bone's frame, and where the motion wants it.
    point = np.linalg.inv(rest[carrier]) @ np.append(rig.joint_rest[root_joint], 1.0)
    target = pelvis_world @ world_inv[:3, :3].T + world_inv[:3, 3]
    tol = 1e-7 * (1.0 + float(np.abs(rig.joint_rest[root_joint]).max()))
    location = np.zeros((frames, 3))
    for attempt in range(4):
        posed, chains, bases = _walk(rig, alignment, joint_world_rot, w_rot, bone_joint, relevant,
                                     root_bone, location)
        error = target - (posed[:, carrier] @ point)[:, :3]
        if attempt == 3 or np.abs(error).max() < tol:
            break
        # A basis location t moves the root bone's subtree by chain_3x3 t.
        location = location + np.linalg.solve(chains[root_bone][:, :3, :3], error[..., None])[..., 0]
    return bases, location


def _relevant_bones(rig: RigRest, needed) -> np.ndarray:
    """(B,) bool: the bones whose pose the mapped bones depend on (themselves, their
    ancestors, and recursively the targets of those bones' constraints)."""
    relevant = np.zeros(len(rig.bones), dtype=bool)
    stack = list(needed)
    while stack:
        b = stack.pop()
        if relevant[b]:
            continue
        relevant[b] = True
        if rig.parent[b] >= 0:
            stack.append(int(rig.parent[b]))
        if rig.constraints:
            for c in rig.constraints[b]:
                stack.extend(c.target_indices())
    return relevant


def _walk(rig, alignment, joint_world_rot, w_rot, bone_joint, relevant, root_bone, root_location):
    """Posed armature-space matrices (F, B, 4, 4) of the relevant bones, parents (and
    constraint targets) first; their chains (where each would be with an identity
    basis); and the mapped bones' basis rotations."""
    frames = joint_world_rot.shape[0]
    nb = len(rig.bones)
    rest = np.asarray(rig.rest, dtype=np.float64)
    body = alignment.body_frame
    posed = np.zeros((frames, nb, 4, 4))
    chains: dict[int, np.ndarray] = {}
    done = np.zeros(nb, dtype=bool)
    bases: dict[str, np.ndarray] = {}
    for b in range(nb):
        if not relevant[b]:
            continue
        p = int(rig.parent[b])
        if p >= 0:
            # L = M_parent P_rest^-1 B_rest: where the bone would be with an identity basis.
            local_rest = np.linalg.inv(rest[p]) @ rest[b]
            chain = posed[:, p] @ local_rest
            if not rig.inherit_rotation[b]:
                chain[:, :3, :3] = np.broadcast_to(rest[b][:3, :3], (frames, 3, 3))
        else:
            chain = np.broadcast_to(rest[b], (frames, 4, 4)).copy()
        j = bone_joint.get(b)
        if j is not None:
            # Desired armature-space orientation M_b = W^T G_j (A R_j)^T B_b.
            offset = (body @ alignment.rest_align[j]).T @ rest[b][:3, :3]
            desired = w_rot.T @ joint_world_rot[:, j] @ offset
            # Normalise out any scale in the chain (bones are unscaled at rest).
            chain_rot = chain[:, :3, :3] / np.linalg.norm(chain[:, :3, :3], axis=1, keepdims=True)
            basis = np.broadcast_to(np.eye(4), (frames, 4, 4)).copy()
            basis[:, :3, :3] = np.swapaxes(chain_rot, -1, -2) @ desired
            if b == root_bone:
                basis[:, :3, 3] = root_location
            bases[rig.bones[b]] = basis[:, :3, :3]
            matrix = chain @ basis
        else:
            constraints = rig.constraints[b] if rig.constraints else ()
            matrix = _constrain(rig, chain, constraints, posed, chains, done) if constraints else chain
        posed[:, b] = matrix
        chains[b] = chain
        done[b] = True
    return posed, chains, bases


# --------------------------------------------------------------------------------------
# The constraints of unmapped bones (numpy; all matrices (F, 4, 4), armature space)

_NO_OP_CONSTRAINTS = frozenset({"COPY_SCALE", "LIMIT_SCALE", "MAINTAIN_VOLUME"})


def _to_space(rig, matrix, chain, space):
    """An armature-space matrix of a bone (whose chain is ``chain``) in a constraint space."""
    if space == "POSE":
        return matrix
    if space == "WORLD":
        return np.asarray(rig.world, dtype=np.float64) @ matrix
    if space == "LOCAL":
        return np.linalg.inv(chain) @ matrix
    return None


def _from_space(rig, matrix, chain, space):
    if space == "POSE":
        return matrix
    if space == "WORLD":
        return np.linalg.inv(np.asarray(rig.world, dtype=np.float64)) @ matrix
    if space == "LOCAL":
        return chain @ matrix
    return None


def _split(matrix):
    """(F, 4, 4) -> rotation (F, 3, 3), scale (F, 3), location (F, 3)."""
    scale = np.linalg.norm(matrix[:, :3, :3], axis=1)
    rot = matrix[:, :3, :3] / np.maximum(scale[:, None, :], 1e-12)
    return rot, scale, matrix[:, :3, 3]


def _compose(rot, scale, loc):
    out = np.broadcast_to(np.eye(4), rot.shape[:-2] + (4, 4)).copy()
    out[:, :3, :3] = rot * scale[:, None, :]
    out[:, :3, 3] = loc
    return out


def _matrix_from_quat(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _interpolate(a, b, t):
    """Blender's interp_m4_m4m4: rotations slerped (shortest way), scale and location lerped."""
    ra, sa, la = _split(a)
    rb, sb, lb = _split(b)
    qa, qb = quat_wxyz_from_matrix(ra), quat_wxyz_from_matrix(rb)
    dot = np.sum(qa * qb, axis=-1)
    qb = np.where(dot[:, None] < 0, -qb, qb)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, sin))
    wb = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, sin))
    q = wa[:, None] * qa + wb[:, None] * qb
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return _compose(_matrix_from_quat(q), sa + (sb - sa) * t, la + (lb - la) * t)


def _target_point(matrix, head_tail):
    """The target's head moved ``head_tail`` along its Y axis (its tail when 1.0 x length)."""
    if not head_tail:
        return matrix
    out = matrix.copy()
    out[:, :3, 3] += matrix[:, :3, 1] * head_tail
    return out


def _constrain(rig, chain, constraints, posed, chains, done):
    """The pose matrix of an unmapped bone after its constraints (start: ``chain``)."""
    matrix = chain
    for c in constraints:
        if c.influence <= 1e-9 or c.kind in _NO_OP_CONSTRAINTS:
            continue
        new = None
        if c.kind == "ARMATURE":
            if c.targets and all(done[t] for t, _ in c.targets):
                deform = sum(w * (posed[:, t] @ np.linalg.inv(rig.rest[t])) for t, w in c.targets)
                new = deform @ matrix
                rot, scale, loc = _split(new)
                u, _, vt = np.linalg.svd(rot)
                new = _compose(u @ vt, scale, loc)
        elif c.kind in ("COPY_TRANSFORMS", "COPY_ROTATION", "COPY_LOCATION") and c.target >= 0 and done[c.target]:
            own = _to_space(rig, matrix, chain, c.owner_space)
            tgt = _to_space(rig, _target_point(posed[:, c.target], c.head_tail), chains[c.target], c.target_space)
            if own is not None and tgt is not None:
                result = _mix(c, own, tgt)
                if result is not None:
                    new = _from_space(rig, result, chain, c.owner_space)
        if new is None:
            continue  # not modelled: treated as doing nothing
        matrix = new if c.influence >= 1.0 - 1e-9 else _interpolate(matrix, new, c.influence)
    return matrix


def _mix(c: BoneConstraint, own, tgt):
    """One Copy Transforms / Rotation / Location constraint, both matrices in its space."""
    if c.kind == "COPY_TRANSFORMS":
        if c.mix_mode == "REPLACE":
            return tgt.copy()
        if c.mix_mode == "BEFORE_FULL":
            return tgt @ own
        if c.mix_mode == "AFTER_FULL":
            return own @ tgt
        return None
    if c.inverted or (c.kind == "COPY_ROTATION" and not all(c.axes)):
        return None
    r_own, s_own, l_own = _split(own)
    r_tgt, _, l_tgt = _split(tgt)
    if c.kind == "COPY_ROTATION":
        if c.use_offset:
            return None
        if c.mix_mode == "REPLACE":
            rot = r_tgt
        elif c.mix_mode == "BEFORE":
            rot = r_tgt @ r_own
        elif c.mix_mode == "AFTER":
            rot = r_own @ r_tgt
        else:
            return None
        return _compose(rot, s_own, l_own)
    # COPY_LOCATION
    loc = l_own.copy()
    for axis in range(3):
        if c.axes[axis]:
            loc[:, axis] = l_tgt[:, axis] + (l_own[:, axis] if c.use_offset else 0.0)
    return _compose(r_own, s_own, loc)


def continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """(F, 4) quaternions with signs flipped so neighbours agree (no interpolation flips)."""
    q = q.copy()
    for f in range(1, q.shape[0]):
        if np.dot(q[f], q[f - 1]) < 0:
            q[f] = -q[f]
    return q


def quat_wxyz_from_matrix(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), numpy."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    out = np.zeros((m.shape[0], 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    for i in range(m.shape[0]):
        r = m[i]
        if tr[i] > 0:
            s = math.sqrt(tr[i] + 1.0) * 2
            out[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            out[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif r[1, 1] > r[2, 2]:
            s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            out[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            out[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    out[out[:, 0] < 0] *= -1
    return out.reshape(shape + (4,))


# --------------------------------------------------------------------------------------
# Blender side: reading rigs, writing actions (bpy imported lazily so the math above can
# be tested without Blender)


def check_armature(obj) -> None:
    """Raise RetargetError for armatures that cannot be keyed."""
    if obj is None or obj.type != "ARMATURE":
        raise RetargetError("choose an armature as the character (NIFTY panel > Character)")
    if obj.library is not None or obj.data.library is not None:
        lib = (obj.library or obj.data.library).filepath
        raise RetargetError(
            f"Armature '{obj.name}' is linked from the library {lib!r} and cannot be animated here: "
            "make a library override (Object > Library Override > Make) or make it local, then try again"
        )


def read_rig_rest(obj, bone_map: BoneMap, template_offsets: np.ndarray | None = None) -> RigRest:
    """Read an armature's rest data for ``bone_map`` (raises RetargetError if unmappable)."""
    check_armature(obj)
    bones = obj.data.bones
    names = [b.name for b in bones]
    missing = bone_map.missing(names)
    if missing:
        raise RetargetError(
            f"the bone map '{bone_map.name}' does not fit armature '{obj.name}': it lacks "
            f"{', '.join(missing)}. Pick another bone map or Auto."
        )
    pose = obj.pose.bones
    # Parents first, and the bones a constraint reads before its owner (a constraint in a
    # dependency cycle is evaluated with its target not yet posed: it is then skipped).
    order: list = []
    state: dict = {}  # name -> 1 while visiting, 2 when placed

    def visit(b):
        if state.get(b.name):
            return
        state[b.name] = 1
        if b.parent is not None:
            visit(b.parent)
            if state.get(b.parent.name) != 2:  # reached from the parent's own constraints
                del state[b.name]
                return
        for t in _constraint_bone_targets(obj, pose[b.name]):
            visit(bones[t])
        state[b.name] = 2
        order.append(b)

    while len(order) < len(bones):
        placed = len(order)
        for b in bones:
            visit(b)
        if len(order) == placed:  # cannot happen (parents form a tree); never loop forever
            order += [b for b in bones if state.get(b.name) != 2]
    index = {b.name: i for i, b in enumerate(order)}
    parent = np.array([index[b.parent.name] if b.parent is not None else -1 for b in order], dtype=np.int64)
    rest = np.array([np.array(b.matrix_local) for b in order], dtype=np.float64)
    inherit = np.array([bool(b.use_inherit_rotation) for b in order])
    resolved = bone_map.resolve(names)
    joint_bone = {j: index[b] for j, b in resolved.items()}
    position_bones = dict(resolved)
    for j, b in bone_map.positions.items():
        for pre in bone_map.prefixes:
            if pre + b in index:
                position_bones[j] = pre + b
                break
    joint_rest = np.full((22, 3), np.nan)
    for j, b in position_bones.items():
        joint_rest[JOINT_INDEX[j]] = np.array(bones[b].head_local)
    modes = tuple(pose[b.name].rotation_mode for b in order)
    constraints = tuple(_read_constraints(obj, pose[b.name], index) for b in order)
    if not any(constraints):
        constraints = ()
    prefix = bone_map.prefix_for(names)
    root_bone = -1
    if bone_map.root_bone and prefix + bone_map.root_bone in index:
        # Only a control above the root joint's bone can carry it.
        candidate, a = index[prefix + bone_map.root_bone], joint_bone[bone_map.root]
        while a >= 0 and a != candidate:
            a = int(parent[a])
        if a == candidate:
            root_bone = candidate
    properties = {}
    for bone, props in bone_map.properties.items():
        pb = pose.get(prefix + bone)
        if pb is None:
            continue
        found = {k: float(v) for k, v in props.items() if k in pb.keys() and isinstance(pb[k], (int, float))}
        if found:
            properties[pb.name] = found
    return RigRest(tuple(b.name for b in order), parent, rest, inherit, joint_bone, joint_rest,
                   np.array(obj.matrix_world, dtype=np.float64), bone_map.root, modes,
                   constraints, root_bone, properties)


def _constraint_bone_targets(obj, pose_bone) -> list[str]:
    """Names of this armature's bones that ``pose_bone``'s active constraints read."""
    out = []
    for c in pose_bone.constraints:
        if c.mute:
            continue
        if c.type == "ARMATURE":
            out += [t.subtarget for t in c.targets if t.target == obj and t.subtarget in obj.data.bones]
        elif getattr(c, "target", None) == obj and getattr(c, "subtarget", "") in obj.data.bones:
            out.append(c.subtarget)
    return out


def _read_constraints(obj, pose_bone, index) -> tuple:
    """``pose_bone``'s active constraints as BoneConstraints (their current influences,
    drivers evaluated)."""
    out = []
    for c in pose_bone.constraints:
        if c.mute or not getattr(c, "is_valid", True) or c.influence <= 0.0:
            continue
        axes = tuple(bool(getattr(c, f"use_{a}", True)) for a in "xyz")
        inverted = any(bool(getattr(c, f"invert_{a}", False)) for a in "xyz")
        common = dict(name=c.name, influence=float(c.influence),
                      owner_space=getattr(c, "owner_space", "WORLD"),
                      target_space=getattr(c, "target_space", "WORLD"),
                      mix_mode=getattr(c, "mix_mode", "REPLACE"), axes=axes, inverted=inverted,
                      use_offset=bool(getattr(c, "use_offset", False)))
        if c.type == "ARMATURE":
            targets = [(t.target, t.subtarget, float(t.weight)) for t in c.targets]
            if targets and all(t == obj and sub in index for t, sub, _ in targets):
                out.append(BoneConstraint("ARMATURE", targets=tuple((index[sub], w) for _, sub, w in targets),
                                          **common))
            else:
                out.append(BoneConstraint("UNSUPPORTED", **common))
            continue
        target = getattr(c, "target", None)
        sub = getattr(c, "subtarget", "")
        if target is None or not hasattr(c, "subtarget"):
            out.append(BoneConstraint(c.type if c.type in _NO_OP_CONSTRAINTS else "UNSUPPORTED", **common))
        elif target == obj and sub in index:
            head_tail = float(getattr(c, "head_tail", 0.0)) * float(obj.data.bones[sub].length)
            out.append(BoneConstraint(c.type, target=index[sub], head_tail=head_tail, **common))
        else:
            out.append(BoneConstraint("UNSUPPORTED", **common))
    return tuple(out)


def _ensure_channelbag(action, slot):
    """The channel bag for ``slot`` (4.4+ layered actions), creating layer and strip."""
    if not action.layers:
        layer = action.layers.new("Layer")
    else:
        layer = action.layers[0]
    strip = layer.strips[0] if layer.strips else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


class ActionWriter:
    """Writes F-curves into a new Action, slotted (Blender 4.4+, required in 5.0) or,
    on 4.2/4.3, through the legacy ``Action.fcurves``."""

    def __init__(self, action, id_name: str):
        self.action = action
        self.slot = None
        if hasattr(action, "slots"):
            self.slot = action.slots.new(id_type="OBJECT", name=id_name)
            self._curves = _ensure_channelbag(action, self.slot).fcurves
            self._groups = _ensure_channelbag(action, self.slot).groups
        else:  # Blender < 4.4
            self._curves = action.fcurves
            self._groups = action.groups

    def curve(self, data_path: str, index: int, group: str):
        fc = self._curves.new(data_path, index=index)
        grp = self._groups.get(group) or self._groups.new(group)
        fc.group = grp
        return fc

    def write(self, data_path: str, values: np.ndarray, frames: np.ndarray, group: str) -> None:
        """values (F, C): one F-curve per column."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        for c in range(values.shape[1]):
            fc = self.curve(data_path, c, group)
            kp = fc.keyframe_points
            kp.add(len(frames))
            co = np.empty((len(frames), 2), dtype=np.float32)
            co[:, 0] = frames
            co[:, 1] = values[:, c]
            kp.foreach_set("co", co.ravel())
            kp.foreach_set("interpolation", [2] * len(frames))  # LINEAR: dense keys, no overshoot
            fc.update()

    def assign(self, obj, push_to_nla: bool, frame_start: int):
        """Make the action play on ``obj``; keep any action it had (fake user)."""
        anim = obj.animation_data or obj.animation_data_create()
        kept = None
        if push_to_nla:
            track = anim.nla_tracks.new()
            track.name = self.action.name
            strip = track.strips.new(self.action.name, int(frame_start), self.action)
            if self.slot is not None and hasattr(strip, "action_slot"):
                strip.action_slot = self.slot
            return kept
        if anim.action is not None and anim.action is not self.action:
            kept = anim.action
            kept.use_fake_user = True
        anim.action = self.action
        if self.slot is not None and hasattr(anim, "action_slot"):
            anim.action_slot = self.slot
        return kept


def _euler_values(basis_rot: np.ndarray, mode: str) -> np.ndarray:
    from mathutils import Matrix

    out = np.zeros((basis_rot.shape[0], 3))
    prev = None
    for f in range(basis_rot.shape[0]):
        e = Matrix(basis_rot[f].tolist()).to_euler(mode, prev) if prev is not None else Matrix(basis_rot[f].tolist()).to_euler(mode)
        out[f] = e[:]
        prev = e
    return out


def key_action(
    obj,
    rig: RigRest,
    bases: dict[str, np.ndarray],
    root_location: np.ndarray,
    frame_start: int,
    action_name: str,
    push_to_nla: bool = False,
    extra_properties: dict | None = None,
):
    """Create a new Action on ``obj`` with the bases keyed from ``frame_start``.

    Returns (action, kept_action_or_None)."""
    import bpy

    frames = frame_start + np.arange(root_location.shape[0], dtype=np.float64)
    action = bpy.data.actions.new(action_name)
    writer = ActionWriter(action, obj.name)
    mode_of = dict(zip(rig.bones, rig.rotation_modes))
    for bone, rot in bases.items():
        path = f'pose.bones["{bone}"]'
        mode = mode_of.get(bone, "QUATERNION")
        if mode == "QUATERNION":
            writer.write(path + ".rotation_quaternion", continuous_quaternions(quat_wxyz_from_matrix(rot)), frames, bone)
        elif mode == "AXIS_ANGLE":
            q = continuous_quaternions(quat_wxyz_from_matrix(rot))
            angle = 2 * np.arccos(np.clip(q[:, 0], -1, 1))
            axis = q[:, 1:] / np.maximum(np.linalg.norm(q[:, 1:], axis=-1, keepdims=True), 1e-12)
            axis[np.linalg.norm(q[:, 1:], axis=-1) < 1e-12] = [0, 1, 0]
            writer.write(path + ".rotation_axis_angle", np.concatenate([angle[:, None], axis], 1), frames, bone)
        else:
            writer.write(path + ".rotation_euler", _euler_values(rot, mode), frames, bone)
    root_bone = rig.bones[rig.root_bone_index()]
    writer.write(f'pose.bones["{root_bone}"].location', root_location, frames, root_bone)
    # Custom properties (the rig's IK/FK switches), one key each: only those the bones have.
    keyed: dict[str, dict] = {}
    for source in (rig.properties, extra_properties or {}):
        for bone, props in source.items():
            pb = obj.pose.bones.get(bone)
            if pb is None:
                continue
            for key, value in props.items():
                if key in pb.keys():
                    keyed.setdefault(bone, {})[key] = float(value)
    for bone, props in keyed.items():
        for key, value in props.items():
            writer.write(f'pose.bones["{bone}"]["{key}"]', np.full(1, value), frames[:1], bone)
    kept = writer.assign(obj, push_to_nla, frame_start)
    return action, kept
