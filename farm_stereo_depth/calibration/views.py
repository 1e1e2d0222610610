"""Calibration view pairs: left and right images from two folders or two video files."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from .errors import RigCalibrationError

__all__ = ['IMAGE_SUFFIXES', 'ViewPair', 'load_view_pairs']

#: File name endings read as images in a folder of views (case-insensitive).
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.pgm', '.ppm')


class ViewPair(NamedTuple):
    """One view of the board by both cameras; images as OpenCV reads them (BGR or grey)."""

    name: str
    left: npt.NDArray[np.uint8]
    right: npt.NDArray[np.uint8]


def _image_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _read_image(path: Path) -> npt.NDArray[np.uint8]:
    image = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        msg = f'cannot read {path} as an image'
        raise RigCalibrationError(msg)
    if image.dtype != np.uint8:
        msg = f'{path} is {image.dtype}; calibration images must be 8-bit'
        raise RigCalibrationError(msg)
    return np.asarray(image)


def _folder_pairs(left: Path, right: Path) -> list[tuple[str, Path, Path]]:
    left_files, right_files = _image_files(left), _image_files(right)
    if not left_files or not right_files:
        empty = left if not left_files else right
        msg = f'no images ({", ".join(IMAGE_SUFFIXES)}) in {empty}'
        raise RigCalibrationError(msg)
    left_names = {p.name: p for p in left_files}
    right_names = {p.name: p for p in right_files}
    if set(left_names) == set(right_names):
        return [(name, left_names[name], right_names[name]) for name in sorted(left_names)]
    if len(left_files) != len(right_files):
        msg = (f'{left} has {len(left_files)} images and {right} has {len(right_files)}, '
               'with different names: cannot tell which images make a pair (use the same '
               'names on both sides, or as many images in sorted order)')
        raise RigCalibrationError(msg)
    return [(f'{lp.name}+{rp.name}', lp, rp)
            for lp, rp in zip(left_files, right_files, strict=True)]


def _video_frames(path: Path, max_frames: int) -> list[npt.NDArray[np.uint8]]:
    capture = cv2.VideoCapture(os.fspath(path))
    try:
        if not capture.isOpened():
            msg = f'cannot open {path} as a video'
            raise RigCalibrationError(msg)
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        keep = (set(np.linspace(0, count - 1, max_frames).round().astype(int).tolist())
                if count > max_frames else None)
        frames = []
        index = 0
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            if keep is None or index in keep:
                frames.append(np.asarray(frame, dtype=np.uint8))
            index += 1
    finally:
        capture.release()
    if not frames:
        msg = f'{path} holds no frames'
        raise RigCalibrationError(msg)
    if len(frames) > max_frames:
        chosen = np.linspace(0, len(frames) - 1, max_frames).round().astype(int)
        frames = [frames[i] for i in chosen]
    return frames


def _video_pairs(left: Path, right: Path, max_frames: int) -> list[ViewPair]:
    capture_left = cv2.VideoCapture(os.fspath(left))
    capture_right = cv2.VideoCapture(os.fspath(right))
    try:
        counts = [int(c.get(cv2.CAP_PROP_FRAME_COUNT)) for c in (capture_left, capture_right)]
    finally:
        capture_left.release()
        capture_right.release()
    if counts[0] > 0 and counts[1] > 0 and counts[0] != counts[1]:
        msg = (f'{left} has {counts[0]} frames and {right} has {counts[1]}: the two videos '
               'must be recorded together, frame for frame')
        raise RigCalibrationError(msg)
    frames_left = _video_frames(left, max_frames)
    frames_right = _video_frames(right, max_frames)
    if len(frames_left) != len(frames_right):
        msg = (f'{left} gave {len(frames_left)} frames and {right} gave {len(frames_right)}: '
               'the two videos must be recorded together, frame for frame')
        raise RigCalibrationError(msg)
    return [ViewPair(f'frame {i}', lf, rf)
            for i, (lf, rf) in enumerate(zip(frames_left, frames_right, strict=True))]


def _check_sizes(pairs: list[ViewPair]) -> None:
    first = pairs[0]
    size = first.left.shape[:2]
    for pair in pairs:
        for side, image in (('left', pair.left), ('right', pair.right)):
            if image.shape[:2] != size:
                msg = (f'views of different sizes: {side} {pair.name} is '
                       f'{image.shape[1]}x{image.shape[0]}, but left {first.name} is '
                       f'{size[1]}x{size[0]}; every view must come from the same camera mode')
                raise RigCalibrationError(msg)


def load_view_pairs(left: str | os.PathLike[str], right: str | os.PathLike[str], *,
                    max_video_frames: int = 40) -> list[ViewPair]:
    """Load the view pairs of a calibration from two folders or two video files.

    Parameters
    ----------
    left, right : path
        Two folders of images (paired by equal file names, or else by sorted order when both
        hold as many), or two video files recorded together (paired frame by frame).
    max_video_frames : int
        Of a video, at most this many frames, evenly spread, are used.

    Returns
    -------
    list of ViewPair
        In name order, all of one size.

    Raises
    ------
    RigCalibrationError
        If a path does not exist, the two are not of one kind, an image cannot be read,
        the images cannot be paired, or the views are not all of one size.

    """
    left_path, right_path = Path(left), Path(right)
    for path in (left_path, right_path):
        if not path.exists():
            msg = f'{path} does not exist; expected a folder of images or a video file'
            raise RigCalibrationError(msg)
    if left_path.is_dir() and right_path.is_dir():
        pairs = [ViewPair(name, _read_image(lp), _read_image(rp))
                 for name, lp, rp in _folder_pairs(left_path, right_path)]
    elif left_path.is_file() and right_path.is_file():
        pairs = _video_pairs(left_path, right_path, max_video_frames)
    else:
        msg = (f'{left_path} and {right_path} must both be folders of images or both be '
               'video files')
        raise RigCalibrationError(msg)
    _check_sizes(pairs)
    return pairs
