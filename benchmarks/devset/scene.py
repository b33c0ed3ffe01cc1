"""A small layered renderer for table-top scenes seen by a pinhole camera (the dev set's own geometry).

World: the table is the plane z = 0, z points up, units are arbitrary ("cm"). Every visible surface
is a horizontal slice: an RGBA canvas (premultiplied, float32) placed at height ``z`` by a canvas ->
plane affine. The camera is above everything, so along any ray a higher slice is nearer: drawing the
slices in increasing z (painter's algorithm) is exact. Solids are stacks of slices:

* a prism (pick object, distractor): filled side slices from its base to its top, then the top face;
* a tray: thin bands just inside its outline (outer walls) from 0 to its height, its wells as a floor
  slice plus thin bands just outside each hole (inner walls), then the top face with the holes cut.

Each slice is warped only into the bounding box of its projection (``cv2.warpPerspective`` on a ROI).
Slices may carry a tag; the renderer keeps the visible coverage of each tag, so an object mask is
what the camera sees of the object (the rim of a well hides its lower part).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from benchmarks.devset.assets import Photo

# ------------------------------------------------------------------------------------------- camera


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


@dataclass
class Camera:
    """Pinhole camera: ``x ~ K (R X + t)`` for world points X; image of ``size`` x ``size`` pixels."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: int

    @classmethod
    def looking_at(cls, target: np.ndarray, distance: float, tilt_deg: float, azimuth_deg: float,
                   fov_deg: float, size: int) -> Camera:
        """A camera ``distance`` away from the plane point ``target``, tilted ``tilt_deg`` off top-down.

        At tilt 0 it looks straight down; the tilt turns the view about the image x axis so that the
        top of the image sees farther; ``azimuth_deg`` turns the world about the vertical.
        """
        focal = (size / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        K = np.array([[focal, 0, size / 2.0], [0, focal, size / 2.0], [0, 0, 1]], dtype=np.float64)
        down = np.diag([1.0, -1.0, -1.0])  # camera x = world x, camera y = -world y, forward = -z
        R = _rot_x(-math.radians(tilt_deg)) @ down @ _rot_z(math.radians(azimuth_deg))
        forward = R.T @ np.array([0.0, 0.0, 1.0])
        centre = np.array([target[0], target[1], 0.0]) - distance * forward
        t = -R @ centre
        return cls(K, R, t, size)

    def homography(self, z: float) -> np.ndarray:
        """3x3 map of plane points (X, Y, 1) at height ``z`` to image pixels (homogeneous)."""
        return self.K @ np.column_stack([self.R[:, 0], self.R[:, 1], self.R[:, 2] * z + self.t])

    def project(self, points: np.ndarray, z: float = 0.0) -> np.ndarray:
        """(N, 2) plane points at height z -> (N, 2) pixels."""
        return apply_h(self.homography(z), points)

    def unproject(self, pixels: np.ndarray, z: float = 0.0) -> np.ndarray:
        """(N, 2) pixels -> (N, 2) plane points at height z."""
        return apply_h(np.linalg.inv(self.homography(z)), pixels)

    def scale_at(self, point: np.ndarray, z: float = 0.0) -> float:
        """Pixels per plane unit near ``point`` (square root of the local area magnification)."""
        eps = 1e-3
        p = np.array([point, point + [eps, 0], point + [0, eps]], dtype=np.float64)
        q = self.project(p, z)
        jac = np.column_stack([(q[1] - q[0]) / eps, (q[2] - q[0]) / eps])
        return math.sqrt(abs(np.linalg.det(jac)))


def apply_h(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    homog = np.column_stack([pts, np.ones(len(pts))]) @ H.T
    return homog[:, :2] / homog[:, 2:3]


def affine(angle: float = 0.0, scale: float = 1.0, tx: float = 0.0, ty: float = 0.0) -> np.ndarray:
    """3x3 rotation-scale-translation."""
    c, s = math.cos(angle) * scale, math.sin(angle) * scale
    return np.array([[c, -s, tx], [s, c, ty], [0, 0, 1]], dtype=np.float64)


# ------------------------------------------------------------------------------------------- shapes


def rounded_rect(width: float, height: float, radius: float, per_corner: int = 8) -> np.ndarray:
    """(N, 2) outline centred on the origin, counter-clockwise."""
    radius = min(radius, width / 2 - 1e-6, height / 2 - 1e-6)
    hx, hy = width / 2 - radius, height / 2 - radius
    points = []
    for cx, cy, start in ((hx, hy, 0.0), (-hx, hy, 90.0), (-hx, -hy, 180.0), (hx, -hy, 270.0)):
        for a in np.linspace(math.radians(start), math.radians(start + 90), per_corner):
            points.append((cx + radius * math.cos(a), cy + radius * math.sin(a)))
    return np.array(points, dtype=np.float64)


def ellipse(rx: float, ry: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([rx * np.cos(a), ry * np.sin(a)])


def blob(radius: float, rng: np.random.Generator, harmonics: int = 4, roughness: float = 0.18, n: int = 72) -> np.ndarray:
    """A smooth star-shaped outline: radius modulated by a few random Fourier terms."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = np.ones_like(a)
    for k in range(2, 2 + harmonics):
        r += rng.uniform(-roughness, roughness) / (k - 1) * np.cos(k * a + rng.uniform(0, 2 * math.pi))
    return np.column_stack([radius * r * np.cos(a), radius * r * np.sin(a)])


def convex_polygon(radius: float, rng: np.random.Generator, corners: int) -> np.ndarray:
    a = np.sort(rng.uniform(0, 2 * math.pi, corners))
    r = radius * rng.uniform(0.75, 1.0, corners)
    pts = np.column_stack([r * np.cos(a), r * np.sin(a)]).astype(np.float32)
    return cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)


def polygon_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def transform(points: np.ndarray, M: np.ndarray) -> np.ndarray:
    return apply_h(M, points)


# ------------------------------------------------------------------------------------------ canvases


@dataclass
class Canvas:
    """An RGBA premultiplied float32 canvas (H, W, 4) and its canvas-px -> plane affine."""

    rgba: np.ndarray
    to_plane: np.ndarray


class CanvasFrame:
    """Pixel grid covering some plane polygons at ``ppu`` pixels per unit, ``pad`` pixels of margin."""

    def __init__(self, polygons: list[np.ndarray], ppu: float, pad: int = 4, max_side: int = 2048) -> None:
        pts = np.concatenate(polygons, axis=0)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        extent = float(max(hi - lo))
        ppu = min(ppu, (max_side - 2 * pad) / max(extent, 1e-6))
        self.ppu = ppu
        self.origin = lo - pad / ppu
        self.width = int(math.ceil((hi[0] - lo[0]) * ppu)) + 2 * pad
        self.height = int(math.ceil((hi[1] - lo[1]) * ppu)) + 2 * pad
        # pixel centres: canvas px (u, v) <-> plane origin + (u + 0.5, v + 0.5) / ppu
        self.to_plane = affine(scale=1.0 / ppu, tx=self.origin[0] + 0.5 / ppu, ty=self.origin[1] + 0.5 / ppu)

    def to_px(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points) - self.origin) * self.ppu - 0.5

    def mask(self, polygon: np.ndarray, holes: list[np.ndarray] = ()) -> np.ndarray:
        """Antialiased coverage (H, W) float32 in [0, 1] of ``polygon`` minus ``holes``."""
        shift = 4
        out = np.zeros((self.height, self.width), np.uint8)
        cv2.fillPoly(out, [np.round(self.to_px(polygon) * (1 << shift)).astype(np.int32)], 255, cv2.LINE_AA, shift)
        for hole in holes:
            cv2.fillPoly(out, [np.round(self.to_px(hole) * (1 << shift)).astype(np.int32)], 0, cv2.LINE_AA, shift)
        return out.astype(np.float32) / 255.0

    def canvas(self, color: np.ndarray, alpha: np.ndarray) -> Canvas:
        """``color`` (H, W, 3) float in [0, 1] and coverage (H, W) -> premultiplied canvas."""
        rgba = np.empty((self.height, self.width, 4), np.float32)
        rgba[..., :3] = color * alpha[..., None]
        rgba[..., 3] = alpha
        return Canvas(rgba, self.to_plane)


def band(frame: CanvasFrame, polygon: np.ndarray, width_px: float, outside: bool) -> np.ndarray:
    """Coverage of a thin band along ``polygon``'s outline, just outside (or inside) it."""
    inside = frame.mask(polygon)
    radius = max(1, int(round(width_px)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    if outside:
        return np.clip(cv2.dilate(inside, kernel) - inside, 0, 1)
    return np.clip(inside - cv2.erode(inside, kernel), 0, 1)


# ------------------------------------------------------------------------------------------ textures


def texture_patch(photo: Photo, shape: tuple[int, int], rng: np.random.Generator,
                  scale: float = 1.0, angle: float | None = None) -> np.ndarray:
    """A (H, W, 3) float32 [0, 1] crop of ``photo``: random position, rotation, ``scale`` photo px per canvas px."""
    h, w = shape
    src = photo.image
    sh, sw = src.shape[:2]
    angle = rng.uniform(0, 2 * math.pi) if angle is None else angle
    cx, cy = rng.uniform(0.2 * sw, 0.8 * sw), rng.uniform(0.2 * sh, 0.8 * sh)
    c, s = math.cos(angle) * scale, math.sin(angle) * scale
    # canvas (u, v) -> photo: centre of the canvas lands on (cx, cy)
    M = np.array([[c, -s, cx - c * w / 2 + s * h / 2], [s, c, cy - s * w / 2 - c * h / 2]], dtype=np.float64)
    patch = cv2.warpAffine(src, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT_101)
    return patch.astype(np.float32) / 255.0


def color_shift(image: np.ndarray, rng: np.random.Generator, hue_deg: float = 12.0, sat: tuple[float, float] = (0.7, 1.25),
                value: tuple[float, float] = (0.75, 1.15), contrast: tuple[float, float] = (0.8, 1.15)) -> np.ndarray:
    """Random hue rotation, saturation, brightness and contrast of a float [0, 1] RGB image."""
    hsv = cv2.cvtColor(np.clip(image, 0, 1).astype(np.float32), cv2.COLOR_RGB2HSV)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-hue_deg, hue_deg)) % 360.0
    hsv[..., 1] = np.clip(hsv[..., 1] * rng.uniform(*sat), 0, 1)
    out = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    mean = out.mean(axis=(0, 1), keepdims=True)
    out = (out - mean) * rng.uniform(*contrast) + mean
    return np.clip(out * rng.uniform(*value), 0, 1).astype(np.float32)


def table_view(camera: Camera, photo: Photo, rng: np.random.Generator) -> np.ndarray:
    """The table top: ``photo`` mapped onto the plane z = 0 and seen through the camera."""
    n = camera.size
    centre = camera.unproject(np.array([[n / 2, n / 2]]))[0]
    px_per_unit = camera.scale_at(centre)
    tex_scale = px_per_unit * rng.uniform(0.5, 1.6)  # photo px per plane unit
    A = affine(float(rng.uniform(0, 2 * math.pi)), tex_scale, rng.uniform(0.3, 0.7) * photo.image.shape[1],
               rng.uniform(0.3, 0.7) * photo.image.shape[0]) @ affine(tx=-centre[0], ty=-centre[1])
    image_to_photo = A @ np.linalg.inv(camera.homography(0.0))
    out = cv2.warpPerspective(photo.image, image_to_photo, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REFLECT_101)
    return color_shift(out.astype(np.float32) / 255.0, rng, hue_deg=10.0, value=(0.6, 1.1))


def wall_behind(n: int, edge_row: float, photo: Photo, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A photograph behind the table's far edge (rows above ``edge_row``), straight alpha."""
    h, w = photo.image.shape[:2]
    crop = rng.uniform(0.4, 0.9)
    ch, cw = int(h * crop), int(w * crop)
    y, x = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    wall = cv2.resize(photo.image[y:y + ch, x:x + cw], (n, n), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    wall = color_shift(wall, rng, hue_deg=5.0, value=(0.5, 0.9))
    rows = np.arange(n, dtype=np.float32)[:, None] + 0.5
    alpha = np.clip(edge_row - rows, 0, 1) * np.ones((1, n), np.float32)
    wall[np.abs(rows[:, 0] - edge_row) < max(1.0, n / 200)] *= 0.35  # the table's dark edge
    return wall, alpha


# ------------------------------------------------------------------------------------------ renderer


class Renderer:
    """Accumulates slices into a (size, size, 3) float32 linear image; keeps per-tag visible coverage."""

    def __init__(self, camera: Camera, tags: tuple[str, ...] = ()) -> None:
        self.camera = camera
        n = camera.size
        self.image = np.zeros((n, n, 3), np.float32)
        self.coverage = {tag: np.zeros((n, n), np.float32) for tag in tags}
        self._homographies: dict[float, np.ndarray] = {}

    def _h(self, z: float) -> np.ndarray:
        if z not in self._homographies:
            self._homographies[z] = self.camera.homography(z)
        return self._homographies[z]

    def fill(self, color: np.ndarray) -> None:
        """Set the whole image (H, W, 3) float32: the background everything else is drawn over."""
        self.image[...] = color

    def draw(self, canvas: Canvas, z: float, tag: str | None = None) -> None:
        """Composite ``canvas`` placed at height ``z`` (premultiplied "over")."""
        H = self._h(z) @ canvas.to_plane
        h, w = canvas.rgba.shape[:2]
        corners = apply_h(H, np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]]))
        n = self.camera.size
        x0, y0 = np.floor(corners.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(corners.max(axis=0)).astype(int) + 1
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, n), min(y1, n)
        if x1 <= x0 or y1 <= y0:
            return
        shifted = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], dtype=np.float64) @ H
        warped = cv2.warpPerspective(canvas.rgba, shifted, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
        alpha = warped[..., 3]
        keep = 1.0 - alpha
        roi = self.image[y0:y1, x0:x1]
        roi *= keep[..., None]
        roi += warped[..., :3]
        for name, cov in self.coverage.items():
            part = cov[y0:y1, x0:x1]
            part *= keep
            if name == tag:
                part += alpha

    def draw_image_space(self, rgb: np.ndarray, alpha: np.ndarray) -> None:
        """Composite a full-size (straight alpha) image-space layer, e.g. a wall behind the table."""
        a = alpha[..., None]
        self.image[...] = self.image * (1 - a) + rgb * a
        for cov in self.coverage.values():
            cov *= 1 - alpha

    def draw_polygons(self, polygons: list[tuple[np.ndarray, np.ndarray]], tag: str | None = None) -> None:
        """Image-space polygons ((N, 2) px, RGB), farther first, composited as one antialiased layer."""
        if not polygons:
            return
        n = self.camera.size
        allpts = np.concatenate([p for p, _ in polygons])
        x0, y0 = np.floor(allpts.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(allpts.max(axis=0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, n), min(y1, n)
        if x1 <= x0 or y1 <= y0:
            return
        shift = 4
        origin = np.array([x0, y0], np.float64)
        fixed = [np.round((p - origin) * (1 << shift)).astype(np.int32) for p, _ in polygons]
        alpha8 = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(alpha8, fixed, 255, cv2.LINE_AA, shift)
        color = np.zeros((y1 - y0, x1 - x0, 3), np.float32)
        for poly, (_, rgb) in zip(fixed, polygons, strict=True):
            # no antialiasing inside: neighbouring faces meet without seams; the union's edge is antialiased
            cv2.fillPoly(color, [poly], tuple(float(c) for c in rgb), cv2.LINE_8, shift)
            cv2.polylines(color, [poly], True, tuple(float(c) for c in rgb), 1, cv2.LINE_8, shift)
        alpha = alpha8.astype(np.float32) / 255.0
        keep = 1.0 - alpha
        roi = self.image[y0:y1, x0:x1]
        roi *= keep[..., None]
        roi += color * alpha[..., None]
        for name, cov in self.coverage.items():
            part = cov[y0:y1, x0:x1]
            part *= keep
            if name == tag:
                part += alpha
