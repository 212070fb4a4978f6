"""Layout network input: range-free depth, explicit validity, normals that match the geometry."""

from __future__ import annotations

import numpy as np
import pytest

from recordings.frame import Intrinsics
from stages.layout.features import FEATURE_CHANNELS, depth_features, pool_depth

K = Intrinsics.kinect2_depth()
LOG_DEPTH, VALID, NX, NY, NZ, RAY_Y = range(6)


def plane_depth_mm(normal: np.ndarray, offset_m: float, intrinsics: Intrinsics = K) -> np.ndarray:
    """Depth of the plane n . X + d = 0 seen by the camera (0 where the ray misses it)."""
    u = (np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), -1)  # HxWx3
    denominator = rays @ normal
    with np.errstate(divide="ignore"):
        z = -offset_m / denominator
    return np.where((z > 0) & np.isfinite(z), np.round(z * 1000), 0).astype(np.uint16)


def test_channels_and_working_resolution():
    features = depth_features(np.full((424, 512), 2000, np.uint16), K)
    assert features.shape == (len(FEATURE_CHANNELS), 106, 128) and features.dtype == np.float32


def test_frontal_wall_normal_points_at_the_camera():
    features = depth_features(np.full((424, 512), 2500, np.uint16), K)
    inner = features[:, 5:-5, 5:-5]
    np.testing.assert_allclose(inner[NZ], -1.0, atol=1e-4)
    np.testing.assert_allclose(inner[NX], 0.0, atol=1e-4)
    np.testing.assert_allclose(inner[LOG_DEPTH], 0.0, atol=1e-4)  # the median of a flat wall


def test_floor_normal_points_up_for_a_level_camera():
    # Floor 1.5 m below a level camera: y = 1.5 (y down), i.e. n = (0, -1, 0), d = 1.5.
    depth = plane_depth_mm(np.array([0.0, -1.0, 0.0]), 1.5)
    features = depth_features(depth, K)
    rows = slice(70, 104)  # the lower image, well below the horizon
    ny = features[NY, rows, 10:-10]
    assert np.median(ny) < -0.99
    assert np.all(features[VALID, rows] == 1.0)


def test_scaling_the_depth_does_not_change_the_input():
    depth = plane_depth_mm(np.array([0.3, -0.8, -0.5]) / np.linalg.norm([0.3, -0.8, -0.5]), 2.0)
    depth = np.minimum(depth, 6000)
    near = depth_features(depth, K)
    far = depth_features((depth.astype(np.float64) * 1.8).round().astype(np.uint16), K)
    both = (near[VALID] == 1) & (far[VALID] == 1)
    assert both.mean() > 0.9
    np.testing.assert_allclose(near[LOG_DEPTH][both], far[LOG_DEPTH][both], atol=2e-3)
    np.testing.assert_allclose(near[NY][both], far[NY][both], atol=5e-3)


def test_missing_depth_is_explicit():
    depth = np.full((424, 512), 2000, np.uint16)
    depth[0:40, 0:40] = 0  # a 10x10-cell hole
    depth[100:104, 200:204] = 0  # one whole cell
    depth[200:202, 300:304] = 0  # half a cell
    depth[300:304, 100:104] = 65535  # a saturation marker counts as missing
    features = depth_features(depth, K)
    assert np.all(features[VALID, 0:10, 0:10] == 0)
    assert np.all(features[:5, 0:10, 0:10] == 0)  # no depth, no normal
    assert features[VALID, 25, 50] == 0
    assert features[VALID, 50, 75] == pytest.approx(0.5)
    assert features[LOG_DEPTH, 50, 75] == pytest.approx(0.0, abs=1e-4)  # the rest of the cell
    assert features[VALID, 75, 25] == 0
    # neighbours of a hole have no normal (it would mix depth with nothing)
    assert np.all(features[NZ, 10, 0:10] == 0) and features[NZ, 20, 20] == pytest.approx(-1, abs=1e-4)


def test_no_depth_at_all_gives_zero_features():
    features = depth_features(np.zeros((424, 512), np.uint16), K)
    assert np.all(features[:5] == 0)
    assert np.all(np.isfinite(features))


def test_other_sizes_are_padded_and_checked():
    nyu = Intrinsics(608, 456, 518.86, 519.47, 309.58, 241.74)
    assert depth_features(np.full((456, 608), 2000, np.uint16), nyu).shape == (6, 114, 152)
    odd = Intrinsics(510, 421, 365.0, 365.0, 255.0, 210.0)
    assert depth_features(np.full((421, 510), 2000, np.uint16), odd).shape == (6, 106, 128)
    with pytest.raises(ValueError, match="intrinsics are for 512x424"):
        depth_features(np.zeros((456, 608), np.uint16), K)
    with pytest.raises(ValueError, match=r"must be \(H, W\)"):
        depth_features(np.zeros((1, 424, 512), np.uint16), K)


@pytest.mark.parametrize("dtype", [np.uint16, np.float32])
def test_pooling_is_the_block_mean_of_the_valid_pixels(dtype):
    # A plain numpy reference: pad with missing pixels, mean of the readings in (0, 12 m] per 4x4 cell.
    rng = np.random.default_rng(3)
    odd = Intrinsics(510, 421, 365.0, 365.0, 255.0, 210.0)
    depth = rng.integers(0, 14000, (421, 510)).astype(dtype)
    depth[rng.random(depth.shape) < 0.3] = 0
    if dtype == np.float32:
        depth[rng.random(depth.shape) < 0.05] = np.nan  # missing, like 0
    z_m, valid = pool_depth(depth, odd, 4)
    padded = np.zeros((424, 512), np.float64)
    padded[:421, :510] = np.nan_to_num(depth.astype(np.float64))
    ok = (padded > 0) & (padded <= 12000)
    cells = lambda a: a.reshape(106, 4, 128, 4).sum(axis=(1, 3))  # noqa: E731
    count = cells(ok)
    expected_valid = count / 16
    with np.errstate(invalid="ignore", divide="ignore"):
        expected_z = np.where(expected_valid >= 0.25, cells(np.where(ok, padded, 0)) / count * 1e-3, 0)
    np.testing.assert_allclose(valid, expected_valid, rtol=0, atol=1e-7)
    np.testing.assert_allclose(z_m, expected_z, rtol=1e-6, atol=0)
    assert z_m.dtype == np.float32 and valid.dtype == np.float32


PLANE_OFFSET = 6  # feature set v2's 7th channel


def test_feature_sets_name_their_channels():
    from stages.layout.features import FEATURE_SETS, feature_channels

    assert feature_channels("v1") == FEATURE_CHANNELS and len(FEATURE_CHANNELS) == 6
    assert feature_channels("v2") == FEATURE_CHANNELS + ("plane_offset",)
    assert set(FEATURE_SETS) == {"v1", "v2"}
    with pytest.raises(ValueError, match="unknown layout feature set"):
        feature_channels("v3")


def test_v2_is_v1_plus_the_plane_offset_in_metres():
    from stages.layout.features import PLANE_OFFSET_SCALE_M

    # A tilted plane 1.7 m from the camera's centre: every cell with a normal gives 1.7 m, whatever
    # its depth, and the first six channels are v1's, bit for bit.
    normal = np.array([0.2, -0.9, -0.3]) / np.linalg.norm([0.2, -0.9, -0.3])
    depth = plane_depth_mm(normal, 1.7)
    depth[depth > 5000] = 0  # the grazing far part: no depth (no normals beside it)
    v1 = depth_features(depth, K)
    v2 = depth_features(depth, K, feature_set="v2")
    assert v2.shape == (7, 106, 128) and v2.dtype == np.float32
    assert np.array_equal(v1, v2[:6])
    has_normal = v2[NZ] != 0
    assert has_normal.mean() > 0.3
    offset_m = v2[PLANE_OFFSET][has_normal] * PLANE_OFFSET_SCALE_M
    # (cells at the cut-off's edge pool part of a cell: their point is off the cell's ray)
    assert np.mean(np.abs(offset_m - 1.7) < 0.02) > 0.95 and abs(np.median(offset_m) - 1.7) < 0.005
    assert np.all(v2[PLANE_OFFSET][~has_normal] == 0)  # no normal, no offset
    # The offset is metric: 1.5x the depth, 1.5x the offset (v1 stays the same).
    far = depth_features((depth.astype(np.float64) * 1.5).round().astype(np.uint16), K, feature_set="v2")
    both = has_normal & (far[NZ] != 0)
    far_m = far[PLANE_OFFSET][both] * PLANE_OFFSET_SCALE_M
    assert np.mean(np.abs(far_m - 2.55) < 0.03) > 0.95 and abs(np.median(far_m) - 2.55) < 0.01


def test_v2_plane_offset_is_clipped_and_empty_without_depth():
    from stages.layout.features import PLANE_OFFSET_CLIP

    wall = depth_features(np.full((424, 512), 9000, np.uint16), K, feature_set="v2")  # 9 m frontal wall
    assert wall[PLANE_OFFSET, 5:-5, 5:-5].min() == PLANE_OFFSET_CLIP
    empty = depth_features(np.zeros((424, 512), np.uint16), K, feature_set="v2")
    assert np.all(empty[PLANE_OFFSET] == 0) and np.all(empty[:5] == 0)
