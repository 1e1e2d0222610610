"""The PointCloud2 of the kept matches, and reading any PointCloud2 back into numpy.

The layout is the one sensor_msgs_py's ``create_cloud`` produces for these fields, and the one
PCL and RViz read: one unorganized row (``height = 1``), little-endian, each point 20 bytes

=========== ======= ======== =======================================================
field       offset  type     meaning
=========== ======= ======== =======================================================
x, y, z     0, 4, 8 FLOAT32  metres in the left camera's optical frame (REP 103)
rgb         12      FLOAT32  the bits of ``0x00RRGGBB`` (uint32) read as a float32
confidence  16      FLOAT32  0..1, the pipeline's per-match confidence
=========== ======= ======== =======================================================
"""

from __future__ import annotations

import array
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import PointCloudError
from .image_codec import copy_header

__all__ = [
    'CLOUD_DTYPE',
    'POINT_STEP',
    'matches_to_cloud',
    'pack_rgb',
    'read_cloud',
    'unpack_rgb',
]

#: Bytes per point.
POINT_STEP = 20

#: The structured dtype of one point of :func:`matches_to_cloud`.
CLOUD_DTYPE = np.dtype({'names': ['x', 'y', 'z', 'rgb', 'confidence'],
                        'formats': ['<f4'] * 5,
                        'offsets': [0, 4, 8, 12, 16],
                        'itemsize': POINT_STEP})

# PointField datatypes (sensor_msgs/PointField constants) and their numpy types.
_POINTFIELD_TYPES = {1: 'i1', 2: 'u1', 3: 'i2', 4: 'u2', 5: 'i4', 6: 'u4', 7: 'f4', 8: 'f8'}
_FLOAT32 = 7


def pack_rgb(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Pack ``(M, 3)`` uint8 RGB into float32 as PCL does: the bits of ``0x00RRGGBB``."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 2 or rgb.shape[1] != 3 or rgb.dtype != np.uint8:
        msg = f'rgb must be (M, 3) uint8, got {rgb.shape} {rgb.dtype}'
        raise PointCloudError(msg)
    c = rgb.astype(np.uint32)
    packed = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    return packed.astype('<u4').view('<f4')


def unpack_rgb(rgb: NDArray[Any]) -> NDArray[np.uint8]:
    """Unpack float32 packed colours (as read from a cloud) into ``(M, 3)`` uint8 RGB."""
    bits = np.ascontiguousarray(rgb, dtype='<f4').view('<u4')
    return np.stack([(bits >> 16) & 0xFF, (bits >> 8) & 0xFF, bits & 0xFF],
                    axis=-1).astype(np.uint8)


def _fields() -> list[Any]:
    from sensor_msgs.msg import PointField

    offsets = {name: spec[1] for name, spec in (CLOUD_DTYPE.fields or {}).items()}
    return [PointField(name=name, offset=offsets[name], datatype=_FLOAT32, count=1)
            for name in CLOUD_DTYPE.names or ()]


def matches_to_cloud(points_m: NDArray[Any], rgb: NDArray[np.uint8], confidence: NDArray[Any],
                     header: Any) -> Any:
    """Build the PointCloud2 of the kept matches.

    Parameters
    ----------
    points_m : ndarray, shape (M, 3)
        X, Y, Z in metres in the left optical frame.
    rgb : ndarray of uint8, shape (M, 3)
        Colour of each point (from the left image).
    confidence : ndarray, shape (M,)
        0..1.
    header : std_msgs/Header or any object with ``stamp.sec``, ``stamp.nanosec``, ``frame_id``
        Copied into the cloud.

    Returns
    -------
    sensor_msgs.msg.PointCloud2
        ``height = 1``, ``width = M``, ``point_step = 20``, little-endian; ``is_dense`` is true
        when every coordinate is finite (always, for matches).

    Raises
    ------
    PointCloudError
        If the shapes do not agree.

    """
    from sensor_msgs.msg import PointCloud2

    points_m = np.asarray(points_m)
    confidence = np.asarray(confidence)
    if points_m.ndim != 2 or points_m.shape[1] != 3:
        msg = f'points_m must be (M, 3), got {points_m.shape}'
        raise PointCloudError(msg)
    count = points_m.shape[0]
    if confidence.shape != (count,):
        msg = f'confidence must be ({count},) like points_m, got {confidence.shape}'
        raise PointCloudError(msg)
    if np.asarray(rgb).shape != (count, 3):
        msg = f'rgb must be ({count}, 3) like points_m, got {np.asarray(rgb).shape}'
        raise PointCloudError(msg)
    cloud_points = np.empty(count, dtype=CLOUD_DTYPE)
    cloud_points['x'] = points_m[:, 0]
    cloud_points['y'] = points_m[:, 1]
    cloud_points['z'] = points_m[:, 2]
    cloud_points['rgb'] = pack_rgb(rgb)
    cloud_points['confidence'] = confidence
    msg_ = PointCloud2()
    msg_.header = copy_header(header)
    msg_.height = 1
    msg_.width = count
    msg_.fields = _fields()
    msg_.is_bigendian = False
    msg_.point_step = POINT_STEP
    msg_.row_step = POINT_STEP * count
    msg_.is_dense = bool(np.isfinite(points_m).all())
    data = array.array('B')
    data.frombytes(cloud_points.tobytes())
    msg_.data = data
    return msg_


def read_cloud(msg: Any) -> NDArray[Any]:
    """Read a PointCloud2 (any fields and layout) into a structured numpy array.

    Parameters
    ----------
    msg : sensor_msgs/PointCloud2 or any object with its fields
        Fields with ``count > 1`` become sub-arrays; row padding (``row_step > width *
        point_step``) and ``is_bigendian`` are honoured.

    Returns
    -------
    ndarray, shape (height * width,)
        Structured, one named field per PointField, in native byte order.

    Raises
    ------
    PointCloudError
        If a field has an unknown datatype or lies outside the point, or the data is too short.

    """
    order = '>' if bool(msg.is_bigendian) else '<'
    names, formats, offsets = [], [], []
    point_step = int(msg.point_step)
    for field in msg.fields:
        code = _POINTFIELD_TYPES.get(int(field.datatype))
        if code is None:
            msg_ = f'point field {field.name!r} has unknown datatype {field.datatype}'
            raise PointCloudError(msg_)
        count = max(int(field.count), 1)
        fmt = np.dtype(order + code) if count == 1 else np.dtype((order + code, (count,)))
        if int(field.offset) + fmt.itemsize > point_step:
            msg_ = (f'point field {field.name!r} (offset {field.offset}, {fmt.itemsize} bytes) '
                    f'lies outside point_step {point_step}')
            raise PointCloudError(msg_)
        names.append(str(field.name))
        formats.append(fmt)
        offsets.append(int(field.offset))
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': point_step})
    height, width, row_step = int(msg.height), int(msg.width), int(msg.row_step)
    raw = np.frombuffer(msg.data, np.uint8) if not isinstance(msg.data, np.ndarray) \
        else msg.data.reshape(-1).view(np.uint8)
    if width * point_step > row_step or raw.size < row_step * height:
        msg_ = (f'cloud data has {raw.size} bytes, expected row_step * height = '
                f'{row_step} * {height} with row_step >= width * point_step = '
                f'{width * point_step}')
        raise PointCloudError(msg_)
    if height * width == 0:
        return np.zeros(0, dtype=dtype.newbyteorder('='))
    rows = raw[:row_step * height].reshape(height, row_step)[:, :width * point_step]
    points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    native = np.dtype({'names': names,
                       'formats': [f.newbyteorder('=') if f.subdtype is None else
                                   np.dtype((f.subdtype[0].newbyteorder('='), f.subdtype[1]))
                                   for f in formats],
                       'offsets': offsets, 'itemsize': point_step})
    if sys.byteorder == ('big' if order == '>' else 'little'):
        return points.copy()
    return points.astype(native)
