"""A ceiling faces down: ceiling runs whose depth is an upright surface relabelled wall (numba).

Through a wide opening (a doorway without a door, an arch into the next room) the top of the
picture is often the wall's band above the opening, its lintel, with the next room's ceiling seen
as a strip below it. The net, which sees a quarter of the resolution, calls the band ceiling with
the strip: on the 42 held-out households of session 18, two such households held 42 % of the
ceiling error left. Depth says otherwise. The room's up is the floor's normal (a plane of 1/z
fitted to the net's floor pixels, outliers dropped), and per block of columns a plane of 1/z over
the first rows of the ceiling's run (where the band lies) gives that surface's normal: a surface
nearer to upright than to level (more than 45 deg from the floor's normal) is not a ceiling, and the
run's pixels on its plane become wall. On a plane, 1/z = a*u + b*v + c, and its normal is
(a*fx, b*fy, c + a*cx + b*cy) (crease.py fits the same planes). Without a floor in view, or where the
first rows fit no one plane, nothing changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from recordings.frame import Intrinsics
from stages.layout.crease import CEILING, FLOOR, _ceiling_runs, _fit_plane, _label, _swap_wall_ceiling
from stages.layout.features import MAX_VALID_DEPTH_MM

FLOOR_FIT_ROUNDS = 3
"""Floor fits: each one after the last dropped the samples off its plane by more than 3 RMS."""


@dataclass(frozen=True, slots=True)
class FacingConfig:
    """Options of the ceiling-facing check (docs/layout_README.md)."""

    block_px: int = 8
    """Columns that share one plane fit."""
    seed_rows: int = 4
    """Rows from each column's first ceiling row that the plane is fitted to (a lintel's band is
    8-10 rows at 2-3 m)."""
    min_samples: int = 12
    """Pixels with depth the fit needs."""
    max_seed_rms: float = 0.004
    """A fit with a larger RMS residual (1/m) is no one plane (two surfaces, an edge): left alone."""
    inlier_tolerance: float = 0.002
    """The run's pixels within this of the plane (1/m; or 3 RMS, the larger) are on it."""
    max_cos_up: float = float(np.cos(np.radians(45.0)))
    """A surface whose normal is farther than 45 deg from the floor's is upright, not a ceiling."""
    floor_step_px: int = 4
    """The floor's plane is fitted to every floor_step_px-th pixel in each axis."""
    min_floor_samples: int = 200
    """Fewer floor samples than this: no up direction, nothing changes."""
    threshold: float = 0.5
    """A pixel whose best heat map is below this is other (as in labels_from_heatmaps)."""


def relabel_upright_ceiling(
    heatmaps: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16], intrinsics: Intrinsics,
    cfg: FacingConfig = FacingConfig(),
) -> int:
    """Relabel wall, in place, the pixels of (3, H, W) heat maps' ceiling runs that lie on an upright
    plane (module docstring); (H, W) depth in mm; returns how many pixels changed."""
    if heatmaps.ndim != 3 or heatmaps.shape[0] != 3 or heatmaps.shape[1:] != depth_mm.shape:
        raise ValueError(f"heat maps {heatmaps.shape} do not match depth {depth_mm.shape}")
    depth_mm = np.ascontiguousarray(depth_mm, dtype=np.uint16)
    threshold = np.float32(cfg.threshold)
    camera = np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy])
    up = np.zeros(3)
    if not _floor_normal(heatmaps, depth_mm, camera, cfg.floor_step_px, cfg.min_floor_samples, threshold, up):
        return 0
    run_start, run_end = _ceiling_runs(heatmaps, threshold)
    return int(_relabel(heatmaps, depth_mm, camera, up, run_start, run_end, cfg.block_px, cfg.seed_rows,
                        cfg.min_samples, cfg.max_seed_rms, cfg.inlier_tolerance, cfg.max_cos_up, threshold))


@njit(cache=True, inline="always")
def _normal_into(plane: npt.NDArray[np.float64], origin_u: float, origin_v: float,
                 camera: npt.NDArray[np.float64], normal: npt.NDArray[np.float64]) -> None:
    """The unit normal of a plane of 1/z fitted in pixel coordinates centred on (origin_u, origin_v)."""
    fx, fy, cx, cy = camera[0], camera[1], camera[2], camera[3]
    a, b = plane[0], plane[1]
    c = plane[2] - a * origin_u - b * origin_v
    normal[0], normal[1], normal[2] = a * fx, b * fy, c + a * cx + b * cy
    length = np.sqrt(normal[0] ** 2 + normal[1] ** 2 + normal[2] ** 2)
    for k in range(3):
        normal[k] /= length


@njit(cache=True)
def _floor_normal(heatmaps: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16],
                  camera: npt.NDArray[np.float64], step: int, min_samples: int, threshold: np.float32,
                  up: npt.NDArray[np.float64]) -> bool:
    """The floor's unit normal into `up` (its sign is of no use here); False without a floor."""
    height, width = depth_mm.shape
    capacity = (height // step + 1) * (width // step + 1)
    u = np.empty(capacity)
    v = np.empty(capacity)
    m = np.empty(capacity)
    n = 0
    origin_u, origin_v = 0.5 * width, 0.5 * height
    for i in range(0, height, step):
        for j in range(0, width, step):
            z = depth_mm[i, j]
            if 0 < z <= MAX_VALID_DEPTH_MM and _label(heatmaps, i, j, threshold) == FLOOR:
                u[n], v[n], m[n] = j - origin_u, i - origin_v, 1000.0 / z
                n += 1
    if n < min_samples:
        return False
    use = np.ones(n, np.bool_)
    plane = np.zeros(3)
    for _ in range(FLOOR_FIT_ROUNDS):
        rms = _fit_plane(u[:n], v[:n], m[:n], use, plane)
        if rms < 0.0:
            return False
        for k in range(n):
            use[k] = abs(m[k] - plane[0] * u[k] - plane[1] * v[k] - plane[2]) <= 3.0 * rms + 1e-6
    _normal_into(plane, origin_u, origin_v, camera, up)
    return True


@njit(cache=True)
def _relabel(heatmaps: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16],
             camera: npt.NDArray[np.float64], up: npt.NDArray[np.float64],
             run_start: npt.NDArray[np.int64], run_end: npt.NDArray[np.int64], block_px: int, seed_rows: int,
             min_samples: int, max_seed_rms: float, inlier_tolerance: float, max_cos_up: float,
             threshold: np.float32) -> int:
    """Per block of columns: the plane of the runs' first `seed_rows` rows; where it is one plane and
    upright, the runs' pixels on it swapped to wall. Returns how many pixels changed."""
    height, width = depth_mm.shape
    capacity = block_px * height
    u = np.empty(capacity)
    v = np.empty(capacity)
    m = np.empty(capacity)
    rows = np.empty(capacity, np.int64)
    columns = np.empty(capacity, np.int64)
    use = np.empty(capacity, np.bool_)
    plane = np.zeros(3)
    normal = np.zeros(3)
    changed = 0
    for first in range(0, width, block_px):
        last = min(first + block_px, width)
        origin_u = 0.5 * (first + last - 1)
        origin_v = 0.0
        n = 0
        for j in range(first, last):
            if run_start[j] < 0:
                continue
            for i in range(run_start[j], run_end[j]):
                z = depth_mm[i, j]
                if 0 < z <= MAX_VALID_DEPTH_MM:
                    u[n], v[n], m[n], rows[n], columns[n] = j - origin_u, float(i), 1000.0 / z, i, j
                    use[n] = i < run_start[j] + seed_rows
                    n += 1
        seeds = 0
        for k in range(n):
            seeds += use[k]
        if seeds < min_samples:
            continue
        rms = _fit_plane(u[:n], v[:n], m[:n], use[:n], plane)
        if rms < 0.0 or rms > max_seed_rms:
            continue
        _normal_into(plane, origin_u, origin_v, camera, normal)
        if abs(normal[0] * up[0] + normal[1] * up[1] + normal[2] * up[2]) >= max_cos_up:
            continue  # level: a ceiling
        # Upright: the run's pixels on its plane, found twice (the plane refitted to them once).
        for _ in range(2):
            tolerance = max(3.0 * rms, inlier_tolerance)
            for k in range(n):
                use[k] = abs(m[k] - plane[0] * u[k] - plane[1] * v[k] - plane[2]) < tolerance
            rms = _fit_plane(u[:n], v[:n], m[:n], use[:n], plane)
            if rms < 0.0:
                break
        if rms < 0.0:
            continue
        tolerance = max(3.0 * rms, inlier_tolerance)
        for k in range(n):
            if abs(m[k] - plane[0] * u[k] - plane[1] * v[k] - plane[2]) < tolerance:
                i, j = rows[k], columns[k]
                if _label(heatmaps, i, j, threshold) == CEILING:
                    _swap_wall_ceiling(heatmaps, i, j)
                    changed += 1
    return changed
