"""Image and mask I/O with errors that name the file (never a bare cv2 traceback).

All images in this project are RGB ``uint8`` arrays of shape (H, W, 3); all masks are ``bool``
arrays of shape (H, W). Files on disk are read with cv2 (BGR) and converted here, once.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from slotnet.errors import SampleError, UserError
from slotnet.fsutil import atomic_write_bytes

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")


def decode_image(data: bytes, name: str) -> np.ndarray:
    """Decode encoded image bytes to RGB uint8 (H, W, 3). ``name`` is used in the error."""
    buf = np.frombuffer(data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if img is None:
        raise SampleError(f"{name}: not a decodable image ({len(data)} bytes)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def decode_mask(data: bytes, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Decode a mask PNG to bool (H, W): pixels > 127 are in the mask (any channel count)."""
    buf = np.frombuffer(data, dtype=np.uint8)
    mask = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
    if mask is None:
        raise SampleError(f"{name}: not a decodable mask image ({len(data)} bytes)")
    if shape is not None and mask.shape[:2] != tuple(shape):
        raise SampleError(f"{name}: mask is {mask.shape[1]}x{mask.shape[0]}, image is {shape[1]}x{shape[0]}")
    return mask > 127


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file to RGB uint8 (H, W, 3), or raise :class:`UserError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"image {path} does not exist")
    try:
        return decode_image(path.read_bytes(), str(path))
    except SampleError as err:
        raise UserError(str(err)) from None


def read_mask(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Read a mask file to bool (H, W); check its size against ``shape`` if given."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"mask {path} does not exist")
    try:
        return decode_mask(path.read_bytes(), str(path), shape)
    except SampleError as err:
        raise UserError(str(err)) from None


def encode_jpeg(image: np.ndarray, quality: int = 95) -> bytes:
    """RGB uint8 -> JPEG bytes (4:2:0, deterministic for the same input)."""
    return encode_jpeg_bgr(cv2.cvtColor(image, cv2.COLOR_RGB2BGR), quality)


def encode_jpeg_bgr(image: np.ndarray, quality: int = 95) -> bytes:
    """BGR uint8 (the channel order cv2 encodes) -> the JPEG bytes :func:`encode_jpeg` gives for
    the same frame in RGB, without its channel-swap pass."""
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("cv2 failed to encode a JPEG")
    return buf.tobytes()


def encode_png(image: np.ndarray) -> bytes:
    """RGB uint8 (H, W, 3) or gray (H, W) -> PNG bytes."""
    arr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, buf = cv2.imencode(".png", arr)
    if not ok:
        raise RuntimeError("cv2 failed to encode a PNG")
    return buf.tobytes()


# Masks: a 1-bit grey PNG (every non-zero pixel is 1; cv2 and libpng read it back as 0/255), no row
# filter, zlib RLE: on 1024² masks a third faster to encode than 8-bit, a third the size and 2-3x
# faster to decode. IMWRITE_PNG_FILTER is OpenCV >= 4.10.
_MASK_PNG_PARAMS = [cv2.IMWRITE_PNG_BILEVEL, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE] + (
    [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE] if hasattr(cv2, "IMWRITE_PNG_FILTER") else []
)


def encode_mask_png(mask: np.ndarray) -> bytes:
    """bool (H, W) (or any array, non-zero = in the mask) -> single-channel PNG bytes, read as 0/255."""
    ones = np.ascontiguousarray(mask if mask.dtype == bool else mask != 0).view(np.uint8)  # 0/1, no copy for bool
    ok, buf = cv2.imencode(".png", ones, _MASK_PNG_PARAMS)
    if not ok:
        raise RuntimeError("cv2 failed to encode a PNG")
    return buf.tobytes()


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Write RGB uint8 or a bool/uint8 mask to ``path`` (format from the suffix), atomically.

    Missing parent folders are created (``mkdir -p``); a failed write is a :class:`UserError` naming ``path``.
    """
    path = Path(path)
    if image.dtype == bool:
        image = np.where(image, 255, 0).astype(np.uint8)
    suffix = path.suffix.lower()
    if suffix in (".jpg", ".jpeg"):
        data = encode_jpeg(image)
    elif suffix == ".png":
        data = encode_png(image)
    else:
        raise UserError(f"{path}: unsupported image suffix {suffix!r} (use .png or .jpg)")
    atomic_write_bytes(path, data)


def dilate_mask(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """bool (H, W) -> bool (H, W) grown by ``radius_px`` pixels with an elliptic kernel."""
    if radius_px <= 0:
        return mask.copy()
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


def to_gray(image: np.ndarray) -> np.ndarray:
    """RGB uint8 -> gray uint8 with the ITU-R 601 weights cv2 uses."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def gray_difference(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """|gray(start) - gray(end)| as uint8 (H, W): the paper's difference image (before 3-channel copy)."""
    if start.shape != end.shape:
        raise UserError(f"start is {start.shape[1]}x{start.shape[0]} but end is {end.shape[1]}x{end.shape[0]}")
    return cv2.absdiff(to_gray(start), to_gray(end))
