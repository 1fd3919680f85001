"""A picture of the object library, drawn with numpy only (no matplotlib or PIL here).

    python tools/render_objects.py docs/objects.png [--seed 0]

One cell per kind: an orthographic view from the front-right, above (the front, +Y,
faces the viewer's left-front), flat-shaded with a z-buffer, on a 10 cm floor grid.
Markers: red arrow = +Y (front), green dot = seat centre, orange dots = grasp centres.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from core.objects.library import OBJECT_KINDS, LibraryObject, make_object

CELL = (300, 320)  # height, width in pixels
LABEL_HEIGHT = 34
BACKGROUND = np.array([246, 246, 242], dtype=np.float64)
GRID = np.array([205, 205, 200], dtype=np.float64)
COLOURS = {
    "chair": (176, 118, 72), "chair_backless": (196, 140, 90), "armchair": (92, 120, 170),
    "stool_low_round": (150, 100, 60), "stool_low_square": (120, 130, 90),
    "stool_high_round": (90, 90, 100), "stool_high_square": (140, 90, 110),
    "bench": (160, 120, 80), "table": (130, 95, 65), "yoga_ball": (80, 150, 190),
    "box": (190, 160, 110), "suitcase": (70, 80, 95),
}
_GLYPHS = {
    "A": "01110 10001 10001 11111 10001 10001 10001", "B": "11110 10001 10001 11110 10001 10001 11110",
    "C": "01110 10001 10000 10000 10000 10001 01110", "D": "11100 10010 10001 10001 10001 10010 11100",
    "E": "11111 10000 10000 11110 10000 10000 11111", "F": "11111 10000 10000 11110 10000 10000 10000",
    "G": "01110 10001 10000 10111 10001 10001 01111", "H": "10001 10001 10001 11111 10001 10001 10001",
    "I": "01110 00100 00100 00100 00100 00100 01110", "J": "00111 00010 00010 00010 00010 10010 01100",
    "K": "10001 10010 10100 11000 10100 10010 10001", "L": "10000 10000 10000 10000 10000 10000 11111",
    "M": "10001 11011 10101 10101 10001 10001 10001", "N": "10001 10001 11001 10101 10011 10001 10001",
    "O": "01110 10001 10001 10001 10001 10001 01110", "P": "11110 10001 10001 11110 10000 10000 10000",
    "Q": "01110 10001 10001 10001 10101 10010 01101", "R": "11110 10001 10001 11110 10100 10010 10001",
    "S": "01111 10000 10000 01110 00001 00001 11110", "T": "11111 00100 00100 00100 00100 00100 00100",
    "U": "10001 10001 10001 10001 10001 10001 01110", "V": "10001 10001 10001 10001 10001 01010 00100",
    "W": "10001 10001 10001 10101 10101 10101 01010", "X": "10001 10001 01010 00100 01010 10001 10001",
    "Y": "10001 10001 10001 01010 00100 00100 00100", "Z": "11111 00001 00010 00100 01000 10000 11111",
    "0": "01110 10001 10011 10101 11001 10001 01110", "1": "00100 01100 00100 00100 00100 00100 01110",
    "2": "01110 10001 00001 00010 00100 01000 11111", "3": "11111 00010 00100 00010 00001 10001 01110",
    "4": "00010 00110 01010 10010 11111 00010 00010", "5": "11111 10000 11110 00001 00001 10001 01110",
    "6": "00110 01000 10000 11110 10001 10001 01110", "7": "11111 00001 00010 00100 01000 01000 01000",
    "8": "01110 10001 10001 01110 10001 10001 01110", "9": "01110 10001 10001 01111 00001 00010 01100",
    "_": "00000 00000 00000 00000 00000 00000 11111", ".": "00000 00000 00000 00000 00000 01100 01100",
    "-": "00000 00000 00000 11111 00000 00000 00000", " ": "00000 00000 00000 00000 00000 00000 00000",
}


def write_png(path, image: np.ndarray, level: int = 9) -> None:
    """(H, W, 3) uint8 -> an RGB PNG file (zlib only, compression ``level`` 0-9: 9 for
    small figures, 6 for rendered frames, where 9 takes seconds for ~3% less)."""
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[row].tobytes() for row in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, level)) + chunk(b"IEND", b""))
    Path(path).write_bytes(png)


def draw_text(image: np.ndarray, text: str, x: int, y: int, *, scale: int = 2, colour=(40, 40, 40)) -> None:
    """Blit ``text`` (upper-cased, 5x7 glyphs) with its top-left corner at (x, y)."""
    for i, ch in enumerate(text.upper()):
        rows = _GLYPHS.get(ch, _GLYPHS[" "]).split()
        glyph = np.array([[c == "1" for c in r] for r in rows])
        mask = np.kron(glyph, np.ones((scale, scale), dtype=bool))
        x0 = x + i * 6 * scale
        sub = image[y:y + mask.shape[0], x0:x0 + mask.shape[1]]
        sub[mask[:sub.shape[0], :sub.shape[1]]] = colour


class _Camera:
    """Orthographic view from azimuth ``az`` (from +Y towards +X) and elevation ``el``."""

    def __init__(self, az_deg: float = 35.0, el_deg: float = 24.0):
        az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
        self.towards_viewer = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
        forward = -self.towards_viewer
        right = np.cross(forward, [0.0, 0.0, 1.0])
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, forward)

    def project(self, p: np.ndarray) -> np.ndarray:
        """(N, 3) -> (N, 3): screen x, screen y (up), depth (larger = nearer)."""
        return np.stack([p @ self.right, p @ self.up, p @ self.towards_viewer], axis=1)


def _rasterise(canvas, depth, tri_xy, tri_z, colours) -> None:
    """Fill triangles (T, 3, 2) pixel coordinates with per-triangle colours, z-buffered."""
    h, w = depth.shape
    for (a, b, c), z, col in zip(tri_xy, tri_z, colours):
        x0, x1 = int(max(0, np.floor(min(a[0], b[0], c[0])))), int(min(w - 1, np.ceil(max(a[0], b[0], c[0]))))
        y0, y1 = int(max(0, np.floor(min(a[1], b[1], c[1])))), int(min(h - 1, np.ceil(max(a[1], b[1], c[1]))))
        if x1 < x0 or y1 < y0:
            continue
        area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(area) < 1e-9:
            continue
        px, py = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area
        w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area
        w2 = 1.0 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        zz = w0 * z[0] + w1 * z[1] + w2 * z[2]
        region = depth[y0:y1 + 1, x0:x1 + 1]
        win = inside & (zz > region)
        region[win] = zz[win]
        canvas[y0:y1 + 1, x0:x1 + 1][win] = col


def render_object(obj: LibraryObject, size=CELL, camera: _Camera | None = None) -> np.ndarray:
    """One object on its floor grid -> (H, W, 3) uint8."""
    cam = camera or _Camera()
    h, w = size
    canvas = np.tile(BACKGROUND, (h, w, 1))
    depth = np.full((h, w), -np.inf)
    v, f = obj.vertices, obj.faces
    half = np.maximum(np.abs(v[:, :2]).max(axis=0) + 0.08, 0.15)  # floor patch around the object
    floor = np.array([[sx * half[0], sy * half[1], 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    screen = cam.project(np.concatenate([v, floor]))
    lo, hi = screen[:, :2].min(axis=0), screen[:, :2].max(axis=0)
    scale = 0.9 * min(w / (hi[0] - lo[0]), h / (hi[1] - lo[1]))
    centre = (lo + hi) / 2

    def to_pixels(p3: np.ndarray) -> np.ndarray:
        s = cam.project(p3)
        return np.stack([(s[:, 0] - centre[0]) * scale + w / 2, h / 2 - (s[:, 1] - centre[1]) * scale, s[:, 2]], 1)

    # Floor grid lines every 10 cm, drawn as thin quads below everything else.
    for axis in (0, 1):
        other = 1 - axis
        for g in np.arange(-np.floor(half[axis] / 0.1) * 0.1, half[axis] + 1e-9, 0.1):
            a = np.zeros((2, 3))
            a[:, axis] = g
            a[:, other] = (-half[other], half[other])
            px = to_pixels(a)
            n = int(np.hypot(*(px[1, :2] - px[0, :2]))) + 1
            xs = np.linspace(px[0, 0], px[1, 0], n).astype(int)
            ys = np.linspace(px[0, 1], px[1, 1], n).astype(int)
            ok = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
            canvas[ys[ok], xs[ok]] = GRID
    px = to_pixels(v)
    tri = px[f]
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    light = np.array([0.35, 0.55, 0.76])
    shade = 0.35 + 0.65 * np.abs(normals @ light)
    base = np.array(COLOURS.get(obj.kind, (150, 150, 150)), dtype=np.float64)
    _rasterise(canvas, depth, tri[:, :, :2], tri[:, :, 2], np.clip(shade[:, None] * base, 0, 255))
    _markers(canvas, obj, to_pixels)
    return canvas.astype(np.uint8)


def _dot(canvas, xy, radius, colour) -> None:
    h, w = canvas.shape[:2]
    yy, xx = np.ogrid[:h, :w]
    canvas[(xx - xy[0]) ** 2 + (yy - xy[1]) ** 2 <= radius ** 2] = colour


def _markers(canvas, obj: LibraryObject, to_pixels) -> None:
    arrow = to_pixels(np.array([[0.0, 0.0, 0.0], [0.0, 0.25, 0.0]]))
    for t in np.linspace(0, 1, 60):
        _dot(canvas, arrow[0, :2] + t * (arrow[1, :2] - arrow[0, :2]), 1.5, (200, 40, 40))
    _dot(canvas, arrow[1, :2], 4, (200, 40, 40))
    if obj.seat is not None:
        _dot(canvas, to_pixels(np.array([obj.seat.centre]))[0, :2], 5, (40, 170, 60))
    for g in obj.grasp_regions:
        _dot(canvas, to_pixels(np.array([g.centre]))[0, :2], 4, (240, 140, 20))


def render_library(seed: int = 0, columns: int = 4) -> np.ndarray:
    """One cell per kind of :data:`OBJECT_KINDS`, labelled -> (H, W, 3) uint8."""
    kinds = list(OBJECT_KINDS)
    rows = -(-len(kinds) // columns)
    ch, cw = CELL
    image = np.full((rows * (ch + LABEL_HEIGHT), columns * cw, 3), 255, dtype=np.uint8)
    for i, kind in enumerate(kinds):
        obj = make_object(kind, seed)
        r, c = divmod(i, columns)
        y, x = r * (ch + LABEL_HEIGHT), c * cw
        image[y:y + ch, x:x + cw] = render_object(obj)
        s = obj.size
        draw_text(image, kind, x + 8, y + ch + 3)
        draw_text(image, f"{s[0]:.2f} x {s[1]:.2f} x {s[2]:.2f} M", x + 8, y + ch + 20, scale=1, colour=(90, 90, 90))
        image[y:y + ch + LABEL_HEIGHT, x + cw - 1] = 220  # cell separators
        image[y + ch + LABEL_HEIGHT - 1, x:x + cw] = 220
    return image
