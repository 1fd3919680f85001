"""The picture sheet of adapted anchors (issue 16): each anchor seen from its side (the
object's +Y, its front, to the right; Z up) and from its front, the object's parts
filled grey (a ball as a disc), the posed body surface as dots, the skeleton as lines,
the floor as a line; a caption with the kind, the seat height, where the feet are and
the pelvis's height over the seat top (cm); for a lift anchor the object's height and
width, the grip, the holding wrists' distance to its surface (a raised box: the table under
it drawn lighter, its top's height).

``anchor_sheet(adapted)`` -> (H, W, 3) uint8, for ``write_png``.
"""

from __future__ import annotations

import numpy as np

from core.factory.pictures.library_sheet import draw_text
from core.factory.pictures.raster import Canvas

CELL = (236, 300)          # (width, height) of one view, pixels
COLUMNS = 4                # anchors per row (each anchor: side + front view)
_OBJECT = (170, 170, 178)
_SUPPORT = (212, 212, 218)   # the table under a raised box
_BODY = (222, 150, 110)
_BONES = (60, 60, 70)
_FLOOR = (90, 130, 90)
_BONE_PAIRS = None


def _bone_pairs():
    from core.skeleton import PARENTS

    return [(j, PARENTS[j]) for j in range(1, len(PARENTS))]


def _fill_rect(canvas: Canvas, x0, x1, y0, y1, colour) -> None:
    u0, v0 = canvas._px(x0, y1)
    u1, v1 = canvas._px(x1, y0)
    a, b = int(max(0, np.floor(min(u0, u1)))), int(min(canvas.w - 1, np.ceil(max(u0, u1))))
    c, d = int(max(0, np.floor(min(v0, v1)))), int(min(canvas.h - 1, np.ceil(max(v0, v1))))
    if b >= a and d >= c:
        canvas.img[c:d + 1, a:b + 1] = colour


def _fill_disc(canvas: Canvas, cx, cy, r, colour) -> None:
    xs = np.linspace(canvas.xlim[0], canvas.xlim[1], canvas.w)
    ys = np.linspace(canvas.ylim[1], canvas.ylim[0], canvas.h)
    gx, gy = np.meshgrid(xs, ys)
    canvas.img[(gx - cx) ** 2 + (gy - cy) ** 2 <= r * r] = colour


def render_view(anchor, axis: int, size=CELL, centre_y: float = 0.0) -> np.ndarray:
    """One view of an anchor: ``axis`` 1 = the side (object Y to the right), 0 = the front
    (object X to the right). (H, W, 3) uint8."""
    from core.factory.anchors.anchor import posed_surface

    w, h = size
    span = 1.7
    lo_x = (centre_y if axis == 1 else 0.0) - span * w / h / 2
    canvas = Canvas(w, h, (lo_x, lo_x + span * w / h), (-0.08, span - 0.08))
    spec = anchor.object
    for lo, hi in spec.support_boxes():
        _fill_rect(canvas, lo[axis], hi[axis], lo[2], hi[2], _SUPPORT)
    for lo, hi in spec.boxes():
        _fill_rect(canvas, lo[axis], hi[axis], lo[2], hi[2], _OBJECT)
    for c, r in spec.spheres():
        _fill_disc(canvas, c[axis], c[2], r, _OBJECT)
    canvas.line([lo_x, lo_x + span * w / h], [0.0, 0.0], _FLOOR, 0)
    verts = posed_surface(anchor.rotations, anchor.root, anchor.offsets)[::3]
    canvas.dots(verts[:, axis], verts[:, 2], _BODY, 0)
    joints = anchor.joints()
    for a, b in _bone_pairs():
        canvas.line(joints[[a, b], axis], joints[[a, b], 2], _BONES, 0)
    return canvas.img


def anchor_sheet(adapted, columns: int = COLUMNS) -> np.ndarray:
    """(H, W, 3) the sheet of ``adapted`` (``core.factory.anchors.adapt.Adapted`` items)."""
    w, h = CELL
    cap = 36
    rows = max(1, -(-len(adapted) // columns))
    sheet = np.full((rows * (h + cap), columns * 2 * w, 3), 255, np.uint8)
    for i, item in enumerate(adapted):
        r, c = divmod(i, columns)
        y0, x0 = r * (h + cap), c * 2 * w
        a = item.anchor
        sheet[y0 + cap:y0 + cap + h, x0:x0 + w] = render_view(a, 1, centre_y=float(a.root[1]) / 2)
        sheet[y0 + cap:y0 + cap + h, x0 + w:x0 + 2 * w] = render_view(a, 0)
        sheet[y0 + cap:y0 + cap + h, x0 + 2 * w - 1] = 200
        ch = item.checks
        if "seat_height_m" in ch:      # a sit anchor
            title = f"{a.object.kind} {ch['seat_height_m'] * 100:.0f}CM FEET {item.feet}"
            line = f"PELVIS +{ch['pelvis_over_seat_m'] * 100:.1f} PEN {ch['penetration_m'] * 100:.1f}CM {item.source}"
        else:                          # a lift anchor: height x width, the grip
            title = f"{a.object.kind} {ch['height_m'] * 100:.0f}X{ch['width_m'] * 100:.0f}CM {item.feet}"
            if "elevation" in a.object.params:
                title += f" {a.object.params['elevation'] * 100:.0f}CM UP"
            line = (f"WRISTS {ch['wrist_surface_m'] * 100:.1f} PEN {ch['penetration_m'] * 100:.1f}CM "
                    f"{item.source}")
        draw_text(sheet, title, x0 + 4, y0 + 4, scale=2)
        draw_text(sheet, line, x0 + 4, y0 + 20, scale=1)
    return sheet
