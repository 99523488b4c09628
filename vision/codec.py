"""Camera images as robotics messages carry them: raw pixel encodings and compressed bytes.

:func:`decode_raw` turns the pixel buffer of a ``sensor_msgs/msg/Image`` (``rgb8``, ``bgr8``,
``rgba8``, ``bgra8``, ``mono8``) into an RGB ``uint8`` array (h, w, 3); :func:`decode_compressed`
does the same for the JPEG or PNG bytes of a ``sensor_msgs/msg/CompressedImage`` (OpenCV reads
them as BGR, as ``image_transport`` writes them); :func:`encode_png` writes an RGB array as such
PNG bytes. No message type is imported here: the bag module (:mod:`lvs.runtime.bag`) hands the
fields over.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["RAW_ENCODINGS", "decode_raw", "decode_compressed", "encode_png", "to_grey", "CodecError"]

#: Raw encodings read: channels per pixel and the permutation to R, G, B.
RAW_ENCODINGS = {"rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)),
                 "bgra8": (4, (2, 1, 0)), "mono8": (1, (0, 0, 0))}


class CodecError(ValueError):
    """An image message whose pixels cannot be decoded (encoding, size or bytes)."""


def decode_raw(data: np.ndarray, encoding: str, height: int, width: int, step: int) -> np.ndarray:
    """RGB image (height, width, 3) uint8 from a raw ``Image`` message's buffer.

    Parameters
    ----------
    data : ndarray (step * height,) uint8
        The row-major pixel buffer (rows may be padded to ``step`` bytes).
    encoding : str
        One of :data:`RAW_ENCODINGS`.
    height, width, step : int
        Image size [px] and bytes per row.
    """
    if encoding not in RAW_ENCODINGS:
        raise CodecError(f"image encoding {encoding!r} is not read; use one of {', '.join(RAW_ENCODINGS)}")
    channels, order = RAW_ENCODINGS[encoding]
    buf = np.asarray(data, dtype=np.uint8)
    if step < width * channels or buf.size < step * height:
        raise CodecError(f"image of {width}x{height} {encoding} has {buf.size} bytes with step {step}; "
                         f"expected at least {width * channels * height}")
    rows = buf[: step * height].reshape(height, step)[:, : width * channels]
    pix = rows.reshape(height, width, channels)
    return np.ascontiguousarray(pix[:, :, list(order)])


def decode_compressed(data: np.ndarray, fmt: str = "") -> np.ndarray:
    """RGB image (h, w, 3) uint8 from a ``CompressedImage``'s JPEG or PNG bytes (BGR or grey)."""
    img = cv2.imdecode(np.asarray(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise CodecError(f"compressed image ({fmt or 'no format'}) is not readable JPEG or PNG data")
    if img.ndim == 2:
        return np.ascontiguousarray(np.repeat(img[:, :, None], 3, axis=2))
    if img.dtype != np.uint8:
        raise CodecError(f"compressed image ({fmt}) has {img.dtype} pixels; 8-bit images only")
    rgb = img[:, :, 2::-1] if img.shape[2] >= 3 else np.repeat(img[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(rgb)


def encode_png(rgb: np.ndarray) -> np.ndarray:
    """PNG bytes (as uint8 array) of an RGB uint8 image, channels stored B, G, R."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8)[:, :, ::-1]),
                           [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise CodecError("PNG encoding failed")
    return buf.reshape(-1)


def to_grey(rgb: np.ndarray) -> np.ndarray:
    """Grey (h, w) uint8 of an RGB uint8 image (OpenCV's luma weights, as it reads grey files)."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
