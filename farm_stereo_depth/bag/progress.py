"""A one-line progress bar on stderr, with rate and time left; silent when not on a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ['ProgressBar']


def _clock(seconds: float) -> str:
    seconds = max(0, round(seconds))
    minutes, sec = divmod(seconds, 60)
    hours, minutes = divmod(minutes, 60)
    return f'{hours}:{minutes:02d}:{sec:02d}' if hours else f'{minutes}:{sec:02d}'


class ProgressBar:
    """Progress of a known (or unknown) number of items, redrawn on one line.

    Parameters
    ----------
    total : int or None
        Items expected; None when unknown (no bar, no time left).
    unit : str
        What an item is called (``pairs``).
    stream : text stream, optional
        Where to draw; stderr when None. Nothing is drawn unless it is a terminal, or when
        ``enabled`` is False.
    enabled : bool, optional
        Force drawing on or off; by default on exactly when the stream is a terminal.
    min_interval_s : float
        Least time between two redraws.
    width : int
        Characters of the bar.

    """

    def __init__(self, total: int | None, *, unit: str = 'items', stream: TextIO | None = None,
                 enabled: bool | None = None, min_interval_s: float = 0.2,
                 width: int = 24) -> None:
        self.total = total if total is not None and total > 0 else None
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, 'isatty', None)
        self.enabled = bool(isatty and isatty()) if enabled is None else enabled
        self.min_interval_s = min_interval_s
        self.width = width
        self.done = 0
        self._start = time.monotonic()
        self._last_draw = -float('inf')
        self._drawn = False

    def line(self, now: float | None = None) -> str:
        """Return the text of the bar for the current state."""
        now = time.monotonic() if now is None else now
        elapsed = max(now - self._start, 1e-9)
        rate = self.done / elapsed
        parts = []
        if self.total is not None:
            share = min(1.0, self.done / self.total)
            filled = round(share * self.width)
            parts.append(f'[{"#" * filled}{"." * (self.width - filled)}]')
            parts.append(f'{self.done}/{self.total} {self.unit}')
        else:
            parts.append(f'{self.done} {self.unit}')
        parts.append(f'{rate:.1f} {self.unit}/s')
        if self.total is not None and rate > 0:
            parts.append(f'{_clock(max(0, self.total - self.done) / rate)} left')
        else:
            parts.append(f'{_clock(elapsed)} elapsed')
        return '  '.join(parts)

    def update(self, done: int | None = None, *, force: bool = False) -> None:
        """Set (or add one to) the items done and redraw if enough time has passed."""
        self.done = self.done + 1 if done is None else done
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        self.stream.write('\r' + self.line(now) + '\x1b[K')
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Draw the final state and end the line."""
        if self.enabled:
            self.update(self.done, force=True)
            if self._drawn:
                self.stream.write('\n')
                self.stream.flush()
