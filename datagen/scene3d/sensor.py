"""Sensor models: a structured-light / stereo-like depth camera and an RGB camera.

Depth: Gaussian noise whose standard deviation grows quadratically with distance
(``sigma = sigma_ref * (z / ref)^2``, the stereo law), quantised to millimetres, holes (0) where the
depth jumps (the two views of a stereo pair disagree there) and a few random dropouts, 0 beyond the
range. RGB: gain, Gaussian read noise and a slight optical blur, then 8 bits.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class DepthSensor:
    sigma_ref_m: float  # noise std at ``ref_m``
    ref_m: float
    edge_jump_m: float  # a neighbour this much nearer or farther makes a depth edge
    edge_hole_probability: float  # chance that an edge pixel reads 0
    dropout_fraction: float  # pixels lost at random
    max_range_m: float

    def sigma(self, depth_m: np.ndarray) -> np.ndarray:
        scaled = depth_m * (1.0 / self.ref_m)
        return (scaled * scaled) * self.sigma_ref_m

    def edges(self, depth_m: np.ndarray) -> np.ndarray:
        """Pixels next to a depth jump larger than ``edge_jump_m`` (or next to no depth), both sides."""
        big = np.where(depth_m > 0, depth_m, 1e3).astype(np.float32)
        kernel = np.ones((3, 3), np.uint8)
        spread = cv2.dilate(big, kernel) - cv2.erode(big, kernel)
        return (spread > self.edge_jump_m) & (depth_m > 0)

    def measure(self, depth_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """True depth (H, W) metres, 0 = nothing -> uint16 millimetres as the sensor reports it."""
        depth = depth_m.astype(np.float32)
        valid = (depth > 0) & (depth < self.max_range_m)
        noise = rng.standard_normal(depth.shape, dtype=np.float32) * self.sigma(depth)
        mm = np.clip(np.rint((depth + noise) * np.float32(1000.0)), 1, 65535).astype(np.uint16)
        mm[~valid] = 0
        edge = np.flatnonzero(self.edges(depth_m))
        flat = mm.reshape(-1)
        flat[edge[rng.random(len(edge)) < self.edge_hole_probability]] = 0
        flat[rng.integers(0, flat.size, int(rng.binomial(flat.size, self.dropout_fraction)))] = 0
        return mm


@dataclass(frozen=True)
class ColorSensor:
    read_noise: float  # std in 8-bit units
    blur_sigma_px: float

    def measure(self, rgb_linear: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Float RGB (H, W, 3) in [0, 1+] -> uint8, with blur and read noise."""
        image = rgb_linear * np.float32(255.0)
        if self.blur_sigma_px > 0:
            image = cv2.GaussianBlur(image, (0, 0), self.blur_sigma_px)
        image += rng.standard_normal(image.shape, dtype=np.float32) * np.float32(self.read_noise)
        np.rint(image, out=image)
        return np.clip(image, 0, 255).astype(np.uint8)


DEFAULT_DEPTH = DepthSensor(sigma_ref_m=0.001, ref_m=0.5, edge_jump_m=0.012, edge_hole_probability=0.75,
                            dropout_fraction=0.002, max_range_m=3.0)
DEFAULT_COLOR = ColorSensor(read_noise=1.5, blur_sigma_px=0.6)
