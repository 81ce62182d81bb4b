"""sensor_msgs/Image <-> numpy without cv_bridge (the one conversion every node uses).

Handles row padding (``step`` larger than ``width * bytes_per_pixel``) and ``is_bigendian``.
Unsupported encodings and inconsistent sizes raise :class:`ImageConversionError` with a message
that names the problem, so a node can log and reject the frame instead of crashing.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import Image


class ImageConversionError(ValueError):
    """An Image message that cannot be turned into an array (or back)."""


@dataclass(frozen=True)
class _Encoding:
    dtype: np.dtype
    channels: int


ENCODINGS: dict[str, _Encoding] = {
    "rgb8": _Encoding(np.dtype(np.uint8), 3),
    "bgr8": _Encoding(np.dtype(np.uint8), 3),
    "rgba8": _Encoding(np.dtype(np.uint8), 4),
    "bgra8": _Encoding(np.dtype(np.uint8), 4),
    "mono8": _Encoding(np.dtype(np.uint8), 1),
    "8UC1": _Encoding(np.dtype(np.uint8), 1),
    "mono16": _Encoding(np.dtype(np.uint16), 1),
    "16UC1": _Encoding(np.dtype(np.uint16), 1),
    "32FC1": _Encoding(np.dtype(np.float32), 1),
}

_HOST_BIG_ENDIAN = sys.byteorder == "big"


def _encoding(name: str) -> _Encoding:
    try:
        return ENCODINGS[name]
    except KeyError:
        raise ImageConversionError(
            f"unsupported image encoding '{name}' (supported: {', '.join(sorted(ENCODINGS))})"
        ) from None


def image_to_numpy(msg: Image) -> np.ndarray:
    """Return an (H, W) or (H, W, C) array in the message's encoding; a copy, host byte order."""
    enc = _encoding(msg.encoding)
    height, width = int(msg.height), int(msg.width)
    if height <= 0 or width <= 0:
        raise ImageConversionError(f"image has no pixels ({width}x{height})")
    row_bytes = width * enc.channels * enc.dtype.itemsize
    step = int(msg.step)
    if step < row_bytes:
        raise ImageConversionError(
            f"step {step} is smaller than width*bytes_per_pixel = {row_bytes} ({msg.encoding})"
        )
    buf = np.frombuffer(msg.data, dtype=np.uint8)  # array('B') or bytes: both are buffers
    if buf.size != step * height:
        raise ImageConversionError(
            f"data has {buf.size} bytes, expected step*height = {step}*{height} = {step * height}"
        )
    rows = buf.reshape(height, step)[:, :row_bytes]
    dtype = enc.dtype.newbyteorder(">" if msg.is_bigendian else "<")
    pixels = np.ascontiguousarray(rows).view(dtype).astype(enc.dtype, copy=False)
    shape = (height, width) if enc.channels == 1 else (height, width, enc.channels)
    return pixels.reshape(shape).copy()


def numpy_to_image(
    array: np.ndarray,
    encoding: str,
    *,
    frame_id: str = "",
    stamp=None,
    step: int | None = None,
    is_bigendian: bool = False,
) -> Image:
    """Build an Image from an array whose dtype and channel count match ``encoding``.

    ``step`` may exceed the packed row size (rows are zero-padded), as some drivers publish.
    """
    enc = _encoding(encoding)
    arr = np.asarray(array)
    if arr.ndim == 2 and enc.channels == 1:
        height, width = arr.shape
    elif arr.ndim == 3 and arr.shape[2] == enc.channels:
        height, width = arr.shape[:2]
    else:
        raise ImageConversionError(
            f"array of shape {arr.shape} does not fit encoding '{encoding}' "
            f"({enc.channels} channel{'s' if enc.channels > 1 else ''})"
        )
    if arr.dtype.newbyteorder("=") != enc.dtype:  # either byte order: we write the one asked
        raise ImageConversionError(
            f"array dtype {arr.dtype} does not match '{encoding}' ({enc.dtype})"
        )
    if height == 0 or width == 0:
        raise ImageConversionError(f"image has no pixels ({width}x{height})")
    row_bytes = width * enc.channels * enc.dtype.itemsize
    step = row_bytes if step is None else int(step)
    if step < row_bytes:
        raise ImageConversionError(f"step {step} is smaller than the packed row size {row_bytes}")
    packed = arr.astype(enc.dtype.newbyteorder(">" if is_bigendian else "<"), copy=False)
    rows = np.ascontiguousarray(packed).view(np.uint8).reshape(height, row_bytes)
    if step > row_bytes:
        rows = np.concatenate([rows, np.zeros((height, step - row_bytes), np.uint8)], axis=1)
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(height), int(width)
    msg.encoding = encoding
    msg.is_bigendian = bool(is_bigendian)
    msg.step = step
    msg.data = rows.tobytes()
    return msg


def depth_to_metres(msg: Image) -> np.ndarray:
    """Depth image (``16UC1`` millimetres or ``32FC1`` metres) as float32 metres; 0 -> NaN."""
    if msg.encoding in ("16UC1", "mono16"):
        depth = image_to_numpy(msg).astype(np.float32) * 1e-3
        depth[depth == 0.0] = np.nan
        return depth
    if msg.encoding == "32FC1":
        depth = image_to_numpy(msg).astype(np.float32)
        depth[~np.isfinite(depth) | (depth <= 0.0)] = np.nan
        return depth
    raise ImageConversionError(f"depth must be 16UC1 (mm) or 32FC1 (m), got '{msg.encoding}'")


def color_to_rgb(msg: Image) -> np.ndarray:
    """Colour image as an (H, W, 3) uint8 RGB array, from rgb8, bgr8, rgba8 or bgra8."""
    img = image_to_numpy(msg)
    if msg.encoding == "rgb8":
        return img
    if msg.encoding == "bgr8":
        return np.ascontiguousarray(img[:, :, ::-1])
    if msg.encoding == "rgba8":
        return np.ascontiguousarray(img[:, :, :3])
    if msg.encoding == "bgra8":
        return np.ascontiguousarray(img[:, :, 2::-1])
    raise ImageConversionError(f"colour must be rgb8, bgr8, rgba8 or bgra8, got '{msg.encoding}'")
