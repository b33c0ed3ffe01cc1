"""Procedural outpainting: a table-top background made from the prompt dict, under the placed object.

The ``background`` prompt text picks the surface (wood grain, marble, stone, tablecloth, plain),
``style`` the light (warm / cool / dim / bright) and both pick the distractor objects (cups, books,
plates, jars, plants, printed sheets, mats, pens, boards, tins ...), drawn as simple shaded shapes, some
textured, away from the placed object or (``outpaint.clutter_near``) right beside it. With probability
``outpaint.texture_prob`` the table is a photo-statistics texture (datagen.render.textures) instead of
the named surface. Everything is drawn at ``outpaint.work_side`` (at most the canvas side) and
upsampled once.

``outpaint`` returns the full END image: the background composited under ``canvas_end`` with
``canvas_alpha`` (pixels where alpha == 1 are exactly ``canvas_end``). ``background`` returns the
background alone (the same pixels for the same prompt and seed), which is what a START crop with a
different alpha (a pick object that stuck out past the placement object) must be composited on.
"""
from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import cv2
import numpy as np

from datagen.defaults import config_section
from datagen.outpaint.distractors import draw_distractor
from datagen.outpaint.shading import tinted
from datagen.render.draw import hsv, value_noise
from datagen.render.textures import random_palette, random_texture
from datagen.shared_arrays import shared_array
from slotnet.imageio import upsample_linear
from slotnet.sections import build_section, setting

SURFACES = ("wood", "marble", "stone", "cloth", "checkered", "plain")
_SURFACE_WORDS = (
    ("checker", "checkered"), ("gingham", "checkered"), ("marble", "marble"), ("granite", "stone"),
    ("stone", "stone"), ("concrete", "stone"), ("slate", "stone"), ("cloth", "cloth"), ("linen", "cloth"),
    ("fabric", "cloth"), ("walnut", "wood"), ("oak", "wood"), ("wood", "wood"), ("pine", "wood"),
    ("bamboo", "wood"), ("white", "plain"), ("plain", "plain"), ("laminate", "plain"),
)
_DISTRACTOR_WORDS = (
    ("mug", "cup"), ("cup", "cup"), ("coffee", "cup"), ("plate", "plate"), ("dish", "plate"), ("book", "book"),
    ("notebook", "book"), ("magazine", "book"), ("jar", "jar"), ("bottle", "jar"), ("vase", "plant"),
    ("plant", "plant"), ("flower", "plant"), ("bowl", "bowl"), ("fruit", "bowl"), ("towel", "towel"),
    ("napkin", "towel"), ("stapler", "box"), ("toaster", "box"), ("box", "box"), ("phone", "box"),
)
DISTRACTORS = ("cup", "plate", "book", "jar", "plant", "bowl", "towel", "box", "sheet", "mat", "pen", "board", "tin")
TEXTURED = ("sheet", "mat", "board", "box", "book", "towel", "tin")  # kinds drawn with a texture when textured
TEXTURE_POOL_PIXELS = 1 << 22  # cached textures per work size: this many pixels (uint8 RGB: 12 MiB)


def texture_pool_size(n: int) -> int:
    """How many cached surface textures of side ``n`` a process keeps (16 to 256)."""
    return int(max(16, min(256, TEXTURE_POOL_PIXELS // max(1, n * n))))


@functools.lru_cache(maxsize=256)
def _texture_tile(n: int, variant: int) -> np.ndarray:
    """A photo-statistics texture (n, n, 3) uint8 from a fixed seed per (n, variant), cached: the
    costly part of a textured table, so each build makes each one once (shared between its worker
    processes; the same bytes everywhere)."""
    def make() -> np.ndarray:
        tex, _ = random_texture(np.random.default_rng(_text_seed(f"texture/{n}/{variant}")), (n, n))
        return cv2.convertScaleAbs(tex, alpha=255.0)

    out = shared_array(f"texture-{n}-{variant}", make)
    out.setflags(write=False)
    return out


def _pool_pick(rng: np.random.Generator) -> dict[str, Any]:
    """A window of a pooled texture (JSON-able): which texture, turned how (one of the 8 turns and
    mirrorings of the square), with which channel order and where (fractions of the free range)."""
    return {"variant": int(rng.integers(0, 1 << 30)), "turn": int(rng.integers(0, 8)),
            "channels": [int(c) for c in rng.permutation(3)],
            "u": round(float(rng.random()), 6), "v": round(float(rng.random()), 6)}


def _turned(tile: np.ndarray, turn: int) -> np.ndarray:
    """One of the 8 symmetries of the square (0: as is): a view, no copy."""
    tile = np.rot90(tile, turn % 4)
    return tile[:, ::-1] if turn >= 4 else tile


def _pool_window(pick: dict[str, Any], n: int, shape: tuple[int, int]) -> np.ndarray:
    """(h, w, 3) float32 window of the pooled texture ``pick`` of side ``n`` (h, w <= n): a wall, a
    printed sheet, a mat; cut from the cache so a textured distractor costs no texture synthesis."""
    h, w = shape
    tile = _turned(_texture_tile(n, pick["variant"] % texture_pool_size(n)), pick["turn"])
    y0, x0 = int(pick["v"] * (n - h + 1)), int(pick["u"] * (n - w + 1))
    return tile[y0:y0 + h, x0:x0 + w][..., pick["channels"]].astype(np.float32) * (1.0 / 255.0)


def _flipped(image: np.ndarray, flip_y: bool, flip_x: bool) -> np.ndarray:
    """``image`` flipped up-down and/or left-right: a contiguous copy (cv2.flip), or itself."""
    if not (flip_y or flip_x):
        return image
    return cv2.flip(image, -1 if flip_y and flip_x else (0 if flip_y else 1))


def _text_seed(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "big") >> 1


def _find(text: str, table: tuple[tuple[str, str], ...]) -> list[str]:
    """Matches of the word table in order of appearance in ``text`` (deduplicated)."""
    hits = sorted((text.find(word), value) for word, value in table if word in text)
    return list(dict.fromkeys(value for _, value in hits))


PATTERN_VARIANTS = 6  # cached grey patterns per surface (x 4 flips x colours per call)


@functools.lru_cache(maxsize=8)
def _centred_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) coordinates in [-0.5, 0.5) of an n x n grid (cached; read-only)."""
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32) / n - 0.5
    xx.setflags(write=False)
    yy.setflags(write=False)
    return xx, yy


def _smooth_noise(rng: np.random.Generator, n: int, cell_px: float, octaves: int) -> np.ndarray:
    """``value_noise`` (n, n) of large cells, drawn on a quarter-resolution grid and upsampled once
    (its finest octave still spans several px there, so the upsampled field is just as smooth)."""
    small = max(8, n // 4)
    field = value_noise(rng, (small, small), cell_px * small / n, octaves)
    return cv2.resize(field, (n, n), interpolation=cv2.INTER_CUBIC)


@functools.lru_cache(maxsize=64)
def _pattern(surface: str, n: int, variant: int) -> np.ndarray:
    """A grey (n, n) float32 pattern around 1.0 for ``surface`` (checkered: (n, n, 3) colour weights).

    Generated once per build (shared between its workers) from a fixed seed per (surface, variant),
    so the background of a given prompt and seed is the same in every process; cached because it is
    the costly part.
    """
    out = shared_array(f"pattern-{surface}-{n}-{variant}", functools.partial(_draw_pattern, surface, n, variant))
    out.setflags(write=False)
    return out


def _draw_pattern(surface: str, n: int, variant: int) -> np.ndarray:
    """:func:`_pattern`, drawn."""
    rng = np.random.default_rng(_text_seed(f"{surface}/{n}/{variant}"))
    shape = (n, n)
    axis = np.arange(n, dtype=np.float32) / n
    yy, xx = axis[:, None], axis[None, :]  # broadcast: a row and a column, not two n x n grids
    if surface == "wood":
        a = math.radians(rng.uniform(-25, 25))  # Python floats: the arrays stay float32
        period = rng.uniform(0.02, 0.05)
        plank = rng.uniform(0.14, 0.25)
        across = -math.sin(a) * xx + math.cos(a) * yy
        along = math.cos(a) * xx + math.sin(a) * yy
        # each plank has its own grain phase; the grain wavers gently along the plank
        plank_index = np.floor(across / plank)
        # the phase hash of each plank, on its few whole plank numbers, then looked up: the same
        # float32 ops on the same values as over the whole grid (sin of 262K floats: most of the pattern's cost)
        first = float(plank_index.min())
        planks = np.arange(first, float(plank_index.max()) + 1.0, dtype=np.float32)
        phase = ((np.sin(planks * 12.9898) * 43758.5453) % 1.0)[(plank_index - first).astype(np.intp)]
        warp = _smooth_noise(rng, n, n / 3, 2) * period * 0.6 + np.sin(along * rng.uniform(4, 9) + phase * 6.28) * period * 0.3
        t = 0.5 + 0.5 * np.sin((across + warp) * (2 * np.pi / period) + phase * 6.28)
        streaks = cv2.blur(rng.standard_normal(shape, dtype=np.float32), (15, 1))
        seams = (np.abs(((across / plank) % 1.0) - 0.5) > 0.493).astype(np.float32)
        tone = 1.0 + 0.08 * (phase - 0.5)
        out = (0.8 + 0.2 * (1 - t ** 3) + 0.035 * streaks) * tone * (1 - 0.35 * seams)
    elif surface == "marble":
        field = _smooth_noise(rng, n, n / 3, 4)
        veins = np.exp(-((field % 0.5 - 0.25) / 0.012) ** 2)  # thin veins along the field's level sets
        fade = np.clip(_smooth_noise(rng, n, n / 4, 2) * 1.5 + 0.3, 0, 1)  # veins fade in and out
        cloud = _smooth_noise(rng, n, n / 6, 3)
        out = 0.96 + 0.04 * cloud - 0.3 * veins * fade
    elif surface == "stone":
        out = 1.0 + 0.12 * value_noise(rng, shape, n / 20, 3) + 0.06 * value_noise(rng, shape, 1.5, 1)
    elif surface in ("cloth", "checkered"):
        weave = 1.0 + np.sin(xx * n * 2.2) * np.sin(yy * n * 2.2) * 0.04 + 0.04 * value_noise(rng, shape, n / 10, 2)
        if surface == "checkered":
            period = rng.uniform(0.04, 0.08)
            bands = (np.floor(xx / period) % 2 + np.floor(yy / period) % 2) * 0.5  # 0, 0.5 or 1
            # gingham colour = light (1 - b) + base b (1.25 where b < 1), times the weave: linear in
            # these 3 channels (see _surface), so one cv2.transform colours it
            full = bands == 1
            out = np.stack([weave * ~full, weave * bands * ~full, weave * full], axis=-1)
        else:
            out = weave
    else:
        out = 1.0 + 0.03 * value_noise(rng, shape, n / 8, 2)
    return np.ascontiguousarray(out, dtype=np.float32)


OCCUPANCY_GRID = 64  # distractors keep clear of the placed object on a grid of this many cells a side


def occupied_cells(canvas_alpha: np.ndarray | None, box: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """bool (64, 64): the grid cells the canvas alpha covers (area mean > 0.005). ``box``: where the
    alpha can be non-zero; on a side that is a multiple of 64 only the cells over it are resized:
    each cell is its own 16² (etc.) block mean, so they are the same floats as the whole frame's."""
    grid = OCCUPANCY_GRID
    if canvas_alpha is None or not canvas_alpha.size:
        return np.zeros((grid, grid), bool)
    alpha = canvas_alpha.astype(np.float32, copy=False)
    h, w = alpha.shape
    if box is None or h % grid or w % grid:
        return cv2.resize(alpha, (grid, grid), interpolation=cv2.INTER_AREA) > 0.005
    ky, kx = h // grid, w // grid
    x0, y0 = max(0, box[0]) // kx, max(0, box[1]) // ky
    x1, y1 = min(grid, -(-box[2] // kx)), min(grid, -(-box[3] // ky))
    cells = np.zeros((grid, grid), np.float32)
    if x1 > x0 and y1 > y0:
        cells[y0:y1, x0:x1] = cv2.resize(alpha[y0 * ky:y1 * ky, x0 * kx:x1 * kx], (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return cells > 0.005


@dataclass(frozen=True)
class OutpaintRandomization:
    """The ``outpaint.*`` keys of the procedural backgrounds (defaults: datagen/defaults.yaml only)."""

    work_side: int = setting(lo=64)  # drawn at min(canvas.size, this) px, then upsampled
    texture_prob: float = setting(lo=0.0, hi=1.0)  # tables (walls, distractors) with a photo-statistics texture
    distractors: tuple[int, int] = setting(lo=0, hi=32, pair=True)  # distractor objects on the table
    clutter_near: float = setting(lo=0.0, hi=1.0)  # share of distractors allowed right beside the placed object

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any] | None) -> "OutpaintRandomization":
        """From a datagen config (its ``outpaint`` section over the defaults' one; ``None``: the
        defaults); one-line :class:`UserError` naming the key on a bad value."""
        return build_section(cls, config_section(cfg, "outpaint"), "outpaint")


class ProceduralOutpaint:
    """Table textures, gradients, light and distractor objects from the prompt dict; no weights."""

    name: ClassVar[str] = "procedural"
    priority: ClassVar[int] = 10
    auto: ClassVar[bool] = True

    @classmethod
    def available(cls, cfg: Any, context: dict) -> tuple[bool, str]:
        return True, "procedural table-top backgrounds (always available)"

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg
        settings = OutpaintRandomization.from_config(cfg)
        self.work_side = settings.work_side
        self.texture_prob = settings.texture_prob
        self.distractors = settings.distractors
        self.clutter_near = settings.clutter_near

    def work_size(self, size: int) -> int:
        """Side of the grid the background is drawn on (then upsampled to ``size``)."""
        return int(min(size, self.work_side))  # work_side >= 64 (OutpaintRandomization)

    # ------------------------------------------------------------------------------------------
    def scene_params(self, size: int, canvas_alpha: np.ndarray | None, prompt: dict[str, str], seed: int,
                     alpha_box: tuple[int, int, int, int] | None = None) -> dict[str, Any]:
        """Every choice of the background (JSON-able): surface, colours, light, distractors.
        ``alpha_box``: (x0, y0, x1, y1), when known, outside which ``canvas_alpha`` is 0."""
        rng = np.random.default_rng(seed)
        background = str(prompt.get("background", "")).lower()
        style = str(prompt.get("style", "")).lower()
        surfaces = _find(background, _SURFACE_WORDS)
        surface = surfaces[0] if surfaces else str(rng.choice(SURFACES))
        if surface == "cloth" and "check" in background:
            surface = "checkered"
        tint = (1.0, 1.0, 1.0)
        if "warm" in style or "cozy" in style or "evening" in style:
            tint = (1.06, 1.0, 0.9)
        elif "cool" in style:
            tint = (0.93, 0.98, 1.06)
        brightness = 0.8 if "dim" in style else (1.08 if "bright" in style else 1.0)
        names = _find(background, _DISTRACTOR_WORDS)
        lo, hi = self.distractors
        count = int(rng.integers(lo, hi + 1))
        names += [str(n) for n in rng.choice(DISTRACTORS, size=max(0, count - len(names)))]
        names = names[:count]
        wall = ("wall" in background or "window" in background or rng.random() < 0.3) and ("top-down" not in style)
        light_dir = float(rng.uniform(0, 2 * np.pi))
        params: dict[str, Any] = {
            "surface": surface,
            "base_color": [round(c, 4) for c in self._surface_color(surface, rng)],
            "accent_color": [round(c, 4) for c in hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.7), rng.uniform(0.5, 0.9))],
            "pattern_variant": int(rng.integers(0, PATTERN_VARIANTS)),
            "flip": [bool(rng.random() < 0.5), bool(rng.random() < 0.5)],
            "tint": list(tint),
            "brightness": brightness,
            "light_dir_rad": round(light_dir, 4),
            "light_falloff": round(float(rng.uniform(0.1, 0.3)), 4),
            "vignette": round(float(rng.uniform(0.1, 0.3)), 4),
            "wall": bool(wall),
            "wall_frac": round(float(rng.uniform(0.12, 0.3)), 4),
            "wall_color": [round(c, 4) for c in hsv(rng.uniform(0.05, 0.15), rng.uniform(0.0, 0.2), rng.uniform(0.75, 0.95))],
            "distractors": self._place(names, size, occupied_cells(canvas_alpha, alpha_box), rng, self.clutter_near,
                                       self.texture_prob),
        }
        # a photo-statistics texture instead of the named surface pattern (the name stays recorded)
        textured = self.texture_prob > 0 and rng.random() < self.texture_prob
        n = self.work_size(size)
        params["texture"] = None if not textured else {
            "variant": int(rng.integers(0, texture_pool_size(n))),
            "transpose": bool(rng.random() < 0.5),
            "gains": [round(float(g), 4) for g in rng.uniform(0.75, 1.2, 3)],
            "channels": [int(c) for c in rng.permutation(3)],
        }
        params["wall_texture"] = _pool_pick(rng) if params["wall"] and rng.random() < self.texture_prob else None
        return params

    @staticmethod
    def _surface_color(surface: str, rng: np.random.Generator) -> tuple[float, float, float]:
        u = rng.uniform
        return {
            "wood": hsv(u(0.06, 0.1), u(0.35, 0.65), u(0.35, 0.8)),
            "marble": hsv(u(0.0, 1.0), u(0.0, 0.05), u(0.85, 0.95)),
            "stone": hsv(u(0.0, 1.0), u(0.0, 0.08), u(0.35, 0.65)),
            "cloth": hsv(u(0.0, 1.0), u(0.2, 0.6), u(0.5, 0.85)),
            "checkered": hsv(float(rng.choice([0.0, 0.6, 0.33])), u(0.5, 0.8), u(0.55, 0.8)),
            "plain": hsv(u(0.0, 1.0), u(0.0, 0.12), u(0.75, 0.95)),
        }[surface]

    @staticmethod
    def _place(names: list[str], size: int, occupied: np.ndarray, rng: np.random.Generator,
               near: float = 0.0, texture_prob: float = 0.0) -> list[dict[str, Any]]:
        """Distractor positions (fractions of the side). A distractor keeps clear of the placed object
        (``occupied``: :func:`occupied_cells`) unless drawn ``near`` (probability): then it may lie
        right beside it or partly under it (the opaque foreground covers it, so it never changes
        what START or END show of the object)."""
        grid = OCCUPANCY_GRID
        placed: list[dict[str, Any]] = []
        for name in names:
            radius = float(rng.uniform(0.04, 0.14))
            close = bool(near > 0 and rng.random() < near)
            for _ in range(30):
                x, y = float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.05, 1.0))
                r_cells = int(np.ceil((radius + 0.03) * grid))
                cx, cy = int(x * grid), int(y * grid)
                window = occupied[max(0, cy - r_cells):cy + r_cells + 1, max(0, cx - r_cells):cx + r_cells + 1]
                clear_of_others = all(math.hypot(x - d["x"], y - d["y"]) > radius + d["r"] + 0.02 for d in placed)
                if (close or not window.any()) and clear_of_others:
                    palette, _ = random_palette(rng, n=1)
                    textured = name in TEXTURED and texture_prob > 0 and rng.random() < texture_prob
                    placed.append({"kind": name, "x": round(x, 4), "y": round(y, 4), "r": round(radius, 4),
                                   "angle": round(float(rng.uniform(0, 180)), 2), "color": [round(c, 4) for c in palette[0]],
                                   "near": close, "texture": _pool_pick(rng) if textured else None})
                    break
        return placed

    # ------------------------------------------------------------------------------------------
    def background(
        self, size: int, canvas_alpha: np.ndarray | None, prompt: dict[str, str], seed: int,
        alpha_box: tuple[int, int, int, int] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The background alone, (size, size, 3) uint8, and its parameters (``alpha_box``: see
        :meth:`scene_params`)."""
        params = self.scene_params(size, canvas_alpha, prompt, seed, alpha_box)
        work = self.work_size(size)
        img = self._surface(params, work)
        for d in params["distractors"]:
            self._distractor(img, d, work, params)
        # the room's light falls on the distractors too; lit, scaled to grey levels and saturated in one pass
        small = cv2.multiply(img, self._lighting(params, work), scale=255.0, dtype=cv2.CV_8U)
        return upsample_linear(small, size, size), params

    def outpaint(
        self, canvas_end: np.ndarray, canvas_alpha: np.ndarray, prompt: dict[str, str], seed: int
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Full END image (S, S, 3) uint8: the background under ``canvas_end`` by ``canvas_alpha``."""
        size = canvas_end.shape[0]
        out_bg, params = self.background(size, canvas_alpha, prompt, seed)
        bg = out_bg
        alpha = canvas_alpha.astype(np.float32, copy=False)
        out = bg  # a fresh array: composite in place
        x, y, w, h = cv2.boundingRect(cv2.compare(alpha, 0.0, cv2.CMP_GT))
        if w and h:  # blend only where the foreground is
            a = alpha[y:y + h, x:x + w]
            fg = canvas_end[y:y + h, x:x + w]
            patch = cv2.blendLinear(fg, out[y:y + h, x:x + w], a, 1.0 - a)
            # where the foreground is opaque, keep its pixels bit for bit
            cv2.copyTo(fg, cv2.compare(a, 1.0, cv2.CMP_GE), patch)
            out[y:y + h, x:x + w] = patch
        info = {"backend": self.name, "model": None, "surface": params["surface"], "textured": params["texture"] is not None,
                "wall": params["wall"],
                "distractors": [d["kind"] for d in params["distractors"]], "params": params}
        return out, info

    # ------------------------------------------------------------------------------------------
    @staticmethod
    def _surface(p: dict[str, Any], n: int) -> np.ndarray:
        """(n, n, 3) float32 surface: a cached grey pattern (or texture), flipped and coloured per call."""
        flip_y, flip_x = p["flip"]
        base = np.asarray(p["base_color"], np.float32)
        texture = p.get("texture")
        if texture is not None:  # a cached photo-statistics texture, turned and recoloured per call
            tile = _texture_tile(n, texture["variant"])
            tile = _flipped(cv2.transpose(tile) if texture["transpose"] else tile, flip_y, flip_x)
            # output channel c = input channel channels[c] x gains[c] / 255, in one pass
            recolour = np.zeros((3, 3), np.float32)
            recolour[np.arange(3), texture["channels"]] = np.asarray(texture["gains"], np.float32) / 255.0
            img = cv2.transform(tile.astype(np.float32), recolour)
        else:
            pattern = _flipped(_pattern(p["surface"], n, p["pattern_variant"]), flip_y, flip_x)
            if p["surface"] == "checkered":
                # gingham: the pattern's channels weigh the light cloth, the half band and the full band
                light = np.float32([0.96, 0.95, 0.92])
                img = cv2.transform(pattern, np.stack([light, 1.25 * base - light, base], axis=1))
            else:
                img = tinted(pattern, base)  # grey pattern x base colour
        img = np.ascontiguousarray(img, dtype=np.float32)
        if p["wall"]:
            horizon = int(p["wall_frac"] * n)
            ramp = (0.92 + 0.08 * np.arange(horizon, dtype=np.float32) / max(horizon, 1))[:, None, None]
            if p.get("wall_texture") is not None and horizon > 0:
                img[:horizon] = _pool_window(p["wall_texture"], n, (horizon, n)) * ramp
            else:
                img[:horizon] = np.asarray(p["wall_color"], np.float32) * ramp
            img[horizon:horizon + max(1, n // 200)] *= 0.6  # the table's back edge
        return img

    @staticmethod
    def _lighting(p: dict[str, Any], n: int) -> np.ndarray:
        """The room's light, (n, n, 3) float32: directional fall-off, vignette, brightness and colour
        tint (computed coarse: it is smooth)."""
        coarse = 32
        xx, yy = _centred_grid(coarse)
        a = p["light_dir_rad"]
        ramp = 1.0 + p["light_falloff"] * 2.0 * (np.cos(a) * xx + np.sin(a) * yy)
        vignette = 1.0 - p["vignette"] * 2.0 * (xx * xx + yy * yy)
        gain = ((ramp * vignette * p["brightness"])[..., None] * np.asarray(p["tint"])).astype(np.float32)
        return upsample_linear(gain, n, n)  # tint folded in

    @staticmethod
    def _distractor(img: np.ndarray, d: dict[str, Any], n: int, p: dict[str, Any]) -> None:
        """Draw one distractor (shaded shapes + soft shadow) in a local window of ``img``."""
        texture = None if d.get("texture") is None else functools.partial(_pool_window, d["texture"], n)
        draw_distractor(img, d, n, p["light_dir_rad"], texture)

BACKEND = ProceduralOutpaint
