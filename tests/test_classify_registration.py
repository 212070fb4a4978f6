"""Depth -> color registration (recordings/registration.py) with real Kinect v2 calibrations
(iai_kinect2), against positions derived by hand, and box_points against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from recordings.frame import Intrinsics, Transform
from recordings.registration import load_iai_kinect2_calib, registration_for

CALIB = ROOT / "recordings" / "synth" / "kinect2_calib"  # the shipped copy of shared/'s iai_kinect2 files
SERIAL = "196605135147"

# calib_pose.yaml of 196605135147, copied by hand: X_ir = R X_color + t (cv::stereoCalibrate(color, ir))
R_IR_FROM_COLOR = [
    [9.9979883926593693e-01, -1.6871335541758126e-02, -1.0846153213119176e-02],
    [1.6891097527572209e-02, 9.9985583336600126e-01, 1.7330055664057141e-03],
    [1.0815351441312036e-02, -1.9158603854556545e-03, 9.9993967700666042e-01],
]
T_IR_FROM_COLOR = [-5.2052476112081990e-02, -4.6313865353939110e-04, 8.8806735554907584e-04]
IR_K = (3.6694757270064110e02, 3.6479117165721783e02, 2.4298551682775121e02, 2.0769853575457685e02)
COLOR_K = (1.0599465578241038e03, 1.0539326808799726e03, 9.5488326677588441e02, 5.2373858291060583e02)


def by_hand(u: float, v: float, z: float) -> tuple[float, float]:
    """Depth pixel (u, v) at depth z -> color pixel, scalar arithmetic straight from the files:
    back-project with K_ir, X_color = R^T (X_ir - t), project with K_color."""
    fx, fy, cx, cy = IR_K
    x_ir = [(u - cx) / fx * z, (v - cy) / fy * z, z]
    d = [x_ir[i] - T_IR_FROM_COLOR[i] for i in range(3)]
    x_color = [sum(R_IR_FROM_COLOR[j][i] * d[j] for j in range(3)) for i in range(3)]  # R^T d
    fx, fy, cx, cy = COLOR_K
    return fx * x_color[0] / x_color[2] + cx, fy * x_color[1] / x_color[2] + cy


def test_calibration_loads_and_inverts_the_pose() -> None:
    depth, color, color_from_depth = load_iai_kinect2_calib(CALIB / SERIAL)
    assert (depth.width, depth.height, color.width, color.height) == (512, 424, 1920, 1080)
    assert (depth.fx, depth.fy, depth.cx, depth.cy) == IR_K
    assert (color.fx, color.fy, color.cx, color.cy) == COLOR_K
    assert len(depth.distortion) == 5
    # Mirage's transform goes the other way: X_color = R^T X_ir - R^T t
    np.testing.assert_allclose(color_from_depth.rotation, np.array(R_IR_FROM_COLOR).T, atol=1e-15)
    np.testing.assert_allclose(color_from_depth.inverse().translation_m, T_IR_FROM_COLOR, atol=1e-15)
    # the color camera is ~5.2 cm along the depth camera's +x, like the nominal Kinect v2
    assert color_from_depth.translation_m[0] == pytest.approx(0.052, abs=0.001)
    assert np.linalg.norm(color_from_depth.translation_m) == pytest.approx(0.0521, abs=0.0005)


@pytest.mark.parametrize(("u", "v", "z_mm", "expected"), [
    (256, 212, 2000, (1031.812, 533.308)),
    (10, 400, 800, (375.314, 1084.647)),  # below the color image: v > 1080
    (500, 20, 4500, (1718.416, -38.024)),  # above it
])
def test_registration_matches_hand_derived_pixels(u: int, v: int, z_mm: int, expected) -> None:
    depth, color, color_from_depth = load_iai_kinect2_calib(CALIB / SERIAL)
    registration = registration_for(depth, color, color_from_depth)
    depth_mm = np.zeros((424, 512), np.uint16)
    depth_mm[v, u] = z_mm
    uv = registration.color_pixels(depth_mm)
    assert uv[v, u] == pytest.approx(by_hand(u, v, z_mm / 1000), abs=2e-3)  # float32 maths
    assert uv[v, u] == pytest.approx(expected, abs=2e-3)
    assert np.isnan(uv[0, 0]).all()  # no return -> no position


def test_parallax_shrinks_with_depth() -> None:
    """The same depth pixel lands further right in color the nearer the point (the color camera
    sits at +x): the shift is ~ fx_color * 0.052 / z."""
    depth, color, color_from_depth = load_iai_kinect2_calib(CALIB / "299150235147")
    registration = registration_for(depth, color, color_from_depth)
    near = registration.color_pixels(np.full((424, 512), 1000, np.uint16))[212, 256]
    far = registration.color_pixels(np.full((424, 512), 8000, np.uint16))[212, 256]
    shift = near[0] - far[0]
    expected = color.fx * 0.052 * (1 / 1.0 - 1 / 8.0)
    assert shift == pytest.approx(expected, rel=0.05)


def test_box_points_are_exactly_the_pixels_that_land_in_the_box() -> None:
    depth, color, color_from_depth = load_iai_kinect2_calib(CALIB / SERIAL)
    registration = registration_for(depth, color, color_from_depth)
    rng = np.random.default_rng(0)
    depth_mm = rng.integers(400, 9000, (424, 512)).astype(np.uint16)
    depth_mm[rng.random((424, 512)) < 0.1] = 0
    uv = registration.color_pixels(depth_mm)
    for _ in range(20):
        x0, y0 = rng.uniform(-100, 1800), rng.uniform(-100, 1000)
        box = np.array([x0, y0, x0 + rng.uniform(5, 600), y0 + rng.uniform(5, 700)])
        inside = ((uv[..., 0] >= box[0]) & (uv[..., 0] <= box[2])
                  & (uv[..., 1] >= box[1]) & (uv[..., 1] <= box[3]))
        points, flat = registration.box_points(depth_mm, box)
        assert set(flat.tolist()) == set(np.flatnonzero(inside).tolist())
        rays = np.asarray(registration.rays).reshape(-1, 3)[flat]
        np.testing.assert_allclose(points, rays * depth_mm.reshape(-1)[flat, None] / 1000, rtol=1e-6)
        sampled, sampled_flat = registration.box_points(depth_mm, box, max_pixels=500)
        assert set(sampled_flat.tolist()) <= set(flat.tolist())


def test_registration_is_cached_per_camera_pair() -> None:
    a = registration_for(Intrinsics.kinect2_depth(), Intrinsics.kinect2_color(),
                         Transform.kinect2_color_from_depth())
    b = registration_for(Intrinsics.kinect2_depth(), Intrinsics.kinect2_color(),
                         Transform.kinect2_color_from_depth())
    c = registration_for(Intrinsics.kinect2_depth(), Intrinsics.kinect2_color(), Transform.identity())
    assert a is b and a is not c


def test_identity_transform_same_camera_maps_pixels_to_themselves() -> None:
    camera = Intrinsics(64, 48, 50.0, 50.0, 31.5, 23.5)
    registration = registration_for(camera, camera, Transform.identity())
    uv = registration.color_pixels(np.full((48, 64), 1500, np.uint16))
    u, v = np.meshgrid(np.arange(64), np.arange(48))
    np.testing.assert_allclose(uv[..., 0], u, atol=1e-4)
    np.testing.assert_allclose(uv[..., 1], v, atol=1e-4)


def test_bad_transform_shape_is_an_error() -> None:
    with pytest.raises(ValueError, match="3x3 rotation and a 3-vector"):
        registration_for(Intrinsics.kinect2_depth(), Intrinsics.kinect2_color(),
                         Transform(np.eye(2), np.zeros(3)))


def color_to_depth_by_hand(x: float, y: float, z: float) -> tuple[float, float]:
    """Color pixel (x, y) with its point at depth z (color camera) -> depth pixel, from the files:
    back-project with K_color, X_ir = R X_color + t, project with K_ir."""
    fx, fy, cx, cy = COLOR_K
    x_color = [(x - cx) / fx * z, (y - cy) / fy * z, z]
    x_ir = [sum(R_IR_FROM_COLOR[i][j] * x_color[j] for j in range(3)) + T_IR_FROM_COLOR[i] for i in range(3)]
    fx, fy, cx, cy = IR_K
    return fx * x_ir[0] / x_ir[2] + cx, fy * x_ir[1] / x_ir[2] + cy


def test_depth_box_is_the_boxs_corners_seen_at_that_depth() -> None:
    import math

    depth, color, color_from_depth = load_iai_kinect2_calib(CALIB / SERIAL)
    registration = registration_for(depth, color, color_from_depth)
    rng = np.random.default_rng(1)
    for _ in range(50):
        x0, y0 = rng.uniform(200, 1500), rng.uniform(100, 800)
        box = np.array([x0, y0, x0 + rng.uniform(5, 300), y0 + rng.uniform(5, 250)], np.float32)
        z = float(rng.uniform(0.8, 6.0))
        corners = [color_to_depth_by_hand(float(x), float(y), z) for x in box[[0, 2]] for y in box[[1, 3]]]
        us, vs = [c[0] for c in corners], [c[1] for c in corners]
        expected = (max(math.floor(min(vs)), 0), min(math.ceil(max(vs)) + 1, 424),
                    max(math.floor(min(us)), 0), min(math.ceil(max(us)) + 1, 512))
        window = registration.depth_box(box, z)
        assert window is not None and np.allclose(window, expected, atol=1)  # +-1 px: rounding at a pixel edge
    assert registration.depth_box(np.array([10.0, 10.0, 10.0, 50.0]), 2.0) is None  # empty box
    assert registration.depth_box(np.array([np.nan, 10.0, 20.0, 50.0]), 2.0) is None
    assert registration.depth_window(np.array([5000.0, 5000.0, 5100.0, 5100.0])) is None  # sees no depth pixel
