"""sensor_msgs/Image and CompressedImage to and from numpy arrays, without cv_bridge.

Every reader works duck-typed on any object with the fields of the message (``height``,
``width``, ``encoding``, ``is_bigendian``, ``step``, ``data`` for Image; ``format`` and ``data``
for CompressedImage), so that messages deserialized by the rosbags library convert as rclpy's do.

Encodings
---------
Read and written: ``mono8``, ``mono16``, ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``8UC1``,
``8UC3``, ``16UC1``, ``32FC1``. :func:`to_rgb8`, the conversion the node uses, takes the six
image encodings only (``mono8``, ``mono16``, ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``) and
refuses the others (Bayer, float, ...), since the pipeline needs an intensity image.

16-bit to 8-bit rule
--------------------
A 16-bit value ``v`` becomes ``round(v * 255 / 65535)``: the full 16-bit range maps linearly onto
0..255 (0 -> 0, 65535 -> 255), the same for every frame and for both cameras, so that left and
right stay comparable. This is the scaling cv_bridge applies when it converts mono16 to mono8.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from .errors import ImageConversionError

__all__ = [
    'ENCODINGS',
    'RGB8_ENCODINGS',
    'EncodingInfo',
    'array_to_compressed_msg',
    'array_to_image_msg',
    'compressed_msg_to_array',
    'compressed_msg_to_rgb8',
    'copy_header',
    'image_msg_to_array',
    'mono16_to_mono8',
    'to_rgb8',
]


class EncodingInfo(NamedTuple):
    """Element type and channel count of an image encoding."""

    dtype: np.dtype[Any]
    channels: int


#: Encodings :func:`image_msg_to_array` reads and :func:`array_to_image_msg` writes.
ENCODINGS: dict[str, EncodingInfo] = {
    'mono8': EncodingInfo(np.dtype(np.uint8), 1),
    'mono16': EncodingInfo(np.dtype(np.uint16), 1),
    'rgb8': EncodingInfo(np.dtype(np.uint8), 3),
    'bgr8': EncodingInfo(np.dtype(np.uint8), 3),
    'rgba8': EncodingInfo(np.dtype(np.uint8), 4),
    'bgra8': EncodingInfo(np.dtype(np.uint8), 4),
    '8UC1': EncodingInfo(np.dtype(np.uint8), 1),
    '8UC3': EncodingInfo(np.dtype(np.uint8), 3),
    '16UC1': EncodingInfo(np.dtype(np.uint16), 1),
    '32FC1': EncodingInfo(np.dtype(np.float32), 1),
}

#: Encodings :func:`to_rgb8` turns into an RGB image.
RGB8_ENCODINGS = ('mono8', 'mono16', 'rgb8', 'bgr8', 'rgba8', 'bgra8')

_CODECS = ('png', 'jpeg')


def _message_bytes(data: Any) -> NDArray[np.uint8]:
    """View the ``data`` field of a message (array.array, bytes, ndarray or list) as uint8."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8:
            msg = f'image data array must be of dtype uint8, got {data.dtype}'
            raise ImageConversionError(msg)
        return data.reshape(-1)
    if isinstance(data, (bytes, bytearray, memoryview, array.array)):
        return np.frombuffer(data, np.uint8)
    if isinstance(data, Sequence):
        return np.asarray(data, dtype=np.uint8)
    msg = f'image data must be bytes or a sequence of bytes, got {type(data).__name__}'
    raise ImageConversionError(msg)


def image_msg_to_array(msg: Any) -> NDArray[Any]:
    """Convert a sensor_msgs/Image to a numpy array of its own encoding.

    Parameters
    ----------
    msg : sensor_msgs/Image or any object with its fields
        Row padding (``step > width * bytes per pixel``) and ``is_bigendian`` are honoured.

    Returns
    -------
    ndarray
        ``(H, W)`` for one channel, ``(H, W, C)`` otherwise, of the encoding's dtype in native
        byte order, channels in the encoding's order (``bgr8`` stays BGR). A copy: it does not
        keep the message alive.

    Raises
    ------
    ImageConversionError
        If the encoding is not one of :data:`ENCODINGS`, the size is zero or negative, ``step``
        is shorter than a row, or ``data`` does not hold ``step * height`` bytes.

    """
    encoding = str(msg.encoding)
    info = ENCODINGS.get(encoding)
    if info is None:
        msg_ = (f'unsupported image encoding {encoding!r}; expected one of '
                f'{", ".join(ENCODINGS)}')
        raise ImageConversionError(msg_)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        msg_ = f'image size must be positive, got {width}x{height}'
        raise ImageConversionError(msg_)
    row_bytes = width * info.channels * info.dtype.itemsize
    if step < row_bytes:
        msg_ = (f'image step {step} is shorter than a row of {width} px of {encoding} '
                f'({row_bytes} bytes)')
        raise ImageConversionError(msg_)
    data = _message_bytes(msg.data)
    if data.size != step * height:
        msg_ = (f'image data has {data.size} bytes, expected step * height = {step} * {height} '
                f'= {step * height} for {width}x{height} {encoding}')
        raise ImageConversionError(msg_)
    rows = data.reshape(height, step)[:, :row_bytes]
    dtype = info.dtype
    if info.dtype.itemsize > 1:
        dtype = info.dtype.newbyteorder('>' if bool(msg.is_bigendian) else '<')
    out = np.ascontiguousarray(rows).view(dtype).astype(info.dtype.newbyteorder('='), copy=True)
    if info.channels == 1:
        return out.reshape(height, width)
    return out.reshape(height, width, info.channels)


def mono16_to_mono8(image: NDArray[np.uint16]) -> NDArray[np.uint8]:
    """Scale 16-bit values to 8 bits: ``round(v * 255 / 65535)`` (see the module docstring)."""
    wide = image.astype(np.uint32)
    return ((wide * 255 + 32767) // 65535).astype(np.uint8)


def _array_to_rgb8(image: NDArray[Any], order: str) -> NDArray[np.uint8]:
    """Turn a decoded array (mono, 16-bit mono, 3 or 4 channels in ``order``) into RGB."""
    if image.dtype == np.uint16:
        image = mono16_to_mono8(image)
    if image.dtype != np.uint8:
        msg = f'cannot turn an image of dtype {image.dtype} into rgb8; expected uint8 or uint16'
        raise ImageConversionError(msg)
    if image.ndim == 2:
        return np.ascontiguousarray(np.repeat(image[:, :, None], 3, axis=2))
    channels = image.shape[2]
    if channels not in (3, 4):
        msg = f'cannot turn an image of {channels} channels into rgb8; expected 1, 3 or 4'
        raise ImageConversionError(msg)
    rgb = image[:, :, :3]
    if order.startswith('bgr'):
        rgb = rgb[:, :, ::-1]
    return np.ascontiguousarray(rgb)


def to_rgb8(msg: Any) -> NDArray[np.uint8]:
    """Convert a sensor_msgs/Image to an ``(H, W, 3)`` uint8 RGB array, as the node needs it.

    Mono images are repeated into three channels, ``mono16`` is scaled to 8 bits by the rule of
    the module docstring, alpha is dropped, BGR is reordered.

    Raises
    ------
    ImageConversionError
        If the encoding is not one of :data:`RGB8_ENCODINGS` (Bayer, float, ...) or the message
        is malformed (see :func:`image_msg_to_array`).

    """
    encoding = str(msg.encoding)
    if encoding not in RGB8_ENCODINGS:
        msg_ = (f'image encoding {encoding!r} cannot be used for stereo matching; expected one '
                f'of {", ".join(RGB8_ENCODINGS)}')
        raise ImageConversionError(msg_)
    return _array_to_rgb8(image_msg_to_array(msg), encoding)


def _parse_format(fmt: str) -> tuple[str, str]:
    """Split a CompressedImage format into (codec, encoding inside the file).

    Accepts image_transport's forms: ``'png'``, ``'jpeg'``, ``'rgb8; jpeg compressed bgr8'``,
    ``'mono16; png compressed mono16'``; the empty string leaves both to the data.
    """
    text = fmt.strip().lower()
    if 'compresseddepth' in text:
        msg = (f'compressed format {fmt!r} is a compressedDepth stream; expected an '
               f'image_transport "compressed" png or jpeg image')
        raise ImageConversionError(msg)
    if not text:
        return '', ''
    codec_part, inner = text, ''
    if ';' in text:
        _, rest = text.split(';', 1)
        words = rest.split()
        codec_part = words[0] if words else ''
        if 'compressed' in words and words.index('compressed') + 1 < len(words):
            inner = words[words.index('compressed') + 1]
    codec = {'jpg': 'jpeg'}.get(codec_part.strip(), codec_part.strip())
    if codec not in _CODECS:
        msg = f'unsupported compressed format {fmt!r}; expected png or jpeg'
        raise ImageConversionError(msg)
    return codec, inner


def compressed_msg_to_array(msg: Any) -> NDArray[Any]:
    """Decode a sensor_msgs/CompressedImage (PNG or JPEG) with ``cv2.imdecode``.

    Returns
    -------
    ndarray
        As OpenCV decodes it: ``(H, W)`` mono, or ``(H, W, 3|4)`` in BGR(A) order; uint8, or
        uint16 for a 16-bit PNG.

    Raises
    ------
    ImageConversionError
        If the format is neither png nor jpeg (compressedDepth included) or the data does not
        decode.

    """
    _parse_format(str(msg.format))
    data = _message_bytes(msg.data)
    if data.size == 0:
        raise ImageConversionError('compressed image has no data; expected a png or jpeg file')
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if image is None:
        msg_ = (f'compressed image data ({data.size} bytes, format {str(msg.format)!r}) does '
                f'not decode as png or jpeg')
        raise ImageConversionError(msg_)
    return np.asarray(image)


def compressed_msg_to_rgb8(msg: Any) -> NDArray[np.uint8]:
    """Decode a sensor_msgs/CompressedImage to an ``(H, W, 3)`` uint8 RGB array.

    image_transport stores colour as BGR in the file (``'rgb8; png compressed bgr8'``) and
    OpenCV decodes it as BGR, so the result is reordered to RGB, unless the format says the file
    holds ``rgb8``; 16-bit files are scaled by the rule of the module docstring.
    """
    _, inner = _parse_format(str(msg.format))
    return _array_to_rgb8(compressed_msg_to_array(msg), 'rgb' if inner == 'rgb8' else 'bgr')


def _check_array(image: NDArray[Any], encoding: str) -> EncodingInfo:
    info = ENCODINGS.get(encoding)
    if info is None:
        msg = f'unsupported image encoding {encoding!r}; expected one of {", ".join(ENCODINGS)}'
        raise ImageConversionError(msg)
    expected_ndim = 2 if info.channels == 1 else 3
    shape_ok = image.ndim == expected_ndim or (image.ndim == 3 and info.channels == 1
                                               and image.shape[2] == 1)
    if not shape_ok or (info.channels > 1 and image.shape[2] != info.channels):
        msg = (f'array of shape {image.shape} does not fit encoding {encoding}; expected '
               f'(H, W{", " + str(info.channels) if info.channels > 1 else ""})')
        raise ImageConversionError(msg)
    if image.dtype != info.dtype:
        msg = (f'array of dtype {image.dtype} does not fit encoding {encoding}; '
               f'expected {info.dtype}')
        raise ImageConversionError(msg)
    if image.shape[0] <= 0 or image.shape[1] <= 0:
        msg = f'image size must be positive, got {image.shape[1]}x{image.shape[0]}'
        raise ImageConversionError(msg)
    return info


def copy_header(header: Any) -> Any:
    """Copy the stamp and frame_id of ``header`` (any object with them) into a std_msgs/Header."""
    from std_msgs.msg import Header

    out = Header()
    if header is not None:
        out.stamp.sec = int(header.stamp.sec)
        out.stamp.nanosec = int(header.stamp.nanosec)
        out.frame_id = str(header.frame_id)
    return out


def array_to_image_msg(image: NDArray[Any], encoding: str, header: Any = None) -> Any:
    """Build a sensor_msgs/Image from an array.

    Parameters
    ----------
    image : ndarray
        ``(H, W)`` or ``(H, W, C)`` of the encoding's dtype and channel count.
    encoding : str
        One of :data:`ENCODINGS`.
    header : std_msgs/Header or any object with ``stamp.sec``, ``stamp.nanosec``, ``frame_id``
        Copied into the message; an empty header when ``None``.

    Returns
    -------
    sensor_msgs.msg.Image
        Little-endian, unpadded (``step = W * bytes per pixel``).

    Raises
    ------
    ImageConversionError
        If the array's shape or dtype do not fit the encoding.

    """
    from sensor_msgs.msg import Image

    image = np.asarray(image)
    info = _check_array(image, encoding)
    msg = Image()
    msg.header = copy_header(header)
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * info.channels * info.dtype.itemsize
    little = np.ascontiguousarray(image, dtype=info.dtype.newbyteorder('<'))
    data = array.array('B')
    data.frombytes(little.tobytes())
    msg.data = data
    return msg


def array_to_compressed_msg(image: NDArray[Any], encoding: str, header: Any = None, *,
                            codec: str = 'png', jpeg_quality: int = 95) -> Any:
    """Build a sensor_msgs/CompressedImage as image_transport's compressed publisher does.

    Parameters
    ----------
    image : ndarray
        ``mono8``/``mono16`` ``(H, W)``, or ``rgb8``/``bgr8`` ``(H, W, 3)``.
    encoding : str
        The array's encoding; colour is stored as BGR in the file, as image_transport does, and
        the format string says so (``'rgb8; png compressed bgr8'``).
    header : std_msgs/Header or compatible, optional
        Copied into the message; an empty header when ``None``.
    codec : {'png', 'jpeg'}
        The file format.
    jpeg_quality : int
        0..100, for JPEG.

    Raises
    ------
    ImageConversionError
        For another encoding or codec, a 16-bit JPEG, or an encoder failure.

    """
    from sensor_msgs.msg import CompressedImage

    if codec not in _CODECS:
        msg_ = f'unsupported codec {codec!r}; expected png or jpeg'
        raise ImageConversionError(msg_)
    if encoding not in ('mono8', 'mono16', 'rgb8', 'bgr8'):
        msg_ = f'cannot compress encoding {encoding!r}; expected mono8, mono16, rgb8 or bgr8'
        raise ImageConversionError(msg_)
    image = np.asarray(image)
    _check_array(image, encoding)
    if codec == 'jpeg' and encoding == 'mono16':
        raise ImageConversionError('jpeg cannot hold mono16; expected png for 16-bit images')
    inner = encoding
    if encoding == 'rgb8':
        image = image[:, :, ::-1]
        inner = 'bgr8'
    params = [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)] if codec == 'jpeg' else []
    ok, buf = cv2.imencode('.png' if codec == 'png' else '.jpg', np.ascontiguousarray(image),
                           params)
    if not ok:
        msg_ = f'OpenCV could not encode a {image.shape} {encoding} image as {codec}'
        raise ImageConversionError(msg_)
    msg = CompressedImage()
    msg.header = copy_header(header)
    msg.format = f'{encoding}; {codec} compressed {inner}'
    data = array.array('B')
    data.frombytes(np.asarray(buf, np.uint8).tobytes())
    msg.data = data
    return msg
