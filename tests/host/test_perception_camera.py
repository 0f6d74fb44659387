"""Camera soft obstacles: homography, OpenCV classes, projection to world hits, synthetic-image accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curlnav.perception.camera import GroundHomography, SoftClass, classify, soft_hits
from curlnav.perception.cameraeval import distance_to_regions, evaluate
from curlnav.perception.synthetic import GroundRaster, SoftRegion, circle_polygon, regions_from_world, render

pytestmark = pytest.mark.timeout(60)

CAM = GroundHomography.from_camera()


def test_camera_homography_geometry():
    # Bottom row, centre: the ray 12 + 27.7 degrees below the horizon from 0.30 m up, 0.1 m ahead.
    vfov_half = math.atan((480 / 2) / ((640 / 2) / math.tan(math.radians(35))))
    x = CAM.to_ground(np.array([[320.0, 480.0]]))[0]
    assert x[0] == pytest.approx(0.1 + 0.30 / math.tan(math.radians(12) + vfov_half), abs=1e-6)
    assert x[1] == pytest.approx(0.0, abs=1e-9)
    left = CAM.to_ground(np.array([[0.0, 400.0]]))[0]
    assert left[1] > 0  # the left of the image is the robot's left
    ground = np.array([[1.0, 0.5], [3.0, -1.0], [0.8, 0.0]])
    np.testing.assert_allclose(CAM.to_ground(CAM.to_image(ground)), ground, atol=1e-9)
    assert CAM.sees_ground(320, 479) and not CAM.sees_ground(320, 0)


def test_calibration_from_clicked_markers(tmp_path):
    markers = np.array([[0.6, -0.4], [0.6, 0.4], [2.0, -1.0], [2.0, 1.0], [3.0, 0.0]])
    hom = GroundHomography.from_correspondences(CAM.to_image(markers), markers, CAM.image_size)
    np.testing.assert_allclose(hom.H, CAM.H, rtol=1e-6, atol=1e-9)
    hom.save(tmp_path / "h.json")
    np.testing.assert_allclose(GroundHomography.load(tmp_path / "h.json").H, hom.H)
    with pytest.raises(ValueError, match="at least 4"):
        GroundHomography.from_correspondences(markers[:3], markers[:3], (640, 480))
    bent = markers.copy()
    bent[4] += (0.5, 0.3)  # one marker mismeasured by half a metre
    with pytest.raises(ValueError, match="do not fit one plane"):
        GroundHomography.from_correspondences(CAM.to_image(markers), bent, CAM.image_size)
    (tmp_path / "bad.json").write_text('{"H_ground_from_pixel": [[1, 0], [0, 1]], "image_size": [640, 480]}')
    with pytest.raises(ValueError, match="bad.json"):
        GroundHomography.load(tmp_path / "bad.json")


def patch(bgr, noise, rng, size=60):
    return np.clip(np.array(bgr, dtype=float) + rng.normal(0, noise, (size, size, 1)), 0, 255).astype(np.uint8)


def test_colour_and_texture_classes():
    rng = np.random.default_rng(0)
    tiles = {
        "grass": patch((40, 135, 55), 28, rng),
        "flat green paint": patch((40, 135, 55), 1, rng),
        "sand": patch((120, 185, 215), 6, rng),
        "tape": patch((35, 35, 205), 3, rng),
        "floor": patch((120, 124, 128), 5, rng),
    }
    found = {}
    for name, tile in tiles.items():
        masks = classify(tile)
        centre = {k: bool(m[20:40, 20:40].mean() > 127) for k, m in masks.items()}
        found[name] = {k for k, v in centre.items() if v}
    assert found == {"grass": {"grass"}, "flat green paint": set(), "sand": {"sand"}, "tape": {"tape"}, "floor": set()}


def test_bad_classes_and_images_are_refused():
    with pytest.raises(ValueError, match="hue range"):
        SoftClass("x", hue=(0, 200))
    with pytest.raises(ValueError, match="saturation range 200..100 is empty"):
        SoftClass("x", hue=(0, 10), saturation=(200, 100))
    with pytest.raises(ValueError, match="8-bit BGR"):
        classify(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="calibrated for 640x480"):
        soft_hits(np.zeros((240, 320, 3), dtype=np.uint8), CAM, (0, 0, 0))


def test_a_grass_patch_ahead_becomes_world_hits_on_it():
    pose = (2.0, 1.0, math.pi / 2)  # facing +y
    grass = SoftRegion("grass", circle_polygon(2.3, 3.0, 0.4))
    raster = GroundRaster([grass], (2.0, 1.0), half_size_m=5.0, seed=1)
    hits = soft_hits(render(raster, CAM, pose, seed=1), CAM, pose)
    assert hits.counts["grass"] > 30 and hits.counts["sand"] == 0 and hits.counts["tape"] == 0
    assert distance_to_regions(hits.points, [grass]).max() <= 0.075
    # And the patch is covered, not just touched: hits span most of its 0.8 m width.
    assert np.ptp(hits.points[:, 0]) > 0.6


def test_regions_come_from_a_simulator_world():
    from curlnav.sim.world import World

    world = World(soft_circles=[(1.0, 2.0, 0.5)], soft_polygons=[[(0, 0), (1, 0), (1, 1)]])
    regions = regions_from_world(world, kinds=("sand", "grass"))
    assert [r.kind for r in regions] == ["sand", "grass"]
    assert regions[0].area() == pytest.approx(math.pi * 0.25, rel=0.01) and regions[1].area() == pytest.approx(0.5)


def test_detector_accuracy_on_synthetic_images():
    s = evaluate(worlds=1, poses_per_world=4, seed=3, raster_res_m=0.02).summary()
    assert s["all"]["regions_in_view"] >= 4
    assert s["all"]["detection_rate"] >= 0.8
    assert s["all"]["false_hit_rate"] < 0.05
    assert s["all"]["error_p95_m"] < 0.10


def test_packaged_perception_config_matches_the_defaults():
    from curlnav.perception.camera import DEFAULT_CLASSES
    from curlnav.perception.config import load_perception_config
    from curlnav.perception.lidar import LidarFilter, LidarMount

    mount, filt, classes = load_perception_config()
    assert mount == LidarMount() and filt == LidarFilter() and classes == DEFAULT_CLASSES


@pytest.mark.parametrize(
    "text,problem",
    [
        ("[lidar]\nx = 'front'\n", "lidar.x: expected a number"),
        ("[lidar]\nheight = 0.3\n", "unknown keys \\['height'\\]"),
        ("[lidar]\nmin_range_m = 6.0\n", "min < max"),
        ("[[camera.class]]\nname = 'grass'\nhue = [35]\n", "hue: expected two numbers"),
        ("[[camera.class]]\nname = 'grass'\nhue = [35, 300]\n", "hue range 35..300 outside"),
        ("[lidar]\n", "no \\[\\[camera.class\\]\\] tables"),
        ("[lidar\n", "not valid TOML"),
    ],
)
def test_bad_perception_config_is_refused_with_the_key(tmp_path, text, problem):
    from curlnav.perception.config import ConfigError, load_perception_config

    path = tmp_path / "perception.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=problem) as err:
        load_perception_config(path)
    assert str(path) in str(err.value)
