"""A progress bar with an ETA for the long factory commands (``data``, ``train``, ``eval``,
``data-report``): tqdm's, behind the few calls the commands make.

    data sit:  38%|███▊      | 19/50 [01:12<01:58, 6.2s/unit, 412 sequences]

It draws on stderr only when stderr is a terminal (``enabled=None``): in a log file, a
pipe or CI it writes nothing, and the commands' own log lines stay as they were.
:meth:`Progress.write` prints a log line above the bar.
"""

from __future__ import annotations

import sys

from tqdm import tqdm

MIN_INTERVAL_S = 0.2  # redraw at most this often (the last update always draws)


class Progress:
    """``with Progress(total, "train denoiser", unit="step") as bar: bar.update(1, postfix=...)``."""

    def __init__(self, total: int, desc: str = "", *, unit: str = "it", stream=None, enabled: bool | None = None):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self._bar = tqdm(total=int(total), desc=desc or None, unit=unit, file=self.stream, disable=not enabled,
                         mininterval=MIN_INTERVAL_S, dynamic_ncols=True, leave=True)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def total(self) -> int:
        return int(self._bar.total or 0)

    @total.setter
    def total(self, value: int) -> None:
        self._bar.total = int(value)
        self._bar.refresh()

    @property
    def done(self) -> int:
        return int(self._bar.n)

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        if postfix is not None:
            self._bar.set_postfix_str(postfix, refresh=False)
        self._bar.update(int(n))

    def write(self, message: str) -> None:
        """A log line (on the stream), above the bar when one is drawn."""
        if self.enabled:
            self._bar.write(message, file=self.stream)
        else:
            self.stream.write(message + "\n")
            self.stream.flush()

    def close(self) -> None:
        self._bar.close()
