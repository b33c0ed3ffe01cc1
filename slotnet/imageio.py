"""Image and mask I/O with errors that name the file (never a bare cv2 traceback).

All images in this project are RGB ``uint8`` arrays of shape (H, W, 3); all masks are ``bool``
arrays of shape (H, W). Files on disk are read with cv2 (BGR) and converted here, once.
"""
from __future__ import annotations

import struct
import zlib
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
# filter, zlib RLE: on 1024² masks a third the size of 8-bit and 2-3x faster to decode. Written here
# (numpy packs the bits, zlib deflates) instead of by cv2.imencode: 3-4x faster, and byte for byte
# what libpng writes with those settings (IDAT chunks of 8 KiB, its deflate window shrunk to fit a
# small image).
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IDAT_BYTES = 8192  # libpng's default zlib buffer: one IDAT chunk per full buffer


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png_window_bits(data_size: int) -> int:
    """The deflate window (log2 bytes) libpng's zlib header claims for ``data_size`` bytes of rows:
    15, less for a small image (png_deflate_claim, then optimize_cmf on the written header)."""
    bits = 15
    if data_size <= 16384:
        half = 1 << (bits - 1)
        while data_size + 262 <= half:
            half >>= 1
            bits -= 1
        bits = max(bits, 9)  # zlib's smallest deflate window
        half = 1 << bits - 1
        while data_size <= half and half >= 256:
            half >>= 1
            bits -= 1
    return bits


def _zlib_stream(raw: bytes, window_bits: int) -> bytes:
    """``raw`` deflated with run-length matches only (distance 1: the window size never matters), its
    header claiming a window of 2 ** ``window_bits`` bytes as libpng's does."""
    deflate = zlib.compressobj(6, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
    stream = bytearray(deflate.compress(raw) + deflate.flush())
    if window_bits != 15:
        stream[0] = (window_bits - 8) << 4 | 8  # CINFO, CM = deflate
        stream[1] &= 0xE0  # FLEVEL and FDICT stay; FCHECK makes the 16-bit header a multiple of 31
        stream[1] += 0x1F - ((stream[0] << 8) + stream[1]) % 0x1F
    return bytes(stream)


def encode_mask_png(mask: np.ndarray) -> bytes:
    """bool (H, W) (or any array, non-zero = in the mask) -> single-channel PNG bytes, read as 0/255."""
    ones = mask if mask.dtype == bool else mask != 0
    h, w = ones.shape
    rows = np.zeros((h, (w + 7) // 8 + 1), np.uint8)  # each row: filter byte 0 (none), then the packed bits
    rows[:, 1:] = np.packbits(ones, axis=1)
    stream = _zlib_stream(rows.tobytes(), _png_window_bits(rows.size))
    idat = b"".join(_png_chunk(b"IDAT", stream[i:i + _PNG_IDAT_BYTES]) for i in range(0, len(stream), _PNG_IDAT_BYTES))
    header = _png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0))  # 1-bit grey, no interlace
    return _PNG_SIGNATURE + header + idat + _png_chunk(b"IEND", b"")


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


def exact_distance(image: np.ndarray) -> np.ndarray:
    """float32 (H, W): the exact Euclidean distance (px) from each nonzero pixel of the uint8 (H, W)
    ``image`` to the nearest zero pixel (0 on the zeros), bit for bit the same in every process.

    ``cv2.distanceTransform(.., DIST_L2, DIST_MASK_PRECISE)`` hands the work to Intel IPP when OpenCV
    runs one thread (or the image is small), and IPP's square roots are off by one ulp or not
    depending on where the output rows lie in memory: the same mask gave other distances after the
    process had allocated other arrays (a build's bytes depended on what a worker built before).
    OpenCV's own exact transform (integer squared distances, an IEEE square root) does not, and is
    no slower: IPP is off for this call only (a per-thread switch of OpenCV's).
    """
    use_ipp = cv2.ipp.useIPP()
    cv2.ipp.setUseIPP(False)
    try:
        return cv2.distanceTransform(np.ascontiguousarray(image, dtype=np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    finally:
        cv2.ipp.setUseIPP(use_ipp)


def padded_box(mask: np.ndarray, pad: int) -> tuple[slice, slice] | None:
    """(rows, cols) of the bounding box of ``mask``'s non-zero pixels (bool or uint8 (H, W)) grown by ``pad``
    pixels and clipped to the image, or None when it has none."""
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(mask).view(np.uint8) if mask.dtype == bool else mask)
    if not w or not h:
        return None
    return slice(max(0, y - pad), min(mask.shape[0], y + h + pad)), slice(max(0, x - pad), min(mask.shape[1], x + w + pad))


def upsample_linear(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """``cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR)`` for an upsampling (the
    same pixel-centre alignment and clamped edges, uint8 results within one grey level), through
    ``cv2.warpAffine``: OpenCV's bilinear resize takes 2-3x as long as its bilinear warp on the same
    grid for uint8 (1024² from 256² or 512², one or three channels), 1.5x for a small float32 one
    (``benchmarks/image_ops_speed.py``).
    The warp rounds source positions to 1/32 px: exact for the 2x and 4x steps datagen takes."""
    sy, sx = image.shape[0] / height, image.shape[1] / width
    to_source = np.float32([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5]])
    return cv2.warpAffine(image, to_source, (width, height), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def to_gray(image: np.ndarray) -> np.ndarray:
    """RGB uint8 -> gray uint8 with the ITU-R 601 weights cv2 uses."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


_CHANNEL_SUM = np.ones((1, 3), np.float32)


def differing_pixels(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """bool (H, W): where two (H, W, 3) uint8 images differ in any channel; ``np.any(a != b,
    axis=2)`` in two cv2 passes (the saturating sum of the channels' absolute differences is 0
    only where all three are): ~8x faster than numpy's reduction over the short last axis."""
    return cv2.transform(cv2.absdiff(a, b), _CHANNEL_SUM) > 0


def gray_difference(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """|gray(start) - gray(end)| as uint8 (H, W): the paper's difference image (before 3-channel copy)."""
    if start.shape != end.shape:
        raise UserError(f"start is {start.shape[1]}x{start.shape[0]} but end is {end.shape[1]}x{end.shape[0]}")
    return cv2.absdiff(to_gray(start), to_gray(end))
