"""The add-on's seams (bpy 4.5 wheel): ``core`` is reached only through
``nifty_blender.core_access`` and its table of core modules; a character's bone map is
stored on its armature (two characters in one scene, each with its own; the Scene-level
map of older files read as the fallback; kept through save and reload); the one job
runner takes its generator from the registered runtime state."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest
from test_addon_helpers import (MIXAMO_NAMES, REPO, add_chair, bpy, bpy_exit_guard,  # noqa: F401
                                build_rig, fresh_scene, rest_joints_for)

ADDON = REPO / "nifty_blender"


def _core_uses(path: Path) -> tuple[list[str], list[str]]:
    """(names passed to core("..."), direct imports of core / importlib) in one file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names, imports = [], []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "core" and node.args:
            arg = node.args[0]
            names.append(arg.value if isinstance(arg, ast.Constant) else "<not a literal>")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and \
                node.module.split(".")[0] in ("core", "importlib"):
            imports.append(node.module)
        elif isinstance(node, ast.Import):
            imports += [a.name for a in node.names if a.name.split(".")[0] in ("core", "importlib")]
    return names, imports


def test_core_is_reached_only_through_core_access():
    from nifty_blender import core_access

    used = set()
    for path in sorted(ADDON.glob("*.py")):
        names, imports = _core_uses(path)
        used |= set(names)
        if path.name == "core_access.py":
            continue
        if path.name == "batch.py":  # finds the add-on package itself, never core
            imports = [m for m in imports if m != "importlib"]
        assert not imports, f"{path.name} imports {imports}: reach core through core_access.core(name)"
    assert used == set(core_access.CORE_MODULES), used ^ set(core_access.CORE_MODULES)  # no more, no less
    for name in core_access.CORE_MODULES:  # every entry imports (the rename is one edit there)
        assert core_access.core(name).__name__ == "core." + core_access.CORE_MODULES[name]
    with pytest.raises(KeyError, match="CORE_MODULES"):
        core_access.core("diffusion.generate")  # the table's short names only


def _two_characters():
    """A Mixamo-named rig and the default character in one scene."""
    from core.skeleton import Skeleton

    fresh_scene()
    mixamo = build_rig("Armature", MIXAMO_NAMES, rest_joints_for(Skeleton.template().offsets))
    bpy.ops.nifty.add_character()
    nifty = bpy.context.object
    return mixamo, nifty


def test_each_character_keeps_its_own_bone_map(tmp_path):
    from nifty_blender.character import bone_map_choice
    from nifty_blender.core_access import RetargetError
    from nifty_blender.job import gather_inputs

    mixamo, nifty = _two_characters()
    chair, _ = add_chair((0.0, 1.6, 0.0), math.pi)
    s = bpy.context.scene.nifty
    s.target, s.object_front = chair, "POS_Y"
    assert mixamo.nifty.bone_map == nifty.nifty.bone_map == "AUTO"
    mixamo.nifty.bone_map = "Mixamo"
    nifty.nifty.bone_map = "NIFTY"
    assert bone_map_choice(mixamo, bpy.context.scene) == "Mixamo"
    for rig, expected in ((mixamo, "Mixamo"), (nifty, "NIFTY")):
        inputs = gather_inputs(bpy.context, s, "sit", armature=rig)
        assert inputs.character.bone_map.name == expected
    # A map that does not fit one character does not touch the other.
    nifty.nifty.bone_map = "Mixamo"
    with pytest.raises(RetargetError, match="does not fit armature 'NIFTY Character'"):
        gather_inputs(bpy.context, s, "sit", armature=nifty)
    assert gather_inputs(bpy.context, s, "sit", armature=mixamo).character.bone_map.name == "Mixamo"
    # Saved with the file, on the armature.
    path = tmp_path / "two.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert bpy.data.objects["Armature"].nifty.bone_map == "Mixamo"
    assert bpy.data.objects["NIFTY Character"].nifty.bone_map == "Mixamo"


def test_scene_level_bone_map_of_older_files_is_the_fallback():
    from nifty_blender.character import bone_map_choice

    mixamo, nifty = _two_characters()
    scene = bpy.context.scene
    assert bone_map_choice(mixamo, scene) == "AUTO"
    scene.nifty.bone_map = "Mixamo"  # what a file saved before the move holds
    assert bone_map_choice(mixamo, scene) == bone_map_choice(nifty, scene) == "Mixamo"
    nifty.nifty.bone_map = "AUTO"  # set on the character: its own setting wins
    assert bone_map_choice(nifty, scene) == "AUTO" and bone_map_choice(mixamo, scene) == "Mixamo"


def test_new_jobs_take_the_registered_generator():
    import addon_standin
    from nifty_blender import job, runtime

    fresh_scene()
    bpy.ops.nifty.add_character()
    chair, _ = add_chair((0.0, 1.6, 0.0), math.pi)
    bpy.context.scene.nifty.target = chair
    assert runtime.state().generator is addon_standin.standin_steps  # installed by fresh_scene
    assert job.new_job(bpy.context, "sit").generator == "mocap-standin"
    runtime.state().generator = None
    made = job.new_job(bpy.context, "sit")
    assert made.generator == "nifty" and made.result is None  # nothing runs before the first step
    assert job.new_job(bpy.context, "sit", generator=addon_standin.standin_steps).generator == "mocap-standin"
    addon_standin.install()
