"""Make the sample bag ``bags/farm_drive``: a rendered drive along a farm road, with ground truth.

Run ``python -m farm_stereo_depth.bag.make_sample`` (about 2 s of rendering per frame). The bag
is made by the project's renderer (:func:`farm_stereo_depth.synthetic.render_drive`): the tractor
drives 2 m/s for 10 s along a track that is straight in sunshine for 6.5 m, then curves under a
partly cloudy sky, then climbs a ramp under clouds. It holds, per frame, with the same stamp
(log time = stamp):

``/left/image_rect/compressed``, ``/right/image_rect/compressed``
    sensor_msgs/CompressedImage, JPEG (``'rgb8; jpeg compressed bgr8'``), as field bags carry
    rectified images through image_transport.
``/left/camera_info``, ``/right/camera_info``
    sensor_msgs/CameraInfo of the rectified rig (the right P has ``Tx = -fx * B``).
``/left/depth_gt/compressed``
    The ground-truth depth of the left camera: sensor_msgs/CompressedImage, a 16-bit PNG
    (``'16UC1; png compressed mono16'``) in millimetres, 0 where unknown (sky, beyond range),
    rounded to the nearest :data:`GT_STEP_MM` mm and compressed at PNG level 9 so that the whole
    bag stays under 20 MB (at the nearest road point, about 2.2 m, 5 mm is 0.23% of the depth).

Deterministic: the renderer is seeded, stamps start at a fixed epoch
(:data:`SAMPLE_START_NS`), nothing of the wall clock goes into the data, the CDR padding bytes
(which rclpy's serializer leaves unset) are zeroed, and the rosbags writer adds no time of its
own, so the same versions of this package, rosbags and OpenCV (its JPEG and
PNG encoders) make the same bytes. The settings are recorded in the bag's ``custom_data``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import hashlib
from pathlib import Path
import shutil
import sys
import time
from typing import Any

import numpy as np

from .errors import BagError
from .msgtypes import CAMERA_INFO, COMPRESSED_IMAGE, canonical_cdr
from .writer import BagWriter, qos_profile

__all__ = ['GT_STEP_MM', 'SAMPLE_START_NS', 'SampleSpec', 'make_sample', 'main']

#: Stamp of the first frame: 2023-11-14 22:13:20 UTC.
SAMPLE_START_NS = 1_700_000_000_000_000_000
#: Ground-truth depth is rounded to this many millimetres.
GT_STEP_MM = 10
#: Most bytes the sample may take in git.
MAX_SAMPLE_BYTES = 20_000_000
#: Bag directory of the sample, relative to the repository.
SAMPLE_PATH = Path('bags') / 'farm_drive'

TOPIC_LEFT = '/left/image_rect/compressed'
TOPIC_RIGHT = '/right/image_rect/compressed'
TOPIC_LEFT_INFO = '/left/camera_info'
TOPIC_RIGHT_INFO = '/right/camera_info'
TOPIC_DEPTH_GT = '/left/depth_gt/compressed'
LEFT_FRAME = 'left_camera_optical_frame'
RIGHT_FRAME = 'right_camera_optical_frame'


@dataclass(frozen=True)
class SampleSpec:
    """What the sample holds (the defaults make ``bags/farm_drive``)."""

    frames: int = 101
    rate_hz: float = 10.0
    speed_mps: float = 2.0
    roads: tuple[str, ...] = ('straight', 'curve', 'ramp')
    weathers: tuple[str, ...] = ('sunny', 'partly_cloudy', 'cloudy')
    segment_length_m: float = 6.5
    seed: int = 0
    jpeg_quality: int = 90

    def describe(self) -> str:
        """One line with every setting, stored in the bag's custom_data."""
        return (f'frames={self.frames} rate_hz={self.rate_hz:g} speed_mps={self.speed_mps:g} '
                f'roads={",".join(self.roads)} weathers={",".join(self.weathers)} '
                f'segment_length_m={self.segment_length_m:g} '
                f'seed={self.seed} jpeg_quality={self.jpeg_quality} gt_step_mm={GT_STEP_MM}')


def depth_to_mm(depth_m: Any) -> Any:
    """Ground-truth depth in metres (NaN unknown) to uint16 mm rounded to GT_STEP_MM, 0 unknown."""
    depth = np.asarray(depth_m, dtype=np.float64)
    known = np.isfinite(depth) & (depth > 0)
    steps = np.rint(np.where(known, depth, 0.0) * 1000.0 / GT_STEP_MM) * GT_STEP_MM
    mm = np.clip(steps, GT_STEP_MM, 65535 // GT_STEP_MM * GT_STEP_MM)
    return np.where(known, mm, 0).astype(np.uint16)


def _frame_messages(scene: Any, stamp_ns: int, infos: tuple[Any, Any],
                    quality: int) -> dict[str, Any]:
    import cv2
    from sensor_msgs.msg import CompressedImage

    from ..ros.image_codec import array_to_compressed_msg, copy_header

    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    for info in infos:
        info.header.stamp.sec, info.header.stamp.nanosec = sec, nanosec
    left_header, right_header = copy_header(infos[0].header), copy_header(infos[1].header)
    gt = CompressedImage()
    gt.header = copy_header(left_header)
    gt.format = '16UC1; png compressed mono16'
    ok, png = cv2.imencode('.png', depth_to_mm(scene.depth_gt_m),
                           [int(cv2.IMWRITE_PNG_COMPRESSION), 9])
    if not ok:
        raise BagError('OpenCV could not encode the ground-truth depth as PNG')
    gt.data = png.tobytes()
    return {
        TOPIC_LEFT_INFO: infos[0],
        TOPIC_RIGHT_INFO: infos[1],
        TOPIC_LEFT: array_to_compressed_msg(scene.left, 'rgb8', left_header, codec='jpeg',
                                            jpeg_quality=quality),
        TOPIC_RIGHT: array_to_compressed_msg(scene.right, 'rgb8', right_header, codec='jpeg',
                                             jpeg_quality=quality),
        TOPIC_DEPTH_GT: gt,
    }


def make_sample(out: str | Path, spec: SampleSpec | None = None, *,
                log: Any = None) -> Path:
    """Render the drive and write it as a bag at ``out`` (which must not exist).

    The bag is written in a scratch folder next to ``out`` and moved into place when complete,
    so that an interrupted run leaves nothing at ``out``.

    Returns
    -------
    Path
        ``out``.

    """
    from rclpy.serialization import serialize_message

    from ..ros.camera_info import camera_info_from_yaml
    from ..synthetic import render_drive

    spec = spec if spec is not None else SampleSpec()
    out = Path(out)
    if out.exists():
        msg = f'{out}: exists already; remove it to make the sample again'
        raise BagError(msg)
    # Written under its final name in a scratch folder (the storage file is named after the
    # bag directory), then moved into place.
    scratch = out.with_name(f'.{out.name}.partial')
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir(parents=True)
    partial = scratch / out.name
    period_ns = round(1e9 / spec.rate_hz)
    topics = ((TOPIC_LEFT, COMPRESSED_IMAGE), (TOPIC_RIGHT, COMPRESSED_IMAGE),
              (TOPIC_LEFT_INFO, CAMERA_INFO), (TOPIC_RIGHT_INFO, CAMERA_INFO),
              (TOPIC_DEPTH_GT, COMPRESSED_IMAGE))
    qos = [qos_profile(reliable=True, depth=10)]
    started = time.monotonic()
    try:
        with BagWriter(partial) as writer:
            writer.set_custom_data('farm_stereo_depth.sample', spec.describe())
            for topic, msgtype in topics:
                writer.add_topic(topic, msgtype, qos)
            infos: tuple[Any, Any] | None = None
            scenes = render_drive(spec.roads, spec.weathers, n_frames=spec.frames,
                                  rate_hz=spec.rate_hz, speed_mps=spec.speed_mps,
                                  segment_length_m=spec.segment_length_m, seed=spec.seed)
            for index, scene in enumerate(scenes):
                if infos is None:
                    dicts = scene.camera_info_dicts()
                    infos = (camera_info_from_yaml(dicts[0]), camera_info_from_yaml(dicts[1]))
                    infos[0].header.frame_id, infos[1].header.frame_id = LEFT_FRAME, RIGHT_FRAME
                stamp_ns = SAMPLE_START_NS + index * period_ns
                for topic, message in _frame_messages(scene, stamp_ns, infos,
                                                      spec.jpeg_quality).items():
                    msgtype = dict(topics)[topic]
                    writer.write(topic, canonical_cdr(serialize_message(message), msgtype),
                                 stamp_ns)
                if log is not None:
                    log(f'frame {index + 1}/{spec.frames}: {scene.road}, {scene.weather} '
                        f'({time.monotonic() - started:.0f} s)')
        partial.rename(out)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return out


def bag_digest(path: str | Path) -> str:
    """SHA-256 over the files of a bag directory (names and bytes), to compare two makes."""
    digest = hashlib.sha256()
    for file in sorted(Path(path).iterdir()):
        digest.update(file.name.encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()


def main(argv: list[str] | None = None) -> int:
    """Make the sample bag from the command line; return the exit code."""
    parser = argparse.ArgumentParser(
        prog='python -m farm_stereo_depth.bag.make_sample',
        description='Render the sample drive and write it as a bag (bags/farm_drive).')
    parser.add_argument('--out', type=Path, default=SAMPLE_PATH,
                        help=f'bag directory to write (default: {SAMPLE_PATH})')
    parser.add_argument('--frames', type=int, default=SampleSpec.frames,
                        help=f'frames to render (default: {SampleSpec.frames})')
    parser.add_argument('--jpeg-quality', type=int, default=SampleSpec.jpeg_quality,
                        help=f'JPEG quality of the images (default: {SampleSpec.jpeg_quality})')
    parser.add_argument('--force', action='store_true', help='replace an existing bag')
    args = parser.parse_args(argv)
    if not 1 <= args.frames <= 10000 or not 1 <= args.jpeg_quality <= 100:
        print('make_sample: error: --frames must be 1..10000 and --jpeg-quality 1..100',
              file=sys.stderr)
        return 2
    if args.force and args.out.exists():
        shutil.rmtree(args.out)
    spec = SampleSpec(frames=args.frames, jpeg_quality=args.jpeg_quality)
    try:
        path = make_sample(args.out, spec, log=lambda line: print(line, file=sys.stderr))
    except BagError as exc:
        print(f'make_sample: error: {exc}', file=sys.stderr)
        return 1
    size = sum(f.stat().st_size for f in path.iterdir())
    if size > MAX_SAMPLE_BYTES:
        print(f'make_sample: warning: {size / 1e6:.2f} MB is more than the '
              f'{MAX_SAMPLE_BYTES / 1e6:.0f} MB the sample may take in git', file=sys.stderr)
    print(f'wrote {path}: {spec.frames} frames, {size / 1e6:.2f} MB, sha256 {bag_digest(path)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
