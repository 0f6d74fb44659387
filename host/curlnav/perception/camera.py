"""Soft obstacles from the camera: ground regions to avoid (grass, sand, tape) as world-frame hits.

1. Classify pixels with OpenCV: each class is a range in HSV colour space and, optionally, a
   range of local texture (the standard deviation of brightness in a small window: grass is
   rough, tape and paint are smooth); masks are cleaned by a morphological opening and small
   blobs are dropped.
2. Project to the ground plane through the calibrated homography H (pixel -> robot-frame ground
   point, x forward, y left): the masks are warped into a bird's-eye raster of the ground ahead.
3. Sample the raster every `spacing_m` and move the points to the world frame with the robot pose:
       p_w = R(theta) p_r + (x, y)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from curlnav.perception.lidar import rotation


@dataclass(frozen=True)
class SoftClass:
    """A kind of ground to avoid. HSV as OpenCV scales it: hue 0..179, saturation and value 0..255.

    `hue` may wrap (lo > hi, e.g. red: (170, 8)). `texture` bounds the local brightness standard
    deviation (grey levels) over a `texture_window` pixel window.
    """

    name: str
    hue: tuple[int, int]
    saturation: tuple[int, int] = (0, 255)
    value: tuple[int, int] = (0, 255)
    texture: tuple[float, float] = (0.0, 255.0)
    min_area_px: int = 60
    open_px: int = 5  # opening kernel: removes speckle thinner than this (keep it below a tape's width)

    def __post_init__(self) -> None:
        for label, (lo, hi), top in (
            ("hue", self.hue, 179),
            ("saturation", self.saturation, 255),
            ("value", self.value, 255),
        ):
            if not (0 <= lo <= top and 0 <= hi <= top):
                raise ValueError(f"soft class {self.name!r}: {label} range {lo}..{hi} outside 0..{top}")
            if label != "hue" and lo > hi:
                raise ValueError(f"soft class {self.name!r}: {label} range {lo}..{hi} is empty")
        if self.texture[0] > self.texture[1]:
            raise ValueError(f"soft class {self.name!r}: texture range {self.texture} is empty")


DEFAULT_CLASSES = (
    SoftClass("grass", hue=(35, 85), saturation=(60, 255), value=(40, 255), texture=(6.0, 255.0)),
    SoftClass("sand", hue=(12, 30), saturation=(50, 170), value=(110, 255)),
    SoftClass("tape", hue=(170, 8), saturation=(130, 255), value=(90, 255), min_area_px=15, open_px=1),
)


class GroundHomography:
    """H maps image pixels (u, v) to ground points (x forward, y left, metres) in the robot frame."""

    def __init__(self, H, image_size: tuple[int, int]):
        H = np.asarray(H, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-12:
            raise ValueError(f"a ground homography must be an invertible 3x3 matrix, got {H.tolist()}")
        self.H = H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H
        self.H_inv = np.linalg.inv(self.H)
        self.image_size = (int(image_size[0]), int(image_size[1]))  # width, height
        # The homogeneous weight changes sign at the horizon; the bottom centre of the image
        # always sees the ground in front, so its sign marks "ground" pixels.
        w, h = self.image_size
        self.ground_sign = float(np.sign(self.H[2] @ (w / 2, h - 1, 1.0)))

    def sees_ground(self, u, v) -> np.ndarray:
        """True where pixel (u, v) sees the ground plane (below the horizon)."""
        return (self.H[2, 0] * u + self.H[2, 1] * v + self.H[2, 2]) * self.ground_sign > 0

    @classmethod
    def from_camera(
        cls,
        image_size=(640, 480),
        hfov_deg: float = 70.0,
        height_m: float = 0.30,
        pitch_deg: float = 12.0,
        x_m: float = 0.1,
    ) -> "GroundHomography":
        """A pinhole camera `height_m` above the ground at `x_m` ahead of the robot centre,
        looking forward and tilted down by `pitch_deg`."""
        w, h = image_size
        f = (w / 2) / math.tan(math.radians(hfov_deg) / 2)
        K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
        p = math.radians(pitch_deg)
        # Camera axes (x right, y down, z optical) in the robot frame (x forward, y left, z up).
        z_c = np.array([math.cos(p), 0.0, -math.sin(p)])
        x_c = np.array([0.0, -1.0, 0.0])
        y_c = np.cross(z_c, x_c)
        R = np.column_stack([x_c, y_c, z_c])
        C = np.array([x_m, 0.0, height_m])
        # Ground point (X, Y, 0): P - C = [e1 e2 -C] (X, Y, 1), and pixel ~ K R^T (P - C).
        H_img = K @ R.T @ np.array([[1, 0, -C[0]], [0, 1, -C[1]], [0, 0, -C[2]]])
        return cls(np.linalg.inv(H_img), image_size)

    @classmethod
    def from_correspondences(cls, pixels, ground, image_size, max_error_m: float = 0.05) -> "GroundHomography":
        """Calibrate from >= 4 marked points: their pixels and their measured ground positions."""
        pixels = np.asarray(pixels, dtype=np.float64)
        ground = np.asarray(ground, dtype=np.float64)
        if pixels.shape != ground.shape or pixels.ndim != 2 or pixels.shape[1] != 2 or len(pixels) < 4:
            raise ValueError(
                f"calibration needs at least 4 matching (u, v) and (x, y) points, got {pixels.shape} and {ground.shape}"
            )
        H, _ = cv2.findHomography(pixels, ground, 0)
        if H is None:
            raise ValueError("calibration points are degenerate (collinear?): no homography fits them")
        hom = cls(H, image_size)
        err = np.hypot(*(hom.to_ground(pixels) - ground).T).max()
        if err > max_error_m:
            raise ValueError(f"calibration points do not fit one plane: worst residual {err:.3f} m > {max_error_m} m")
        return hom

    def to_ground(self, pixels) -> np.ndarray:
        p = np.column_stack([np.asarray(pixels, dtype=float), np.ones(len(pixels))]) @ self.H.T
        return p[:, :2] / p[:, 2:3]

    def to_image(self, ground) -> np.ndarray:
        p = np.column_stack([np.asarray(ground, dtype=float), np.ones(len(ground))]) @ self.H_inv.T
        return p[:, :2] / p[:, 2:3]

    def save(self, path: str | Path) -> None:
        Path(path).write_text(
            json.dumps({"H_ground_from_pixel": self.H.tolist(), "image_size": list(self.image_size)}, indent=2) + "\n"
        )

    @classmethod
    def load(cls, path: str | Path) -> "GroundHomography":
        path = Path(path)
        try:
            doc = json.loads(path.read_text())
            return cls(doc["H_ground_from_pixel"], tuple(doc["image_size"]))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a ground homography file ({exc})") from exc


@dataclass
class SoftHits:
    points: np.ndarray  # (N, 2) world frame
    labels: np.ndarray  # (N,) class names
    counts: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.points)


def classify(image_bgr: np.ndarray, classes=DEFAULT_CLASSES, texture_window: int = 7) -> dict[str, np.ndarray]:
    """One cleaned uint8 mask (0/255) per class."""
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.dtype != np.uint8:
        raise ValueError(f"expected an 8-bit BGR image (H, W, 3), got {image_bgr.dtype} {image_bgr.shape}")
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    v = hsv[:, :, 2].astype(np.float32)
    mean = cv2.blur(v, (texture_window, texture_window))
    sq = cv2.blur(v * v, (texture_window, texture_window))
    texture = np.sqrt(np.maximum(sq - mean * mean, 0))
    masks = {}
    for c in classes:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (c.open_px, c.open_px))
        h0, h1 = c.hue
        lo_sv = (c.saturation[0], c.value[0])
        hi_sv = (c.saturation[1], c.value[1])
        if h0 <= h1:
            m = cv2.inRange(hsv, (h0, *lo_sv), (h1, *hi_sv))
        else:
            m = cv2.bitwise_or(
                cv2.inRange(hsv, (h0, *lo_sv), (179, *hi_sv)), cv2.inRange(hsv, (0, *lo_sv), (h1, *hi_sv))
            )
        m = cv2.bitwise_and(m, ((texture >= c.texture[0]) & (texture <= c.texture[1])).astype(np.uint8) * 255)
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, kernel)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        small = np.where(stats[:, cv2.CC_STAT_AREA] < c.min_area_px)[0]
        small = small[small > 0]
        if len(small):
            m[np.isin(lab, small)] = 0
        masks[c.name] = m
    return masks


def soft_hits(
    image_bgr: np.ndarray,
    homography: GroundHomography,
    robot_pose,
    classes=DEFAULT_CLASSES,
    spacing_m: float = 0.1,
    max_range_m: float = 4.0,
    half_width_m: float = 3.0,
) -> SoftHits:
    """Soft-obstacle hits (world frame) seen in one image taken at `robot_pose` = (x, y, theta)."""
    h, w = image_bgr.shape[:2]
    if (w, h) != homography.image_size:
        raise ValueError(
            f"image is {w}x{h} but the homography was calibrated for {homography.image_size[0]}x{homography.image_size[1]}"
        )
    if spacing_m <= 0 or max_range_m <= 0:
        raise ValueError("spacing_m and max_range_m must be positive")
    masks = classify(image_bgr, classes)
    # Bird's-eye raster: column i <-> x = (i + 0.5) * res, row j <-> y = half_width - (j + 0.5) * res.
    res = spacing_m / 2
    cols, rows = 2 * int(math.ceil(max_range_m / spacing_m)), 2 * int(math.ceil(2 * half_width_m / spacing_m))
    S = np.array([[1 / res, 0, -0.5], [0, -1 / res, half_width_m / res - 0.5], [0, 0, 1]])
    M = S @ homography.H
    # Pixels above the horizon map behind the camera: mask them out of the warp.
    vv, uu = np.mgrid[0:h, 0:w]
    ahead = homography.sees_ground(uu, vv).astype(np.uint8)
    pts, labels, counts = [], [], {}
    for name, m in masks.items():
        bird = cv2.warpPerspective(m * ahead, M, (cols, rows), flags=cv2.INTER_NEAREST, borderValue=0)
        # One sample per spacing_m cell: a cell counts if any of its raster pixels is set.
        pooled = bird.reshape(rows // 2, 2, cols // 2, 2).max(axis=(1, 3))
        j, i = np.nonzero(pooled)
        xr = (i * 2 + 1.0) * res
        yr = half_width_m - (j * 2 + 1.0) * res
        keep = np.hypot(xr, yr) <= max_range_m
        p_r = np.column_stack([xr[keep], yr[keep]])
        counts[name] = len(p_r)
        pts.append(p_r)
        labels += [name] * len(p_r)
    p_r = np.vstack(pts) if pts else np.empty((0, 2))
    x, y, theta = (float(v) for v in robot_pose)
    p_w = p_r @ rotation(theta).T + (x, y)
    return SoftHits(p_w, np.array(labels, dtype=object), counts)
