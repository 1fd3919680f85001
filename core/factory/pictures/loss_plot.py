"""The training loss as a picture (``loss.png`` beside ``checkpoint.pt``): every step's
loss as pale dots and their running mean as a line, on a log scale, with the first,
lowest and last values written out. No matplotlib: core.factory.pictures' raster."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from core.factory.pictures.library_sheet import draw_text
from core.factory.pictures.raster import Canvas

WIDTH, HEIGHT, MARGIN = 640, 360, 40


def running_mean(values: np.ndarray, window: int) -> np.ndarray:
    c = np.concatenate([[0.0], np.cumsum(values)])
    k = np.arange(1, len(values) + 1)
    lo = np.maximum(0, k - window)
    return (c[k] - c[lo]) / (k - lo)


def plot_loss(losses, path: str | Path) -> None:
    """Write the loss curve of ``losses`` (one per step) as a PNG at ``path`` (atomic)."""
    loss = np.asarray(losses, dtype=np.float64)
    loss = loss[np.isfinite(loss) & (loss > 0)]
    path = Path(path)
    if len(loss) == 0:
        loss = np.ones(1)
    y = np.log10(loss)
    lo, hi = float(y.min()), float(y.max())
    if hi - lo < 1e-6:
        lo, hi = lo - 0.5, hi + 0.5
    pad = 0.05 * (hi - lo)
    steps = np.arange(1, len(loss) + 1)
    # the plot area inside the margins: extend the limits so the margins stay blank
    x0, x1 = 1.0, float(max(2, len(loss)))
    sx = (x1 - x0) / (WIDTH - 2 * MARGIN)
    sy = (hi - lo + 2 * pad) / (HEIGHT - 2 * MARGIN)
    c = Canvas(WIDTH, HEIGHT, (x0 - MARGIN * sx, x1 + MARGIN * sx), (lo - pad - MARGIN * sy, hi + pad + MARGIN * sy))
    c.polygon([x0, x1, x1, x0], [lo - pad, lo - pad, hi + pad, hi + pad], (120, 120, 120))
    for decade in range(math.ceil(lo - pad), math.floor(hi + pad) + 1):  # a grid line per power of ten
        c.line([x0, x1], [decade, decade], (225, 225, 225))
    c.dots(steps, y, (170, 190, 230), radius=0)
    c.line(steps, np.log10(running_mean(loss, max(1, len(loss) // 50))), (30, 70, 180), width=1)
    draw_text(c.img, f"LOSS LOG SCALE  {len(loss)} STEPS", MARGIN, 12, scale=2)
    draw_text(c.img, f"FIRST {loss[0]:.4G}  LOWEST {loss.min():.4G}  LAST {loss[-1]:.4G}", MARGIN, HEIGHT - 28, scale=2)
    tmp = path.with_name(path.name + ".tmp.png")
    c.save(tmp)
    tmp.replace(path)
