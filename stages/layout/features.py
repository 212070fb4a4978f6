"""Depth image -> the layout network's input at the working resolution (numpy, two numba kernels).

The working resolution is the depth image's divided by `downsample` (4: 512x424 -> 128x106), by an
area average over the valid pixels only, so holes do not drag depth toward zero. Channels
(FEATURE_CHANNELS):

- `log_depth_rel`: log(z / median valid z) clipped to +-LOG_DEPTH_CLIP: invariant to the scene's
  range (a 3 m and a 6 m room of the same shape give the same values) and untouched by outliers,
  unlike a per-scene min-max scaling; 0 where there is no depth.
- `valid`: the fraction of the cell's pixels with depth (0..1): missing depth is explicit, the net
  learns to read the layout around holes from context.
- `normal_x, normal_y, normal_z`: the surface normal in the camera's frame (toward the camera) from
  the back-projected points of neighbouring cells; 0 where a neighbour has no depth. Floor, ceiling
  and walls differ most in this.
- `ray_y`: (v - cy) / fy of the cell: where the cell looks, up or down, so that a tilted camera's
  normals can be read against the viewing direction.

Those six are feature set "v1" (scale-free: nothing in them is in metres). Feature set "v2" adds one
metric channel (FEATURE_SETS):

- `plane_offset`: |n . X| / PLANE_OFFSET_SCALE_M, clipped to PLANE_OFFSET_CLIP: the distance in metres
  from the camera's centre to the cell's tangent plane (n the unit normal above, X the cell's
  back-projected point), scaled to about unit range; 0 where there is no normal. It does not depend on
  the camera's orientation: every floor cell gives the camera's height, every ceiling cell the
  ceiling's height above the camera, a table top the camera's height less the table's.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import numpy.typing as npt
from numba import njit

from recordings.frame import Intrinsics
from recordings.geometry import pixel_rays

FEATURE_CHANNELS: tuple[str, ...] = (
    "log_depth_rel",
    "valid",
    "normal_x",
    "normal_y",
    "normal_z",
    "ray_y",
)
"""The channels of feature set "v1" (what every weights file without a feature set was trained on)."""
FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "v1": FEATURE_CHANNELS,
    "v2": FEATURE_CHANNELS + ("plane_offset",),
}
"""Feature set name -> its channels, in order."""
PLANE_OFFSET_SCALE_M = 2.0
"""v2's plane offset is given in units of this many metres (floors of 1.4-2.2 m cameras: ~1)."""
PLANE_OFFSET_CLIP = 2.0
"""... clipped to this (4 m: far walls all look alike)."""
LOG_DEPTH_CLIP = 1.5
MAX_VALID_DEPTH_MM = 12000
"""Readings beyond this (e.g. 65535 saturation markers) are treated as missing."""
MIN_CELL_VALID_FRACTION = 0.25
"""A working-resolution cell needs this fraction of valid pixels to carry depth."""


def feature_channels(feature_set: str) -> tuple[str, ...]:
    """The channel names of a feature set ("v1" or "v2"); a ValueError for anything else."""
    try:
        return FEATURE_SETS[feature_set]
    except KeyError:
        raise ValueError(f"unknown layout feature set {feature_set!r} ({' or '.join(FEATURE_SETS)})") from None


def working_shape(height: int, width: int, downsample: int) -> tuple[int, int]:
    """Depth (H, W) -> working (h, w); H and W are padded up to a multiple of `downsample`."""
    return -(-height // downsample), -(-width // downsample)


@lru_cache(maxsize=16)
def cell_rays(intrinsics: Intrinsics, downsample: int) -> npt.NDArray[np.float32]:
    """(h, w, 3) rays z = 1 through the centres of the working-resolution cells."""
    height, width = working_shape(intrinsics.height, intrinsics.width, downsample)
    cells = Intrinsics(
        width,
        height,
        intrinsics.fx / downsample,
        intrinsics.fy / downsample,
        (intrinsics.cx + 0.5) / downsample - 0.5,
        (intrinsics.cy + 0.5) / downsample - 0.5,
    )
    return pixel_rays(cells)


@lru_cache(maxsize=16)
def cell_rays_planar(intrinsics: Intrinsics, downsample: int) -> npt.NDArray[np.float32]:
    """(3, h, w) the same rays, one plane per axis."""
    rays = np.ascontiguousarray(cell_rays(intrinsics, downsample).transpose(2, 0, 1))
    rays.setflags(write=False)
    return rays


def pool_depth(
    depth_mm: npt.NDArray[np.integer] | npt.NDArray[np.floating],
    intrinsics: Intrinsics,
    downsample: int = 4,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """(H, W) depth mm (0 = no return) -> (h, w) mean depth of each cell's valid pixels in metres
    (0 where fewer than MIN_CELL_VALID_FRACTION are valid) and (h, w) fraction of valid pixels."""
    if depth_mm.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {depth_mm.shape}")
    height, width = depth_mm.shape
    if (height, width) != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"depth is {width}x{height} but the intrinsics are for "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    return _pool_cells(depth_mm, downsample, MAX_VALID_DEPTH_MM, MIN_CELL_VALID_FRACTION)


@njit(cache=True, nogil=True)
def _pool_cells(depth_mm, downsample, max_valid_mm, min_valid_fraction):  # -> (z_cell_m, valid_fraction)
    """One pass over the pixels: each cell's sum and count of readings in (0, max_valid_mm] (NaN is
    missing too); the image is padded with missing pixels up to a multiple of `downsample`."""
    height, width = depth_mm.shape
    h, w = -(-height // downsample), -(-width // downsample)
    z_sum_mm = np.zeros((h, w), np.float64)
    count = np.zeros((h, w), np.int32)
    cell_of_col = np.arange(width) // downsample
    for r in range(height):
        sums = z_sum_mm[r // downsample]
        counts = count[r // downsample]
        for c in range(width):
            d = depth_mm[r, c]
            if d > 0 and d <= max_valid_mm:
                sums[cell_of_col[c]] += d
                counts[cell_of_col[c]] += 1
    z_cell = np.zeros((h, w), np.float32)
    valid_fraction = np.empty((h, w), np.float32)
    area = downsample * downsample
    for i in range(h):
        for j in range(w):
            valid_fraction[i, j] = count[i, j] / area
            if count[i, j] > 0 and valid_fraction[i, j] >= min_valid_fraction:
                z_cell[i, j] = z_sum_mm[i, j] / count[i, j] * 1e-3
    return z_cell, valid_fraction


def depth_features(
    depth_mm: npt.NDArray[np.integer] | npt.NDArray[np.floating],
    intrinsics: Intrinsics,
    downsample: int = 4,
    feature_set: str = "v1",
) -> npt.NDArray[np.float32]:
    """(H, W) depth in mm (0 = no return) -> (C, h, w) float32 features in FEATURE_SETS[feature_set]
    order (C = 6 for v1, 7 for v2), h, w = ceil(H / downsample), ceil(W / downsample)."""
    z_cell, valid_fraction = pool_depth(depth_mm, intrinsics, downsample)
    return pooled_features(z_cell, valid_fraction, intrinsics, downsample, feature_set)


def pooled_features(
    z_cell: npt.NDArray[np.float32],
    valid_fraction: npt.NDArray[np.float32],
    intrinsics: Intrinsics,
    downsample: int = 4,
    feature_set: str = "v1",
) -> npt.NDArray[np.float32]:
    """(h, w) cell depth m (0 = none) and valid fraction -> (C, h, w) features of `feature_set`."""
    h, w = z_cell.shape
    cell_valid = z_cell > 0  # hxw
    features = np.zeros((len(feature_channels(feature_set)), h, w), np.float32)
    if not cell_valid.any():
        features[5] = cell_rays_planar(intrinsics, downsample)[1]
        return features
    # Range-free depth: log depth relative to the frame's median valid depth.
    log_z = np.log(np.maximum(z_cell, np.float32(1e-3)))
    # Every other cell is plenty for a normaliser, at a quarter of the cost.
    sample = log_z[::2, ::2][cell_valid[::2, ::2]]
    median = np.median(sample if sample.size else log_z[cell_valid])
    rays = cell_rays_planar(intrinsics, downsample)  # 3xhxw
    _cell_features(
        z_cell, log_z, valid_fraction, rays, np.float32(median), np.float32(LOG_DEPTH_CLIP),
        np.float32(1.0 / PLANE_OFFSET_SCALE_M), np.float32(PLANE_OFFSET_CLIP), features,
    )
    return features


@njit(cache=True, nogil=True)
def _cell_features(z_cell, log_z, valid_fraction, rays, median, clip, offset_gain, offset_clip, features):
    """Fills features (6 or 7, h, w). Per cell: the clipped relative log depth, the valid fraction,
    the unit normal toward the camera from central differences of the back-projected neighbours
    (d_v x d_u; 0 on the border and where a neighbour has no depth) and the ray's y; with a 7th
    channel, the plane offset |n . X| * offset_gain clipped to offset_clip (0 without a normal).
    float32 throughout, like the inputs."""
    h, w = z_cell.shape
    metric = features.shape[0] > 6
    zero = np.float32(0.0)
    for i in range(h):
        for j in range(w):
            features[1, i, j] = valid_fraction[i, j]
            features[5, i, j] = rays[1, i, j]
            z = z_cell[i, j]
            if not z > 0:
                continue
            features[0, i, j] = min(max(log_z[i, j] - median, -clip), clip)
            if i == 0 or j == 0 or i == h - 1 or j == w - 1:
                continue
            if not (z_cell[i, j + 1] > 0 and z_cell[i, j - 1] > 0 and z_cell[i + 1, j] > 0 and z_cell[i - 1, j] > 0):
                continue
            du0 = rays[0, i, j + 1] * z_cell[i, j + 1] - rays[0, i, j - 1] * z_cell[i, j - 1]
            du1 = rays[1, i, j + 1] * z_cell[i, j + 1] - rays[1, i, j - 1] * z_cell[i, j - 1]
            du2 = rays[2, i, j + 1] * z_cell[i, j + 1] - rays[2, i, j - 1] * z_cell[i, j - 1]
            dv0 = rays[0, i + 1, j] * z_cell[i + 1, j] - rays[0, i - 1, j] * z_cell[i - 1, j]
            dv1 = rays[1, i + 1, j] * z_cell[i + 1, j] - rays[1, i - 1, j] * z_cell[i - 1, j]
            dv2 = rays[2, i + 1, j] * z_cell[i + 1, j] - rays[2, i - 1, j] * z_cell[i - 1, j]
            n0 = dv1 * du2 - dv2 * du1
            n1 = dv2 * du0 - dv0 * du2
            n2 = dv0 * du1 - dv1 * du0
            length = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            if not length > zero:
                continue
            toward = n0 * rays[0, i, j] * z + n1 * rays[1, i, j] * z + n2 * rays[2, i, j] * z
            scale = (np.float32(-1.0) if toward > zero else np.float32(1.0)) / length
            features[2, i, j] = n0 * scale
            features[3, i, j] = n1 * scale
            features[4, i, j] = n2 * scale
            if metric:
                # toward = n_raw . X with n_raw pointing either way: |toward| / |n_raw| = |n . X|.
                features[6, i, j] = min(abs(toward) / length * offset_gain, offset_clip)


def batch_features(
    depth_mm: npt.NDArray[np.integer] | npt.NDArray[np.floating],
    intrinsics: Intrinsics,
    downsample: int = 4,
    feature_set: str = "v1",
) -> npt.NDArray[np.float32]:
    """(B, H, W) depth mm -> (B, C, h, w) features of `feature_set`."""
    return np.stack([depth_features(d, intrinsics, downsample, feature_set) for d in depth_mm])
