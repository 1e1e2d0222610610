"""Image and CompressedImage conversion: known answers, padding, byte order, refusals."""

from types import SimpleNamespace

import numpy as np
import pytest

from farm_stereo_depth.ros.errors import ImageConversionError, RosLayerError
from farm_stereo_depth.ros.image_codec import (
    array_to_compressed_msg,
    array_to_image_msg,
    compressed_msg_to_array,
    compressed_msg_to_rgb8,
    image_msg_to_array,
    mono16_to_mono8,
    to_rgb8,
)

RNG = np.random.default_rng(3)


def _rgb(height=5, width=7):
    return RNG.integers(0, 256, (height, width, 3), dtype=np.uint8)


def _raw(array, encoding, *, pad=0, bigendian=False):
    """Make a duck-typed Image (as rosbags gives) with ``pad`` bytes of padding per row."""
    height, width = array.shape[:2]
    dtype = array.dtype.newbyteorder('>' if bigendian else '<')
    rows = np.ascontiguousarray(array, dtype=dtype).reshape(height, -1).view(np.uint8)
    padded = np.concatenate([rows, np.full((height, pad), 0xAB, np.uint8)], axis=1)
    return SimpleNamespace(height=height, width=width, encoding=encoding,
                           is_bigendian=int(bigendian), step=padded.shape[1],
                           data=padded.reshape(-1).copy())


@pytest.mark.parametrize(('encoding', 'dtype', 'channels'), [
    ('mono8', np.uint8, 1), ('mono16', np.uint16, 1), ('rgb8', np.uint8, 3),
    ('bgr8', np.uint8, 3), ('rgba8', np.uint8, 4), ('bgra8', np.uint8, 4),
    ('32FC1', np.float32, 1), ('16UC1', np.uint16, 1)])
def test_round_trip_every_encoding(encoding, dtype, channels):
    shape = (6, 9) if channels == 1 else (6, 9, channels)
    if dtype is np.float32:
        array = RNG.random(shape).astype(np.float32)
        array[0, 0] = np.nan
    else:
        array = RNG.integers(0, np.iinfo(dtype).max, shape, dtype=dtype, endpoint=True)
    msg = array_to_image_msg(array, encoding)
    assert msg.encoding == encoding
    assert msg.step == 9 * channels * np.dtype(dtype).itemsize
    assert msg.is_bigendian == 0
    back = image_msg_to_array(msg)
    assert back.dtype == dtype and back.shape == shape
    np.testing.assert_array_equal(back, array)


@pytest.mark.parametrize('pad', [0, 1, 3, 64])
@pytest.mark.parametrize('bigendian', [False, True])
def test_padding_and_byte_order(pad, bigendian):
    mono16 = RNG.integers(0, 65536, (4, 5), dtype=np.uint16)
    np.testing.assert_array_equal(image_msg_to_array(_raw(mono16, 'mono16', pad=pad,
                                                          bigendian=bigendian)), mono16)
    rgb = _rgb()
    np.testing.assert_array_equal(image_msg_to_array(_raw(rgb, 'rgb8', pad=pad)), rgb)


def test_known_pixel_values_of_mono16_big_endian():
    msg = SimpleNamespace(height=1, width=2, encoding='mono16', is_bigendian=1, step=4,
                          data=bytes([0x01, 0x02, 0xFF, 0x00]))
    np.testing.assert_array_equal(image_msg_to_array(msg), [[0x0102, 0xFF00]])


def test_to_rgb8_reorders_and_drops_alpha():
    rgb = _rgb()
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    alpha = np.full(rgb.shape[:2] + (1,), 7, np.uint8)
    np.testing.assert_array_equal(to_rgb8(_raw(rgb, 'rgb8')), rgb)
    np.testing.assert_array_equal(to_rgb8(_raw(bgr, 'bgr8', pad=2)), rgb)
    np.testing.assert_array_equal(to_rgb8(_raw(np.concatenate([rgb, alpha], 2), 'rgba8')), rgb)
    np.testing.assert_array_equal(to_rgb8(_raw(np.concatenate([bgr, alpha], 2), 'bgra8')), rgb)
    mono = rgb[:, :, 0].copy()
    out = to_rgb8(_raw(mono, 'mono8'))
    assert out.shape == rgb.shape
    for c in range(3):
        np.testing.assert_array_equal(out[:, :, c], mono)


def test_mono16_scaling_rule():
    values = np.array([[0, 128, 129, 257, 32896, 65535]], np.uint16)
    np.testing.assert_array_equal(mono16_to_mono8(values), [[0, 0, 1, 1, 128, 255]])
    out = to_rgb8(_raw(values, 'mono16'))
    np.testing.assert_array_equal(out[:, :, 1], [[0, 0, 1, 1, 128, 255]])


@pytest.mark.parametrize('encoding', ['bayer_rggb8', '32FC1', '16UC1', 'yuv422', 'nonsense'])
def test_to_rgb8_refuses_other_encodings(encoding):
    msg = SimpleNamespace(height=2, width=2, encoding=encoding, is_bigendian=0, step=8,
                          data=bytes(16))
    with pytest.raises(ImageConversionError, match='expected one of'):
        to_rgb8(msg)


@pytest.mark.parametrize(('step', 'length', 'match'), [
    (21, 21 * 5 - 1, 'bytes, expected step'),
    (21, 21 * 5 + 1, 'bytes, expected step'),
    (20, 20 * 5, 'shorter than a row'),
])
def test_malformed_messages_are_refused(step, length, match):
    msg = SimpleNamespace(height=5, width=7, encoding='rgb8', is_bigendian=0, step=step,
                          data=bytes(length))
    with pytest.raises(ImageConversionError, match=match):
        image_msg_to_array(msg)


def test_zero_size_is_refused():
    msg = SimpleNamespace(height=0, width=7, encoding='mono8', is_bigendian=0, step=7, data=b'')
    with pytest.raises(RosLayerError, match='positive'):
        image_msg_to_array(msg)


def test_array_to_image_msg_refuses_a_mismatch():
    with pytest.raises(ImageConversionError, match='does not fit encoding rgb8'):
        array_to_image_msg(np.zeros((4, 4), np.uint8), 'rgb8')
    with pytest.raises(ImageConversionError, match='dtype'):
        array_to_image_msg(np.zeros((4, 4), np.float64), '32FC1')


def test_header_is_copied():
    header = SimpleNamespace(stamp=SimpleNamespace(sec=12, nanosec=34), frame_id='cam')
    msg = array_to_image_msg(np.zeros((2, 2), np.float32), '32FC1', header)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == \
        (12, 34, 'cam')


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'mono8', 'mono16'])
def test_compressed_png_round_trip(encoding):
    if encoding in ('rgb8', 'bgr8'):
        array = _rgb(12, 10)
    elif encoding == 'mono8':
        array = _rgb(12, 10)[:, :, 0].copy()
    else:
        array = RNG.integers(0, 65536, (12, 10), dtype=np.uint16)
    msg = array_to_compressed_msg(array, encoding)
    inner = 'bgr8' if encoding in ('rgb8', 'bgr8') else encoding
    assert msg.format == f'{encoding}; png compressed {inner}'
    rgb = compressed_msg_to_rgb8(msg)
    if encoding == 'rgb8':
        np.testing.assert_array_equal(rgb, array)
    elif encoding == 'bgr8':
        np.testing.assert_array_equal(rgb, array[:, :, ::-1])
    elif encoding == 'mono8':
        np.testing.assert_array_equal(rgb[:, :, 2], array)
    else:
        np.testing.assert_array_equal(compressed_msg_to_array(msg), array)
        np.testing.assert_array_equal(rgb[:, :, 0], mono16_to_mono8(array))


def test_compressed_jpeg_is_close():
    smooth = np.tile(np.linspace(0, 255, 64, dtype=np.uint8), (48, 1))
    rgb = np.stack([smooth, smooth[:, ::-1], np.full_like(smooth, 90)], axis=2)
    msg = array_to_compressed_msg(rgb, 'rgb8', codec='jpeg', jpeg_quality=98)
    assert msg.format == 'rgb8; jpeg compressed bgr8'
    out = compressed_msg_to_rgb8(msg)
    assert np.abs(out.astype(int) - rgb.astype(int)).mean() < 2.0


@pytest.mark.parametrize('fmt', ['png', 'jpeg', 'jpg', '', 'bgr8; png compressed bgr8'])
def test_compressed_format_strings(fmt):
    rgb = _rgb(8, 8)
    msg = array_to_compressed_msg(rgb, 'rgb8')
    duck = SimpleNamespace(format=fmt, data=np.frombuffer(msg.data, np.uint8).copy())
    np.testing.assert_array_equal(compressed_msg_to_rgb8(duck), rgb)


def test_compressed_file_holding_rgb_order():
    rgb = _rgb(8, 8)
    msg = array_to_compressed_msg(np.ascontiguousarray(rgb[:, :, ::-1]), 'rgb8')
    duck = SimpleNamespace(format='rgb8; png compressed rgb8', data=bytes(msg.data))
    np.testing.assert_array_equal(compressed_msg_to_rgb8(duck), rgb)


@pytest.mark.parametrize(('fmt', 'data', 'match'), [
    ('32FC1; compressedDepth png', b'\x89PNG', 'compressedDepth'),
    ('tiff', b'II*\x00', 'expected png or jpeg'),
    ('png', b'', 'no data'),
    ('png', b'not a png at all', 'does not decode'),
])
def test_compressed_refusals(fmt, data, match):
    with pytest.raises(ImageConversionError, match=match):
        compressed_msg_to_rgb8(SimpleNamespace(format=fmt, data=data))


def test_rosbags_style_message_with_numpy_data():
    rgb = _rgb()
    msg = array_to_image_msg(rgb, 'rgb8')
    duck = SimpleNamespace(height=msg.height, width=msg.width, encoding=msg.encoding,
                           is_bigendian=msg.is_bigendian, step=msg.step,
                           data=np.frombuffer(msg.data, np.uint8).copy())
    np.testing.assert_array_equal(to_rgb8(duck), rgb)
