"""A progress bar with an ETA for the long factory commands (``data``, ``train``, ``eval``,
``data-report``), in the style of tqdm, without the dependency:

    data sit: 38%|███████▋            | 19/50 units [01:12<01:58, 6.2 s/unit] 412 sequences

It draws on stderr only when stderr is a terminal (``enabled=None``): in a log file, a
pipe or CI it writes nothing, and the commands' own log lines stay as they were.
:meth:`Progress.write` prints a log line above the bar.
"""

from __future__ import annotations

import sys
import time

BAR_WIDTH = 20
MIN_INTERVAL_S = 0.2  # redraw at most this often (the last update always draws)


def _clock(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h:d}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def format_bar(done: int, total: int, elapsed: float, desc: str = "", unit: str = "it", postfix: str = "") -> str:
    """One line: description, percentage, bar, counts, elapsed<remaining, rate, postfix."""
    total = max(int(total), 0)
    frac = min(1.0, done / total) if total else 0.0
    eighths = int(frac * BAR_WIDTH * 8)
    full, part = divmod(eighths, 8)
    bar = "█" * full + (" ▏▎▍▌▋▊▉"[part] if part and full < BAR_WIDTH else "")
    bar = bar.ljust(BAR_WIDTH)[:BAR_WIDTH]
    remaining = elapsed / done * (total - done) if done else float("nan")
    if done and elapsed / done >= 1.0:
        rate = f"{elapsed / done:.1f} s/{unit}"
    else:
        rate = f"{done / elapsed:.1f} {unit}/s" if elapsed > 0 else f"? {unit}/s"
    head = f"{desc}: " if desc else ""
    tail = f" {postfix}" if postfix else ""
    return f"{head}{frac * 100:3.0f}%|{bar}| {done}/{total} {unit}s [{_clock(elapsed)}<{_clock(remaining)}, {rate}]{tail}"


class Progress:
    """``with Progress(total, "train denoiser", unit="step") as bar: bar.update(1, postfix=...)``."""

    def __init__(self, total: int, desc: str = "", *, unit: str = "it", stream=None, enabled: bool | None = None,
                 clock=time.monotonic):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.done = 0
        self.postfix = ""
        self._clock = clock
        self._start = clock()
        self._last_draw = float("-inf")
        self._width = 0

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        self.done += int(n)
        if postfix is not None:
            self.postfix = postfix
        now = self._clock()
        if self.enabled and (now - self._last_draw >= MIN_INTERVAL_S or self.done >= self.total):
            self._draw(now)

    def _draw(self, now: float) -> None:
        line = format_bar(self.done, self.total, now - self._start, self.desc, self.unit, self.postfix)
        pad = max(0, self._width - len(line))
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()
        self._width = len(line)
        self._last_draw = now

    def write(self, message: str) -> None:
        """A log line (on the stream), above the bar when one is drawn."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        self.stream.write(message + "\n")
        self.stream.flush()
        if self.enabled and self.done:
            self._draw(self._clock())

    def close(self) -> None:
        if self.enabled and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
