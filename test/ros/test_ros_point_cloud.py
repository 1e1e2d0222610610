"""PointCloud2 of the matches: the byte layout sensor_msgs_py would write, and reading back."""

import struct
from types import SimpleNamespace

import numpy as np
import pytest
from sensor_msgs.msg import PointField

from farm_stereo_depth.ros.errors import PointCloudError
from farm_stereo_depth.ros.point_cloud import (
    matches_to_cloud,
    pack_rgb,
    read_cloud,
    unpack_rgb,
)

HEADER = SimpleNamespace(stamp=SimpleNamespace(sec=5, nanosec=6), frame_id='left_optical')


def _expected_bytes(points, rgb, confidence):
    """Pack by hand what sensor_msgs_py.point_cloud2.create_cloud gives for these fields.

    create_cloud packs each point with the fields' dtype (five little-endian float32 at offsets
    0, 4, 8, 12, 16); rgb is the uint32 0x00RRGGBB reinterpreted as float32, as PCL packs it.
    """
    out = b''
    for (x, y, z), (r, g, b), c in zip(points, rgb, confidence, strict=True):
        packed = struct.unpack('<f', struct.pack('<I', (int(r) << 16) | (int(g) << 8) | int(b)))[0]
        out += struct.pack('<fffff', x, y, z, packed, c)
    return out


def test_layout_matches_sensor_msgs_py():
    points = np.array([[0.5, -0.25, 2.0], [1.0, 2.0, 3.5], [-1.5, 0.0, 10.0]], np.float32)
    rgb = np.array([[255, 0, 0], [1, 2, 3], [0, 128, 255]], np.uint8)
    confidence = np.array([1.0, 0.5, 0.0], np.float32)
    msg = matches_to_cloud(points, rgb, confidence, HEADER)
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ('x', 0, PointField.FLOAT32, 1), ('y', 4, PointField.FLOAT32, 1),
        ('z', 8, PointField.FLOAT32, 1), ('rgb', 12, PointField.FLOAT32, 1),
        ('confidence', 16, PointField.FLOAT32, 1)]
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 3, 20, 60)
    assert msg.is_bigendian is False and msg.is_dense is True
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == \
        (5, 6, 'left_optical')
    assert bytes(msg.data) == _expected_bytes(points, rgb, confidence)


def test_round_trip():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(50, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (50, 3), dtype=np.uint8)
    confidence = rng.random(50).astype(np.float32)
    cloud = read_cloud(matches_to_cloud(points, rgb, confidence, HEADER))
    assert cloud.dtype.names == ('x', 'y', 'z', 'rgb', 'confidence')
    np.testing.assert_array_equal(np.stack([cloud['x'], cloud['y'], cloud['z']], 1), points)
    np.testing.assert_array_equal(unpack_rgb(cloud['rgb']), rgb)
    np.testing.assert_array_equal(cloud['confidence'], confidence)


def test_packing_known_values():
    packed = pack_rgb(np.array([[0x12, 0x34, 0x56]], np.uint8))
    assert packed.view(np.uint32)[0] == 0x00123456
    np.testing.assert_array_equal(unpack_rgb(packed), [[0x12, 0x34, 0x56]])


def test_empty_cloud():
    msg = matches_to_cloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8),
                           np.zeros(0, np.float32), HEADER)
    assert (msg.width, msg.row_step, len(msg.data)) == (0, 0, 0)
    assert read_cloud(msg).shape == (0,)


def test_read_a_foreign_layout():
    """A big-endian organized cloud with padding and a uint8 field reads by its own fields."""
    fields = [SimpleNamespace(name='z', offset=4, datatype=PointField.FLOAT32, count=1),
              SimpleNamespace(name='ring', offset=0, datatype=PointField.UINT16, count=1)]
    rows = []
    for row in range(2):
        data = b''
        for col in range(3):
            data += struct.pack('>Hxx', 10 * row + col) + struct.pack('>f', row + col / 4)
            data += b'\x00' * 4  # point padding: point_step 12
        rows.append(data + b'\xee' * 5)  # row padding
    msg = SimpleNamespace(fields=fields, is_bigendian=True, point_step=12, height=2, width=3,
                          row_step=41, data=b''.join(rows))
    cloud = read_cloud(msg)
    np.testing.assert_array_equal(cloud['ring'], [0, 1, 2, 10, 11, 12])
    np.testing.assert_allclose(cloud['z'], [0, 0.25, 0.5, 1, 1.25, 1.5])


@pytest.mark.parametrize(('points', 'rgb', 'confidence', 'match'), [
    (np.zeros((3, 2)), np.zeros((3, 3), np.uint8), np.zeros(3), 'points_m must be'),
    (np.zeros((3, 3)), np.zeros((2, 3), np.uint8), np.zeros(3), 'rgb must be'),
    (np.zeros((3, 3)), np.zeros((3, 3), np.uint8), np.zeros(4), 'confidence must be'),
    (np.zeros((3, 3)), np.zeros((3, 3), np.int32), np.zeros(3), 'uint8'),
])
def test_shape_mismatch_is_refused(points, rgb, confidence, match):
    with pytest.raises(PointCloudError, match=match):
        matches_to_cloud(points, rgb, confidence, HEADER)


def test_short_data_is_refused():
    msg = matches_to_cloud(np.zeros((2, 3), np.float32), np.zeros((2, 3), np.uint8),
                           np.zeros(2, np.float32), HEADER)
    short = SimpleNamespace(fields=msg.fields, is_bigendian=False, point_step=20, height=1,
                            width=2, row_step=40, data=bytes(msg.data)[:30])
    with pytest.raises(PointCloudError, match='cloud data has 30 bytes'):
        read_cloud(short)
