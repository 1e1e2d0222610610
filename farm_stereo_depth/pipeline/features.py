"""Step 2: feature points, the Canny edge pixels of the mean image.

The paper smooths with a 9x9 Gaussian (sigma 1) and uses a low/high threshold ratio of 0.4. The
high threshold is either fixed or chosen automatically so that the left image gives about
``target_count`` points: a secant search on log(count) against log(threshold), warm-started from
the previous frame's threshold when one is given, which usually needs one or two Canny runs.

Speed (640x480, this project's 2-core VM): the Sobel derivatives of the smoothed image are
computed once per image (:func:`gradients`, int16, ~0.1 ms) and handed to every Canny run of the
threshold search (``cv2.Canny(dx, dy, ...)`` gives the same edges as Canny on the image with
aperture 3); edge pixels are listed by ``cv2.findNonZero`` (~0.2 ms for 18000 points, row-major
like ``np.nonzero``, which took ~1 ms).

With the compiled kernels (:mod:`.kernels.canny`), :class:`CannyMaxima` suppresses the
non-maxima of an image once, and each threshold then costs one hysteresis pass that lists the
edge pixels itself: the same points as ``cv2.Canny`` and ``cv2.findNonZero``, pixel for pixel.
On a rendered 640x480 textured plane, 18000 points wanted (min of 40 runs, two OpenCV threads):
the suppression takes ~0.27 ms and each threshold ~0.28 ms; :func:`canny_points` ~0.6 ms
(``cv2``: ~1.5 ms) and :func:`auto_canny` with three thresholds ~1.1 ms (``cv2``: ~3.7 ms).
With one OpenCV thread, OpenCV hands Canny to Intel IPP when it has it, whose edges differ
from OpenCV's own at thresholds within float32 rounding of a gradient magnitude; the kernels,
which follow OpenCV's own, then leave Canny to OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import threading
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from . import kernels
from .kernels.canny import hysteresis, padded_stride, suppress
from .workspace import Workspace

__all__ = ['CannyMaxima', 'EdgePoints', 'Gradients', 'auto_canny', 'canny_points', 'gradients',
           'smooth']

_MAX_THRESHOLD = 1000.0
_MIN_THRESHOLD = 1.0
_INT32_MIN = -2147483648

#: Sobel derivatives (dx, dy) of a smoothed image, int16, aperture 3.
Gradients = tuple[NDArray[np.int16], NDArray[np.int16]]


@dataclass(frozen=True)
class EdgePoints:
    """Canny edge pixels of one image.

    Attributes
    ----------
    xy : ndarray of int32, shape (N, 2)
        x, y of each edge pixel, in row-major order.
    high_threshold : float
        The Canny high threshold used.

    """

    xy: NDArray[np.int32]
    high_threshold: float


def smooth(mean_u8: NDArray[np.uint8], *, kernel_px: int, sigma_px: float) -> NDArray[np.uint8]:
    """Gaussian-smooth the mean image before Canny."""
    if kernel_px <= 1:
        return mean_u8
    return np.asarray(cv2.GaussianBlur(mean_u8, (kernel_px, kernel_px), sigma_px), np.uint8)


def gradients(smoothed: NDArray[np.uint8]) -> Gradients:
    """Sobel derivatives of a smoothed image, as Canny computes them (aperture 3)."""
    # Canny's own Sobel replicates the border.
    dx = cv2.Sobel(smoothed, cv2.CV_16S, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    dy = cv2.Sobel(smoothed, cv2.CV_16S, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    return np.asarray(dx, np.int16), np.asarray(dy, np.int16)


def _canny(smoothed: NDArray[np.uint8], high: float, low_ratio: float,
           derivatives: Gradients | None = None) -> NDArray[np.uint8]:
    if derivatives is None:
        edges = cv2.Canny(smoothed, high * low_ratio, high, apertureSize=3, L2gradient=True)
    else:
        edges = cv2.Canny(derivatives[0], derivatives[1], high * low_ratio, high,
                          L2gradient=True)
    return np.asarray(edges, np.uint8)


def _edge_xy(edges: NDArray[np.uint8]) -> NDArray[np.int32]:
    found = cv2.findNonZero(edges)
    if found is None:
        return np.zeros((0, 2), np.int32)
    return np.asarray(found, np.int32).reshape(-1, 2)


def _integer_threshold(threshold: float) -> int | None:
    """OpenCV's integer bound on the squared magnitude for an L2 Canny threshold.

    ``cvFloor(t * t)`` after clipping ``t`` to 32767 (NaN counts as 32767 there too), ``t``
    itself when not positive; None when that is no int32.
    """
    clipped = min(32767.0, threshold)  # as std::min(32767.0, t): NaN gives 32767
    if clipped > 0:
        clipped *= clipped
    if not math.isfinite(clipped) or math.floor(clipped) < _INT32_MIN:
        return None
    return math.floor(clipped)


def _opencv_uses_ipp(shape: tuple[int, ...]) -> bool:
    """Tell whether ``cv2.Canny(dx, dy, ...)`` of this size runs Intel IPP's Canny here.

    OpenCV hands it to IPP (when built with it, and not turned off) only with one OpenCV thread
    and for images larger than 3x3. IPP takes the thresholds as float32 and (as measured)
    compares squared magnitudes with their float32 squares, not with OpenCV's integer
    thresholds: where a threshold lies within float32 rounding of a magnitude, the edges differ.
    """
    ipp = getattr(cv2, 'ipp', None)
    return (ipp is not None and bool(ipp.useIPP()) and cv2.getNumThreads() <= 1
            and len(shape) >= 2 and shape[0] > 3 and shape[1] > 3)


def _use_kernels(shape: tuple[int, ...]) -> bool:
    """Tell whether Canny of an image of this size runs on the compiled kernels."""
    return kernels.enabled() and not _opencv_uses_ipp(shape)


_THREAD_SCRATCH = threading.local()


def _scratch(name: str, shape: tuple[int, ...], dtype: type, *,
             zero: bool = False) -> NDArray[Any]:
    """Return the calling thread's scratch array ``name`` (made on first use, then reused)."""
    workspace = getattr(_THREAD_SCRATCH, 'workspace', None)
    if workspace is None:
        workspace = _THREAD_SCRATCH.workspace = Workspace(max_arrays=8)
    return workspace.array(f'canny.{name}', shape, dtype, zero=zero)


class CannyMaxima:
    """One image's Canny non-maximum suppression, and its edges at any pair of thresholds.

    :meth:`edges` gives the pixels of ``cv2.Canny(dx, dy, low, high, L2gradient=True)`` in
    row-major order (as ``cv2.findNonZero``). The suppression runs once, here; each call then
    runs only the hysteresis (:mod:`.kernels.canny`). It calls ``cv2.Canny`` instead without
    the compiled kernels, for thresholds out of int32 range, and when OpenCV would hand Canny
    to Intel IPP (one OpenCV thread), whose edges differ at some thresholds. The instance is
    not meant for two threads at once: the hysteresis marks its arrays for the time of a call.
    """

    def __init__(self, derivatives: Gradients) -> None:
        dx, dy = derivatives
        self._derivatives = derivatives
        self._compiled = (kernels.enabled() and dx.ndim == 2 and dx.shape == dy.shape
                          and dx.dtype == np.int16 and dy.dtype == np.int16)
        if not self._compiled:
            return
        height, width = dx.shape
        self._stride = padded_stride(width)
        # Scratch reused by the thread from image to image (faulting in ~4 MB of fresh pages
        # for every image cost more than the suppression itself); the hysteresis leaves the
        # visited bitmap cleared as it found it.
        self._marks = _scratch('marks', ((height + 2) * self._stride,), np.int32)
        suppress(np.ascontiguousarray(dx), np.ascontiguousarray(dy), self._stride, self._marks)
        self._queue = _scratch('queue', (height * width + 1,), np.uint64)
        self._visited = _scratch('visited', (self._marks.size // 64,), np.uint64, zero=True)

    def edges(self, low_threshold: float, high_threshold: float) -> NDArray[np.int32]:
        """X, y (int32, shape (N, 2)) of the Canny edge pixels, row-major."""
        dx, dy = self._derivatives
        if low_threshold > high_threshold:
            low_threshold, high_threshold = high_threshold, low_threshold
        low = _integer_threshold(low_threshold)
        high = _integer_threshold(high_threshold)
        if not self._compiled or low is None or high is None or _opencv_uses_ipp(dx.shape):
            return _edge_xy(np.asarray(cv2.Canny(dx, dy, low_threshold, high_threshold,
                                                 L2gradient=True), np.uint8))
        height, width = dx.shape
        return hysteresis(self._marks, self._stride, height, width, low, high, self._queue,
                          self._visited)


def canny_points(smoothed: NDArray[np.uint8], *, high_threshold: float, low_ratio: float,
                 derivatives: Gradients | None = None) -> EdgePoints:
    """Canny edge pixels of a smoothed image at a fixed high threshold.

    ``derivatives`` are the image's :func:`gradients`, when already computed.
    """
    if _use_kernels(smoothed.shape):
        maxima = CannyMaxima(gradients(smoothed) if derivatives is None else derivatives)
        return EdgePoints(xy=maxima.edges(high_threshold * low_ratio, high_threshold),
                          high_threshold=float(high_threshold))
    edges = _canny(smoothed, high_threshold, low_ratio, derivatives)
    return EdgePoints(xy=_edge_xy(edges), high_threshold=float(high_threshold))


def auto_canny(smoothed: NDArray[np.uint8], *, target_count: int, low_ratio: float,
               start_threshold: float | None = None, tolerance: float = 0.05,
               max_iterations: int = 8, derivatives: Gradients | None = None) -> EdgePoints:
    """Canny edge pixels with the high threshold chosen to give about ``target_count`` points.

    The count falls as the threshold rises. The search keeps a bracket (a threshold giving too
    many points and one giving too few), steps by a power law in the count until it has one, and
    then interpolates log(count) linearly in the threshold inside it.

    Parameters
    ----------
    smoothed : ndarray of uint8, shape (H, W)
        The smoothed mean image.
    target_count : int
        Points wanted.
    low_ratio : float
        Low/high threshold ratio.
    start_threshold : float, optional
        First threshold tried (the previous frame's); a guess from the gradient when None.
    tolerance : float
        Relative count error accepted.
    max_iterations : int
        Canny runs at most; the result closest to the target is returned.
    derivatives : Gradients, optional
        The image's :func:`gradients`, when already computed.

    """
    if derivatives is None:
        derivatives = gradients(smoothed)
    if start_threshold is None or not math.isfinite(start_threshold):
        magnitude = cv2.magnitude(derivatives[0].astype(np.float32),
                                  derivatives[1].astype(np.float32))
        # Edge pixels after non-maximum suppression are roughly the strongest third of the pixels
        # above the threshold: start at the magnitude quantile that leaves 3x the target.
        share = min(0.99, 3.0 * target_count / magnitude.size)
        start_threshold = float(np.quantile(magnitude[::2, ::2], 1.0 - share))
    threshold = float(np.clip(start_threshold, _MIN_THRESHOLD, _MAX_THRESHOLD))
    maxima = CannyMaxima(derivatives) if _use_kernels(derivatives[0].shape) else None
    # Each try's edges: a mask from cv2.Canny, or the points from the compiled kernels.
    tried: list[tuple[float, NDArray[np.uint8] | NDArray[np.int32], int]] = []
    too_many: tuple[float, int] | None = None  # (threshold, count) with count > target
    too_few: tuple[float, int] | None = None
    for _ in range(max_iterations):
        if maxima is not None:
            found: NDArray[np.uint8] | NDArray[np.int32] = maxima.edges(threshold * low_ratio,
                                                                         threshold)
            count = int(found.shape[0])
        else:
            found = _canny(smoothed, threshold, low_ratio, derivatives)
            count = int(cv2.countNonZero(found))
        tried.append((threshold, found, count))
        if abs(count - target_count) <= tolerance * target_count:
            break
        if count > target_count:
            too_many = (threshold, count) if too_many is None or threshold > too_many[0] \
                else too_many
        else:
            too_few = (threshold, count) if too_few is None or threshold < too_few[0] \
                else too_few
        if too_many is not None and too_few is not None:
            (t0, n0), (t1, n1) = too_many, too_few
            if t1 - t0 < 0.5:
                break
            log_n0, log_n1 = math.log(n0), math.log(max(n1, 1))
            share = (log_n0 - math.log(target_count)) / max(log_n0 - log_n1, 1e-9)
            share = min(max(share, 0.1), 0.9)  # stay strictly inside the bracket
            new_threshold = t0 + share * (t1 - t0)
        else:
            # Outside a bracket: count ~ threshold^-2, at most a factor 3 per step.
            factor = math.sqrt(max(count, 1) / target_count)
            new_threshold = threshold * min(max(factor, 1.0 / 3.0), 3.0)
        new_threshold = float(np.clip(new_threshold, _MIN_THRESHOLD, _MAX_THRESHOLD))
        if abs(new_threshold - threshold) < 1e-3:
            break
        threshold = new_threshold
    best_threshold, best_edges, _ = min(tried, key=lambda t: abs(t[2] - target_count))
    if maxima is None:
        xy = _edge_xy(np.asarray(best_edges, np.uint8))
    else:
        xy = np.asarray(best_edges, np.int32)
    return EdgePoints(xy=xy, high_threshold=best_threshold)
