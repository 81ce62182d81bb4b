"""sensor_msgs/Image <-> numpy: round trips, row padding, byte order, depth and colour helpers."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Image

from quadruped_grasp.ros.image_conversion import (
    ImageConversionError,
    color_to_rgb,
    depth_to_metres,
    image_to_numpy,
    numpy_to_image,
)

RNG = np.random.default_rng(7)
H, W = 5, 7


def sample(encoding: str) -> np.ndarray:
    if encoding in ("rgb8", "bgr8"):
        return RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
    if encoding == "16UC1":
        return RNG.integers(0, 65536, (H, W), dtype=np.uint16)
    if encoding == "32FC1":
        return RNG.uniform(-10.0, 10.0, (H, W)).astype(np.float32)
    raise AssertionError(encoding)


def raw_message(encoding, height, width, step, data: bytes, bigendian=False) -> Image:
    """An Image filled in by hand, as a driver would publish it (no use of the code under test)."""
    msg = Image()
    msg.encoding, msg.height, msg.width, msg.step = encoding, height, width, step
    msg.is_bigendian = int(bigendian)
    msg.data = data
    return msg


ENCODINGS = ["rgb8", "bgr8", "16UC1", "32FC1"]


@pytest.mark.parametrize("encoding", ENCODINGS)
@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("padding", [0, 3, 16])
def test_round_trip(encoding, bigendian, padding):
    array = sample(encoding)
    packed_row = W * array.itemsize * (3 if array.ndim == 3 else 1)
    msg = numpy_to_image(
        array, encoding, frame_id="cam", step=packed_row + padding, is_bigendian=bigendian
    )
    assert (msg.height, msg.width, msg.step) == (H, W, packed_row + padding)
    assert msg.encoding == encoding and msg.header.frame_id == "cam"
    assert bool(msg.is_bigendian) == bigendian
    assert len(msg.data) == msg.step * H
    back = image_to_numpy(msg)
    assert back.dtype == array.dtype and back.dtype.isnative
    np.testing.assert_array_equal(back, array)


def test_message_built_by_hand_with_padding_and_big_endian_is_read_correctly():
    """Bytes laid out independently of numpy_to_image: 16UC1, big-endian, 2 pad bytes a row."""
    values = np.array([[1, 258, 65535], [4096, 0, 7]], dtype=np.uint16)
    rows = [b"".join(int(v).to_bytes(2, "big") for v in row) + b"\xee\xee" for row in values]
    msg = raw_message("16UC1", 2, 3, 8, b"".join(rows), bigendian=True)
    np.testing.assert_array_equal(image_to_numpy(msg), values)
    little = [b"".join(int(v).to_bytes(2, "little") for v in row) + b"\x00\x00" for row in values]
    msg = raw_message("16UC1", 2, 3, 8, b"".join(little), bigendian=False)
    np.testing.assert_array_equal(image_to_numpy(msg), values)


def test_float_big_endian_by_hand():
    values = np.array([[1.5, -2.25]], dtype=np.float32)
    msg = raw_message("32FC1", 1, 2, 8, values.astype(">f4").tobytes(), bigendian=True)
    np.testing.assert_array_equal(image_to_numpy(msg), values)


def test_padding_bytes_are_zero_and_pixels_come_first():
    array = np.arange(2 * 2 * 3, dtype=np.uint8).reshape(2, 2, 3)
    msg = numpy_to_image(array, "rgb8", step=8)
    assert bytes(msg.data) == bytes(range(6)) + b"\0\0" + bytes(range(6, 12)) + b"\0\0"


def test_result_is_a_writable_copy_of_the_message_data():
    msg = numpy_to_image(sample("16UC1"), "16UC1")
    before = bytes(msg.data)
    out = image_to_numpy(msg)
    assert out.flags.writeable
    out[...] = 0
    assert bytes(msg.data) == before


def test_non_contiguous_and_non_native_input_arrays():
    base = sample("rgb8")
    view = base[:, ::2]  # strided
    np.testing.assert_array_equal(image_to_numpy(numpy_to_image(view, "rgb8")), view)
    depth = sample("16UC1").astype(">u2")  # same values, big-endian dtype
    np.testing.assert_array_equal(image_to_numpy(numpy_to_image(depth, "16UC1")), depth)


def test_stamp_is_copied():
    msg = numpy_to_image(sample("32FC1"), "32FC1", stamp=Time(sec=3, nanosec=4))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 4)


# --- errors ---------------------------------------------------------------------------------


@pytest.mark.parametrize("encoding", ["yuv422", "bayer_rggb8", "64FC1", ""])
def test_unsupported_encoding_is_named(encoding):
    msg = raw_message(encoding, 1, 1, 2, b"\0\0")
    with pytest.raises(ImageConversionError, match=f"unsupported image encoding '{encoding}'"):
        image_to_numpy(msg)
    with pytest.raises(ImageConversionError, match="unsupported image encoding"):
        numpy_to_image(np.zeros((1, 1), np.uint8), encoding)


def test_data_size_mismatch():
    with pytest.raises(ImageConversionError, match="data has 5 bytes, expected step\\*height"):
        image_to_numpy(raw_message("rgb8", 1, 2, 6, b"\0" * 5))
    with pytest.raises(ImageConversionError, match="data has 14 bytes"):
        image_to_numpy(raw_message("16UC1", 2, 3, 6, b"\0" * 14))


def test_step_smaller_than_a_row():
    with pytest.raises(ImageConversionError, match="step 5 is smaller"):
        image_to_numpy(raw_message("rgb8", 1, 2, 5, b"\0" * 5))
    with pytest.raises(ImageConversionError, match="step 5 is smaller"):
        numpy_to_image(np.zeros((1, 2, 3), np.uint8), "rgb8", step=5)


def test_empty_image():
    with pytest.raises(ImageConversionError, match="no pixels"):
        image_to_numpy(raw_message("mono8", 0, 4, 4, b""))
    with pytest.raises(ImageConversionError, match="no pixels"):
        numpy_to_image(np.zeros((0, 4), np.uint8), "mono8")


@pytest.mark.parametrize(
    ("array", "encoding", "message"),
    [
        (np.zeros((2, 2), np.uint8), "rgb8", "does not fit encoding 'rgb8'"),
        (np.zeros((2, 2, 4), np.uint8), "bgr8", "does not fit encoding 'bgr8'"),
        (np.zeros((2, 2, 3), np.uint16), "16UC1", "does not fit encoding '16UC1'"),
        (np.zeros(4, np.float32), "32FC1", "does not fit"),
        (np.zeros((2, 2), np.float64), "32FC1", "dtype float64 does not match '32FC1'"),
        (np.zeros((2, 2), np.int16), "16UC1", "dtype int16 does not match"),
        (np.zeros((2, 2, 3), np.float32), "rgb8", "dtype float32 does not match"),
    ],
)
def test_array_that_does_not_fit_the_encoding(array, encoding, message):
    with pytest.raises(ImageConversionError, match=message):
        numpy_to_image(array, encoding)


def test_errors_are_value_errors():
    assert issubclass(ImageConversionError, ValueError)


# --- depth and colour helpers ---------------------------------------------------------------


def test_depth_16uc1_millimetres_to_metres_with_zero_as_nan():
    mm = np.array([[0, 1, 1000], [65535, 250, 0]], dtype=np.uint16)
    depth = depth_to_metres(numpy_to_image(mm, "16UC1", step=8, is_bigendian=True))
    assert depth.dtype == np.float32
    expected = np.array([[np.nan, 0.001, 1.0], [65.535, 0.25, np.nan]], dtype=np.float32)
    np.testing.assert_allclose(depth, expected, rtol=1e-6, equal_nan=True)


def test_depth_32fc1_metres_invalid_values_become_nan():
    metres = np.array([[0.0, 1.25, np.nan], [np.inf, -0.5, 3.0]], dtype=np.float32)
    depth = depth_to_metres(numpy_to_image(metres, "32FC1"))
    expected = np.array([[np.nan, 1.25, np.nan], [np.nan, np.nan, 3.0]], dtype=np.float32)
    np.testing.assert_array_equal(depth, expected)  # NaN positions compare equal here
    assert depth.dtype == np.float32


def test_depth_rejects_colour():
    with pytest.raises(ImageConversionError, match="depth must be 16UC1"):
        depth_to_metres(numpy_to_image(sample("rgb8"), "rgb8"))


def test_color_to_rgb_from_every_colour_encoding():
    rgb = sample("rgb8")
    rgba = np.concatenate([rgb, np.full((H, W, 1), 200, np.uint8)], axis=2)
    bgr = rgb[:, :, ::-1]
    bgra = np.concatenate([bgr, rgba[:, :, 3:]], axis=2)
    for array, encoding in ((rgb, "rgb8"), (bgr, "bgr8"), (rgba, "rgba8"), (bgra, "bgra8")):
        out = color_to_rgb(numpy_to_image(array, encoding, step=W * array.shape[2] + 5))
        assert out.shape == (H, W, 3) and out.dtype == np.uint8 and out.flags.c_contiguous
        np.testing.assert_array_equal(out, rgb, err_msg=encoding)


def test_color_to_rgb_rejects_depth():
    with pytest.raises(ImageConversionError, match="colour must be"):
        color_to_rgb(numpy_to_image(sample("16UC1"), "16UC1"))
