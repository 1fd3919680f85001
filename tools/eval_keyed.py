"""Measure what the animator gets: motions keyed onto the default NIFTY character through
the add-on (bpy wheel, headless), scored on the skinned character as Blender evaluates it.

    python tools/eval_keyed.py [--scenes 30] [--actions sit lift] [--fps 30] [--cmu 12]
                               [--generalisation | --data DATA/val] [--no-cleanup] [--kinds KIND ...]
                               [--raise LO HI] [--json OUT.json]

Scenes: the evaluation's library scenes (``core.factory.evaluation.scenes``, the object's
canonical frame as the world, the character where the scene's person starts, facing its
way; ``--front auto`` as the add-on's default), or with ``--generalisation`` seats and boxes
built here whose proportions the library does not draw, or with ``--data`` held-out scenes
from a dataset split (``python -m core data``'s ``val``: a held-out motion's fitted object,
placed 1-5 m away; its start pose is not used, the character stands where the scene's
person starts); ``--raise LO HI`` stands each scene's object on a surface LO-HI m up (a box
on a table: the surface is not modelled). Each scene: Generate (10
candidates, the product's generator, the weights' defaults), the best candidate keyed
with Clean Up Feet (unless ``--no-cleanup``), then per frame the character's evaluated
mesh and bones.

Columns (per action; means over the motions unless said):
  below1cm  % of motions with any vertex more than 1 cm below the floor in any frame
  low_cm    the lowest vertex over all frames and motions, cm
  plant_cm  |sole height| over the frames a foot stands on the floor (toe under 0.15 m/s in
            3D, sole under 3 cm; 95th pct), cm
  skate     the paper's foot skating (right toe joint), cm/frame at 30 fps
  sole_sk   the same formula with the foot's lowest vertex as its height (the toe joint
            stands 3 cm over the sole, so the paper's weight never fires on a flat foot)
  d2o<=2cm  % of motions whose last-frame body is within 2 cm of the object
  pen<=2cm  % of the reaching motions whose body is never more than 2 cm inside the object
            before the last second (every 3rd frame)
  seat_cm   sit: the pelvis joint's height over the seat top in the last frame (median,
            [5th, 95th]); real seated CMU anchors over their fitted seats beside it
  front     % of scenes whose chosen front is the object's true one (``core.objects.front.
            front_is_right``: the open side of a seat with a back, a long side of an elongated
            object; stools and near-square boxes and tables have none to score)
  table     lift from a table (``--raise``, raised dataset scenes): % of motions whose body
            never goes more than 2 cm into the table's top (a generic table, ``table_boxes``),
            % whose final wrists are both over its top, the final pelvis height and the back's
            lean from the vertical (pelvis to neck, degrees; 5/50/95)
  floating  % of motions with both soles more than 5 cm over the floor in some frame of the
            walk (before the last second and before the pelvis first drops 10 cm under
            its start: walking keeps a foot down; a body lifted onto a tall seat too early
            floats; two swings of the finishing that overlap, each 5 cm up at mid-swing,
            count too); walk_air: the lower sole's highest point during the walk (95th pct
            over the motions), cm
  hands     lift: % of motions whose last frame has both wrist bones within 5 cm of the
            object, on opposite sides or on a handle (``core.factory.metrics.hands``)

``--cmu N``: N real clips each of walking, sitting down and picking up (../shared/mocap/cmu)
re-posed on the character's bone lengths (``on_character_bones``, as a generated motion is
made for them), then sent through the same keying path onto the same character: the yardstick.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
STILL_M_S = 0.15  # a foot this slow (3D) is standing
FLOAT_M = 0.05    # both soles higher than this during the walk: the body floats
SIT_DROP_M = 0.10  # the walk ends where the pelvis first drops this far under its start


def _setup(fps: int):
    import bpy

    import nifty_blender

    bpy.ops.wm.read_factory_settings(use_empty=True)
    nifty_blender.register()
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, 1.0
    return bpy


def _character(bpy):
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    body = [c for c in rig.children if c.type == "MESH"][0]
    return rig, body


def _mesh_object(bpy, name, vertices, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices).tolist(), [], np.asarray(faces).tolist())
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _foot_vertex_sets(body):
    """Indices of the body's vertices skinned mostly to each foot (ankle + toe groups)."""
    groups = {g.index: g.name for g in body.vertex_groups}
    weight = {side: np.zeros(len(body.data.vertices)) for side in ("left", "right")}
    for v in body.data.vertices:
        for g in v.groups:
            name = groups[g.group]
            for side in ("left", "right"):
                if name in (f"{side}_ankle", f"{side}_foot"):
                    weight[side][v.index] += g.weight
    return [np.flatnonzero(weight[s] >= 0.5) for s in ("left", "right")]


def _read_frames(bpy, rig, body, first, last):
    """(F, V, 3) evaluated body vertices and {bone: (F, 3)} heads, world."""
    scene = bpy.context.scene
    verts, heads = [], {b: [] for b in ("pelvis", "right_foot", "left_foot", "left_wrist", "right_wrist", "neck")}
    for f in range(first, last + 1):
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        ev = body.evaluated_get(dg)
        m = ev.to_mesh()
        v = np.empty(len(m.vertices) * 3)
        m.vertices.foreach_get("co", v)
        ev.to_mesh_clear()
        w = np.array(body.matrix_world)
        verts.append(v.reshape(-1, 3) @ w[:3, :3].T + w[:3, 3])
        rw = np.array(rig.matrix_world)
        for b in heads:
            heads[b].append(rw[:3, :3] @ np.array(rig.pose.bones[b].head) + rw[:3, 3])
    return np.array(verts), {b: np.array(h) for b, h in heads.items()}


def _floor_and_feet(verts, heads, feet, fps):
    from core.factory.metrics.foot_skate import foot_skating, skate_weights

    lowest = verts[:, :, 2].min(1)
    soles = np.stack([verts[:, idx, 2].min(1) for idx in feet], axis=1)  # (F, 2)
    planted = []
    for k, side in enumerate(("left", "right")):
        toe = heads[f"{side}_foot"]
        # planted = standing still on the floor: the toe moving under 0.15 m/s in 3D, the
        # sole within 3 cm of the floor (a speed-and-height detector with hysteresis, as
        # the finishing uses, also counts a foot rising slowly into its swing, 3-5 cm on
        # real clips; a seated foot resting in the air is not planted)
        still = np.linalg.norm(np.gradient(toe, axis=0), axis=-1) * fps < STILL_M_S
        mask = still & (soles[:, k] < 0.03)
        planted += list(np.abs(soles[mask, k]))
    toe = heads["right_foot"]
    joints = np.zeros((len(toe), 22, 3))
    joints[:, 11] = toe
    step = np.linalg.norm(np.diff(toe[:, :2], axis=0), axis=-1)
    h = 0.5 * (soles[1:, 1] + soles[:-1, 1])
    sole_skate = 100.0 * float(np.mean(skate_weights(h) * step)) * (fps / 30.0) if len(step) else 0.0
    # the walk: before the last second and before the pelvis first drops 10 cm under its
    # start (a seated sitter may lift its feet, a bar stool's rests them on the rung)
    pelvis = heads["pelvis"][:, 2]
    dropped = np.flatnonzero(pelvis < pelvis[0] - SIT_DROP_M)
    walk_end = min(len(soles) - int(round(fps)), int(dropped[0]) if len(dropped) else len(soles))
    approach = soles[: max(0, walk_end)]
    floating = bool((approach.min(1) > FLOAT_M).any()) if len(approach) else False
    walk_air = float(approach.min(1).max()) if len(approach) else 0.0   # the lower sole's highest, m
    return {"below_1cm": bool((lowest < -0.01).any()), "lowest_m": float(lowest.min()), "floating": floating,
            "walk_air_m": walk_air,
            "planted_sole_m": float(np.percentile(planted, 95)) if planted else 0.0,
            "skate": float(foot_skating(joints, fps)), "sole_skate": sole_skate}


def _contact(verts, vertices, faces, fps, action):
    from core.geometry.mesh_distance import MeshQuery

    q = MeshQuery(np.asarray(vertices, np.float64), np.asarray(faces))
    d2o = float(q.unsigned_distance(verts[-1]).min())
    approach = range(0, max(1, len(verts) - int(fps)), 3)
    depth = 0.0
    if d2o <= 0.02:
        depth = max(float(max(0.0, -q.signed_distance(verts[f]).min())) for f in approach)
    return {"d2o_m": d2o, "reached": d2o <= 0.02, "approach_depth_m": depth}


def _both_hands(heads, vertices, faces) -> bool:
    """The keyed wrists of the last frame against the object (the evaluation's rule)."""
    from core.factory.metrics.hands import WRISTS, both_hands_on
    from core.factory.metrics.object_geometry import object_geometry

    joints = np.zeros((22, 3))
    joints[list(WRISTS)] = heads["left_wrist"][-1], heads["right_wrist"][-1]
    return both_hands_on(joints, object_geometry(np.asarray(vertices, np.float64), np.asarray(faces)))


TABLE_MARGIN_M = 0.10     # the table under a raised object: its top this much wider on every side
TABLE_TOP_M = 0.03        # ... and this thick


def table_boxes(vertices):
    """[(lo (3,), hi (3,))] the generic table under a raised object (scored and drawn, not
    given to Generate): its top under the object, TABLE_MARGIN_M wider on every side, and
    four legs at its corners."""
    v = np.asarray(vertices, np.float64)
    lo, hi, e = v[:, :2].min(0) - TABLE_MARGIN_M, v[:, :2].max(0) + TABLE_MARGIN_M, float(v[:, 2].min())
    boxes = [(np.array([lo[0], lo[1], e - TABLE_TOP_M]), np.array([hi[0], hi[1], e]))]
    for x in (lo[0], hi[0] - 0.05):
        for y in (lo[1], hi[1] - 0.05):
            boxes.append((np.array([x, y, 0.0]), np.array([x + 0.05, y + 0.05, e - TABLE_TOP_M])))
    return boxes


def _on_a_table(verts, heads, vertices):
    """A lift from a table: how deep the body goes into the table's top (every 3rd frame,
    the whole motion: the character ends beside it), whether both final wrists are over
    the table's top (on the object, not reaching under it), the final pelvis height."""
    (lo, hi), = table_boxes(vertices)[:1]
    c, half = (lo + hi) / 2, (hi - lo) / 2
    depth = 0.0
    for f in range(0, len(verts), 3):
        q = np.abs(verts[f] - c) - half
        inside = np.minimum(q.max(-1), 0.0)
        depth = max(depth, float(-inside.min()))
    top = float(hi[2])
    wrists = np.array([heads["left_wrist"][-1], heads["right_wrist"][-1]])
    back = heads["neck"][-1] - heads["pelvis"][-1]
    return {"table_depth_m": depth, "wrists_over_top": bool((wrists[:, 2] > top + 0.02).all()),
            "pelvis_last_m": float(heads["pelvis"][-1, 2]),
            "lean_deg": float(np.degrees(np.arctan2(np.linalg.norm(back[:2]), back[2])))}


def _generalisation_scenes(action, count, seed, start_state, offsets):
    """Objects of the library's kinds with proportions outside its draws, 1-5 m in front."""
    import sys as _sys

    _sys.path.insert(0, str(REPO / "tests" / "runtime"))
    from core.factory.data.standin import Box, box_mesh
    from core.factory.evaluation.scenes import TestScene, _yaw
    from test_front import GENERALISATION

    extra_lift = {"wide_crate": [Box((0, 0, 0.2), (0.9, 0.5, 0.4))], "flat_parcel": [Box((0, 0, 0.06), (0.6, 0.4, 0.12))],
                  "tall_box": [Box((0, 0, 0.4), (0.3, 0.3, 0.8))]}
    shapes = GENERALISATION if action == "sit" else extra_lift
    rng = np.random.default_rng(40_000 + seed)
    names = sorted(shapes)
    out = []
    for s in range(count):
        name = names[s % len(names)]
        v, f = box_mesh(shapes[name])
        v = v - [0.0, 0.0, v[:, 2].min()]
        lo, hi = v.min(0), v.max(0)
        v = v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]
        distance = rng.uniform(1.5, 4.0)
        bearing = math.radians(rng.uniform(-45.0, 45.0))
        where = np.array([-math.sin(bearing), math.cos(bearing)]) * distance
        pose = _yaw(math.atan2(where[0], -where[1]) + math.radians(rng.uniform(-60.0, 60.0)))
        pose[:2, 3] = where
        out.append(TestScene(v, f, pose, start_state, offsets, name, f"generalisation:{name}"))
    return out


def _seat_height(scene):
    from core.objects.library import make_object

    if not scene.source.startswith("library:"):
        return None
    _, kind, seed = scene.source.split(":")
    seat = make_object(kind, int(seed)).seat
    return None if seat is None else float(seat.height)


def run_scenes(bpy, action, scenes, fps, cleanup, log, kinds=None, refused=None, steps=None):
    """The scenes keyed and scored (one row each); a scene the add-on refuses is appended
    to ``refused`` instead."""
    from core.errors import InputError
    from core.generate import is_raised
    from core.generate.feet import finish_feet  # noqa: F401  (the add-on's Clean Up Feet)
    from core.objects.front import front_is_right
    from nifty_blender import job as job_mod

    rows = []
    refused = [] if refused is None else refused
    for i, scene in enumerate(scenes):
        if kinds and scene.kind.removesuffix(RAISED_SUFFIX) not in kinds:
            continue  # (the others keep their seeds: each scene's seed is its place in the list)
        for o in list(bpy.data.objects):
            bpy.data.objects.remove(o, do_unlink=True)
        rig, body = _character(bpy)
        feet = _foot_vertex_sets(body)
        person = np.linalg.inv(scene.object_pose)   # the person's canonical frame in the object's
        rig.location = (float(person[0, 3]), float(person[1, 3]), 0.0)
        rig.rotation_euler = (0.0, 0.0, math.atan2(person[1, 0], person[0, 0]))
        obj = _mesh_object(bpy, scene.kind, scene.vertices, scene.faces)
        bpy.context.view_layer.update()  # the character's new place, as Generate reads it
        s = bpy.context.scene.nifty
        s.target, s.character, s.object_front = obj, rig, "AUTO"
        s.candidates, s.seed, s.clean_up_feet = 10, i, cleanup
        if steps is not None:
            s.steps = steps   # the panel's Steps (default: its own, the shipped weights' steps)
        t0 = time.perf_counter()
        job = job_mod.new_job(bpy.context, action, generator=job_mod.nifty_steps)
        try:
            job.run()
        except InputError as e:
            # the add-on refuses it (a held-out placement clipped to the 5 m the models learned,
            # which the add-on measures a millimetre farther): counted, not scored
            refused.append({"scene": i, "kind": scene.kind, "why": str(e)})
            if log:
                log(f"  {action} {i + 1}/{len(scenes)} {scene.kind}: refused: {e}")
            continue
        job.apply(bpy.context)
        seconds = time.perf_counter() - t0
        first, last = (int(x) for x in rig.animation_data.action.frame_range)
        verts, heads = _read_frames(bpy, rig, body, first, last)
        row = {"kind": scene.kind, "seconds": seconds, **_floor_and_feet(verts, heads, feet, fps),
               **_contact(verts, scene.vertices, scene.faces, fps, action)}
        # (a dataset scene's fitted object is not in the library's canonical frame: no front to score)
        row["front_right"] = (front_is_right(scene.kind, scene.vertices, job.result.world_from_objects[job.result.best][:2, 1])
                              if scene.source.startswith("library:") or scene.source.startswith("generalisation")
                              else None)
        if action == "lift" and is_raised(scene.vertices):
            row.update(_on_a_table(verts, heads, scene.vertices))
        if action == "lift":
            row["both_hands"] = _both_hands(heads, scene.vertices, scene.faces)
            row["wrists_last"] = [heads["left_wrist"][-1].tolist(), heads["right_wrist"][-1].tolist()]
        seat = _seat_height(scene) if action == "sit" else None
        if seat is not None:
            row["pelvis_over_seat_m"] = float(heads["pelvis"][-1, 2] - seat)
            row["seat_height_m"] = seat
        rows.append(row)
        if log:
            log(f"  {action} {i + 1}/{len(scenes)} {scene.kind}: low {row['lowest_m'] * 100:.1f} cm, "
                f"d2o {row['d2o_m'] * 100:.1f} cm, {seconds:.1f} s")
    return rows


def on_character_bones(motion, bone_lengths):
    """A real clip re-posed on the character's bone lengths (its rotations kept; the path
    scaled about its start on the floor by the ratio of leg lengths), as a generated
    motion is made for the character's bones (the add-on passes them to the generator).
    The CMU skeletons' bone directions are the template's to within 2.3 degrees. Keyed
    on its own skeleton, a clip's feet are matched to the character's by their joints,
    and the character's longer toes went 2 cm through the floor where a foot pitched."""
    from core.motion.motion import Motion
    from core.skeleton import Skeleton

    skeleton = Skeleton.from_bone_lengths(np.asarray(bone_lengths, dtype=np.float64))
    ratio = float(skeleton.bone_lengths[[3, 6]].sum() / motion.skeleton.bone_lengths[[3, 6]].sum())
    root = motion.root_translation
    origin = np.array([root[0, 0], root[0, 1], 0.0])
    return Motion(motion.rotations, origin + (root - origin) * ratio, skeleton, motion.fps)


def run_cmu(bpy, per_category, fps, cleanup, log):
    """Real clips through the same keying path (apply_motion) onto the same character."""
    from core.factory.mocap.cached_set import default_mocap_dir, load_mocap_dataset
    from core.motion.canonical import canonicalize
    from nifty_blender.apply import apply_motion
    from nifty_blender.character import character

    folder = default_mocap_dir()
    if folder is None:
        return {}
    dataset = load_mocap_dataset(folder)
    out = {}
    for category in ("locomotion", "sit", "lift"):
        rows = []
        for clip in dataset.by_category(category)[:per_category]:
            m = clip.motion
            if m.num_frames < 60:
                continue
            m, _ = canonicalize(m.slice(0, min(150, m.num_frames)), 0)
            for o in list(bpy.data.objects):
                bpy.data.objects.remove(o, do_unlink=True)
            rig, body = _character(bpy)
            feet = _foot_vertex_sets(body)
            m = on_character_bones(m, character(rig).bone_lengths)
            apply_motion(bpy.context, rig, m, f"CMU {clip.info.clip}", 1, clean_up_feet=cleanup)
            first, last = (int(x) for x in rig.animation_data.action.frame_range)
            verts, heads = _read_frames(bpy, rig, body, first, last)
            rows.append({"clip": clip.info.clip, **_floor_and_feet(verts, heads, feet, fps)})
        out[category] = rows
        if log:
            log(f"  cmu {category}: {len(rows)} clips")
    return out


def summarize(rows):
    if not rows:
        return {}
    s = {"n": len(rows),
         "pct_below_1cm": 100.0 * np.mean([r["below_1cm"] for r in rows]),
         "pct_floating": 100.0 * np.mean([r.get("floating", False) for r in rows]),
         "walk_air_cm_p95": 100.0 * float(np.percentile([r.get("walk_air_m", 0.0) for r in rows], 95)),
         "lowest_cm": 100.0 * min(r["lowest_m"] for r in rows),
         "planted_sole_cm_p95": 100.0 * float(np.percentile([r["planted_sole_m"] for r in rows], 95)),
         "skate": float(np.mean([r["skate"] for r in rows])),
         "sole_skate": float(np.mean([r["sole_skate"] for r in rows]))}
    if "d2o_m" in rows[0]:
        reached = [r for r in rows if r["reached"]]
        s["pct_d2o_2cm"] = 100.0 * len(reached) / len(rows)
        s["pct_pen_2cm"] = 100.0 * np.mean([r["approach_depth_m"] <= 0.02 for r in reached]) if reached else None
        fronted = [r["front_right"] for r in rows if r.get("front_right") is not None]
        s["pct_front_right"] = 100.0 * float(np.mean(fronted)) if fronted else None
        s["seconds"] = float(np.mean([r["seconds"] for r in rows]))
    hands = [r["both_hands"] for r in rows if "both_hands" in r]
    if hands:
        s["pct_both_hands"] = 100.0 * float(np.mean(hands))
    tables = [r for r in rows if "table_depth_m" in r]
    if tables:
        s["pct_table_2cm"] = 100.0 * float(np.mean([r["table_depth_m"] <= 0.02 for r in tables]))
        s["pct_wrists_over_top"] = 100.0 * float(np.mean([r["wrists_over_top"] for r in tables]))
        s["pelvis_last_cm"] = [round(100 * float(np.percentile([r["pelvis_last_m"] for r in tables], q)), 1)
                               for q in (5, 50, 95)]
        s["lean_deg"] = [round(float(np.percentile([r["lean_deg"] for r in tables], q)), 1) for q in (5, 50, 95)]
    seats = [r["pelvis_over_seat_m"] for r in rows if "pelvis_over_seat_m" in r]
    if seats:
        s["pelvis_over_seat_cm"] = [round(100 * float(np.percentile(seats, q)), 1) for q in (5, 50, 95)]
    return s


def anchor_seat_range():
    """Pelvis joint over the fitted seat top of the real seated CMU anchors, cm (5/50/95 pct)."""
    from core.factory.anchors.anchor import anchors_from_list
    from core.factory.mocap.cached_set import default_mocap_dir, load_mocap_dataset

    folder = default_mocap_dir()
    if folder is None:
        return None
    anchors = anchors_from_list(load_mocap_dataset(folder), action="sit", mirror=False)
    over = []
    for a in anchors:
        if "seat_height" in a.object.params:
            from core.skeleton import forward_kinematics

            import torch

            j, _ = forward_kinematics(torch.from_numpy(a.rotations), torch.from_numpy(a.root), a.offsets)
            over.append(float(j[0, 2]) - float(a.object.params["seat_height"]))
    return [round(100 * float(np.percentile(over, q)), 1) for q in (5, 50, 95)] if over else None


def _use_weights(folder: Path) -> None:
    """Generate with the weights under ``folder`` (``folder/sit``, ``folder/lift``), as the
    add-on does when its Weights preference names that folder."""
    import dataclasses

    from nifty_blender import job as job_mod

    if not any((folder / a).is_dir() for a in ("sit", "lift")):
        raise SystemExit(f"--weights {folder}: no sit/ or lift/ folder in it")

    original = job_mod.get_preferences
    job_mod.get_preferences = lambda context=None: dataclasses.replace(original(context), weights_dir=str(folder))


RAISED_SUFFIX = " on a table"


def raised_scenes(scenes, lo: float, hi: float, seed: int = 0):
    """Each scene's object lifted onto a surface a seeded ``lo``-``hi`` m up (its kind
    named "... on a table")."""
    import dataclasses

    rng = np.random.default_rng(50_000 + seed)
    out = []
    for scene in scenes:
        up = float(rng.uniform(lo, hi))
        out.append(dataclasses.replace(scene, vertices=np.asarray(scene.vertices) + [0.0, 0.0, up],
                                       kind=scene.kind + RAISED_SUFFIX, source=f"{scene.source}@{up:.2f}m"))
    return out


def per_kind(rows):
    """summarize() per object kind, kinds sorted."""
    return {k: summarize([r for r in rows if r["kind"] == k]) for k in sorted({r["kind"] for r in rows})}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", type=int, default=30)
    p.add_argument("--actions", nargs="+", default=["sit", "lift"], choices=("sit", "lift"))
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--cmu", type=int, default=0, help="real clips per category through the same keying path")
    p.add_argument("--generalisation", action="store_true", help="seats and boxes outside the library's draws")
    p.add_argument("--data", type=Path, default=None,
                   help="a dataset split folder (e.g. DATA/val): held-out scenes, each a held-out motion's "
                        "fitted object and placement (core.factory.evaluation.scenes_from_dataset)")
    p.add_argument("--no-cleanup", action="store_true", help="key without Clean Up Feet")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--kinds", nargs="+", default=None, help="only the scenes of these kinds (each keeps its seed)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--weights", type=Path, default=None,
                   help="a folder holding sit/ and/or lift/ weights folders (the add-on's Weights preference)")
    p.add_argument("--raise", dest="raise_m", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="stand every scene's object on a surface LO-HI m up (seeded per scene; the surface itself "
                        "is not modelled): lifts from a table or shelf")
    p.add_argument("--steps", type=int, default=None,
                   help="the panel's Steps (default: the panel's own; the panel passes it over the weights' defaults)")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    bpy = _setup(args.fps)
    if args.weights is not None:
        _use_weights(args.weights.resolve())
    from core.factory.evaluation.scenes import scenes_from_dataset, scenes_from_library
    from core.generate import load_models
    from core.skeleton import Skeleton

    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    report = {"fps": args.fps, "cleanup": not args.no_cleanup, "scenes": {}, "cmu": {}}
    for action in args.actions:
        skeleton = Skeleton.template()
        start = load_models(action).start_pose.state(skeleton).numpy()
        if args.data is not None:
            scenes = scenes_from_dataset(args.data, args.scenes, 0)
        elif args.generalisation:
            scenes = _generalisation_scenes(action, args.scenes, 0, start, skeleton.offsets)
        else:
            scenes = scenes_from_library(action, args.scenes, start, skeleton.offsets, 0)
        if args.raise_m is not None:
            scenes = raised_scenes(scenes, *args.raise_m)
        refused = []
        rows = run_scenes(bpy, action, scenes, args.fps, not args.no_cleanup, log, args.kinds, refused, args.steps)
        summary = summarize(rows)
        summary["refused"] = len(refused)
        report["scenes"][action] = {"summary": summary, "per_kind": per_kind(rows), "rows": rows, "refused": refused}
    if args.cmu:
        for category, rows in run_cmu(bpy, args.cmu, args.fps, not args.no_cleanup, log).items():
            report["cmu"][category] = {"summary": summarize(rows), "rows": rows}
        report["anchor_pelvis_over_seat_cm"] = anchor_seat_range()
    print(json.dumps({k: ({a: v["summary"] for a, v in report[k].items()} if k in ("scenes", "cmu") else report[k])
                      for k in report}, indent=1))
    for action, v in report["scenes"].items():
        print(f"per kind, {action}: kind n d2o<=2cm pen<=2cm pelvis_over_seat_cm(p5/50/95) below1cm both_hands floating")
        for kind, s in v["per_kind"].items():
            print(f"  {kind:24s} {s['n']:3d} {s['pct_d2o_2cm']:6.1f} {s['pct_pen_2cm'] if s['pct_pen_2cm'] is not None else float('nan'):6.1f} "
                  f"{s.get('pelvis_over_seat_cm', '-')} {s['pct_below_1cm']:5.1f} {s.get('pct_both_hands', '-')} "
                  f"{s['pct_floating']:5.1f}"
                  + (f"  table<=2cm {s['pct_table_2cm']:.1f} wrists_over_top {s['pct_wrists_over_top']:.1f} "
                     f"pelvis_cm {s['pelvis_last_cm']} lean_deg {s['lean_deg']}" if "pct_table_2cm" in s else ""))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    import os

    sys.stdout.flush()
    os._exit(0)  # bpy 4.5 can hang in its exit handlers after scene work


if __name__ == "__main__":
    sys.exit(main())
