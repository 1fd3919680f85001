"""Figures of the Blender add-on on the bpy 4.5 wheel (headless), with the REAL generator.

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_addon.py [--per-side 578] [--json]

Prints, one line each:

1. enabling the extension: ``import bpy``, then ``import nifty_blender`` +
   ``register()``, in a fresh process, and whether torch or core got imported by it:
   the first time (a fresh copy of the add-on, its source compiled, nothing written) and
   at every later start (Python's bytecode cache, written by a first start, read);
2. Generate Sit with the panel's defaults (10 candidates, 10 steps) on the NIFTY
   character and a library chair: the first press (loads torch and the weights) and a
   second one;
3. a preview refresh after a slider move (Guidance 1.0 -> 1.5 with Auto Preview on):
   from the debounced regeneration's start to the refreshed preview, driving
   ``preview.tick`` the way its timer does (a 0.08 s budget per tick; the timer's
   0.02 s gaps between ticks are added as the wall time it would take in Blender);
4. a 2-million-face target (a box of 6 x per-side^2 quads, stool-sized; 4 million
   triangles): building it, gathering the inputs (mesh conversion included) and a whole
   Generate Sit, each with its time and its peak memory (RSS high-water mark, reset
   before each step where Linux allows it).

``add_big_box`` (tests/addon/addon_bigbox.py) is shared with tests/addon/test_addon_bigmesh.py.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from test_support import load_test_helper  # noqa: E402


_bigbox = load_test_helper("addon_bigbox")  # the big box and the memory figures, shared with the tests
add_big_box, peak_rss_mb, reset_peak_rss, rss_mb = (_bigbox.add_big_box, _bigbox.peak_rss_mb,
                                                     _bigbox.reset_peak_rss, _bigbox.rss_mb)


class Step:
    """Time and peak RSS of a block: with Step() as s: ...; s.seconds, s.peak_mb."""

    def __enter__(self):
        self.reset = reset_peak_rss()
        self.rss_before = rss_mb()
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
        self.peak_mb = peak_rss_mb()
        self.rss_after = rss_mb()
        return False

    def figure(self) -> dict:
        return {"seconds": round(self.seconds, 3), "peak_rss_mb": round(self.peak_mb), "rss_before_mb": round(self.rss_before),
                "rss_after_mb": round(self.rss_after), "peak_is_since_start_of_step": self.reset}


# --------------------------------------------------------------------------------------
# The figures

_ENABLE = (
    "import os, sys, time\n"
    "t = time.perf_counter()\n"
    "import bpy\n"
    "t_bpy = time.perf_counter() - t\n"
    "sys.path.insert(0, {repo!r})\n"
    "t = time.perf_counter()\n"
    "import nifty_blender\n"
    "nifty_blender.register()\n"
    "t_reg = time.perf_counter() - t\n"
    "core = any(m == 'core' or m.startswith('core.') for m in sys.modules)\n"
    "print(repr((t_bpy, t_reg, 'torch' in sys.modules, core)))\n"
    "sys.stdout.flush(); os._exit(0)\n"
)


def _enable_once(repo: Path, write_bytecode: bool) -> tuple:
    env = dict(os.environ)
    if write_bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    out = subprocess.run([sys.executable, "-c", _ENABLE.format(repo=str(repo))], capture_output=True, text=True,
                         timeout=300, env=env)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    import ast

    return ast.literal_eval(out.stdout.strip().splitlines()[-1])


def enable_figures() -> dict:
    """Enabling, the first time (a fresh copy of the add-on: every module compiled from
    source, nothing written) and at a later start (the bytecode cache a first start wrote,
    as Python keeps it unless told not to)."""
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(REPO / "nifty_blender", Path(tmp) / "nifty_blender",
                        ignore=shutil.ignore_patterns("__pycache__"))
        t_bpy, t_first, torch_loaded, core_loaded = _enable_once(Path(tmp), write_bytecode=False)
        _enable_once(Path(tmp), write_bytecode=True)   # the first start that writes the cache
        _, t_later, _, _ = _enable_once(Path(tmp), write_bytecode=False)
    return {"import_bpy_s": round(t_bpy, 3), "register_s": round(t_first, 4), "register_cached_s": round(t_later, 4),
            "torch_imported": torch_loaded, "core_imported": core_loaded}


def _generate_sit(bpy) -> float:
    t = time.perf_counter()
    result = bpy.ops.nifty.generate_sit()
    if result != {"FINISHED"}:
        raise RuntimeError(f"Generate Sit returned {result}")
    return time.perf_counter() - t


def preview_refresh(bpy) -> dict:
    """A slider move -> the debounced regeneration, ticked like the timer does."""
    from nifty_blender import job, preview, runtime

    context = bpy.context
    s = context.scene.nifty
    before = preview.get()
    assert before is not None and s.auto_preview
    s.guidance = 1.5  # the update callback schedules the regeneration (after runtime.REGEN_DELAY_S)
    debounce = runtime.state().debounce
    assert debounce.due is not None, "moving the slider did not schedule a regeneration"
    due = debounce.due
    ticks, t0 = 0, time.perf_counter()
    first = None  # the first refreshed preview (the coarse pass, issue 18): seconds and ticks
    wait = preview.tick(context, now=due)  # the first tick after the pause: starts the job
    ticks += 1
    while wait is not None:
        if first is None and preview.get() is not before:
            first = (time.perf_counter() - t0, ticks)
        wait = preview.tick(context)
        ticks += 1
    compute = time.perf_counter() - t0
    if first is None:
        first = (compute, ticks)
    if bpy.app.timers.is_registered(preview._timer):
        bpy.app.timers.unregister(preview._timer)
    after = preview.get()
    assert after is not None and after is not before and after.job is not before.job, preview.message()
    return {"compute_s": round(compute, 3), "ticks": ticks,
            "wall_in_blender_s": round(compute + (ticks - 1) * job.TICK_INTERVAL_S, 3),
            "first_refresh_s": round(first[0], 3),
            "first_refresh_in_blender_s": round(first[0] + (first[1] - 1) * job.TICK_INTERVAL_S, 3),
            "coarse_steps": getattr(runtime, "PREVIEW_COARSE_STEPS", None), "steps": s.steps,
            "coarse_pass": s.steps >= getattr(runtime, "PREVIEW_COARSE_FROM", 10**9),
            "plus_debounce_pause_s": runtime.REGEN_DELAY_S, "candidates": after.num_candidates}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--per-side", type=int, default=578, help="quads per box side and row (578: 2.0 M faces)")
    p.add_argument("--json", action="store_true", help="also print all figures as one JSON line")
    p.add_argument("--skip-big", action="store_true", help="leave out the 2-million-face target (4.)")
    p.add_argument("--previews", type=int, default=1, help="preview refreshes to time (the median is printed)")
    args = p.parse_args(argv)
    figures = {"omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "cpu_count": os.cpu_count()}

    figures["enable"] = e = enable_figures()
    print(f"enable: import bpy {e['import_bpy_s']:.2f} s; import nifty_blender + register() {e['register_s'] * 1000:.0f} ms "
          f"the first time, {e['register_cached_s'] * 1000:.0f} ms at a later start (the bytecode cache); "
          f"torch imported: {e['torch_imported']}, core imported: {e['core_imported']}", flush=True)

    import bpy

    sys.path.insert(0, str(REPO))
    bpy.ops.wm.read_factory_settings(use_empty=True)  # the only reset in this process
    import nifty_blender
    from nifty_blender import job, scene_read

    nifty_blender.register()
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    bpy.ops.nifty.add_character()
    rig = bpy.context.active_object
    scene.cursor.location = (0.0, 1.5, 0.0)
    bpy.ops.nifty.add_object(kind="chair")
    chair = bpy.context.active_object
    chair.rotation_euler = (0.0, 0.0, np.pi)
    s = scene.nifty
    s.target, s.character = chair, rig  # everything else at the panel's defaults
    torch_before = "torch" in sys.modules  # Add NIFTY Character's body (core.body) imports it
    cold = _generate_sit(bpy)
    warm = _generate_sit(bpy)
    figures["generate_sit_chair"] = {"first_s": round(cold, 2), "second_s": round(warm, 2), "candidates": s.candidates,
                                     "steps": s.steps, "faces": len(chair.data.polygons),
                                     "torch_already_imported": torch_before}
    loads = "the weights; torch was already imported by Add NIFTY Character" if torch_before else "torch and the weights"
    print(f"Generate Sit (NIFTY character + library chair, {s.candidates} candidates x {s.steps} steps, real model): "
          f"first press {cold:.2f} s (loads {loads}), second {warm:.2f} s", flush=True)
    with Step() as st:
        job.gather_inputs(bpy.context, s, "sit")
    figures["gather_inputs_chair"] = st.figure()

    refreshes = []
    for k in range(args.previews):
        s.guidance = 1.0 + 0.1 * (k % 2)  # a different value each time: a real change
        from nifty_blender import preview as _preview

        _preview.cancel_regenerate()
        refreshes.append(preview_refresh(bpy))
    figures["preview_refreshes"] = refreshes
    figures["preview_refresh"] = r = sorted(refreshes, key=lambda x: x["compute_s"])[len(refreshes) // 2]
    if not r["coarse_pass"]:
        print(f"preview refresh after a slider move (after the {r['plus_debounce_pause_s']} s pause): "
              f"{r['compute_s']:.2f} s of sampling in {r['ticks']} timer ticks ({r['wall_in_blender_s']:.2f} s with "
              f"the timer's gaps), {r['steps']} steps, one pass", flush=True)
    else:
        print(f"preview refresh after a slider move (after the {r['plus_debounce_pause_s']} s pause): the coarse "
              f"{r['coarse_steps']}-step ghosts in {r['first_refresh_s']:.2f} s ({r['first_refresh_in_blender_s']:.2f} s "
              f"with the timer's gaps), the {r['steps']}-step ones in {r['compute_s']:.2f} s of sampling in {r['ticks']} "
              f"timer ticks ({r['wall_in_blender_s']:.2f} s with the gaps)", flush=True)
    s.guidance = 1.0
    from nifty_blender import preview

    preview.cancel_regenerate()
    if args.skip_big:
        if args.json:
            print(json.dumps(figures))
        return 0

    with Step() as st:
        big = add_big_box(bpy, "Big Box", args.per_side, location=(0.0, 1.6, 0.0), rotation_z=np.pi)
        bpy.context.view_layer.update()
    faces, verts = len(big.data.polygons), len(big.data.vertices)
    figures["big_build"] = {**st.figure(), "faces": faces, "vertices": verts}
    print(f"2M target: built {faces:,} quads / {verts:,} vertices in {st.seconds:.2f} s (peak RSS {st.peak_mb:.0f} MB)",
          flush=True)
    chair.hide_set(True)
    s.target = big
    with Step() as st:
        verts_w, tris = scene_read.mesh_world_arrays(big, bpy.context.evaluated_depsgraph_get())
    figures["big_mesh_world_arrays"] = {**st.figure(), "triangles": len(tris)}
    del verts_w, tris
    with Step() as st:
        inputs = job.gather_inputs(bpy.context, s, "sit")
    figures["big_gather_inputs"] = {**st.figure(), "triangles": len(inputs.faces)}
    print(f"2M target: mesh conversion {figures['big_mesh_world_arrays']['seconds']:.2f} s; gather inputs "
          f"{st.seconds:.2f} s, {len(inputs.faces):,} triangles, peak RSS {st.peak_mb:.0f} MB "
          f"(from {st.rss_before:.0f} MB)", flush=True)
    del inputs
    with Step() as st:
        _generate_sit(bpy)
    figures["big_generate_sit"] = st.figure()
    print(f"2M target: Generate Sit (defaults, front Auto) {st.seconds:.2f} s, peak RSS {st.peak_mb:.0f} MB "
          f"(from {st.rss_before:.0f} MB; reset of the peak: {st.reset})", flush=True)
    action = rig.animation_data.action
    print(f"  keyed '{action.name}', frames {int(action.frame_range[0])}-{int(action.frame_range[1])}", flush=True)
    if args.json:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # bpy 4.5 can deadlock in its exit handlers (see tests/conftest.py)
