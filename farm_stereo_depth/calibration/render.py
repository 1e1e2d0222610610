"""Views of planar targets rendered from a known, distorted stereo pair: test ground truth.

Each raw pixel is traced back to its ray with the exact inverse of OpenCV's lens model (the
``plumb_bob`` distortion iterated to convergence), the ray is cut with the target's plane, and the
plane's texture is sampled there; several rays per pixel average into an anti-aliased image. The
corners of a chessboard project through ``cv2.projectPoints`` to where the image shows them, so a
calibration of the rendered views can be checked against the pair that rendered them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from farm_stereo_depth.rectify.maps import undistort_points

from .board import Chessboard
from .errors import RigCalibrationError

__all__ = [
    'BoardPose',
    'PinholeCamera',
    'PlaneRenderer',
    'StereoRigTruth',
    'Texture',
    'chessboard_texture',
    'default_rig',
    'image_texture',
    'random_board_poses',
    'render_stereo_views',
    'true_corners',
]

#: A texture maps plane coordinates ``(u_m, v_m)`` (arrays of one shape) to grey levels 0..255,
#: NaN where the plane shows nothing (the background is seen there).
Texture = Callable[[npt.NDArray[np.float32], npt.NDArray[np.float32]], npt.NDArray[np.float32]]

_WHITE = 215.0
_BLACK = 35.0


def _rotation(rx_rad: float, ry_rad: float, rz_rad: float) -> npt.NDArray[np.float64]:
    matrix, _ = cv2.Rodrigues(np.array([rx_rad, ry_rad, rz_rad], dtype=np.float64))
    return np.asarray(matrix, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """A raw camera: K, ``plumb_bob`` distortion ``(k1, k2, p1, p2, k3)`` and image size."""

    camera_matrix: npt.NDArray[np.float64]
    distortion: npt.NDArray[np.float64]
    width_px: int
    height_px: int

    def project(self, points_m: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Project ``(N, 3)`` points of the camera frame to raw pixel coordinates ``(N, 2)``."""
        pixels, _ = cv2.projectPoints(np.asarray(points_m, dtype=np.float64).reshape(-1, 1, 3),
                                      np.zeros(3), np.zeros(3), self.camera_matrix,
                                      self.distortion)
        return np.asarray(pixels, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class StereoRigTruth:
    """A stereo pair: ``X_right = rotation @ X_left + translation_m`` (OpenCV's R, T)."""

    left: PinholeCamera
    right: PinholeCamera
    rotation: npt.NDArray[np.float64]
    translation_m: npt.NDArray[np.float64]

    @property
    def baseline_m(self) -> float:
        """Distance between the optical centres."""
        return float(np.linalg.norm(self.translation_m))

    def to_right(self, points_left_m: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Move ``(N, 3)`` points from the left camera frame to the right one."""
        return np.asarray(points_left_m) @ self.rotation.T + self.translation_m


@dataclass(frozen=True, eq=False)
class BoardPose:
    """Pose of a target plane in the left camera frame: ``X_left = rotation @ X_board + t``."""

    rotation: npt.NDArray[np.float64]
    translation_m: npt.NDArray[np.float64]

    def in_right(self, rig: StereoRigTruth) -> BoardPose:
        """Return the same pose seen from the right camera of ``rig``."""
        return BoardPose(rig.rotation @ self.rotation,
                         rig.rotation @ self.translation_m + rig.translation_m)

    def board_to_camera(self, points_m: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Move ``(N, 3)`` board points into the camera frame."""
        return np.asarray(points_m, dtype=np.float64) @ self.rotation.T + self.translation_m


def default_rig(*, width_px: int = 640, height_px: int = 480) -> StereoRigTruth:
    """Return a rig like the tractor's: 640x480, f about 700 px, 0.12 m baseline, barrel lens.

    The right camera differs a little in focal length, principal point and distortion, and is
    turned by a fraction of a degree about each axis, so that rectification has work to do.
    """
    sx, sy = width_px / 640.0, height_px / 480.0
    left = PinholeCamera(
        camera_matrix=np.array([[700.0 * sx, 0.0, 322.5 * sx], [0.0, 702.0 * sy, 236.0 * sy],
                                [0.0, 0.0, 1.0]]),
        distortion=np.array([-0.28, 0.09, 0.0008, -0.0006, 0.0]),
        width_px=width_px, height_px=height_px)
    right = PinholeCamera(
        camera_matrix=np.array([[706.0 * sx, 0.0, 317.0 * sx], [0.0, 707.5 * sy, 243.5 * sy],
                                [0.0, 0.0, 1.0]]),
        distortion=np.array([-0.26, 0.08, -0.0005, 0.0004, 0.0]),
        width_px=width_px, height_px=height_px)
    rotation = _rotation(np.radians(0.6), np.radians(-0.9), np.radians(0.4))
    translation_m = np.array([-0.1195, 0.0012, -0.0009])
    return StereoRigTruth(left=left, right=right, rotation=rotation,
                          translation_m=translation_m)


def chessboard_texture(board: Chessboard, *, margin_squares: float = 0.8) -> Texture:
    """Texture of ``board``: black and white squares, a white margin, NaN beyond it.

    The first inner corner is at the plane's origin, x along the rows and y down the columns,
    matching :meth:`Chessboard.object_points`.
    """
    s = board.square_m
    u_low, u_high = -(1.0 + margin_squares) * s, (board.cols + margin_squares) * s
    v_low, v_high = -(1.0 + margin_squares) * s, (board.rows + margin_squares) * s

    def texture(u_m: npt.NDArray[np.float32],
                v_m: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        a = np.floor(u_m / s).astype(np.int64)
        b = np.floor(v_m / s).astype(np.int64)
        inside_squares = (a >= -1) & (a < board.cols) & (b >= -1) & (b < board.rows)
        black = inside_squares & ((a + b) % 2 == 0)
        value = np.where(black, np.float32(_BLACK), np.float32(_WHITE))
        on_board = (u_m >= u_low) & (u_m < u_high) & (v_m >= v_low) & (v_m < v_high)
        return np.where(on_board, value, np.float32(np.nan))

    return texture


def image_texture(image: npt.NDArray[np.uint8], *, metres_per_texel: float,
                  origin_m: tuple[float, float] = (0.0, 0.0)) -> Texture:
    """Texture that lays a grey image on the plane, ``metres_per_texel`` apart, NaN outside it.

    ``origin_m`` is where the image's first texel lies on the plane.
    """
    if image.ndim != 2 or image.dtype != np.uint8:
        msg = f'texture image must be HxW uint8, got shape {image.shape} and dtype {image.dtype}'
        raise RigCalibrationError(msg)
    if not metres_per_texel > 0.0:
        msg = f'metres_per_texel must be positive, got {metres_per_texel}'
        raise RigCalibrationError(msg)
    source = image.astype(np.float32)

    def texture(u_m: npt.NDArray[np.float32],
                v_m: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        map_x = ((u_m - origin_m[0]) / metres_per_texel).astype(np.float32)
        map_y = ((v_m - origin_m[1]) / metres_per_texel).astype(np.float32)
        flat_x = map_x.reshape(-1, 1)
        flat_y = map_y.reshape(-1, 1)
        values = np.empty(flat_x.shape, dtype=np.float32)
        # cv2.remap takes maps of fewer than 32767 rows: sample in chunks.
        chunk = 32000
        for start in range(0, flat_x.shape[0], chunk):
            values[start:start + chunk] = cv2.remap(
                source, flat_x[start:start + chunk], flat_y[start:start + chunk],
                cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
        return values.reshape(u_m.shape)

    return texture


class PlaneRenderer:
    """Render textured planes as one raw camera sees them.

    The rays of the camera's pixels (``supersample`` x ``supersample`` per pixel) are computed
    once, when the renderer is made.

    Parameters
    ----------
    camera : PinholeCamera
        The raw camera.
    supersample : int
        Rays per pixel along each axis (anti-aliasing).

    """

    def __init__(self, camera: PinholeCamera, *, supersample: int = 3) -> None:
        if supersample < 1:
            msg = f'supersample must be at least 1, got {supersample}'
            raise RigCalibrationError(msg)
        self.camera = camera
        self._supersample = supersample
        offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
        ys, xs = np.mgrid[0:camera.height_px, 0:camera.width_px].astype(np.float64)
        sub_y = ys[:, :, None, None] + offsets[None, None, :, None]
        sub_x = xs[:, :, None, None] + offsets[None, None, None, :]
        sub_y, sub_x = np.broadcast_arrays(sub_y, sub_x)
        pixels = np.stack([sub_x.ravel(), sub_y.ravel()], axis=1)
        rays = undistort_points(pixels, camera.camera_matrix, camera.distortion)
        shape = (camera.height_px, camera.width_px, supersample * supersample)
        # float32 is ample here (1e-4 px) and halves the work of every render.
        self._ray_x = rays[:, 0, 0].reshape(shape).astype(np.float32)
        self._ray_y = rays[:, 0, 1].reshape(shape).astype(np.float32)
        self._background = np.float32(25.0) * np.sin(9.0 * self._ray_x) * np.cos(7.0 * self._ray_y)

    def render(self, texture: Texture, pose: BoardPose, *,
               background: float = 110.0) -> npt.NDArray[np.float64]:
        """Render the plane ``z = 0`` of ``pose`` with ``texture``.

        Returns
        -------
        ndarray, shape (H, W), float64
            Grey levels 0..255; rays that miss the textured plane see a smooth background
            pattern around ``background``.

        """
        normal = pose.rotation[:, 2].astype(np.float32)
        t = pose.translation_m.astype(np.float32)
        denom = normal[0] * self._ray_x + normal[1] * self._ray_y + normal[2]
        with np.errstate(divide='ignore', invalid='ignore'):
            depth = np.float32(normal @ t) / denom
        # Point on the plane minus its origin, in board coordinates (rotation transposed).
        px = depth * self._ray_x - t[0]
        py = depth * self._ray_y - t[1]
        pz = depth - t[2]
        r = pose.rotation.astype(np.float32)
        u_m = r[0, 0] * px + r[1, 0] * py + r[2, 0] * pz
        v_m = r[0, 1] * px + r[1, 1] * py + r[2, 1] * pz
        valid = np.isfinite(depth) & (depth > 0.0)
        if np.all(valid):
            values = texture(u_m, v_m)
        else:
            values = np.full(depth.shape, np.nan, dtype=np.float32)
            values[valid] = texture(u_m[valid], v_m[valid])
        missed = np.isnan(values)
        values[missed] = np.float32(background) + self._background[missed]
        return np.asarray(values.mean(axis=2), dtype=np.float64)


def true_corners(rig: StereoRigTruth, board: Chessboard,
                 pose: BoardPose) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Raw pixel coordinates ``(N, 2)`` of the board's inner corners in the left and right view."""
    points_left = pose.board_to_camera(board.object_points().astype(np.float64))
    return rig.left.project(points_left), rig.right.project(rig.to_right(points_left))


def _outline_m(board: Chessboard, margin_squares: float) -> npt.NDArray[np.float64]:
    s = board.square_m
    low_u, high_u = -(1.0 + margin_squares) * s, (board.cols + margin_squares) * s
    low_v, high_v = -(1.0 + margin_squares) * s, (board.rows + margin_squares) * s
    us = np.linspace(low_u, high_u, 9)
    vs = np.linspace(low_v, high_v, 9)
    edge = [(u, low_v) for u in us] + [(u, high_v) for u in us]
    edge += [(low_u, v) for v in vs] + [(high_u, v) for v in vs]
    return np.array([(u, v, 0.0) for u, v in edge])


def _fits(camera: PinholeCamera, points_m: npt.NDArray[np.float64], border_px: float) -> bool:
    if np.any(points_m[:, 2] <= 0.05):
        return False
    pixels = camera.project(points_m)
    return bool(np.all((pixels[:, 0] >= border_px) & (pixels[:, 0] < camera.width_px - border_px)
                       & (pixels[:, 1] >= border_px)
                       & (pixels[:, 1] < camera.height_px - border_px)))


def random_board_poses(rig: StereoRigTruth, board: Chessboard, count: int, *, seed: int = 0,
                       distance_m: tuple[float, float] = (0.45, 0.9),
                       max_tilt_deg: float = 35.0, border_px: float = 6.0) -> list[BoardPose]:
    """Draw ``count`` board poses, varied in distance, tilt and place, seen whole by both cameras.

    Poses are spread over the image so that the corners of the field of view, where the lens
    distortion is strongest, are covered.

    Raises
    ------
    RigCalibrationError
        If no pose fitting both views is found for one of the draws (board too large for the
        distance range).

    """
    rng = np.random.default_rng(seed)
    centre_board = np.array([(board.cols - 1) * board.square_m / 2.0,
                             (board.rows - 1) * board.square_m / 2.0, 0.0])
    outline = _outline_m(board, 0.8)
    k = rig.left.camera_matrix
    poses: list[BoardPose] = []
    for _ in range(count):
        for _attempt in range(400):
            tilt = np.radians(max_tilt_deg)
            rotation = _rotation(rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt),
                                 rng.uniform(-0.3, 0.3))
            z = rng.uniform(*distance_m)
            target_px = np.array([rng.uniform(0.0, rig.left.width_px),
                                  rng.uniform(0.0, rig.left.height_px)])
            centre = np.array([(target_px[0] - k[0, 2]) / k[0, 0] * z,
                               (target_px[1] - k[1, 2]) / k[1, 1] * z, z])
            pose = BoardPose(rotation, centre - rotation @ centre_board)
            points_left = pose.board_to_camera(outline)
            if (_fits(rig.left, points_left, border_px)
                    and _fits(rig.right, rig.to_right(points_left), border_px)):
                poses.append(pose)
                break
        else:
            msg = (f'no pose of the {board} fits both views between {distance_m[0]} and '
                   f'{distance_m[1]} m')
            raise RigCalibrationError(msg)
    return poses


def render_stereo_views(rig: StereoRigTruth, board: Chessboard, poses: Sequence[BoardPose], *,
                        supersample: int = 3, noise_std: float = 1.0, seed: int = 0,
                        ) -> list[tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]]:
    """Render the board at each pose as the left and the right camera of ``rig`` see it.

    Returns
    -------
    list of (left, right)
        uint8 grey images of the raw (distorted) cameras, with Gaussian noise of ``noise_std``
        grey levels.

    """
    rng = np.random.default_rng(seed)
    texture = chessboard_texture(board)
    left = PlaneRenderer(rig.left, supersample=supersample)
    right = PlaneRenderer(rig.right, supersample=supersample)
    views = []
    for pose in poses:
        pair = []
        for renderer, camera_pose in ((left, pose), (right, pose.in_right(rig))):
            image = renderer.render(texture, camera_pose)
            image = image + rng.normal(0.0, noise_std, image.shape)
            pair.append(np.clip(np.rint(image), 0, 255).astype(np.uint8))
        views.append((pair[0], pair[1]))
    return views
