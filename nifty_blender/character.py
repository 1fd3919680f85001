"""The character: an armature read as what generation and keying need (its bone map,
rest pose, alignment with NIFTY's skeleton and bone lengths), and its own settings.

Per-character settings live on the armature object (``object.nifty``, see
:mod:`nifty_blender.properties`), so one scene can hold several characters, each with
its own bone map. Files saved before the bone map moved there kept it on the Scene
(``scene.nifty.bone_map``): it is read as the fallback of a character that has none set.

:func:`user_bone_map_dir` is the one place where the user's preset folder (from the
preferences) is read; :func:`available_bone_maps` lists the built-in maps and the presets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bone_mapping
from .bone_mapping import BoneMap
from .core_access import RetargetError, core
from .preferences import get_preferences
from .rig_math import RigAlignment, RigRest, align_rest, rig_bone_lengths, world_rotation_and_scale
from .rig_read import check_armature, read_rig_rest

AUTO = "AUTO"


@dataclass
class Character:
    obj: object
    bone_map: BoneMap
    rig: RigRest
    alignment: RigAlignment
    bone_lengths: np.ndarray   # (21,) metres, world scale


def user_bone_map_dir(context=None) -> str:
    """The user's bone-map preset folder (the preferences')."""
    return get_preferences(context).bone_map_dir


def available_bone_maps(context=None) -> dict[str, BoneMap]:
    """The built-in bone maps and the user's presets."""
    return bone_mapping.load_bone_maps(user_bone_map_dir(context))


def bone_map_choice(obj, scene=None) -> str:
    """The character's Bone Map setting: ``obj.nifty.bone_map`` where it is set, else the
    Scene-level one of an older file, else Auto."""
    own = getattr(obj, "nifty", None)
    if own is not None and own.is_property_set("bone_map"):
        return own.bone_map or AUTO
    legacy = getattr(scene, "nifty", None) if scene is not None else None
    if legacy is not None and legacy.is_property_set("bone_map"):
        return legacy.bone_map or AUTO
    return AUTO


def template_offsets() -> np.ndarray:
    """(22, 3) the template skeleton's rest offsets (core.skeleton)."""
    return np.asarray(core("skeleton").Skeleton.template().offsets)


def resolve_bone_map(obj, choice: str | None = None, maps: dict[str, BoneMap] | None = None) -> BoneMap:
    """The bone map for armature ``obj``: ``choice`` (None: the character's own setting)
    by name, or the one detected from its bone names for Auto."""
    check_armature(obj)
    if choice is None:
        choice = bone_map_choice(obj)
    maps = available_bone_maps() if maps is None else maps
    names = [b.name for b in obj.data.bones]
    if choice and choice != AUTO:
        if choice not in maps:
            raise RetargetError(f"the bone map '{choice}' does not exist (any more); pick Auto or another map")
        return maps[choice]
    found = bone_mapping.detect_bone_map(names, maps)
    if found is None:
        raise RetargetError(bone_mapping.unmappable_message(obj.name, names, maps))
    return found


def character(obj, choice: str | None = None, maps: dict[str, BoneMap] | None = None) -> Character:
    """Read armature ``obj`` as a Character (raises RetargetError when it cannot be used)."""
    bone_map = resolve_bone_map(obj, choice, maps)
    rig = read_rig_rest(obj, bone_map)
    tmpl = template_offsets()
    alignment = align_rest(rig.joint_rest, tmpl)
    _, scale = world_rotation_and_scale(rig.world)
    lengths = rig_bone_lengths(alignment, tmpl, float(scale.mean()))
    if not (np.all(lengths > 0) and np.all(lengths < 2.0)):
        raise RetargetError(
            f"the character '{obj.name}' measures {lengths.sum():.1f} m of bones: is it in centimetres? "
            "Scale the armature object so the character is human-sized in metres")
    return Character(obj, bone_map, rig, alignment, lengths)
