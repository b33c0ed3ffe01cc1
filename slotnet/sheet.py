"""Mask overlays and contact sheets: the one drawing module of predict, evaluate, datagen preview and training.

* :func:`tint_mask` / :func:`outline_mask` / :func:`overlay_mask`: an RGB image with a bool mask
  tinted and/or outlined (``slotnet predict --overlay``, datagen's slot overlay, sheet cells);
* :func:`render_grid`: any table of images (rows x columns of RGB, gray or bool cells) with column
  names and row titles, each image fitted into a ``cell`` x ``cell`` square;
* :class:`SheetRow` / :func:`render_sheet` / :func:`write_sheet`: evaluation's worst cases, columns
  start | diff | prediction | ground truth.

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
PRED_COLOUR = (255, 40, 40)  # red: a predicted slot (and datagen's slot)
GT_COLOUR = (40, 220, 40)  # green: the ground truth (and datagen's pick object outline)
TEXT_COLOUR = (235, 235, 235)
Color = tuple[int, int, int]


# ------------------------------------------------------------------------------------------ overlays


def tint_mask(image: np.ndarray, mask: np.ndarray, color: Color, alpha: float = 0.45, dim: float = 1.0) -> np.ndarray:
    """RGB uint8 (H, W, 3) -> a copy scaled by ``dim``, with the bool (H, W) mask's pixels blended
    toward ``color``: ``x * (1 - alpha) + color * alpha`` (rounded)."""
    if mask.shape != image.shape[:2]:
        mask = cv2.resize(mask.astype(np.uint8), (image.shape[1], image.shape[0]), interpolation=cv2.INTER_NEAREST) > 0
    if dim == 1.0:
        out = image.copy()
        if mask.any():
            blended = image[mask].astype(np.float32) * (1 - alpha) + np.asarray(color, np.float32) * alpha
            out[mask] = blended.round().clip(0, 255).astype(np.uint8)
        return out
    pixels = image.astype(np.float32) * dim
    pixels[mask] = pixels[mask] * (1 - alpha) + np.asarray(color, np.float32) * alpha
    return pixels.round().clip(0, 255).astype(np.uint8)


def outline_thickness(height: int, width: int) -> int:
    """Outline width in px for an image of that size (1 px up to 449 px, then growing with the long side)."""
    return max(1, round(max(height, width) / 300))


def outline_mask(image: np.ndarray, mask: np.ndarray, color: Color, thickness: int | None = None) -> np.ndarray:
    """RGB uint8 (H, W, 3) -> a copy with the outer contours of the bool (H, W) mask drawn in ``color``."""
    out = image.copy()
    if mask.any():
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        width = thickness if thickness is not None else outline_thickness(*image.shape[:2])
        cv2.drawContours(out, contours, -1, color, thickness=width)
    return out


def overlay_mask(image: np.ndarray, mask: np.ndarray, color: Color = (0, 255, 0), alpha: float = 0.45,
                 outline: bool = True) -> np.ndarray:
    """RGB uint8 (H, W, 3) with the bool (H, W) mask tinted in ``color`` and (by default) outlined."""
    out = tint_mask(image, mask, color, alpha)
    return outline_mask(out, mask, color) if outline else out


def overlay_slot(image: np.ndarray, slot_mask: np.ndarray, object_mask: np.ndarray | None = None) -> np.ndarray:
    """Datagen's triplet overlay: the slot tinted red, the pick object (if given) outlined green."""
    out = tint_mask(image, slot_mask, PRED_COLOUR, alpha=0.55)
    return outline_mask(out, object_mask, GT_COLOUR) if object_mask is not None else out


# ----------------------------------------------------------------------------------------- sheets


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


def _place(canvas: np.ndarray, image: np.ndarray, top: int, left: int, cell: int) -> None:
    if image.dtype == bool:
        image = np.where(image, 255, 0).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if max(image.shape[:2]) > cell - 2 * GUTTER_PX:
        image = thumbnail(image, cell)
    h, w = image.shape[:2]
    y, x = top + (cell - h) // 2, left + (cell - w) // 2
    canvas[y:y + h, x:x + w] = image


def _text(canvas: np.ndarray, text: str, x: int, y: int, scale: float = 0.45) -> None:
    cv2.putText(canvas, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, TEXT_COLOUR, 1, cv2.LINE_AA)


def render_grid(cells: Sequence[Sequence[np.ndarray]], cell: int = DEFAULT_CELL, columns: Sequence[str] = (),
                row_titles: Sequence[str] = (), title: str = "") -> np.ndarray:
    """RGB uint8 sheet of a table of images, shape (header + rows * (row title + cell), n_columns * cell, 3).

    ``cells[r][c]`` is RGB uint8 (h, w, 3), gray uint8 (h, w) or a bool mask (h, w); an image larger
    than a cell is shrunk into it (see :func:`thumbnail`), smaller ones are centred. The header is
    HEADER_PX high when ``columns`` are named (plus TITLE_PX for ``title``); each row gets TITLE_PX
    above it when ``row_titles`` are given.
    """
    n_columns = max([len(columns)] + [len(row) for row in cells])
    width = max(1, n_columns) * cell
    header_px = (HEADER_PX if columns else 0) + (TITLE_PX if title else 0)
    row_title_px = TITLE_PX if row_titles else 0
    canvas = np.empty((header_px + len(cells) * (row_title_px + cell), width, 3), dtype=np.uint8)
    canvas[:] = PAD_COLOUR
    if title:
        _text(canvas, title[: max(8, width // 8)], 6, TITLE_PX - 6, 0.5)
    for column, name in enumerate(columns):
        _text(canvas, name, column * cell + 6, header_px - 8, 0.5)
    for index, row in enumerate(cells):
        top = header_px + index * (row_title_px + cell)
        if row_titles:
            _text(canvas, row_titles[index][: max(8, width // 8)], 6, top + TITLE_PX - 6)
        for column, image in enumerate(row):
            _place(canvas, image, top + row_title_px, column * cell, cell)
    return canvas


def render_sheet(rows: Sequence[SheetRow], title: str = "", cell: int = DEFAULT_CELL) -> np.ndarray:
    """RGB uint8 sheet of shape (header + len(rows) * (TITLE_PX + cell), 4 * cell, 3).

    The header is HEADER_PX high (column names), plus TITLE_PX when ``title`` is given.
    """
    cells = [(row.start, row.diff, tint_mask(row.start, row.prediction, PRED_COLOUR, alpha=0.6, dim=0.45),
              tint_mask(row.start, row.ground_truth, GT_COLOUR, alpha=0.6, dim=0.45)) for row in rows]
    canvas = render_grid(cells, cell, COLUMNS, [row.title for row in rows] or [""], title)
    return canvas


def write_sheet(path: str | Path, rows: Sequence[SheetRow], title: str = "", cell: int = DEFAULT_CELL) -> Path:
    """Render ``rows`` and write the sheet (PNG or JPEG by suffix); returns the path."""
    path = Path(path)
    write_image(path, render_sheet(rows, title, cell))
    return path
