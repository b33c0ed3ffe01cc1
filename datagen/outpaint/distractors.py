"""Distractor objects of the procedural background (cups, plates, tins, pens, books, towels, ...):
shaded shapes with a soft shadow, drawn seen from above into a local window of the image."""
from __future__ import annotations

from typing import Any, Callable

import cv2
import numpy as np

from datagen.outpaint.shading import shade_fill, soft_shadow
from datagen.render.draw import hsv

Draw = Callable[[np.ndarray], Any]  # draws a shape into a uint8 mask (255 inside)

RECTANGLES = {"book": (1.5, 2.0), "towel": (1.4, 2.2), "box": (1.6, 1.1), "sheet": (1.4, 1.98), "mat": (2.5, 1.8), "board": (2.2, 1.4)}


class _Window:
    """A local window of the image around one distractor (centre ``cx, cy`` in window px, size ``r``)."""

    def __init__(self, region: np.ndarray, cx: float, cy: float, r: float, light_dir_rad: float) -> None:
        self.region, self.shape = region, region.shape[:2]
        self.cx, self.cy, self.r, self.a = cx, cy, r, light_dir_rad
        self.sdx, self.sdy = -np.cos(light_dir_rad) * r * 0.25, -np.sin(light_dir_rad) * r * 0.25

    def mask_of(self, draw: Draw) -> np.ndarray:
        mask = np.zeros(self.shape, np.uint8)
        draw(mask)
        return mask

    def fill(self, shape: Draw | np.ndarray, rgb: np.ndarray, profile: str = "dome") -> None:
        """Composite ``rgb`` inside the shape (a draw, or the mask :meth:`shadow` drew of it), shaded
        as a dome, a bevel or flat."""
        shade_fill(self.region, shape if isinstance(shape, np.ndarray) else self.mask_of(shape), rgb, profile, self.a)

    def shadow(self, draw: Draw) -> np.ndarray:
        """Darken a blurred copy of the shape, offset away from the light; returns the shape's mask
        (the object itself is filled through it next: drawn once, not twice)."""
        mask = self.mask_of(draw)
        moved = cv2.warpAffine(mask, np.float32([[1, 0, self.sdx], [0, 1, self.sdy]]), (self.shape[1], self.shape[0]))
        soft_shadow(self.region, moved, max(1.0, self.r * 0.12))
        return mask

    def circle(self, rad: float, x: float | None = None, y: float | None = None) -> Draw:
        x = self.cx if x is None else x
        y = self.cy if y is None else y
        return lambda m: cv2.circle(m, (int(round(x * 16)), int(round(y * 16))), int(round(rad * 16)), 255, -1, cv2.LINE_AA, 4)

    def box(self, w: float, h: float, ang: float) -> Draw:
        pts = cv2.boxPoints(((self.cx, self.cy), (w, h), ang))
        return lambda m: cv2.fillPoly(m, [np.round(pts * 16).astype(np.int32)], 255, cv2.LINE_AA, 4)


def _vessel(win: _Window, kind: str, color: np.ndarray) -> None:
    """A cup, jar or potted plant: a rim with its contents (and a cup's handle)."""
    r = win.r
    win.fill(win.shadow(win.circle(r * 0.75)), color, "bevel")
    inner = {"cup": np.float32([0.3, 0.18, 0.1]), "jar": color * 0.6, "plant": np.float32([0.2, 0.45, 0.18])}[kind]
    win.fill(win.circle(r * (0.6 if kind != "plant" else 0.7)), inner, "dome" if kind == "plant" else "flat")
    if kind == "cup":
        win.fill(win.circle(r * 0.22, win.cx + r * 0.85, win.cy), color, "bevel")


def _dish(win: _Window, kind: str, color: np.ndarray) -> None:
    """A plate (white) or a bowl (coloured, with three round things in it)."""
    r, cx, cy = win.r, win.cx, win.cy
    win.fill(win.shadow(win.circle(r)), np.float32([0.95, 0.95, 0.93]) if kind == "plate" else color, "bevel")
    win.fill(win.circle(r * 0.65), np.float32([0.9, 0.9, 0.88]) if kind == "plate" else color * 0.8, "flat")
    if kind == "bowl":
        for k in range(3):
            win.fill(
                win.circle(r * 0.25, cx + r * 0.3 * np.cos(k * 2.1), cy + r * 0.3 * np.sin(k * 2.1)),
                np.asarray(hsv(0.02 + 0.1 * k, 0.8, 0.8), np.float32),
            )


def _tin(win: _Window, albedo: np.ndarray) -> None:
    """A printed can seen from above."""
    win.fill(win.shadow(win.circle(win.r * 0.7)), albedo, "bevel")
    win.fill(win.circle(win.r * 0.55), np.float32([0.75, 0.75, 0.78]), "dome")


def _pen(win: _Window, color: np.ndarray, angle_deg: float) -> None:
    """Thin and long: sharp edges, strong colour."""
    r, cx, cy = win.r, win.cx, win.cy
    a_rad = np.deg2rad(angle_deg)
    ex, ey = np.cos(a_rad) * r * 1.3, np.sin(a_rad) * r * 1.3
    pts = np.float32([[cx - ex, cy - ey], [cx + ex, cy + ey]])

    def pen(m: np.ndarray) -> None:
        cv2.line(m, tuple(np.round(pts[0] * 16).astype(int)), tuple(np.round(pts[1] * 16).astype(int)), 255,
                 max(1, int(round(r * 0.18))), cv2.LINE_AA, 4)
    win.fill(win.shadow(pen), color, "bevel")


def _rectangle(win: _Window, kind: str, albedo: np.ndarray, angle_deg: float) -> None:
    """A book, towel, box, sheet, mat or board; flat ones (towel, sheet, mat) are unshaded, a mat casts no shadow."""
    fw, fh = RECTANGLES[kind]
    w, h = fw * win.r, fh * win.r
    flat = kind in ("towel", "sheet", "mat")
    outline = win.box(w, h, angle_deg)
    win.fill(win.shadow(outline) if kind != "mat" else outline, albedo, "flat" if flat else "bevel")
    if kind == "book":
        win.fill(win.box(w * 0.9, h * 0.15, angle_deg), np.float32([0.95, 0.92, 0.82]), "flat")


def draw_distractor(img: np.ndarray, d: dict[str, Any], n: int, light_dir_rad: float,
                    texture: Callable[[tuple[int, int]], np.ndarray] | None) -> None:
    """Draw distractor ``d`` (kind, x, y, r as fractions of the side ``n``, color, angle) into ``img``
    (n, n, 3) float32; ``texture(shape)`` gives its texture window (None: its plain colour)."""
    r = d["r"] * n
    half = int(np.ceil(r * 1.6)) + 4
    cx_full, cy_full = d["x"] * n, d["y"] * n
    x0, y0 = int(cx_full) - half, int(cy_full) - half
    xa, ya, xb, yb = max(0, x0), max(0, y0), min(n, x0 + 2 * half), min(n, y0 + 2 * half)
    if xa >= xb or ya >= yb:
        return
    win = _Window(img[ya:yb, xa:xb], cx_full - xa, cy_full - ya, r, light_dir_rad)
    color = np.asarray(d["color"], np.float32)
    albedo = color if texture is None else texture(win.shape)
    kind = d["kind"]
    if kind in ("cup", "jar", "plant"):
        _vessel(win, kind, color)
    elif kind in ("plate", "bowl"):
        _dish(win, kind, color)
    elif kind == "tin":
        _tin(win, albedo)
    elif kind == "pen":
        _pen(win, color, d["angle"])
    else:
        _rectangle(win, kind, albedo, d["angle"])
