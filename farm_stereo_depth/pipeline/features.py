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
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['EdgePoints', 'Gradients', 'auto_canny', 'canny_points', 'gradients', 'smooth']

_MAX_THRESHOLD = 1000.0
_MIN_THRESHOLD = 1.0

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


def canny_points(smoothed: NDArray[np.uint8], *, high_threshold: float, low_ratio: float,
                 derivatives: Gradients | None = None) -> EdgePoints:
    """Canny edge pixels of a smoothed image at a fixed high threshold.

    ``derivatives`` are the image's :func:`gradients`, when already computed.
    """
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
    tried: list[tuple[float, NDArray[np.uint8], int]] = []
    too_many: tuple[float, int] | None = None  # (threshold, count) with count > target
    too_few: tuple[float, int] | None = None
    for _ in range(max_iterations):
        edges = _canny(smoothed, threshold, low_ratio, derivatives)
        count = int(cv2.countNonZero(edges))
        tried.append((threshold, edges, count))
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
    return EdgePoints(xy=_edge_xy(best_edges), high_threshold=best_threshold)
