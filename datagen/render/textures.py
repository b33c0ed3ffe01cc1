"""Textures with the statistics of photographs, for domain randomization of renders and backgrounds.

    tex, info = random_texture(rng, (h, w))            # (h, w, 3) float32 in [0, 1], JSON-able info
    tex, info = random_texture(rng, (h, w), kinds=("wood", "stone"), palette=pal)

Kinds: 1/f multi-scale noise mapped through a palette, wood, stone (granite / marble / terrazzo),
fabric (weave, plaid, stripes), paper (fibres, ruled lines), printed matter (text lines and logos
drawn with ``cv2.putText`` and filled shapes), and sharp geometric patterns (checks, stripes, dots).
Palettes are saturated, dull or natural. Everything is built from small random grids upsampled
with cv2 (no per-pixel Python loops): a 512² texture takes a few milliseconds.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import cv2
import numpy as np

from datagen.render.draw import hsv

TEXTURE_KINDS = ("noise", "wood", "stone", "fabric", "paper", "print", "pattern")
PALETTE_KINDS = ("saturated", "dull", "natural")
WORDS = (
    "FRESH", "ORGANIC", "SALE", "NEW", "Made in", "Quality", "Kitchen", "Store", "Daily", "Best before", "100%",
    "Lot 4721", "Net wt", "PREMIUM", "EXTRA", "Natural", "Brand", "www.", "No. 9", "Original", "Classic", "Free",
    "Home", "Office", "Coffee", "Tea", "Milk", "Bio", "Eco", "Select", "Pure", "Light", "MAX", "mini", "2024",
)
FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_TRIPLEX,
         cv2.FONT_HERSHEY_PLAIN, cv2.FONT_HERSHEY_SCRIPT_SIMPLEX, cv2.FONT_ITALIC | cv2.FONT_HERSHEY_SIMPLEX)

Palette = list[tuple[float, float, float]]


def random_palette(rng: np.random.Generator, kind: str | None = None, n: int = 4) -> tuple[Palette, str]:
    """``n`` RGB colours: ``saturated`` (strong hues), ``dull`` (greys, low saturation) or
    ``natural`` (browns, greens, off-whites), with a spread of values so light and dark both occur."""
    kind = kind or str(rng.choice(PALETTE_KINDS))
    hue = float(rng.uniform(0, 1))
    colors: Palette = []
    for _ in range(n):
        if kind == "saturated":
            colors.append(hsv(hue + rng.uniform(-0.5, 0.5), rng.uniform(0.65, 1.0), rng.uniform(0.45, 1.0)))
        elif kind == "dull":
            colors.append(hsv(hue + rng.uniform(-0.08, 0.08), rng.uniform(0.0, 0.25), rng.uniform(0.12, 0.95)))
        else:
            colors.append(hsv(rng.uniform(0.05, 0.33), rng.uniform(0.1, 0.6), rng.uniform(0.2, 0.95)))
    return colors, kind


def noise_grid(rng: np.random.Generator, shape: tuple[int, int], cell_px: float) -> np.ndarray:
    """One octave of value noise (h, w) float32: a standard normal grid of cell ``cell_px`` px, bicubic."""
    h, w = shape
    cell = max(1.0, float(cell_px))
    if cell <= 1.5:  # per-pixel grain: no grid to upsample
        return rng.standard_normal((h, w), dtype=np.float32)
    gh, gw = int(np.ceil(h / cell)) + 3, int(np.ceil(w / cell)) + 3
    grid = rng.standard_normal((gh, gw), dtype=np.float32)
    big = cv2.resize(grid, (int(np.ceil(gw * cell)), int(np.ceil(gh * cell))), interpolation=cv2.INTER_CUBIC)
    oy, ox = int(rng.integers(0, max(1, big.shape[0] - h))), int(rng.integers(0, max(1, big.shape[1] - w)))
    return big[oy:oy + h, ox:ox + w]


PYRAMID_CELL_PX = 16.0  # an octave with cells this many px or more is drawn at half resolution (recursively)


def pink_noise(rng: np.random.Generator, shape: tuple[int, int], largest_px: float | None = None, beta: float = 1.0,
               finest_px: float = 2.0) -> np.ndarray:
    """1/f^beta noise (h, w) float32 with zero mean and unit std: octaves of value noise whose
    amplitude grows with their cell size (beta = 1: the amplitude spectrum of natural images).

    Coarse octaves are smooth, so each is drawn on the coarsest grid of a half-resolution pyramid
    where its cells still span ``PYRAMID_CELL_PX / 2`` px or more; the levels are summed coarse to
    fine with one 2x bicubic upsampling each (the cost of about two full-resolution octaves).
    """
    h, w = shape
    cell = float(largest_px or max(h, w) / 2)
    levels: list[np.ndarray] = [np.zeros(shape, np.float32)]  # levels[k]: the octaves drawn at 1 / 2**k
    while cell >= finest_px:
        k = 0
        while cell / 2 ** (k + 1) >= PYRAMID_CELL_PX / 2 and min(h, w) // 2 ** (k + 1) >= 8:
            k += 1
        while len(levels) <= k:
            levels.append(np.zeros((-(-h // 2 ** len(levels)), -(-w // 2 ** len(levels))), np.float32))
        levels[k] += (cell ** beta) * noise_grid(rng, levels[k].shape, cell / 2 ** k)
        cell /= 2.0
    out = levels[-1]
    for finer in reversed(levels[:-1]):
        fh, fw = finer.shape
        up = cv2.resize(out, (2 * out.shape[1], 2 * out.shape[0]), interpolation=cv2.INTER_CUBIC)
        out = cv2.add(finer, up[:fh, :fw])
    out -= out.mean()
    return out / max(float(out.std()), 1e-6)


def colorize(t: np.ndarray, palette: Sequence[tuple[float, float, float]]) -> np.ndarray:
    """Map t (h, w) in [0, 1] through a piecewise-linear palette ramp -> (h, w, 3) float32 (256 levels)."""
    stops = np.asarray(palette, np.float32)
    x = np.linspace(0.0, 1.0, 256, dtype=np.float32) * (len(stops) - 1)
    lut = np.stack([np.interp(x, np.arange(len(stops)), stops[:, c]) for c in range(3)], axis=-1)
    table = np.clip(lut * 255.0 + 0.5, 0, 255).astype(np.uint8).reshape(256, 1, 3)
    levels = cv2.convertScaleAbs(t, alpha=255.0)  # [0, 1] -> uint8, saturating
    out = cv2.LUT(cv2.merge([levels, levels, levels]), table)
    return out.astype(np.float32) * (1.0 / 255.0)


def _squash(n: np.ndarray, contrast: float) -> np.ndarray:
    """Unit-std noise -> [0, 1] with a soft S-curve."""
    return (0.5 + 0.5 * np.tanh(n * contrast)).astype(np.float32)


def _noise_texture(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    beta = float(rng.uniform(0.6, 1.4))
    contrast = float(rng.uniform(0.4, 1.5))
    info.update(beta=round(beta, 3), contrast=round(contrast, 3))
    return colorize(_squash(pink_noise(rng, shape, beta=beta), contrast), pal)


def _wood(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = float(rng.uniform(0, np.pi))
    ring = float(rng.uniform(0.015, 0.08)) * max(h, w)
    across = -math.sin(a) * xx + math.cos(a) * yy  # Python floats: the arrays stay float32
    warp = pink_noise(rng, shape, max(h, w) / 2, 1.2, 4.0) * ring * float(rng.uniform(0.5, 2.0))
    t = 0.5 + 0.5 * np.sin((across + warp) * (2 * np.pi / ring))
    fibre = rng.standard_normal(shape, dtype=np.float32)
    k = max(3, int(ring)) | 1
    fibre = cv2.blur(fibre, (k, 1)) if abs(math.cos(a)) > 0.7 else cv2.blur(fibre, (1, k))
    t = np.clip(t ** float(rng.uniform(1.5, 3.5)) * 0.8 + 0.12 * fibre + 0.1, 0, 1)
    dark = np.asarray(pal[0], np.float32) * 0.6
    light = np.asarray(pal[1], np.float32)
    info.update(ring_px=round(ring, 2), angle_rad=round(a, 3))
    return (dark + (light - dark) * (1 - t)[..., None]).astype(np.float32)


def _stone(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    base = colorize(_squash(pink_noise(rng, shape, beta=1.2), 0.6), pal[:2])
    variant = str(rng.choice(["granite", "marble", "terrazzo"]))
    info["variant"] = variant
    if variant == "granite":
        for color in pal[2:]:
            spots = noise_grid(rng, shape, float(rng.uniform(1.0, 3.0))) > float(rng.uniform(1.0, 1.8))
            base[spots] = color
    elif variant == "marble":
        field = pink_noise(rng, shape, beta=1.5, finest_px=2.0)
        veins = np.exp(-((field % 0.8 - 0.4) / float(rng.uniform(0.02, 0.06))) ** 2)
        base = base * (1 - 0.7 * veins[..., None]) + np.asarray(pal[-1], np.float32) * 0.7 * veins[..., None]
    else:
        cell = float(rng.uniform(3.0, 10.0))
        for color in pal[1:]:
            chips = noise_grid(rng, shape, cell) > float(rng.uniform(1.2, 1.9))
            base[chips] = color
    grain = noise_grid(rng, shape, 1.0)[..., None] * float(rng.uniform(0.02, 0.06))
    return np.clip(base * (1 + grain), 0, 1).astype(np.float32)


def _fabric(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    period = float(rng.uniform(2.0, 6.0))
    weave = (np.sin(xx * (2 * np.pi / period)) * np.sin(yy * (2 * np.pi / period))).astype(np.float32)
    variant = str(rng.choice(["plain", "plaid", "stripes", "knit"]))
    info.update(variant=variant, period_px=round(period, 2))
    if variant == "plaid":
        band = float(rng.uniform(0.03, 0.15)) * max(h, w)
        bx = np.floor(xx / band).astype(np.int32) % len(pal)
        by = np.floor(yy / (band * rng.uniform(0.5, 2.0))).astype(np.int32) % len(pal)
        lut = np.asarray(pal, np.float32)
        img = 0.5 * (lut[bx] + lut[by])
    elif variant == "stripes":
        band = float(rng.uniform(0.02, 0.12)) * max(h, w)
        idx = np.floor((xx if rng.random() < 0.5 else yy) / band).astype(np.int32) % len(pal)
        img = np.asarray(pal, np.float32)[idx]
    elif variant == "knit":
        v = np.abs(((xx / (period * 2) + np.abs(((yy / (period * 3)) % 1.0) - 0.5)) % 1.0) - 0.5)
        img = colorize(v * 2, pal[:2])
    else:
        img = np.broadcast_to(np.asarray(pal[0], np.float32), shape + (3,)).copy()
    mottle = pink_noise(rng, shape, beta=1.0, finest_px=3.0)[..., None] * 0.05
    return np.clip(img * (1 + float(rng.uniform(0.04, 0.15)) * weave[..., None] + mottle), 0, 1).astype(np.float32)


def _paper(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    h, w = shape
    tone = np.asarray(hsv(rng.uniform(0.05, 0.15), rng.uniform(0.0, 0.15), rng.uniform(0.8, 0.98)), np.float32)
    if rng.random() < 0.3:
        tone = np.asarray(pal[0], np.float32) * 0.4 + 0.6
    fibres = cv2.blur(rng.standard_normal(shape, dtype=np.float32), (int(rng.integers(3, 9)) | 1, 1))
    img = tone * (1 + 0.03 * fibres[..., None] + 0.03 * pink_noise(rng, shape, beta=1.0, finest_px=4.0)[..., None])
    variant = str(rng.choice(["plain", "ruled", "grid", "printed"]))
    info["variant"] = variant
    if variant in ("ruled", "grid"):
        step = int(rng.integers(6, 20))
        ink = np.asarray(hsv(rng.uniform(0.55, 0.65), 0.5, 0.75), np.float32)
        lines = np.zeros(shape, np.float32)
        lines[::step] = 0.6
        if variant == "grid":
            lines[:, ::step] = 0.6
        img = img * (1 - lines[..., None]) + ink * lines[..., None]
    elif variant == "printed":
        img = _draw_print(rng, img, pal, info, logos=False)
    return np.clip(img, 0, 1).astype(np.float32)


def _draw_print(rng: np.random.Generator, img: np.ndarray, pal: Palette, info: dict[str, Any], logos: bool = True) -> np.ndarray:
    """Text lines (cv2.putText, random fonts and sizes) and filled logo shapes drawn on ``img``."""
    h, w = img.shape[:2]
    canvas = np.ascontiguousarray(np.clip(img * 255, 0, 255).astype(np.uint8))
    vertical = bool(rng.random() < 0.25)
    if vertical:
        canvas = np.ascontiguousarray(np.transpose(canvas, (1, 0, 2)))
    ch, cw = canvas.shape[:2]
    n_lines = int(rng.integers(2, 9))
    ink = [tuple(int(c * 255) for c in pal[int(rng.integers(0, len(pal)))]) for _ in range(3)]
    if rng.random() < 0.5:
        ink[0] = (int(rng.integers(0, 50)),) * 3
    for _ in range(n_lines):
        font = int(FONTS[int(rng.integers(0, len(FONTS)))])
        scale = float(rng.uniform(0.2, 2.5)) * max(ch, cw) / 256
        thick = max(1, int(round(scale * rng.uniform(0.8, 2.5))))
        text = " ".join(str(rng.choice(WORDS)) for _ in range(int(rng.integers(1, 4))))
        org = (int(rng.integers(-cw // 4, cw)), int(rng.integers(0, ch + ch // 8)))
        cv2.putText(canvas, text, org, font, scale, ink[int(rng.integers(0, len(ink)))], thick, cv2.LINE_AA)
    n_logos = int(rng.integers(1, 4)) if logos else 0
    for _ in range(n_logos):
        color = tuple(int(c * 255) for c in pal[int(rng.integers(0, len(pal)))])
        cx, cy = int(rng.integers(0, cw)), int(rng.integers(0, ch))
        r = int(rng.uniform(0.03, 0.2) * max(ch, cw)) + 1
        shape = int(rng.integers(0, 4))
        if shape == 0:
            cv2.circle(canvas, (cx, cy), r, color, -1, cv2.LINE_AA)
            cv2.circle(canvas, (cx, cy), max(1, int(r * 0.6)), tuple(255 - c for c in color), max(1, r // 6), cv2.LINE_AA)
        elif shape == 1:
            cv2.rectangle(canvas, (cx - r, cy - r // 2), (cx + r, cy + r // 2), color, -1, cv2.LINE_AA)
        elif shape == 2:
            pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
            cv2.fillPoly(canvas, [pts], color, cv2.LINE_AA)
        else:
            k = int(rng.integers(5, 9))
            t = np.linspace(0, 2 * np.pi, 2 * k, endpoint=False)
            rad = np.where(np.arange(2 * k) % 2 == 0, r, r * 0.45)
            pts = np.stack([cx + rad * np.cos(t), cy + rad * np.sin(t)], 1).astype(np.int32)
            cv2.fillPoly(canvas, [pts], color, cv2.LINE_AA)
    info.update(text_lines=n_lines, logos=n_logos, vertical=vertical)
    if vertical:
        canvas = np.transpose(canvas, (1, 0, 2))
    return canvas.astype(np.float32) * (1.0 / 255.0)


def _print(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    ground = np.asarray(pal[-1], np.float32) if rng.random() < 0.5 else np.asarray(hsv(0, 0, rng.uniform(0.85, 1.0)), np.float32)
    img = np.broadcast_to(ground, shape + (3,)).copy()
    if rng.random() < 0.4:  # a printed colour band, as on packaging
        y0 = int(rng.integers(0, shape[0]))
        img[y0:y0 + int(rng.integers(1, max(2, shape[0] // 3)))] = pal[0]
    return _draw_print(rng, img, pal, info, logos=True)


def _pattern(rng: np.random.Generator, shape: tuple[int, int], pal: Palette, info: dict[str, Any]) -> np.ndarray:
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = float(rng.uniform(0, np.pi))
    ca, sa = math.cos(a), math.sin(a)  # Python floats: the arrays stay float32
    u, v = ca * xx + sa * yy, -sa * xx + ca * yy
    period = float(rng.uniform(0.02, 0.2)) * max(h, w)
    variant = str(rng.choice(["checks", "stripes", "dots", "tiles"]))
    info.update(variant=variant, period_px=round(period, 2))
    lut = np.asarray(pal, np.float32)
    if variant == "checks":
        idx = (np.floor(u / period) + np.floor(v / period)).astype(np.int32) % 2
    elif variant == "stripes":
        idx = np.floor(u / period).astype(np.int32) % len(pal)
    elif variant == "dots":
        du, dv = (u % period) - period / 2, (v % period) - period / 2
        idx = (du * du + dv * dv < (period * rng.uniform(0.15, 0.4)) ** 2).astype(np.int32)
    else:
        grout = np.minimum(np.abs((u % period) - period / 2), np.abs((v % period) - period / 2)) > period * 0.45
        idx = np.where(grout, 0, 1 + (np.floor(u / period) * 7 + np.floor(v / period) * 3).astype(np.int32) % (len(pal) - 1))
    img = lut[idx]
    return np.clip(img * (1 + 0.04 * pink_noise(rng, shape, beta=1.0, finest_px=2.0)[..., None]), 0, 1).astype(np.float32)


_MAKERS = {"noise": _noise_texture, "wood": _wood, "stone": _stone, "fabric": _fabric, "paper": _paper, "print": _print,
           "pattern": _pattern}


def random_texture(
    rng: np.random.Generator,
    shape: tuple[int, int],
    kinds: Sequence[str] = TEXTURE_KINDS,
    palette: Palette | None = None,
    detail: float | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """A random photo-statistics texture (h, w, 3) float32 in [0, 1] and its JSON-able parameters.

    ``palette``: the colours to use (default: a random saturated / dull / natural palette).
    ``detail``: amplitude of the per-pixel high-frequency grain added on top (default random 0-0.06).
    """
    h, w = int(shape[0]), int(shape[1])
    if h <= 0 or w <= 0:
        return np.zeros((max(h, 0), max(w, 0), 3), np.float32), {"kind": "empty"}
    kind = str(kinds[int(rng.integers(0, len(kinds)))])
    if palette is None:
        pal, palette_kind = random_palette(rng)
    else:
        pal, palette_kind = list(palette), "given"
    info: dict[str, Any] = {"kind": kind, "palette": palette_kind}
    tex = _MAKERS[kind](rng, (h, w), pal, info)
    amount = float(rng.uniform(0.0, 0.06)) if detail is None else float(detail)
    if amount > 0:
        tex = tex * (1.0 + amount * noise_grid(rng, (h, w), 1.0)[..., None])
    info["detail"] = round(amount, 4)
    return np.clip(tex, 0.0, 1.0).astype(np.float32, copy=False), info
