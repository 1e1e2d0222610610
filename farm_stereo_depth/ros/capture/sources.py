"""One video source of the capture bridge: a V4L2 device or a video file, reopened on loss.

A :class:`VideoSource` wraps ``cv2.VideoCapture``. When it fails (the device is unplugged, the
card stops answering, the file is gone), it is closed and reopened later with an exponential
:class:`Backoff`; the caller never sees an exception from OpenCV. A video file that reaches its
end is reopened at once when ``loop`` is set, so recorded files play as an endless stream (and a
file replaced on disk is picked up at the next loop). Nothing here imports ROS.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import os
import threading
import time
from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from .errors import CaptureError

__all__ = ['Backoff', 'CaptureSettings', 'SourceStatus', 'VideoSource', 'open_capture',
           'parse_device']

#: Opens a capture: ``(device, settings) -> object with the cv2.VideoCapture methods``.
CaptureFactory = Callable[[int | str, 'CaptureSettings'], Any]


def parse_device(text: str) -> int | str:
    """Read a ``devices`` entry: ``'0'`` is the index 0, anything else a path (``~`` expanded).

    Raises
    ------
    CaptureError
        If the entry is empty.

    """
    value = str(text).strip()
    if not value:
        msg = 'a device must be a V4L2 index (0), a device path (/dev/video0) or a video file'
        raise CaptureError(msg)
    if value.isdigit():
        return int(value)
    return os.path.expanduser(value)


def is_device(device: int | str) -> bool:
    """Whether ``device`` names a camera (an index or a ``/dev/`` path) rather than a file."""
    return isinstance(device, int) or str(device).startswith('/dev/')


@dataclass(frozen=True)
class CaptureSettings:
    """What is asked of a camera when it is opened (files keep their own size and rate).

    Attributes
    ----------
    width_px, height_px : int
        Frame size requested from the driver; 0 leaves the driver's.
    fps : float
        Frame rate requested from the driver; 0 leaves the driver's.
    fourcc : str
        Pixel format requested (such as ``'MJPG'`` or ``'YUYV'``); ``''`` leaves the driver's.

    """

    width_px: int = 0
    height_px: int = 0
    fps: float = 0.0
    fourcc: str = ''


def open_capture(device: int | str, settings: CaptureSettings) -> Any:
    """Open ``device`` with OpenCV: V4L2 for cameras, any backend for files."""
    if is_device(device):
        capture = cv2.VideoCapture(device, cv2.CAP_V4L2)
        if capture.isOpened():
            if settings.fourcc:
                capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*settings.fourcc))
            if settings.width_px > 0:
                capture.set(cv2.CAP_PROP_FRAME_WIDTH, settings.width_px)
            if settings.height_px > 0:
                capture.set(cv2.CAP_PROP_FRAME_HEIGHT, settings.height_px)
            if settings.fps > 0:
                capture.set(cv2.CAP_PROP_FPS, settings.fps)
            # Keep the driver from queueing old frames: a pair must be grabbed fresh.
            capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        return capture
    return cv2.VideoCapture(str(device))


class Backoff:
    """Exponential delays between reopen attempts: ``initial_s``, doubled, up to ``max_s``."""

    def __init__(self, initial_s: float = 0.5, max_s: float = 5.0, factor: float = 2.0) -> None:
        if not (initial_s > 0.0 and max_s >= initial_s and factor >= 1.0):
            msg = (f'backoff needs 0 < initial_s <= max_s and factor >= 1, got initial_s='
                   f'{initial_s}, max_s={max_s}, factor={factor}')
            raise CaptureError(msg)
        self.initial_s = initial_s
        self.max_s = max_s
        self.factor = factor
        self.attempts = 0

    def next_delay_s(self) -> float:
        """Count one failed attempt and return how long to wait before the next one."""
        delay = min(self.max_s, self.initial_s * self.factor ** self.attempts)
        self.attempts += 1
        return delay

    def reset(self) -> None:
        """Forget the failures (the source works again)."""
        self.attempts = 0


class SourceStatus(NamedTuple):
    """What the diagnostics say about one source."""

    device: str
    is_open: bool
    frames: int
    losses: int
    reopen_attempts: int  # failed opens since the source was last open
    retry_in_s: float
    last_error: str
    frame_size: tuple[int, int] | None


class VideoSource:
    """A video source that reopens itself after a failure.

    Parameters
    ----------
    device : int or str
        V4L2 index, device path or video file.
    settings : CaptureSettings
        Requested size, rate and pixel format (cameras only).
    loop : bool
        Reopen a video file at its end and go on (a camera's end is a loss).
    backoff : Backoff, optional
        Delays between reopen attempts.
    factory : callable, optional
        Opens the capture; :func:`open_capture` by default (tests pass fakes).
    clock : callable, optional
        Steady clock in seconds; ``time.monotonic`` by default.

    """

    def __init__(self, device: int | str, settings: CaptureSettings | None = None, *,
                 loop: bool = True, backoff: Backoff | None = None,
                 factory: CaptureFactory | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        self.device = device
        self.settings = settings or CaptureSettings()
        self.loop = loop
        self.is_file = not is_device(device)
        self._backoff = backoff or Backoff()
        self._factory = factory or open_capture
        self._clock = clock or time.monotonic
        self._capture: Any = None
        self._retry_at = 0.0
        self._frames = 0
        self._losses = 0
        self._last_error = ''
        self._failed_opens = 0
        self._frame_size: tuple[int, int] | None = None
        self._lock = threading.Lock()

    @property
    def is_open(self) -> bool:
        """Whether the capture is open now."""
        return self._capture is not None

    def seconds_until_retry(self) -> float:
        """Seconds before the next reopen attempt is due (0 when open or due now)."""
        if self._capture is not None:
            return 0.0
        return max(0.0, self._retry_at - self._clock())

    def status(self) -> SourceStatus:
        """Return a snapshot for the diagnostics (safe from another thread)."""
        with self._lock:
            return SourceStatus(
                device=str(self.device), is_open=self._capture is not None,
                frames=self._frames, losses=self._losses,
                reopen_attempts=self._failed_opens,
                retry_in_s=self.seconds_until_retry(), last_error=self._last_error,
                frame_size=self._frame_size)

    def ensure_open(self) -> bool:
        """Open the source if it is closed and a reopen is due; return whether it is open."""
        if self._capture is not None:
            return True
        if self._clock() < self._retry_at:
            return False
        return self._open()

    def _open(self) -> bool:
        problem = ''
        try:
            capture = self._factory(self.device, self.settings)
            opened = capture is not None and bool(capture.isOpened())
        except cv2.error as error:
            capture, opened, problem = None, False, str(error).strip()
        if not opened:
            if capture is not None:
                capture.release()
            if not problem:
                problem = ('file not found' if self.is_file and not os.path.exists(
                    str(self.device)) else 'OpenCV cannot open it')
            with self._lock:
                self._last_error = f'cannot open {self.device}: {problem}'
                self._failed_opens += 1
            self._schedule_retry()
            return False
        with self._lock:
            self._capture = capture
            self._backoff.reset()
            self._failed_opens = 0
            self._last_error = ''
        return True

    def _schedule_retry(self) -> None:
        with self._lock:
            self._retry_at = self._clock() + self._backoff.next_delay_s()

    def lose(self, reason: str) -> None:
        """Close the source after a failure; it is reopened after the next backoff delay."""
        with self._lock:
            capture, self._capture = self._capture, None
            self._losses += 1
            self._last_error = reason
        if capture is not None:
            capture.release()
        self._schedule_retry()

    def grab(self) -> bool:
        """Grab the next frame (not decoded yet); False, with the source lost, on failure.

        A video file at its end is reopened and grabbed again when ``loop`` is set.
        """
        if self._capture is None:
            return False
        if self._grab_once():
            return True
        if self.is_file and self.loop:
            # The finished capture stays in place until the next one is open: the source
            # never looks closed while it loops (a status taken meanwhile said "gone").
            finished = self._capture
            if not self._open():
                with self._lock:
                    self._capture = None
                    self._losses += 1
                finished.release()
                return False
            finished.release()
            if self._grab_once():
                return True
        self.lose(f'{self.device}: no frame (end of file)' if self.is_file
                  else f'{self.device}: grab failed (device gone?)')
        return False

    def _grab_once(self) -> bool:
        try:
            return bool(self._capture.grab())
        except cv2.error:
            return False

    def retrieve(self) -> npt.NDArray[np.uint8] | None:
        """Decode the grabbed frame (BGR or grey as the source gives it); None when lost."""
        if self._capture is None:
            return None
        try:
            ok, frame = self._capture.retrieve()
        except cv2.error:
            ok, frame = False, None
        if not ok or frame is None:
            self.lose(f'{self.device}: cannot decode the grabbed frame')
            return None
        image = np.asarray(frame)
        with self._lock:
            self._frames += 1
            self._frame_size = (int(image.shape[1]), int(image.shape[0]))
        return image

    def close(self) -> None:
        """Release the capture (no loss is counted)."""
        with self._lock:
            capture, self._capture = self._capture, None
        if capture is not None:
            capture.release()
