"""Keying puts the character's own soles where the motion's body has its soles: a rig
whose mesh reaches further below its foot joints (thick-soled boots, another body) is
raised by the difference, so its feet are not sunk through the floor."""

from __future__ import annotations

import math

import numpy as np
from test_addon_helpers import add_chair, bpy, bpy_exit_guard, fresh_scene  # noqa: F401


def _body(rig):
    return [c for c in rig.children if c.type == "MESH"][0]


def _lowest_vertex(rig, frame: int) -> float:
    bpy.context.scene.frame_set(frame)
    body = _body(rig)
    ev = body.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    w = np.array(body.matrix_world)
    return float((co.reshape(-1, 3) @ w[:3, :3].T + w[:3, 3])[:, 2].min())


def _generate_sit(deeper_soles_m: float) -> tuple[float, float]:
    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    if deeper_soles_m:
        body = _body(rig)
        co = np.empty(len(body.data.vertices) * 3)
        body.data.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        feet = {g.index for g in body.vertex_groups if g.name.endswith(("_ankle", "_foot"))}
        for v in body.data.vertices:     # the feet's vertices reach further down (boots)
            if sum(g.weight for g in v.groups if g.group in feet) >= 0.5:
                co[v.index, 2] -= deeper_soles_m
        body.data.vertices.foreach_set("co", co.ravel())
        body.data.update()
    from nifty_blender.apply import rig_sole_depth
    from nifty_blender.character import character

    depth = rig_sole_depth(character(rig))
    obj, _ = add_chair((0.0, 1.5, 0.0), math.pi)
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front, s.candidates = obj, rig, "POS_Y", 2
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    first = int(rig.animation_data.action.frame_range[0])
    return depth, _lowest_vertex(rig, first)


def test_a_rig_with_deeper_soles_still_stands_on_the_floor():
    depth, lowest = _generate_sit(0.0)
    from core.generate.feet import sole_depth
    from core.skeleton import Skeleton

    assert abs(depth - sole_depth(Skeleton.template())) < 0.01   # the default character: the body's own soles
    booted_depth, booted_lowest = _generate_sit(0.04)
    assert abs(booted_depth - depth - 0.04) < 0.002
    # standing at the start: the soles on the floor for both, not 4 cm under it for the booted one
    assert abs(booted_lowest - lowest) < 0.01
    assert booted_lowest > -0.015


def test_a_motion_made_for_other_bones_is_keyed_with_the_soles_on_the_floor():
    """A real CMU walk on its own subject's skeleton (legs 5% shorter than the default
    character's) keyed with Clean Up Feet: the path is scaled to the character's legs, and
    its feet were matched on the unscaled path, which raised the walk by that scaling
    twice: the soles floated 4.2 cm over the floor (median over the frames)."""
    from pathlib import Path

    import pytest

    cmu = Path(__file__).resolve().parents[2].parent / "shared" / "mocap" / "cmu" / "locomotion" / "07_01.bvh"
    if not cmu.is_file():
        pytest.skip("../shared/mocap/cmu is not present")
    import addon_standin

    from core.motion.canonical import canonicalize
    from nifty_blender.apply import apply_motion

    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    motion, _ = canonicalize(addon_standin.load_clip("locomotion/07_01.bvh").slice(0, 60), 0)
    apply_motion(bpy.context, rig, motion, "CMU walk", 1, clean_up_feet=True)
    lowest = [_lowest_vertex(rig, f) for f in range(1, 61, 3)]
    assert abs(float(np.median(lowest))) < 0.01, np.round(lowest, 3)
