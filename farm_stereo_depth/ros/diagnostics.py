"""Frequency and timing statistics, and diagnostic_msgs in diagnostic_updater's shape.

diagnostic_updater itself is C++/Python code that is not available here; this module builds the
same messages: one ``DiagnosticArray`` per period, one ``DiagnosticStatus`` per task, named
``'<node name>: <task>'``, with the rig's ``hardware_id``, a level, a summary message and
key/value pairs. The summary merges as ``DiagnosticStatusWrapper.mergeSummary`` does: the level is
the worst of the parts, their messages are joined with ``'; '``.

All times are taken on a steady clock (``time.monotonic_ns`` unless another is given), never on
the ROS clock, so that simulated time does not distort rates and durations.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
import math
import threading
import time
from typing import Any

import numpy as np

__all__ = [
    'ERROR',
    'LEVEL_NAMES',
    'OK',
    'STALE',
    'WARN',
    'FrequencyMonitor',
    'RollingStats',
    'StatsSummary',
    'TaskReport',
    'format_value',
    'to_diagnostic_array',
]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}

Clock = Callable[[], int]


class FrequencyMonitor:
    """Rate of events over a sliding window, on a steady clock.

    ``rate_hz`` counts the events of the last ``window_s`` seconds and divides by the window, or
    by the time since the monitor was made while that is shorter; a stream that stops therefore
    falls to 0 Hz within one window. Thread-safe.

    Parameters
    ----------
    window_s : float
        Length of the window, s (> 0).
    clock : callable returning int ns, optional
        Steady clock; ``time.monotonic_ns`` by default.

    """

    def __init__(self, window_s: float = 5.0, clock: Clock | None = None) -> None:
        if not window_s > 0:
            msg = f'window_s must be > 0, got {window_s!r}'
            raise ValueError(msg)
        self._clock: Clock = clock or time.monotonic_ns
        self._window_ns = int(window_s * 1e9)
        self._start_ns = self._clock()
        self._events: deque[int] = deque()
        self._total = 0
        self._last_ns: int | None = None
        self._lock = threading.Lock()

    @property
    def window_s(self) -> float:
        """Length of the window, s."""
        return self._window_ns / 1e9

    def tick(self, now_ns: int | None = None) -> None:
        """Record one event (now, or at ``now_ns`` on the same clock)."""
        now = self._clock() if now_ns is None else int(now_ns)
        with self._lock:
            self._events.append(now)
            self._total += 1
            self._last_ns = now
            self._expire(now)

    def _expire(self, now_ns: int) -> None:
        limit = now_ns - self._window_ns
        while self._events and self._events[0] <= limit:
            self._events.popleft()

    @property
    def total(self) -> int:
        """Events since the monitor was made."""
        with self._lock:
            return self._total

    def events_in_window(self, now_ns: int | None = None) -> int:
        """Events of the last window."""
        now = self._clock() if now_ns is None else int(now_ns)
        with self._lock:
            self._expire(now)
            return len(self._events)

    def rate_hz(self, now_ns: int | None = None) -> float:
        """Events per second over the last window (0 before the first event)."""
        now = self._clock() if now_ns is None else int(now_ns)
        with self._lock:
            self._expire(now)
            span_ns = min(self._window_ns, now - self._start_ns)
            if span_ns <= 0 or not self._events:
                return 0.0
            return len(self._events) / (span_ns / 1e9)

    def seconds_since_last(self, now_ns: int | None = None) -> float:
        """Seconds since the last event; since the monitor was made when there was none."""
        now = self._clock() if now_ns is None else int(now_ns)
        with self._lock:
            last = self._start_ns if self._last_ns is None else self._last_ns
        return max(0.0, (now - last) / 1e9)


@dataclass(frozen=True)
class StatsSummary:
    """Count, mean, median, 95th percentile and maximum of a window of samples (NaN if none)."""

    count: int
    mean: float
    p50: float
    p95: float
    max: float


class RollingStats:
    """The last ``size`` samples of a quantity, summarized on demand. Thread-safe."""

    def __init__(self, size: int = 300) -> None:
        if size < 1:
            msg = f'size must be >= 1, got {size!r}'
            raise ValueError(msg)
        self._samples: deque[float] = deque(maxlen=size)
        self._total = 0
        self._lock = threading.Lock()

    def add(self, value: float) -> None:
        """Record one sample; non-finite samples are ignored."""
        if math.isfinite(value):
            with self._lock:
                self._samples.append(float(value))
                self._total += 1

    @property
    def total(self) -> int:
        """Finite samples recorded since the start."""
        with self._lock:
            return self._total

    def summary(self) -> StatsSummary:
        """Summary of the samples in the window."""
        with self._lock:
            values = np.array(self._samples, dtype=np.float64)
        if values.size == 0:
            nan = math.nan
            return StatsSummary(0, nan, nan, nan, nan)
        p50, p95 = np.percentile(values, [50.0, 95.0])
        return StatsSummary(int(values.size), float(values.mean()), float(p50), float(p95),
                            float(values.max()))


def format_value(value: Any) -> str:
    """Format a diagnostic value: floats with 4 significant digits, NaN as ``'nan'``."""
    if isinstance(value, bool):
        return 'True' if value else 'False'
    if isinstance(value, float):
        if math.isnan(value):
            return 'nan'
        return f'{value:.4g}'
    return str(value)


@dataclass
class TaskReport:
    """One diagnostic task's status: level, summary and values, as DiagnosticStatusWrapper."""

    task: str
    level: int = OK
    message: str = ''
    values: list[tuple[str, str]] = field(default_factory=list)

    def add(self, key: str, value: Any) -> None:
        """Add a key/value pair (the value formatted by :func:`format_value`)."""
        self.values.append((key, format_value(value)))

    def merge_summary(self, level: int, message: str) -> None:
        """Raise the level to ``level`` if higher and append ``message`` to the summary.

        As diagnostic_updater: the messages of problems (WARN and worse) accumulate and replace
        those of an OK summary; OK messages are kept only while the level is OK.
        """
        if level > self.level:
            if self.level == OK:
                self.message = ''
            self.level = level
        elif level < self.level:
            return
        self.message = message if not self.message else f'{self.message}; {message}'

    def value(self, key: str) -> str | None:
        """Return the value stored under ``key`` (the first one), or ``None``."""
        for k, v in self.values:
            if k == key:
                return v
        return None


def to_diagnostic_array(reports: Iterable[TaskReport], *, node_name: str, hardware_id: str,
                        stamp: Any = None) -> Any:
    """Build a diagnostic_msgs/DiagnosticArray from task reports.

    Parameters
    ----------
    reports : iterable of TaskReport
        One status each, named ``'<node_name>: <task>'``.
    node_name : str
        The node's name (``Node.get_name()``), as diagnostic_updater uses it.
    hardware_id : str
        Put in every status.
    stamp : builtin_interfaces/Time, optional
        The array's header stamp (the node clock's now, as diagnostic_updater does).

    Returns
    -------
    diagnostic_msgs.msg.DiagnosticArray

    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    array = DiagnosticArray()
    if stamp is not None:
        array.header.stamp = stamp
    for report in reports:
        status = DiagnosticStatus()
        status.level = bytes([int(report.level)])
        status.name = f'{node_name}: {report.task}'
        status.message = report.message
        status.hardware_id = hardware_id
        status.values = [KeyValue(key=k, value=v) for k, v in report.values]
        array.status.append(status)
    return array
