"""Bone maps: which of a rig's bones is which of NIFTY's 22 joints (no bpy, no core).

``bone_maps/*.json`` (built in) and ``*.json`` in the user's preset folder (the
preferences' Cache folder, read in one place: :func:`nifty_blender.character.available_bone_maps`).
Each maps our joint names to bone names; ``prefixes`` lists name prefixes to try
(``mixamorig:``); ``positions`` may name other bones whose heads give the rest joint
positions; ``root_bone`` may name a control above the pelvis bone that carries the root
motion (the pelvis joint's world rotation and the location that puts the pelvis where
the motion does; Rigify's ``torso``); ``properties`` (bone -> {custom property: value})
are keyed, once, into every new Action (Rigify's IK/FK switches set to FK).

Also the bone-map editor's checks (:func:`check_bone_rows`) and the map it saves
(:func:`map_from_rows`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from .core_access import RetargetError
from .joints import JOINT_NAMES, REQUIRED_JOINTS, UPPER_BODY_JOINTS

BUILTIN_MAP_DIR = Path(__file__).resolve().parent / "bone_maps"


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


def load_bone_maps(user_dir: str | os.PathLike | None = None) -> dict[str, BoneMap]:
    """Built-in maps then the presets in ``user_dir`` (a preset with a built-in's name
    replaces it; a broken preset is skipped)."""
    maps: dict[str, BoneMap] = {}
    folders = [BUILTIN_MAP_DIR]
    user = Path(user_dir) if user_dir else None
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


def is_builtin(bone_map: BoneMap) -> bool:
    """True for a map read from the add-on's own ``bone_maps`` folder."""
    return bool(bone_map.path) and Path(bone_map.path).resolve().parent == BUILTIN_MAP_DIR


def builtin_names() -> set[str]:
    return {BoneMap.from_json(p).name for p in BUILTIN_MAP_DIR.glob("*.json")}


def detect_bone_map(bone_names, maps: dict[str, BoneMap] | None = None) -> BoneMap | None:
    """The map (of ``maps``; default: the built-in ones) that covers the required joints
    and finds the most bones, or None."""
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

