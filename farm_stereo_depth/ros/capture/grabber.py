"""Grabbing left/right pairs: both frames grabbed first, then both decoded.

``grab()`` only latches a frame, ``retrieve()`` decodes it; grabbing both before decoding either
keeps the two exposures as close in time as the sources allow. The time between the two grabs
is the pair's *grab skew*. A single side-by-side source (one frame holding both images) is
split into its halves instead. Nothing here imports ROS.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import threading
import time
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .errors import CaptureError
from .sources import SourceStatus, VideoSource

__all__ = ['GrabCounts', 'PairGrab', 'StereoGrabber', 'split_side_by_side']


class PairGrab(NamedTuple):
    """One grabbed pair.

    Attributes
    ----------
    left, right : ndarray
        The decoded frames (BGR or grey, as the source gives them).
    grab_skew_ns : int
        Steady-clock time between the left and the right grab (0 for side-by-side), ns.
    grabbed_ns : int
        Steady-clock time when the last grab returned, ns.

    """

    left: npt.NDArray[np.uint8]
    right: npt.NDArray[np.uint8]
    grab_skew_ns: int
    grabbed_ns: int


class GrabCounts(NamedTuple):
    """Pairs grabbed and dropped since the start."""

    pairs: int
    failed_grabs: int
    skew_drops: int

    @property
    def dropped(self) -> int:
        """Every pair that was attempted but not delivered."""
        return self.failed_grabs + self.skew_drops


def split_side_by_side(frame: npt.NDArray[np.uint8],
                       ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
    """Split a side-by-side frame into its left and right halves (an odd last column is lost).

    Raises
    ------
    CaptureError
        If the frame is narrower than 2 pixels.

    """
    half = frame.shape[1] // 2
    if half < 1:
        msg = f'a side-by-side frame must be at least 2 pixels wide, got shape {frame.shape}'
        raise CaptureError(msg)
    return frame[:, :half], frame[:, half:2 * half]


class StereoGrabber:
    """Grab pairs from two sources, or from one side-by-side source.

    Parameters
    ----------
    sources : sequence of VideoSource
        ``(left, right)``, or ``(source,)`` with ``side_by_side``.
    side_by_side : bool
        Split the one source's frames into halves.
    max_grab_skew_ns : int
        Pairs whose grabs are further apart are dropped; 0 keeps every pair.
    clock_ns : callable, optional
        Steady clock in ns; ``time.monotonic_ns`` by default.

    """

    def __init__(self, sources: Sequence[VideoSource], *, side_by_side: bool = False,
                 max_grab_skew_ns: int = 0, clock_ns: Callable[[], int] | None = None) -> None:
        expected = 1 if side_by_side else 2
        if len(sources) != expected:
            mode = 'a side-by-side source' if side_by_side else 'left and right sources'
            msg = f'{mode} need(s) {expected} device(s), got {len(sources)}'
            raise CaptureError(msg)
        self.sources = tuple(sources)
        self.side_by_side = side_by_side
        self._max_skew_ns = int(max_grab_skew_ns)
        self._clock_ns = clock_ns or time.monotonic_ns
        self._pairs = 0
        self._failed = 0
        self._skew_drops = 0
        self._lock = threading.Lock()

    @property
    def all_open(self) -> bool:
        """Whether every source is open."""
        return all(source.is_open for source in self.sources)

    @property
    def all_files(self) -> bool:
        """Whether every source is a video file (so the bridge sets the pace)."""
        return all(source.is_file for source in self.sources)

    def counts(self) -> GrabCounts:
        """Return the pairs grabbed and dropped so far (safe from another thread)."""
        with self._lock:
            return GrabCounts(self._pairs, self._failed, self._skew_drops)

    def statuses(self) -> tuple[SourceStatus, ...]:
        """Return the status of each source."""
        return tuple(source.status() for source in self.sources)

    def seconds_until_retry(self) -> float:
        """Seconds before the next closed source may be reopened (0 when all are open)."""
        waits = [s.seconds_until_retry() for s in self.sources if not s.is_open]
        return min(waits) if waits else 0.0

    def grab_pair(self) -> PairGrab | None:
        """Grab, then decode, one pair; None when a source is closed or fails.

        A source that fails is lost and reopened later (see :class:`VideoSource`); the pair is
        counted as dropped. A pair whose grab skew exceeds the limit is dropped as well.
        """
        opened = [source.ensure_open() for source in self.sources]
        if not all(opened):
            return None
        grabbed = []
        times_ns = []
        for source in self.sources:
            grabbed.append(source.grab())
            times_ns.append(self._clock_ns())
        if not all(grabbed):
            self._count_failure()
            return None
        frames = [source.retrieve() for source in self.sources]
        if any(frame is None for frame in frames):
            self._count_failure()
            return None
        if self.side_by_side:
            assert frames[0] is not None
            left, right = split_side_by_side(frames[0])
            skew_ns = 0
        else:
            assert frames[0] is not None and frames[1] is not None
            left, right = frames[0], frames[1]
            skew_ns = times_ns[1] - times_ns[0]
        if self._max_skew_ns > 0 and skew_ns > self._max_skew_ns:
            with self._lock:
                self._skew_drops += 1
            return None
        with self._lock:
            self._pairs += 1
        return PairGrab(left, right, skew_ns, times_ns[-1])

    def _count_failure(self) -> None:
        with self._lock:
            self._failed += 1

    def close(self) -> None:
        """Release every source."""
        for source in self.sources:
            source.close()
