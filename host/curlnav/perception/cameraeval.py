"""Accuracy of the soft-obstacle detector on synthetic images of simulator worlds.

Each trial builds a `curlnav.sim.world.World` with soft circles and polygons (grass and sand
patches, strips of red tape), drives the camera to random poses among them, renders the image
(`curlnav.perception.synthetic`) and runs the detector. Against the known regions:
  - detection rate: of the regions at least 30 % in view (within range, below the horizon),
    the fraction with at least one hit of the right class on them (hits are the centres of
    10 cm cells, so "on" means within 7.5 cm);
  - position error: each hit's distance to the nearest region of its class (0 inside it);
  - false hits: hits more than 10 cm from every region of their class. Each world also has
    distractors that are not obstacles: flat green paint (grass colour without its texture)
    and shadows.
The detector's homography is calibrated as on the robot, from 8 floor markers clicked in an
image with 1 pixel of noise, so the errors include calibration error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from curlnav.perception.camera import DEFAULT_CLASSES, GroundHomography, soft_hits
from curlnav.perception.lidar import rotation
from curlnav.perception.synthetic import GroundRaster, SoftRegion, regions_from_world, render
from curlnav.sim.world import points_in_polygon

KINDS = ("grass", "sand", "tape")
ON_REGION_M = 0.075  # hits sit at the centres of 10 cm cells: within this of a region, they are on it


def random_world(rng: np.random.Generator, size_m: float = 8.0):
    """A sim World with 14 soft regions in a `size_m` square around the origin, and the painted
    regions: those 14 with their kinds, then 5 distractors (kinds "paint" and "shadow")."""
    from curlnav.sim.world import World

    circles, polygons, kinds = [], [], []
    for i in range(14):
        kind = KINDS[i % 3]
        cx, cy = rng.uniform(-size_m / 2, size_m / 2, 2)
        if kind == "tape":
            a, length, width = rng.uniform(0, np.pi), rng.uniform(1.0, 2.5), 0.05
            d, n = np.array([math.cos(a), math.sin(a)]) * length / 2, np.array([-math.sin(a), math.cos(a)]) * width / 2
            polygons.append(np.array([(cx, cy) - d - n, (cx, cy) + d - n, (cx, cy) + d + n, (cx, cy) - d + n]))
            kinds.append(("poly", kind))
        elif i % 2:
            circles.append((cx, cy, rng.uniform(0.25, 0.6)))
            kinds.append(("circle", kind))
        else:
            k = rng.integers(5, 9)
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            rad = rng.uniform(0.3, 0.7, k)
            polygons.append(np.column_stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)]))
            kinds.append(("poly", kind))
    world = World(soft_circles=np.array(circles), soft_polygons=polygons)
    # regions_from_world lists circles first, then polygons: give each its kind in that order.
    ordered = [k for shape, k in kinds if shape == "circle"] + [k for shape, k in kinds if shape == "poly"]
    regions = [SoftRegion(kind, r.polygon) for kind, r in zip(ordered, regions_from_world(world))]
    # Distractors on the floor that are not obstacles: hits on them are false hits.
    for kind in ("paint", "paint", "shadow", "shadow", "shadow"):
        cx, cy = rng.uniform(-size_m / 2, size_m / 2, 2)
        w, h, a = rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.2), rng.uniform(0, np.pi)
        corners = (
            np.array([[-w, -h], [w, -h], [w, h], [-w, h]])
            / 2
            @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        )
        regions.append(SoftRegion(kind, corners + (cx, cy)))
    return world, regions


def region_samples(region: SoftRegion, spacing: float = 0.03) -> np.ndarray:
    lo, hi = region.polygon.min(axis=0), region.polygon.max(axis=0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inside = points_in_polygon(pts, region.polygon)
    return pts[inside] if inside.any() else region.polygon.mean(axis=0, keepdims=True)


def in_view(points_w: np.ndarray, pose, hom: GroundHomography, max_range_m: float) -> np.ndarray:
    x, y, th = pose
    p_r = (points_w - (x, y)) @ rotation(th)
    uv = hom.to_image(p_r)
    w, h = hom.image_size
    return (
        (p_r[:, 0] > 0)
        & (np.hypot(*p_r.T) <= max_range_m)
        & (uv[:, 0] >= 0)
        & (uv[:, 0] < w)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] < h)
        & hom.sees_ground(uv[:, 0], uv[:, 1])
    )


def distance_to_regions(points: np.ndarray, regions: list[SoftRegion]) -> np.ndarray:
    """Distance of each point to the nearest region (0 inside)."""
    out = np.full(len(points), np.inf)
    for r in regions:
        a = r.polygon
        b = np.roll(a, -1, axis=0)
        ab = b - a  # (E, 2)
        ap = points[:, None, :] - a[None, :, :]  # (N, E, 2)
        f = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
        edge = np.hypot(*(ap - f[..., None] * ab).transpose(2, 0, 1)).min(axis=1)
        out = np.minimum(out, np.where(points_in_polygon(points, a), 0.0, edge))
    return out


@dataclass
class CameraEval:
    visible: dict = field(default_factory=lambda: {k: 0 for k in KINDS})
    detected: dict = field(default_factory=lambda: {k: 0 for k in KINDS})
    errors: dict = field(default_factory=lambda: {k: [] for k in KINDS})
    images: int = 0
    example: tuple | None = None
    example_score: tuple = (0, 0)

    def summary(self) -> dict:
        out: dict[str, object] = {}
        for k in KINDS:
            e = np.asarray(self.errors[k])
            out[k] = {
                "regions_in_view": self.visible[k],
                "detection_rate": self.detected[k] / self.visible[k] if self.visible[k] else float("nan"),
                "hits": int(len(e)),
                "error_median_m": float(np.median(e)) if len(e) else float("nan"),
                "error_p95_m": float(np.percentile(e, 95)) if len(e) else float("nan"),
                "false_hit_rate": float((e > 0.10).mean()) if len(e) else float("nan"),
            }
        allv, alld = sum(self.visible.values()), sum(self.detected.values())
        e = np.concatenate([np.asarray(v, dtype=float) for v in self.errors.values()])
        out["all"] = {
            "regions_in_view": allv,
            "detection_rate": alld / allv if allv else float("nan"),
            "hits": int(len(e)),
            "error_median_m": float(np.median(e)),
            "error_p95_m": float(np.percentile(e, 95)),
            "false_hit_rate": float((e > 0.10).mean()),
        }
        out["images"] = self.images
        return out


def calibrate_with_clicks(
    true_hom: GroundHomography, rng: np.random.Generator, click_sigma_px: float
) -> GroundHomography:
    """The calibration a person makes: 8 floor markers at measured spots, clicked with pixel noise."""
    markers = np.array(
        [[0.6, -0.4], [0.6, 0.4], [1.0, -0.8], [1.0, 0.8], [2.0, -1.2], [2.0, 1.2], [3.0, -1.5], [3.0, 1.5]]
    )
    clicks = true_hom.to_image(markers) + rng.normal(0, click_sigma_px, markers.shape)
    return GroundHomography.from_correspondences(clicks, markers, true_hom.image_size, max_error_m=0.2)


def evaluate(
    worlds: int = 3,
    poses_per_world: int = 8,
    seed: int = 0,
    max_range_m: float = 4.0,
    camera: GroundHomography | None = None,
    click_sigma_px: float = 1.0,
    classes=DEFAULT_CLASSES,
    raster_res_m: float = 0.01,
) -> CameraEval:
    """`camera` renders the images; the detector uses a homography calibrated from noisy clicks on it."""
    camera = camera or GroundHomography.from_camera()
    ev = CameraEval()
    rng = np.random.default_rng(seed)
    hom = calibrate_with_clicks(camera, rng, click_sigma_px) if click_sigma_px > 0 else camera
    for wi in range(worlds):
        _, painted = random_world(rng)
        # Distractors are painted first, so obstacles lying over them stay whole.
        painted = sorted(painted, key=lambda r: r.kind in KINDS)
        regions = [r for r in painted if r.kind in KINDS]
        samples = [region_samples(r) for r in regions]
        raster = GroundRaster(painted, (0.0, 0.0), half_size_m=9.0, res_m=raster_res_m, seed=seed * 100 + wi)
        for pi in range(poses_per_world):
            pose = (*rng.uniform(-3.0, 3.0, 2), rng.uniform(-np.pi, np.pi))
            img = render(raster, camera, pose, seed=pi, brightness=rng.uniform(0.75, 1.2), noise_sigma=3.0)
            hits = soft_hits(img, hom, pose, classes, max_range_m=max_range_m)
            ev.images += 1
            for r, pts in zip(regions, samples):
                if in_view(pts, pose, camera, max_range_m).mean() >= 0.3:
                    ev.visible[r.kind] += 1
                    mine = hits.points[hits.labels == r.kind]
                    if len(mine) and (distance_to_regions(mine, [r]) <= ON_REGION_M).any():
                        ev.detected[r.kind] += 1
            for k in KINDS:
                mine = hits.points[hits.labels == k]
                if len(mine):
                    ev.errors[k] += distance_to_regions(mine, [r for r in regions if r.kind == k]).tolist()
            score = (len(set(hits.labels)), len(hits))
            if ev.example is None or score > ev.example_score:
                ev.example, ev.example_score = (img, hits, pose, regions), score
    return ev


def plot_example(ev: CameraEval, path):
    """The example image beside a top view of its hits over the true regions."""
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    if ev.example is None:
        raise ValueError("no example image with hits was recorded")
    img, hits, pose, regions = ev.example
    colours = {"grass": "tab:green", "sand": "goldenrod", "tape": "tab:red"}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    ax1.imshow(img[:, :, ::-1])
    ax1.set_title("synthetic camera image")
    ax1.axis("off")
    for r in regions:
        ax2.add_patch(Polygon(r.polygon, closed=True, fill=False, ec=colours[r.kind], lw=1))
    for k in KINDS:
        p = hits.points[hits.labels == k]
        ax2.plot(p[:, 0], p[:, 1], ".", ms=3, color=colours[k], label=f"{k} hits ({len(p)})")
    x, y, th = pose
    ax2.arrow(x, y, 0.4 * np.cos(th), 0.4 * np.sin(th), width=0.03, color="k")
    ax2.set_xlim(x - 4.5, x + 4.5)
    ax2.set_ylim(y - 4.5, y + 4.5)
    ax2.set_aspect("equal")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_title("world frame: true regions (outlines) and soft hits")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
