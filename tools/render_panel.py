"""A screenshot-style picture of the NIFTY sidebar tab, made headless.

    .venv/bin/python tools/render_panel.py [--out docs/panel.png] [--no-preview] [--candidates 5]
    blender -b -P tools/render_panel.py -- --out docs/panel.png

Background Blender has no UI regions, so nothing can be screen-captured. Instead, on an
empty scene with the add-on registered (Add NIFTY Character, a library chair 2.5 m in
front of it, the chair selected; a Preview Sit so that the candidate list shows), the
REAL ``draw()`` of every panel in ``nifty_blender/panels.py`` is called with a
*recording layout* as ``self.layout``. It records the widgets the panel asks for, with
the labels, values and operator names read from the real RNA (a property's UI name, its
current value: enum item name, checkbox, number, slider fill, pointer's object name; an
operator's ``bl_label``). Unknown layout calls, properties, operator properties and
icon names raise, so the picture cannot silently drift from the panel. That recording
layout lives in ``tests/addon/panel_recording.py`` (this script loads it by path), where
``tests/addon/test_panel_picture.py`` checks the recorded tree.

The tree is then laid out roughly the way Blender lays out a panel (the default style's
spacings, property split at 40 %, aligned columns and rows joined) and drawn in the
colours of the running Blender's theme: the shapes with numpy (anti-aliased signed
distances), the text with Blender's own UI font through ``blf`` into a ``GPUOffScreen``
(which works headless once a Workbench render has set up the GPU), written with
``core.factory.pictures.library_sheet.write_png``. Icons are simple stand-in shapes.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import types
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))


# ---------------------------------------------------------------------------------------
from test_support import load_test_helper  # noqa: E402

# The recording layout: tests/addon/panel_recording.py (shared with tests/addon/test_panel_picture.py)


_recording = load_test_helper("panel_recording")
Widget, RecordingLayout, PanelRecord = _recording.Widget, _recording.RecordingLayout, _recording.PanelRecord
record_panels, iter_widgets, texts = _recording.record_panels, _recording.iter_widgets, _recording.texts



# ---------------------------------------------------------------------------------------
# The scene


def build_scene(bpy, preview: bool = True, candidates: int = 5) -> None:
    """An empty scene with the add-on: Add NIFTY Character, a library chair 2.5 m ahead
    (front towards the character), the chair selected and active, the character picked;
    with ``preview``, Preview Sit so that the Preview sub-panel lists candidates."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import nifty_blender

    nifty_blender.register()
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    s = scene.nifty
    scene.cursor.location = (0.0, 0.0, 0.0)
    if bpy.ops.nifty.add_character() != {"FINISHED"}:
        raise RuntimeError("Add NIFTY Character failed")
    character = bpy.context.active_object
    scene.cursor.location = (0.0, 2.5, 0.0)
    if bpy.ops.nifty.add_object(kind="chair") != {"FINISHED"}:
        raise RuntimeError("Add Library Object (chair) failed")
    chair = bpy.context.active_object
    chair.rotation_euler = (0.0, 0.0, math.pi)  # its front (local +Y) towards the character
    scene.cursor.location = (0.0, 0.0, 0.0)
    s.character = character  # the target stays empty: the panel says it uses the selected chair
    s.candidates = candidates
    bpy.context.view_layer.update()
    if preview:
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:
            pass
        if bpy.ops.nifty.preview_sit() != {"FINISHED"}:
            raise RuntimeError("Preview Sit failed")


# ---------------------------------------------------------------------------------------
# Layout


U = 20.0  # Blender's UI unit (widget height) at scale 1
STYLE = dict(templatespace=5, boxspace=5, buttonspacex=8, buttonspacey=2, panelspace=8, panelouter=4)
SPLIT = 0.4  # UI_ITEM_PROP_SEP_DIVIDE
ALL = frozenset("tl tr br bl".split())


class Theme:
    """The running Blender's theme colours (the default dark theme in a fresh bpy)."""

    def __init__(self, bpy):
        th = bpy.context.preferences.themes[0]
        ui = th.user_interface
        sp = th.view_3d.space

        def rgba(c, a=None):
            c = tuple(c)
            return c[:3] + ((c[3] if len(c) > 3 else 1.0) if a is None else a,)

        self.wcol = {}
        for key in ("regular", "tool", "toggle", "option", "num", "numslider", "text", "menu", "box", "progress",
                    "radio", "tab"):
            w = getattr(ui, f"wcol_{key}")
            self.wcol[key] = types.SimpleNamespace(inner=rgba(w.inner), inner_sel=rgba(w.inner_sel),
                                                   item=rgba(w.item), outline=rgba(w.outline), text=rgba(w.text, 1),
                                                   text_sel=rgba(w.text_sel, 1), roundness=float(w.roundness))
        self.region = rgba(sp.button, 1.0)  # the sidebar's background (drawn opaque: no overlap)
        self.panel_header = rgba(sp.panelcolors.header)
        self.panel_back = rgba(sp.panelcolors.back)
        self.sub_back = rgba(sp.panelcolors.sub_back)
        self.title = rgba(sp.title, 1)
        self.text = rgba(sp.button_text, 1)
        self.text_hi = rgba(sp.button_text_hi, 1)
        self.tab_active = rgba(sp.tab_active, 1)
        self.tab_inactive = rgba(sp.tab_inactive, 1)
        self.tab_back = rgba(sp.tab_back, 1)
        self.tab_outline = rgba(sp.tab_outline, 1)
        self.panel_roundness = float(ui.panel_roundness)
        self.icon_object = rgba(ui.icon_object)
        self.icon_object_data = rgba(ui.icon_object_data)
        self.emboss = rgba(ui.widget_emboss)


class Painter:
    """Collects shapes (drawn into a numpy image) and text runs (drawn with blf)."""

    def __init__(self, scale: float):
        self.s = scale
        self.shapes: list = []   # (fn_name, args, kwargs)
        self.text_runs: list = []  # (x, baseline_y, text, rgba, size_px, rotated)

    def __getattr__(self, name):  # painter.rrect(...) etc. are recorded and replayed
        if name.startswith("_"):
            raise AttributeError(name)

        def record(*args, **kwargs):
            self.shapes.append((name, args, kwargs))
        return record


class Fonts:
    """Text metrics and drawing with Blender's UI font (blf font 0: Inter)."""

    def __init__(self, size_px: float):
        import blf

        self.blf = blf
        self.id = 0
        self.size = size_px
        blf.size(self.id, size_px)
        self.cap = blf.dimensions(self.id, "H")[1]

    def width(self, text: str, size: float | None = None) -> float:
        self.blf.size(self.id, size or self.size)
        w = self.blf.dimensions(self.id, text)[0]
        self.blf.size(self.id, self.size)
        return w

    def fit(self, text: str, width: float) -> str:
        """``text`` or its start with an ellipsis, to fit ``width`` (as Blender clips)."""
        if self.width(text) <= width:
            return text
        while text and self.width(text + "\u2026") > width:
            text = text[:-1]
        return text + "\u2026" if text else ""


class Layouter:
    def __init__(self, theme: Theme, fonts: Fonts, painter: Painter, scale: float):
        self.t, self.f, self.p, self.s = theme, fonts, painter, scale
        self.u = U * scale
        self._box_marks: list[int] = []  # where each open box's background goes in the shapes

    def px(self, v: float) -> float:
        return v * self.s

    # -- measuring (for rows: Blender shares a row's width in proportion to each item's estimate)
    def estimate(self, node) -> float:
        u = self.u
        if isinstance(node, Widget):
            icon = u if node.icon != "NONE" else 0.0
            if node.kind == "operator" and not node.text:
                return u
            text = node.text if node.kind != "prop" or node.prop_type == "BOOLEAN" else node.text + node.value
            return max(u, self.f.width(text) + icon + 0.8 * u)
        ests = [self.estimate(c) for c in node.children]
        return sum(ests) if node.kind == "row" else max(ests, default=0.0)

    # -- heights
    def scale_y(self, chain) -> float:
        return float(np.prod([n.scale_y for n in chain]))

    def place(self, node: RecordingLayout, x: float, y: float, w: float, chain=(), corners=ALL) -> float:
        """Lay ``node`` out at (x, y) (top-left, y down), ``w`` wide; returns its height."""
        chain = chain + (node,)
        if node.kind in ("root", "column", "box"):
            return self._column(node, x, y, w, chain, corners)
        if node.kind in ("row", "split"):
            return self._row(node, x, y, w, chain, corners)
        raise NotImplementedError(node.kind)

    def _is_field(self, c) -> bool:
        if isinstance(c, Widget):
            return c.kind in ("operator", "menu_enum", "prop_search", "progress") or (
                c.kind == "prop" and c.prop_type != "BOOLEAN")
        return True

    def _column(self, node, x, y, w, chain, corners):
        st = STYLE
        if node.kind == "box":
            pad = self.px(st["boxspace"])
            inner = self._column_items(node, x + pad, y + pad, w - 2 * pad, chain, ALL)
            h = inner + 2 * pad
            box = self.t.wcol["box"]
            self.p.rrect(x, y, x + w, y + h, self.radius(box), fill=box.inner, outline=box.outline)
            # The box is drawn under its contents: move its shapes before them.
            self.p.shapes.insert(self._box_marks.pop(), self.p.shapes.pop())
            return h
        return self._column_items(node, x, y, w, chain, corners)

    def _column_items(self, node, x, y, w, chain, corners):
        st = STYLE
        space = 0.0 if node.align else self.px(st["templatespace"] if node.kind == "root" else st["buttonspacey"])
        kids = [c for c in node.children]
        y0 = y
        for i, c in enumerate(kids):
            if node.align:
                prev_field = i > 0 and self._is_field(kids[i - 1])
                next_field = i + 1 < len(kids) and self._is_field(kids[i + 1])
                mine = set(corners)
                if prev_field:
                    mine -= {"tl", "tr"}
                if next_field:
                    mine -= {"bl", "br"}
            else:
                mine = set(ALL)
            h = self._child(c, x, y, w, chain, frozenset(mine))
            # Joined fields share their 1 px outline (as Blender draws aligned buttons).
            joined = node.align and i + 1 < len(kids) and self._is_field(c) and self._is_field(kids[i + 1])
            y += h + (space if i + 1 < len(kids) else 0.0) - (1.0 if joined else 0.0)
        return y - y0

    def _child(self, c, x, y, w, chain, corners) -> float:
        """Place one child of a column or row (a widget or a nested layout); its height."""
        if isinstance(c, Widget):
            return self.widget(c, x, y, w, chain, corners)
        if c.kind == "box":
            self._box_marks.append(len(self.p.shapes))
        return self.place(c, x, y, w, chain, corners)

    def _row(self, node, x, y, w, chain, corners):
        kids = node.children
        if not kids:
            return 0.0
        space = 0.0 if node.align else self.px(STYLE["buttonspacex"])
        avail = w - space * (len(kids) - 1)
        if node.kind == "split":
            f = node.factor or 0.5
            widths = [avail * f] + [avail * (1 - f) / max(len(kids) - 1, 1)] * (len(kids) - 1)
        else:
            fixed = [self.u if isinstance(c, Widget) and c.kind == "operator" and not c.text else None for c in kids]
            rest = avail - sum(f for f in fixed if f)
            est = [self.estimate(c) for c, f in zip(kids, fixed) if f is None]
            total = sum(est) or 1.0
            it = iter(est)
            widths = [f if f else rest * next(it) / total for f in fixed]
        h = 0.0
        cx = x
        for i, (c, cw) in enumerate(zip(kids, widths)):
            mine = set(corners) if node.align else set(ALL)
            if node.align:
                if i > 0:
                    mine -= {"tl", "bl"}
                if i + 1 < len(kids):
                    mine -= {"tr", "br"}
            ch = self._child(c, cx, y, cw, chain, frozenset(mine))
            h = max(h, ch)
            cx += cw + space
            if node.align and i + 1 < len(kids):  # joined: share the outline
                cx -= 1.0
                widths[i + 1] += 1.0
        return h

    # -- drawing widgets
    def radius(self, wcol, h=None) -> float:
        return wcol.roundness * (h or self.u) * 0.5

    def text(self, x, y0, y1, text, color, align="left", width=None, size=None, alpha=1.0):
        if not text:
            return
        if width is not None:
            text = self.f.fit(text, width)
        tw = self.f.width(text, size)
        cap = self.f.cap * ((size or self.f.size) / self.f.size)
        if align == "center":
            x = x - tw / 2
        elif align == "right":
            x = x - tw
        baseline = (y0 + y1) / 2 + cap / 2
        c = tuple(color[:3]) + (color[3] * alpha,)
        self.p.text_runs.append((x, baseline, text, c, size or self.f.size, False))

    def widget(self, wd: Widget, x, y, w, chain, corners) -> float:
        sy = self.scale_y(chain)
        h = self.u * sy
        enabled = all(n.enabled for n in chain) and all(n.active for n in chain)
        alpha = 1.0 if enabled else 0.5
        alert = any(n.alert for n in chain)
        u, t, pad = self.u, self.t, 0.4 * self.u
        if wd.kind == "separator":
            return self.px(8) * wd.factor * 0.5
        if wd.kind == "label":
            tx = x + 0.15 * u
            if wd.icon != "NONE":
                self.icon(wd.icon, tx + 0.4 * u, y + h / 2, alpha)
                tx += 1.0 * u
            self.text(tx, y, y + h, wd.text, t.wcol["regular"].text, width=x + w - tx, alpha=alpha)
            return h
        label_w = 0.0
        if wd.split and wd.kind in ("prop", "prop_search"):
            label_w = w * SPLIT
            if wd.prop_type != "BOOLEAN" and wd.text:
                self.text(x + label_w - 0.45 * u, y, y + h, wd.text, t.wcol["regular"].text, align="right",
                          width=label_w - 0.6 * u, alpha=alpha)
        fx, fw = x + label_w, w - label_w
        if wd.kind == "prop" and wd.prop_type == "BOOLEAN":
            self.checkbox(wd, fx, y, fw, h, alpha)
            return h
        kind = {"operator": "tool", "menu_enum": "menu", "prop_search": "text", "progress": "progress"}.get(wd.kind)
        if wd.kind == "prop":
            kind = {"ENUM": "menu", "POINTER": "text", "STRING": "text"}.get(
                wd.prop_type, "numslider" if wd.fraction is not None else "num")
        wc = t.wcol[kind]
        inner, text_col = (wc.inner_sel, wc.text_sel) if wd.depress else (wc.inner, wc.text)
        if alert:
            inner = (0.6, 0.2, 0.2, 1.0)
        r = self.radius(wc, u)
        self.p.rrect(fx, y, fx + fw, y + h, r, fill=_fade(inner, alpha), outline=_fade(wc.outline, alpha),
                     corners=corners)
        if kind == "numslider" or kind == "progress":
            frac = wd.fraction or 0.0
            if frac > 0:
                fill_corners = set(corners) - ({"tr", "br"} if frac < 1 else set())
                self.p.rrect(fx + 1, y + 1, fx + 1 + (fw - 2) * frac, y + h - 1, max(r - 1, 0),
                             fill=_fade(wc.item, alpha), corners=frozenset(fill_corners))
        if wd.kind == "prop" and wd.prop_type in ("INT", "FLOAT"):
            if wd.split or not wd.text:
                self.text(fx + fw / 2, y, y + h, wd.value, text_col, align="center", width=fw - u, alpha=alpha)
            else:
                self.text(fx + pad, y, y + h, wd.text, text_col, width=fw / 2, alpha=alpha)
                self.text(fx + fw - pad, y, y + h, wd.value, text_col, align="right", alpha=alpha)
        elif kind == "menu":
            label = wd.value if wd.kind == "prop" else wd.text
            if wd.kind == "prop" and not wd.split and wd.text:
                label = f"{wd.text}: {wd.value}"
            tx = fx + pad
            if wd.icon != "NONE":
                self.icon(wd.icon, tx + 0.3 * u, y + h / 2, alpha)
                tx += 0.9 * u
            self.text(tx, y, y + h, label, text_col, width=fw - (tx - fx) - u, alpha=alpha)
            self.chevron(fx + fw - 0.6 * u, y + h / 2, _fade(wc.text, alpha * 0.8))
        elif kind == "text":  # an ID pointer / search field: icon, name, clear button
            tx = fx + 0.3 * u
            if wd.icon != "NONE":
                self.icon(wd.icon, tx + 0.4 * u, y + h / 2, alpha)
                tx += 1.0 * u
            if wd.kind == "prop_search" and not wd.split and wd.text:
                self.text(tx, y, y + h, wd.text + ":", text_col, alpha=alpha)
                tx += self.f.width(wd.text + ":") + 0.3 * u
            self.text(tx, y, y + h, wd.value, text_col, width=fx + fw - tx - u, alpha=alpha)
            if wd.value and wd.kind == "prop":
                self.cross(fx + fw - 0.55 * u, y + h / 2, 0.2 * u, _fade(wc.text, 0.7 * alpha))
        elif kind in ("tool", "progress"):
            has_icon = wd.icon != "NONE"
            label = wd.text if kind == "tool" else (wd.text or f"{(wd.fraction or 0) * 100:.0f}%")
            tw = self.f.width(self.f.fit(label, fw - (1.6 if has_icon else 0.6) * u)) if label else 0.0
            group = tw + (0.9 * u if has_icon and label else (0.8 * u if has_icon else 0.0))
            gx = fx + (fw - group) / 2
            if has_icon:
                self.icon(wd.icon, gx + 0.4 * u, y + h / 2, alpha, on_blue=wd.depress)
                gx += 0.9 * u
            self.text(gx, y, y + h, label, text_col, width=fw - (1.6 if has_icon else 0.6) * u, alpha=alpha)
        return h

    def checkbox(self, wd, x, y, w, h, alpha):
        u, wc = self.u, self.t.wcol["option"]
        size = 0.7 * u
        bx, by = x + 0.1 * u, y + (h - size) / 2
        inner = wc.inner_sel if wd.checked else wc.inner
        self.p.rrect(bx, by, bx + size, by + size, 0.2 * size, fill=_fade(inner, alpha),
                     outline=_fade(wc.outline, alpha))
        if wd.checked:
            cx, cy = bx + size / 2, by + size / 2
            pts = [(cx - 0.27 * size, cy + 0.02 * size), (cx - 0.07 * size, cy + 0.22 * size),
                   (cx + 0.28 * size, cy - 0.2 * size)]
            self.p.polyline(pts, 0.085 * size * 1.2, _fade(wc.item, alpha))
        self.text(bx + size + 0.3 * u, y, y + h, wd.text, wc.text, width=w - size - 0.6 * u, alpha=alpha)

    def chevron(self, cx, cy, color):
        d = 0.14 * self.u
        self.p.polyline([(cx - d, cy - d * 0.5), (cx, cy + d * 0.5), (cx + d, cy - d * 0.5)], 0.055 * self.u, color)

    def cross(self, cx, cy, d, color):
        self.p.polyline([(cx - d, cy - d), (cx + d, cy + d)], 0.05 * self.u, color)
        self.p.polyline([(cx - d, cy + d), (cx + d, cy - d)], 0.05 * self.u, color)

    def icon(self, name, cx, cy, alpha=1.0, on_blue=False):
        """Simple stand-ins for Blender's icons (about 16 px at scale 1)."""
        u = self.u
        lw = 0.06 * u
        white = _fade((0.9, 0.9, 0.9, 1.0), alpha)
        orange = _fade(self.t.icon_object, alpha)
        green = _fade(self.t.icon_object_data, alpha)
        P = self.p
        s = 0.32 * u  # half size
        if name in ("ARMATURE_DATA", "OUTLINER_OB_ARMATURE"):
            col = green if name == "ARMATURE_DATA" else orange
            # a little bone: two knobs joined by a tapered shaft
            P.polyline([(cx - 0.6 * s, cy + 0.6 * s), (cx + 0.6 * s, cy - 0.6 * s)], 0.22 * s * 1.3, col)
            P.circle(cx - 0.62 * s, cy + 0.62 * s, 0.3 * s, fill=col)
            P.circle(cx + 0.62 * s, cy - 0.62 * s, 0.3 * s, fill=col)
        elif name == "OBJECT_DATA":
            tri = [(cx, cy - 0.8 * s), (cx + 0.85 * s, cy + 0.65 * s), (cx - 0.85 * s, cy + 0.65 * s)]
            P.polyline(tri + [tri[0]], lw, orange)
            for px_, py_ in tri:
                P.circle(px_, py_, 0.2 * s, fill=orange)
        elif name == "HIDE_OFF":  # an eye
            P.ellipse_ring(cx, cy, 0.95 * s, 0.55 * s, lw, white)
            P.circle(cx, cy, 0.3 * s, fill=white)
        elif name == "ACTION":
            P.polyline([(cx - 0.8 * s, cy + 0.7 * s), (cx - 0.8 * s, cy - 0.7 * s)], lw, white)
            for i, dx in enumerate((-0.2, 0.35, 0.8)):
                P.diamond(cx + dx * s, cy + (0.35 - 0.35 * i) * s, 0.3 * s, white)
        elif name == "MESH_CUBE":
            a, b = 0.75 * s, 0.38 * s
            hexagon = [(cx, cy - a), (cx + a, cy - b), (cx + a, cy + b), (cx, cy + a), (cx - a, cy + b),
                       (cx - a, cy - b)]
            P.polyline(hexagon + [hexagon[0]], lw, white)
            P.polyline([(cx - a, cy - b), (cx, cy), (cx + a, cy - b)], lw, white)
            P.polyline([(cx, cy), (cx, cy + a)], lw, white)
        elif name in ("FILE_TICK", "CHECKMARK"):
            if name == "FILE_TICK":
                P.rrect(cx - 0.75 * s, cy - 0.85 * s, cx + 0.75 * s, cy + 0.85 * s, 0.15 * s, fill=None,
                        outline=white, width=lw)
            k = 0.55 if name == "FILE_TICK" else 0.8
            P.polyline([(cx - 0.7 * k * s, cy), (cx - 0.15 * k * s, cy + 0.55 * k * s),
                        (cx + 0.75 * k * s, cy - 0.55 * k * s)], lw * 1.2, white)
        elif name in ("RADIOBUT_ON", "RADIOBUT_OFF"):
            P.circle(cx, cy, 0.62 * s, fill=None, outline=white, width=lw)
            if name == "RADIOBUT_ON":
                P.circle(cx, cy, 0.32 * s, fill=white)
        elif name in ("INFO", "ERROR"):
            P.circle(cx, cy, 0.75 * s, fill=None, outline=white, width=lw)
            P.polyline([(cx, cy - 0.05 * s), (cx, cy + 0.42 * s)], lw * 1.2, white)
            P.circle(cx, cy - 0.35 * s, 0.09 * s, fill=white)
        elif name == "X":
            self.cross(cx, cy, 0.5 * s, white)
        else:  # anything else: a small rounded square
            P.rrect(cx - 0.6 * s, cy - 0.6 * s, cx + 0.6 * s, cy + 0.6 * s, 0.2 * s, fill=None, outline=white,
                    width=lw)


def _fade(c, alpha):
    return tuple(c[:3]) + (c[3] * alpha,)


# ---------------------------------------------------------------------------------------
# The sidebar: panels, headers, the tab strip


def layout_sidebar(records: list[PanelRecord], theme: Theme, fonts: Fonts, scale: float, width_px: int):
    """Lay the panels out in a sidebar ``width_px`` wide; returns (painter, height)."""
    painter = Painter(scale)
    L = Layouter(theme, fonts, painter, scale)
    u = L.u
    tab_w = round(1.0 * u)
    margin = L.px(5)
    x0, x1 = margin, width_px - tab_w - margin
    header_h = 1.25 * u
    y = margin
    painter.rrect(0, 0, width_px, 10 ** 5, 0, fill=theme.region)  # clipped to the image later
    by_id = {r.idname: r for r in records}
    top = [r for r in records if r.parent is None or r.parent not in by_id]
    panel_r = theme.panel_roundness * u * 0.5

    def header(rec, hx0, hx1, hy, closed):
        cx = hx0 + 0.55 * u
        cy = hy + header_h / 2
        d = 0.17 * u
        tri = ([(cx - d, cy - d * 0.75), (cx + d, cy - d * 0.75), (cx, cy + d * 0.8)] if not closed
               else [(cx - d * 0.75, cy - d), (cx + d * 0.8, cy), (cx - d * 0.75, cy + d)])
        painter.polygon(tri, theme.title[:3] + (0.85,))
        L.text(hx0 + 1.05 * u, hy, hy + header_h, rec.label, theme.title, width=hx1 - hx0 - 2.5 * u)
        # the drag grip at the right: two columns of three dots
        gx = hx1 - 0.75 * u
        for i in range(3):
            for j in range(2):
                painter.circle(gx + j * 0.22 * u, cy + (i - 1) * 0.22 * u, 0.055 * u,
                               fill=theme.title[:3] + (0.35,))

    def draw_panel(rec, px0, px1, py, sub):
        mark = len(painter.shapes)
        closed = rec.layout is None
        header(rec, px0, px1, py, closed)
        yy = py + header_h
        if not closed:
            pad = L.px(STYLE["panelspace"])
            yy += L.px(2)
            h = L.place(rec.layout, px0 + pad, yy, px1 - px0 - 2 * pad)
            yy += h + pad
        for child in [r for r in records if r.parent == rec.idname]:
            yy = draw_panel(child, px0, px1, yy, True)
        back = theme.sub_back if sub else theme.panel_back
        corners = ALL if not sub else (frozenset({"bl", "br"}) if child_is_last(rec) else frozenset())
        painter.shapes.insert(mark, ("rrect", (px0, py, px1, yy, panel_r), dict(fill=back, corners=corners)))
        if sub:  # a thin dark line between a sub-panel's header and what is above it
            painter.shapes.insert(mark + 1, ("rrect", (px0, py, px1, py + max(1.0, L.px(1)), 0),
                                             dict(fill=(0.0, 0.0, 0.0, 0.18))))
        return yy

    def child_is_last(rec):
        sibs = [r for r in records if r.parent == rec.parent]
        return sibs and sibs[-1] is rec

    for rec in top:
        y = draw_panel(rec, x0, x1, y, False) + L.px(STYLE["panelouter"]) * 1.5
    height = int(math.ceil(y + margin))

    # The tab strip on the right edge: Blender's own tabs and NIFTY (active), text rotated
    # to read upwards, as Blender draws them.
    tx0 = width_px - tab_w
    painter.rrect(tx0, 0, width_px, height, 0, fill=theme.tab_back)
    painter.rrect(tx0, 0, tx0 + max(1.0, L.px(1)), height, 0, fill=theme.tab_outline[:3] + (0.6,))
    ty = L.px(6)
    tab_size = fonts.size / 1.1
    for name in ("Item", "Tool", "View", "NIFTY"):
        active = name == "NIFTY"
        tw = fonts.width(name, tab_size)
        th = tw + 1.1 * u
        fill = theme.tab_active if active else theme.tab_inactive
        tr = theme.wcol["tab"].roundness * u * 0.5
        painter.rrect(tx0 - (L.px(1) if active else 0), ty, width_px - L.px(3), ty + th, tr, fill=fill,
                      corners=frozenset({"tr", "br"}), outline=None if active else theme.tab_outline[:3] + (0.5,))
        col = theme.wcol["tab"].text_sel if active else theme.wcol["tab"].text
        cx = tx0 + (tab_w - L.px(3)) / 2 + L.px(0.5)
        painter.text_runs.append((cx + fonts.cap * (tab_size / fonts.size) / 2, ty + th / 2 + tw / 2, name, col,
                                  tab_size, True))
        ty += th + L.px(3)
    return painter, height


# ---------------------------------------------------------------------------------------
# Rasterising: shapes with numpy, text with blf


class Canvas:
    """An RGB float image with anti-aliased shapes (coverage from signed distances)."""

    def __init__(self, w: int, h: int):
        self.w, self.h = w, h
        self.img = np.zeros((h, w, 3), dtype=np.float32)

    def _grid(self, x0, y0, x1, y1, pad=2):
        ix0, iy0 = max(int(math.floor(x0)) - pad, 0), max(int(math.floor(y0)) - pad, 0)
        ix1, iy1 = min(int(math.ceil(x1)) + pad, self.w), min(int(math.ceil(y1)) + pad, self.h)
        if ix1 <= ix0 or iy1 <= iy0:
            return None
        ys, xs = np.mgrid[iy0:iy1, ix0:ix1].astype(np.float32) + 0.5
        return (slice(iy0, iy1), slice(ix0, ix1)), xs, ys

    def _blend(self, sl, cov, color):
        if color is None:
            return
        a = np.clip(cov, 0, 1)[..., None] * float(color[3] if len(color) > 3 else 1.0)
        region = self.img[sl]
        region[:] = region * (1 - a) + np.asarray(color[:3], dtype=np.float32) * a

    def rrect(self, x0, y0, x1, y1, r, fill=None, outline=None, corners=ALL, width=1.0):
        g = self._grid(x0, y0, x1, y1)
        if g is None:
            return
        sl, xs, ys = g
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        bx, by = (x1 - x0) / 2, (y1 - y0) / 2
        r = min(r, bx, by)
        left, top = xs < cx, ys < cy
        rad = np.where(top, np.where(left, r if "tl" in corners else 0.0, r if "tr" in corners else 0.0),
                       np.where(left, r if "bl" in corners else 0.0, r if "br" in corners else 0.0))
        qx = np.abs(xs - cx) - bx + rad
        qy = np.abs(ys - cy) - by + rad
        d = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0) - rad
        outer = np.clip(0.5 - d, 0, 1)
        if outline is None:
            self._blend(sl, outer, fill)
            return
        inner = np.clip(0.5 - (d + width), 0, 1)
        self._blend(sl, inner, fill)
        self._blend(sl, outer - inner, outline)

    def circle(self, cx, cy, r, fill=None, outline=None, width=1.0):
        g = self._grid(cx - r, cy - r, cx + r, cy + r)
        if g is None:
            return
        sl, xs, ys = g
        d = np.hypot(xs - cx, ys - cy) - r
        if outline is None:
            self._blend(sl, np.clip(0.5 - d, 0, 1), fill)
        else:
            self._blend(sl, np.clip(0.5 - (d + width), 0, 1), fill)
            self._blend(sl, np.clip(0.5 - np.abs(d + width / 2) + width / 2, 0, 1) * (np.abs(d + width / 2) <
                                                                                       width / 2 + 1), outline)

    def ellipse_ring(self, cx, cy, rx, ry, width, color):
        g = self._grid(cx - rx, cy - ry, cx + rx, cy + ry)
        if g is None:
            return
        sl, xs, ys = g
        k = np.hypot((xs - cx) / rx, (ys - cy) / ry)
        d = (k - 1.0) * min(rx, ry)  # approximate distance
        self._blend(sl, np.clip(width / 2 + 0.5 - np.abs(d), 0, 1), color)

    def polyline(self, pts, width, color):
        pts = np.asarray(pts, dtype=np.float32)
        r = width / 2
        g = self._grid(pts[:, 0].min() - r, pts[:, 1].min() - r, pts[:, 0].max() + r, pts[:, 1].max() + r)
        if g is None:
            return
        sl, xs, ys = g
        d = np.full(xs.shape, np.inf, dtype=np.float32)
        for a, b in zip(pts[:-1], pts[1:]):
            ab = b - a
            t = np.clip(((xs - a[0]) * ab[0] + (ys - a[1]) * ab[1]) / max(float(ab @ ab), 1e-9), 0, 1)
            d = np.minimum(d, np.hypot(xs - (a[0] + t * ab[0]), ys - (a[1] + t * ab[1])))
        self._blend(sl, np.clip(r + 0.5 - d, 0, 1), color)

    def polygon(self, pts, color):
        """A convex polygon (anti-aliased from its edges' half-planes)."""
        pts = np.asarray(pts, dtype=np.float32)
        g = self._grid(pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())
        if g is None:
            return
        sl, xs, ys = g
        area = np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
        sign = 1.0 if area > 0 else -1.0
        d = np.full(xs.shape, -np.inf, dtype=np.float32)
        for a, b in zip(pts, np.roll(pts, -1, axis=0)):
            e = b - a
            n = np.array([e[1], -e[0]]) * sign / max(float(np.hypot(*e)), 1e-9)
            d = np.maximum(d, (xs - a[0]) * n[0] + (ys - a[1]) * n[1])
        self._blend(sl, np.clip(0.5 - d, 0, 1), color)

    def diamond(self, cx, cy, r, color):
        self.polygon([(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)], color)


def init_gpu(bpy) -> None:
    """Headless, the gpu module only draws once a render has set up the GPU (EGL): render
    one 8x8 Workbench frame through a throwaway camera (about half a second)."""
    import tempfile

    from render_demo import _quiet

    scene = bpy.context.scene
    old = (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
           scene.render.resolution_percentage, scene.camera, scene.render.filepath)
    cam = bpy.data.objects.new("NIFTY panel camera", bpy.data.cameras.new("NIFTY panel camera"))
    scene.collection.objects.link(cam)
    try:
        scene.render.engine = "BLENDER_WORKBENCH"
        scene.render.resolution_x = scene.render.resolution_y = 8
        scene.render.resolution_percentage = 100
        scene.camera = cam
        with tempfile.TemporaryDirectory() as tmp, _quiet():
            scene.render.filepath = os.path.join(tmp, "gpu_init.png")
            bpy.ops.render.render(write_still=True)
    finally:
        (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
         scene.render.resolution_percentage, scene.camera, scene.render.filepath) = old
        data = cam.data
        bpy.data.objects.remove(cam)
        bpy.data.cameras.remove(data)


def draw_text_layer(runs, w: int, h: int) -> np.ndarray:
    """The text runs drawn by blf into a transparent offscreen buffer: (H, W, 4) float,
    premultiplied (ALPHA blending onto transparent black)."""
    import blf
    import gpu
    from gpu_extras.batch import batch_for_shader
    from mathutils import Matrix

    offscreen = gpu.types.GPUOffScreen(w, h)
    try:
        with offscreen.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=(0.0, 0.0, 0.0, 0.0))
            with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                gpu.matrix.load_matrix(Matrix.Identity(4))
                gpu.matrix.load_projection_matrix(Matrix(((2 / w, 0, 0, -1), (0, 2 / h, 0, -1), (0, 0, 1, 0),
                                                          (0, 0, 0, 1))))
                for x, baseline, text, color, size, rotated in runs:
                    blf.size(0, size)
                    blf.color(0, *color)
                    if rotated:
                        blf.enable(0, blf.ROTATION)
                        blf.rotation(0, math.pi / 2)
                    blf.position(0, round(x), round(h - baseline), 0)
                    blf.draw(0, text)
                    if rotated:
                        blf.disable(0, blf.ROTATION)
                # blf batches glyphs: one more (invisible) draw call flushes the last run
                shader = gpu.shader.from_builtin("UNIFORM_COLOR")
                batch = batch_for_shader(shader, "TRIS", {"pos": [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]})
                shader.bind()
                shader.uniform_float("color", (0.0, 0.0, 0.0, 0.0))
                batch.draw(shader)
            buf = fb.read_color(0, 0, w, h, 4, 0, "FLOAT")
    finally:
        offscreen.free()
    buf.dimensions = w * h * 4
    return np.array(buf, dtype=np.float32).reshape(h, w, 4)[::-1]


def rasterise(painter: Painter, w: int, h: int) -> np.ndarray:
    canvas = Canvas(w, h)
    for name, args, kwargs in painter.shapes:
        getattr(canvas, name)(*args, **kwargs)
    text = draw_text_layer(painter.text_runs, w, h)
    alpha = np.clip(text[..., 3:], 0, 1)
    picture = canvas.img * (1 - alpha) + np.clip(text[..., :3], 0, 1)
    return np.ascontiguousarray((np.clip(picture, 0, 1) * 255 + 0.5).astype(np.uint8))


def render_picture(bpy, records, out: Path, width: int = 400, scale: float = 1.35) -> tuple[int, int]:
    from core.factory.pictures.library_sheet import write_png

    init_gpu(bpy)
    theme = Theme(bpy)
    fonts = Fonts(11 * scale)  # UI_DEFAULT_TEXT_POINTS
    painter, height = layout_sidebar(records, theme, fonts, scale, width)
    image = rasterise(painter, width, height)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_png(out, image)
    return width, height


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs" / "panel.png")
    p.add_argument("--width", type=int, default=400, help="picture width in pixels (default 400)")
    p.add_argument("--scale", type=float, default=1.35, help="UI scale (default 1.35)")
    p.add_argument("--candidates", type=int, default=5, help="candidates of the preview (default 5)")
    p.add_argument("--no-preview", action="store_true", help="skip Preview Sit (no model run)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    import bpy

    build_scene(bpy, preview=not args.no_preview, candidates=args.candidates)
    records = record_panels(bpy.context)
    t1 = time.perf_counter()
    w, h = render_picture(bpy, records, args.out, args.width, args.scale)
    print(f"wrote {args.out} ({w}x{h}; scene + preview {t1 - t0:.1f} s, drawing {time.perf_counter() - t1:.1f} s)")
    return 0


if __name__ == "__main__":
    try:
        code = main()
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # bpy 4.5 can deadlock in its exit handlers (see tests/conftest.py)
