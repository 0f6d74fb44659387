"""Synthetic camera images of a simulator world's ground, with known ground truth.

The world's soft regions (circles and polygons of `curlnav.sim.world.World`) are painted as
grass, sand or red tape on a concrete floor in a top-down raster (1 cm cells, each surface with
its own texture); every image pixel is traced through the camera's ground homography to the
ground point it sees and takes that point's colour (pixels above the horizon see a plain sky).
Brightness changes and sensor noise are added. This is a test bench for the detector, not a
photorealistic renderer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from curlnav.perception.camera import GroundHomography
from curlnav.perception.lidar import rotation

SURFACES = {  # BGR base colour, per-cell noise sigma, blur of the noise (cells)
    "floor": ((120, 124, 128), 5.0, 3),
    "grass": ((40, 135, 55), 28.0, 1),
    "sand": ((120, 185, 215), 7.0, 1),
    "tape": ((35, 35, 205), 3.0, 1),
    # Distractors, not obstacles: flat green paint (grass colour, no texture) and shadows.
    "paint": ((45, 130, 50), 1.5, 1),
    "shadow": ((62, 64, 67), 4.0, 3),
}
SKY = (235, 215, 190)


@dataclass(frozen=True)
class SoftRegion:
    kind: str
    polygon: np.ndarray  # (V, 2) world frame

    def area(self) -> float:
        x, y = self.polygon[:, 0], self.polygon[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def circle_polygon(cx: float, cy: float, r: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def regions_from_world(world, kinds=("grass", "sand", "tape")) -> list[SoftRegion]:
    """The world's soft circles and polygons, given surface kinds in turn."""
    shapes = [circle_polygon(*c) for c in world.soft_circles] + [
        np.asarray(p, dtype=float) for p in world.soft_polygons
    ]
    return [SoftRegion(kinds[i % len(kinds)], s) for i, s in enumerate(shapes)]


class GroundRaster:
    """The painted ground around a point, 1 cm per cell by default."""

    def __init__(self, regions: list[SoftRegion], centre, half_size_m: float = 6.0, res_m: float = 0.01, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.res = res_m
        self.origin = np.asarray(centre, dtype=float) - half_size_m  # world (x, y) of cell (0, 0)'s corner
        n = int(round(2 * half_size_m / res_m))
        self.image = self._surface("floor", n, rng)
        # Slow brightness variation of the floor (stains, light).
        low = cv2.resize(rng.normal(0, 8, (8, 8)).astype(np.float32), (n, n), interpolation=cv2.INTER_CUBIC)
        self.image = np.clip(self.image.astype(np.float32) + low[..., None], 0, 255).astype(np.uint8)
        textures: dict[str, np.ndarray] = {}
        for region in regions:
            if region.kind not in SURFACES:
                raise ValueError(f"unknown surface kind {region.kind!r}; known: {sorted(SURFACES)}")
            mask = np.zeros((n, n), dtype=np.uint8)
            cells = np.round((region.polygon - self.origin) / res_m).astype(np.int32)
            cv2.fillPoly(mask, [cells.reshape(-1, 1, 2)], 1)  # x -> column, y -> row
            if mask.any():
                if region.kind not in textures:
                    textures[region.kind] = self._surface(region.kind, n, rng)
                self.image[mask.astype(bool)] = textures[region.kind][mask.astype(bool)]

    @staticmethod
    def _surface(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
        base, sigma, blur = SURFACES[kind]
        noise = rng.normal(0, sigma, (n, n)).astype(np.float32)
        if blur > 1:
            noise = cv2.GaussianBlur(noise, (0, 0), blur) * math.sqrt(blur * 2)
        out = np.empty((n, n, 3), dtype=np.float32)
        for ch in range(3):
            out[:, :, ch] = base[ch] + noise * (0.8 + 0.2 * ch / 2)
        return np.clip(out, 0, 255).astype(np.uint8)


def render(
    raster: GroundRaster,
    homography: GroundHomography,
    robot_pose,
    seed: int = 0,
    brightness: float = 1.0,
    noise_sigma: float = 3.0,
    far_m: float = 6.0,
) -> np.ndarray:
    """The camera image (BGR uint8) seen from `robot_pose` = (x, y, theta)."""
    rng = np.random.default_rng(seed)
    w, h = homography.image_size
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.column_stack([uu.ravel() + 0.5, vv.ravel() + 0.5])
    p = np.column_stack([pix, np.ones(len(pix))]) @ homography.H.T
    ahead = homography.sees_ground(pix[:, 0], pix[:, 1])
    ground = p[:, :2] / np.where(ahead, p[:, 2], 1.0)[:, None]
    visible = ahead & (ground[:, 0] > 0) & (np.hypot(*ground.T) < far_m)
    x, y, theta = (float(v) for v in robot_pose)
    world = ground @ rotation(theta).T + (x, y)
    cells = (world - raster.origin) / raster.res - 0.5
    map_x = np.where(visible, cells[:, 0], -1).reshape(h, w).astype(np.float32)
    map_y = np.where(visible, cells[:, 1], -1).reshape(h, w).astype(np.float32)
    img = cv2.remap(raster.image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=SKY)
    img[~visible.reshape(h, w)] = SKY
    out = img.astype(np.float32) * brightness + rng.normal(0, noise_sigma, img.shape)
    return np.clip(out, 0, 255).astype(np.uint8)
