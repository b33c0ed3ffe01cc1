"""Contact sheets of evaluation cases: one row per case, columns start | diff | prediction | ground truth.

Images are shrunk to thumbnails (long side ``cell`` px) when a case is kept, so a sheet of the
worst K cases costs K small thumbnails of memory, never full images. The prediction column is
the start image, dimmed, with the predicted slot in red; the ground-truth column the same in green.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from slotnet.imageio import write_image

COLUMNS = ("start", "diff", "prediction", "ground truth")
DEFAULT_CELL = 256
TITLE_PX = 22
HEADER_PX = 26
GUTTER_PX = 3  # free pixels around each image so neighbouring cells stay apart
PAD_COLOUR = (40, 40, 40)
PRED_COLOUR = np.array([255, 40, 40], dtype=np.float32)
GT_COLOUR = np.array([40, 220, 40], dtype=np.float32)


def thumbnail_size(height: int, width: int, cell: int) -> tuple[int, int]:
    """(h, w) with the long side ``cell - 2 * GUTTER_PX`` (small images are enlarged; at least 1 px)."""
    scale = (cell - 2 * GUTTER_PX) / max(height, width)
    return max(1, round(height * scale)), max(1, round(width * scale))


def thumbnail(image: np.ndarray, cell: int) -> np.ndarray:
    """Shrink/enlarge an RGB (H, W, 3) or gray (H, W) uint8 image to fit a sheet cell of side ``cell``."""
    h, w = thumbnail_size(image.shape[0], image.shape[1], cell)
    if (h, w) == image.shape[:2]:
        return image.copy()
    interpolation = cv2.INTER_AREA if h < image.shape[0] else cv2.INTER_LINEAR
    return cv2.resize(image, (w, h), interpolation=interpolation)


def mask_thumbnail(mask: np.ndarray, cell: int) -> np.ndarray:
    """bool (H, W) -> bool thumbnail; area-averaged then > 0.5 coverage, so thin slots survive roughly."""
    small = thumbnail(np.where(mask, 255, 0).astype(np.uint8), cell)
    return small > 127


@dataclass
class SheetRow:
    """One case: ``start`` RGB thumbnail, ``diff`` gray thumbnail, ``prediction``/``ground_truth`` bool thumbnails."""

    title: str
    start: np.ndarray
    diff: np.ndarray
    prediction: np.ndarray
    ground_truth: np.ndarray


def make_row(title: str, start: np.ndarray, diff: np.ndarray, prediction: np.ndarray,
             ground_truth: np.ndarray, cell: int = DEFAULT_CELL) -> SheetRow:
    """Full-size start RGB (H, W, 3), diff gray (H, W), bool masks (H, W) -> a :class:`SheetRow` of thumbnails."""
    return SheetRow(title, thumbnail(start, cell), thumbnail(diff, cell),
                    mask_thumbnail(prediction, cell), mask_thumbnail(ground_truth, cell))


def _overlay(start: np.ndarray, mask: np.ndarray, colour: np.ndarray) -> np.ndarray:
    if mask.shape != start.shape[:2]:  # thumbnails of one case agree, but be safe
        mask = cv2.resize(mask.astype(np.uint8), (start.shape[1], start.shape[0]), interpolation=cv2.INTER_NEAREST) > 0
    out = start.astype(np.float32) * 0.45
    out[mask] = out[mask] * 0.4 + colour * 0.6
    return out.clip(0, 255).astype(np.uint8)


def _place(canvas: np.ndarray, image: np.ndarray, top: int, left: int, cell: int) -> None:
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    h, w = image.shape[:2]
    y, x = top + (cell - h) // 2, left + (cell - w) // 2
    canvas[y:y + h, x:x + w] = image


def _text(canvas: np.ndarray, text: str, x: int, y: int, scale: float = 0.45) -> None:
    cv2.putText(canvas, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (235, 235, 235), 1, cv2.LINE_AA)


def render_sheet(rows: Sequence[SheetRow], title: str = "", cell: int = DEFAULT_CELL) -> np.ndarray:
    """RGB uint8 sheet of shape (header + len(rows) * (TITLE_PX + cell), 4 * cell, 3).

    The header is HEADER_PX high (column names), plus TITLE_PX when ``title`` is given.
    """
    width = len(COLUMNS) * cell
    header_px = HEADER_PX + (TITLE_PX if title else 0)
    height = header_px + len(rows) * (TITLE_PX + cell)
    canvas = np.empty((height, width, 3), dtype=np.uint8)
    canvas[:] = PAD_COLOUR
    if title:
        _text(canvas, title[: max(8, width // 8)], 6, TITLE_PX - 6, 0.5)
    for column, name in enumerate(COLUMNS):
        _text(canvas, name, column * cell + 6, header_px - 8, 0.5)
    for index, row in enumerate(rows):
        top = header_px + index * (TITLE_PX + cell)
        _text(canvas, row.title[: max(8, width // 8)], 6, top + TITLE_PX - 6)
        cells = (row.start, row.diff, _overlay(row.start, row.prediction, PRED_COLOUR),
                 _overlay(row.start, row.ground_truth, GT_COLOUR))
        for column, image in enumerate(cells):
            _place(canvas, image, top + TITLE_PX, column * cell, cell)
    return canvas


def write_sheet(path: str | Path, rows: Sequence[SheetRow], title: str = "", cell: int = DEFAULT_CELL) -> Path:
    """Render ``rows`` and write the sheet (PNG or JPEG by suffix); returns the path."""
    path = Path(path)
    write_image(path, render_sheet(rows, title, cell))
    return path
