"""The capture bridge's diagnostics: one task per camera, one for the capture, one for calibration.

Levels: a camera that is gone is ERROR for as long as it is gone (with the reopen countdown); the
capture task is WARN when pairs were dropped in the last window or the rate falls below half the
target; calibration is WARN for a camera without a calibration file (its CameraInfo has K all
zero) and ERROR when the file's image size is not the size of the frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from farm_stereo_depth.ros.diagnostics import ERROR, OK, WARN, StatsSummary, TaskReport

from .grabber import GrabCounts
from .sources import SourceStatus

__all__ = ['CalibrationNote', 'CaptureSnapshot', 'capture_reports']


@dataclass(frozen=True)
class CalibrationNote:
    """What was loaded for one camera's CameraInfo."""

    side: str
    url: str
    size: tuple[int, int] | None
    problem: str


@dataclass(frozen=True)
class CaptureSnapshot:
    """Everything the diagnostics report, taken at one moment."""

    sources: Sequence[SourceStatus]
    source_names: Sequence[str]
    counts: GrabCounts
    dropped_in_window: int
    rate_hz: float
    target_fps: float
    window_s: float
    skew_ms: StatsSummary
    calibration: Sequence[CalibrationNote]
    published_size: tuple[int, int] | None


def _source_report(name: str, status: SourceStatus) -> TaskReport:
    report = TaskReport(name)
    report.add('device', status.device)
    report.add('open', status.is_open)
    report.add('frames grabbed', status.frames)
    report.add('times lost', status.losses)
    report.add('reopen attempts', status.reopen_attempts)
    if status.frame_size is not None:
        report.add('frame size', f'{status.frame_size[0]}x{status.frame_size[1]}')
    if status.is_open:
        report.merge_summary(OK, 'open')
    else:
        report.add('last error', status.last_error)
        report.add('reopen in (s)', status.retry_in_s)
        report.merge_summary(ERROR, f'device gone, reopening (attempt '
                                    f'{status.reopen_attempts + 1}): {status.last_error}')
    return report


def _capture_report(s: CaptureSnapshot) -> TaskReport:
    report = TaskReport('capture')
    report.add('Actual frequency (Hz)', s.rate_hz)
    report.add('Target frequency (Hz)', s.target_fps)
    report.add('Duration of window (s)', s.window_s)
    report.add('pairs published', s.counts.pairs)
    report.add('dropped grabs', s.counts.dropped)
    report.add('dropped grabs in window', s.dropped_in_window)
    report.add('failed grabs', s.counts.failed_grabs)
    report.add('pairs dropped for skew', s.counts.skew_drops)
    report.add('grab skew mean (ms)', s.skew_ms.mean)
    report.add('grab skew p95 (ms)', s.skew_ms.p95)
    report.add('grab skew max (ms)', s.skew_ms.max)
    if s.published_size is not None:
        report.add('image size', f'{s.published_size[0]}x{s.published_size[1]}')
    if not all(status.is_open for status in s.sources):
        report.merge_summary(ERROR, 'no pairs: a device is gone')
    elif s.counts.pairs == 0:
        report.merge_summary(WARN, 'no pair grabbed yet')
    else:
        if s.dropped_in_window:
            report.merge_summary(WARN, f'{s.dropped_in_window} grab(s) dropped in the last '
                                       f'{s.window_s:g} s')
        if s.target_fps > 0 and s.rate_hz < 0.5 * s.target_fps:
            report.merge_summary(WARN, f'frame rate {s.rate_hz:.3g} Hz is below half the target '
                                       f'{s.target_fps:g} Hz')
        if report.level == OK:
            report.merge_summary(OK, f'{s.rate_hz:.3g} Hz')
    return report


def _calibration_report(s: CaptureSnapshot) -> TaskReport:
    report = TaskReport('calibration')
    for note in s.calibration:
        report.add(f'{note.side} camera_info_url', note.url or '(none)')
        if note.problem:
            report.merge_summary(WARN, f'{note.side} uncalibrated: {note.problem}')
            continue
        size = s.published_size
        if note.size is not None and size is not None and note.size != size:
            report.merge_summary(
                ERROR, f'{note.side} calibration is for {note.size[0]}x{note.size[1]} images, '
                       f'the camera gives {size[0]}x{size[1]}')
    if report.level == OK:
        report.merge_summary(OK, 'left and right calibrated')
    return report


def capture_reports(snapshot: CaptureSnapshot) -> list[TaskReport]:
    """Build the diagnostic tasks of one snapshot, cameras first."""
    reports = [_source_report(name, status)
               for name, status in zip(snapshot.source_names, snapshot.sources, strict=True)]
    reports.append(_capture_report(snapshot))
    reports.append(_calibration_report(snapshot))
    return reports
