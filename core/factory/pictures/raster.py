"""Tiny raster plots without matplotlib (not installed in the project's environment):
lines and dots on a numpy canvas, written as PNG by core.factory.pictures.library_sheet.write_png."""

from __future__ import annotations

import numpy as np


class Canvas:
    def __init__(self, width: int, height: int, xlim, ylim, background=(255, 255, 255)):
        self.w, self.h = width, height
        self.xlim, self.ylim = xlim, ylim
        self.img = np.empty((height, width, 3), np.uint8)
        self.img[:] = background

    def _px(self, x, y):
        x0, x1 = self.xlim
        y0, y1 = self.ylim
        u = (np.asarray(x) - x0) / (x1 - x0) * (self.w - 1)
        v = (1 - (np.asarray(y) - y0) / (y1 - y0)) * (self.h - 1)
        return u, v

    def dots(self, x, y, color, radius: int = 1):
        u, v = self._px(x, y)
        u, v = np.round(u).astype(int), np.round(v).astype(int)
        for du in range(-radius, radius + 1):
            for dv in range(-radius, radius + 1):
                uu, vv = u + du, v + dv
                ok = (uu >= 0) & (uu < self.w) & (vv >= 0) & (vv < self.h)
                self.img[vv[ok], uu[ok]] = color

    def line(self, x, y, color, width: int = 0):
        """A polyline through the points (x, y)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        u, v = self._px(x, y)
        seg = np.hypot(np.diff(u), np.diff(v))
        xs, ys = [], []
        for i in range(len(seg)):
            n = max(2, int(seg[i]) + 2)
            t = np.linspace(0, 1, n)
            xs.append(x[i] + (x[i + 1] - x[i]) * t)
            ys.append(y[i] + (y[i + 1] - y[i]) * t)
        if xs:
            self.dots(np.concatenate(xs), np.concatenate(ys), color, width)

    def polygon(self, x, y, color, width: int = 0):
        self.line(list(x) + [x[0]], list(y) + [y[0]], color, width)

    def save(self, path) -> None:
        from core.factory.pictures.library_sheet import write_png

        write_png(path, np.ascontiguousarray(self.img))


def colour(i: int, n: int) -> tuple[int, int, int]:
    """A hue wheel of n colours."""
    h = (i / max(n, 1)) * 6.0
    k = int(h) % 6
    f = h - int(h)
    q, t = int(255 * (1 - f)), int(255 * f)
    return [(255, t, 0), (q, 255, 0), (0, 255, t), (0, q, 255), (t, 0, 255), (255, 0, q)][k]
