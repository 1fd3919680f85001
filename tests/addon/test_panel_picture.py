"""The README's picture of the NIFTY sidebar tab (tools/render_panel.py, bpy 4.5 wheel):
the panels' real draw() recorded through the stand-in layout (tests/addon/panel_recording.py,
which the script loads) shows what the panels should (operator names from their
bl_label, property names and values from the RNA), unknown layout calls and properties
fail loudly, and the whole script, run as a tool in its own process, writes a PNG."""

from __future__ import annotations

import struct
import subprocess
import sys

import numpy as np
import panel_recording
import pytest
from test_addon_helpers import REPO, bpy, bpy_exit_guard, fresh_scene  # noqa: F401


def _by_id(records):
    return {r.idname: r for r in records}


def _widgets(record):
    return list(panel_recording.iter_widgets(record.layout))


def _prop(record, identifier):
    (w,) = [w for w in _widgets(record) if w.kind == "prop" and w.identifier == identifier]
    return w


def test_main_panel_records_the_real_labels_and_values():
    from nifty_blender import operators

    fresh_scene()
    records = _by_id(panel_recording.record_panels(bpy.context))
    assert list(records) == ["NIFTY_PT_main", "NIFTY_PT_preview", "NIFTY_PT_bone_map"]
    main = records["NIFTY_PT_main"]
    shown = panel_recording.texts(main.layout)
    # Operator buttons say their operator's bl_label (unless the panel gives a text).
    for cls in (operators.NIFTY_OT_generate_sit, operators.NIFTY_OT_generate_lift, operators.NIFTY_OT_preview_sit,
                operators.NIFTY_OT_preview_lift, operators.NIFTY_OT_add_character):
        assert cls.bl_label in shown
    assert {"Generate Sit", "Generate Lift", "Add NIFTY Character", "Add Chair", "Add Box"} <= set(shown)
    # Properties say their RNA UI name; an explicit text= wins.
    s = bpy.context.scene.nifty
    for name in ("target", "character", "guidance", "cfg", "candidates", "seed", "duration", "clean_up_feet"):
        assert s.bl_rna.properties[name].name in shown
    assert "Quality (steps)" in shown and "Steps" not in shown
    assert "Select a mesh" in shown and "Start here" in shown  # an empty scene: no target to fall back on
    # ... and their current values, as Blender shows them.
    assert _prop(main, "candidates").value == "10"
    assert _prop(main, "duration").value == "5 s"
    guidance = _prop(main, "guidance")
    assert guidance.value == "1.50" and guidance.fraction == pytest.approx(1.5 / 5.0)
    assert _prop(main, "object_front").value == "Auto"
    assert _prop(main, "clean_up_feet").checked and not _prop(main, "push_to_nla").checked
    assert _prop(main, "target").value == "" and _prop(main, "target").split
    big = [w for w in _widgets(main) if w.identifier in ("nifty.generate_sit", "nifty.generate_lift")]
    assert len(big) == 2
    (chair,) = [w for w in _widgets(main) if w.text == "Add Chair"]
    assert chair.op_props == {"kind": "chair"}
    # Closed by default: drawn as its header only.
    assert records["NIFTY_PT_bone_map"].closed and records["NIFTY_PT_bone_map"].layout is None
    assert "Preview Sit / Lift shows candidates here" in panel_recording.texts(records["NIFTY_PT_preview"].layout)


def test_scene_values_and_preview_candidates_show():
    from nifty_blender import preview

    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.active_object
    bpy.ops.nifty.add_object(kind="chair")  # selected and active: the panel's fallback target
    s = bpy.context.scene.nifty
    s.character = rig
    data = preview.PreviewData(action="sit", target_name="Chair", armature_name=rig.name,
                               joints=np.zeros((3, 2, 22, 3), np.float32), parents=tuple(range(22)),
                               scores=np.array([0.5, 0.25, 0.75]), best=1, chosen=2, seed=7)
    preview.set_data(data)
    try:
        records = _by_id(panel_recording.record_panels(bpy.context))
    finally:
        preview.clear()
    main = records["NIFTY_PT_main"]
    assert "Using: Chair" in panel_recording.texts(main.layout)
    assert _prop(main, "character").value == rig.name
    shown = panel_recording.texts(records["NIFTY_PT_preview"].layout)
    assert "Sit Chair: 3 candidates, seed 7" in shown
    assert "#1  score 0.25 (best)" in shown and "Apply #2" in shown and "Clear Preview" in shown
    picks = [w for w in _widgets(records["NIFTY_PT_preview"]) if w.identifier == "nifty.preview_pick"]
    assert [w.depress for w in picks] == [False, False, True]
    assert [w.op_props["index"] for w in picks] == [0, 1, 2]


def test_recording_layout_refuses_what_it_does_not_draw():
    fresh_scene()
    panel_recording.record_panels(bpy.context)  # loads the icon names
    layout = panel_recording.RecordingLayout()
    s = bpy.context.scene.nifty
    with pytest.raises(AttributeError, match="template_list"):
        layout.template_list
    with pytest.raises(AttributeError, match="no property"):
        layout.prop(s, "no_such_setting")
    with pytest.raises(ValueError, match="unknown operator"):
        layout.operator("nifty.no_such_operator")
    with pytest.raises(AttributeError, match="no property"):
        layout.operator("nifty.add_object").no_such_option = 1
    with pytest.raises(ValueError, match="unknown icon"):
        layout.label(text="x", icon="NO_SUCH_ICON")
    with pytest.raises(AttributeError):
        layout.use_property_splitt = True


def test_script_writes_the_picture(tmp_path):
    """The whole script (no Preview Sit: no model run) in its own process: the GPU set-up
    by a Workbench render, the text drawn with blf, a PNG of a sane size."""
    out = tmp_path / "panel.png"
    run = subprocess.run([sys.executable, str(REPO / "tools" / "render_panel.py"), "--no-preview", "--out",
                          str(out)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    png = out.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png[12:16] == b"IHDR"
    width, height = struct.unpack(">II", png[16:24])
    assert width == 400 and 600 < height < 1400
