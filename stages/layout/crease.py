"""The ceiling's edges moved to where depth puts them (numba passes over heat maps).

The net sees depth at a quarter of its resolution, so the line where the ceiling meets a wall comes
out a pixel or two off, and along a ceiling that is only a sliver at the top of the picture those
pixels are most of it. Depth knows better: on a plane, inverse depth is linear in the pixel, 1/z =
a*u + b*v + c, and inside a room the surface a pixel sees is the nearer of the two planes, so the
ceiling is where the ceiling's plane gives the larger 1/z.

In each column, the first run of ceiling from the top (wherever it starts). Its lower edge, per
block of columns, where a wall ends it: a least-squares plane of 1/z over the ceiling's pixels just
above the net's boundary and one over the wall's just below (a gap of rows left out on each side:
the blurred edge), then both planes fitted once more about the crease they give (a boundary a few
rows off puts wall pixels on the ceiling's side), and where the two planes cross within `band_px`
rows of the net's boundary, the pixels of that band are relabelled by which plane is nearer. Its
upper edge, where the run starts below the top row (a ceiling seen under a lintel or a soffit): what
lies above is nearer and the edge occludes, so the planes' crossing says nothing there; the split
row is where the pixels' 1/z leaves the ceiling's plane for the one above (`_refine_top`).
Relabelling swaps the wall and ceiling heat values of a pixel (or lifts an "other" pixel's ceiling
value to the threshold), so every other consumer of the heat maps (labels, thresholds) sees the
change as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from stages.layout.features import MAX_VALID_DEPTH_MM

WALL, FLOOR, CEILING = 0, 1, 2  # heat-map channels (LAYOUT_CLASSES order)
FIT_ROUNDS = 2
"""Plane fits per block: one about the net's boundary, one about the crease it gives."""
TOP_FIT_ROUNDS = 3
"""Plane fits at a ceiling's upper edge: one from the net's sides of it, two from the samples each
plane fitted better (an edge three rows off takes both to settle, on a ray-cast soffit)."""
PROBE_ROWS = 4
"""Rows between the probes for a ceiling's first row (the net works at a quarter of the resolution)."""


@dataclass(frozen=True, slots=True)
class CreaseConfig:
    """Options of the ceiling-crease refinement (tuned on two layout sets made for it, seeds 303 and
    404, not the held-out one; docs/layout_README.md)."""

    block_px: int = 8
    """Columns that share one pair of plane fits."""
    band_px: int = 6
    """Rows either side of the net's boundary that may change label; a crease farther away is ignored."""
    gap_rows: int = 1
    """Rows next to the net's boundary left out of the fits."""
    fit_rows: int = 10
    """Rows on each side (beyond the gap) that the fits use."""
    min_samples: int = 12
    """Pixels with depth that each fit needs."""
    extend: bool = True
    """Columns of a block whose net says wall up to the top row get the block's crease too."""
    separation_sigmas: float = 3.0
    """The two planes must differ, over the rows fitted, by this many times the fits' RMS residual."""
    noise_floor: float = 0.0005
    """The least RMS residual assumed (1/m): a noise-free image still has millimetre steps."""
    threshold: float = 0.5
    """A pixel whose best heat map is below this is other (as in labels_from_heatmaps)."""
    top_edge: bool = True
    """Also move the upper edge of a ceiling that starts below the top row (seen under a lintel or
    a soffit: an occluding edge, not a crease) to where the pixels' depth leaves the ceiling's plane."""


def refine_ceiling_crease(
    heatmaps: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16], cfg: CreaseConfig = CreaseConfig()
) -> int:
    """Relabel, in place, the bands about the ceiling's edges in (3, H, W) heat maps for (H, W)
    depth in mm; returns how many pixels changed."""
    if heatmaps.ndim != 3 or heatmaps.shape[0] != 3 or heatmaps.shape[1:] != depth_mm.shape:
        raise ValueError(f"heat maps {heatmaps.shape} do not match depth {depth_mm.shape}")
    depth_mm = np.ascontiguousarray(depth_mm, dtype=np.uint16)
    threshold = np.float32(cfg.threshold)
    run_start, run_end = _ceiling_runs(heatmaps, threshold)
    changed = _refine(heatmaps, depth_mm, run_start, run_end, cfg.block_px, cfg.band_px, cfg.gap_rows,
                      cfg.fit_rows, cfg.min_samples, threshold, cfg.extend, cfg.separation_sigmas,
                      cfg.noise_floor)
    if cfg.top_edge:
        changed += _refine_top(heatmaps, depth_mm, run_start, run_end, cfg.block_px, cfg.band_px,
                               cfg.gap_rows, cfg.fit_rows, cfg.min_samples, threshold,
                               cfg.separation_sigmas, cfg.noise_floor)
    return int(changed)


@njit(cache=True, inline="always")
def _label(heatmaps: npt.NDArray[np.float32], i: int, j: int, threshold: np.float32) -> int:
    """labels_from_heatmaps for one pixel, as channel (-1 = other)."""
    wall, floor, ceiling = heatmaps[WALL, i, j], heatmaps[FLOOR, i, j], heatmaps[CEILING, i, j]
    best, label = (wall, WALL) if wall >= floor else (floor, FLOOR)
    if ceiling > best:
        best, label = ceiling, CEILING
    return label if best >= threshold else -1


@njit(cache=True)
def _fit_plane(u: npt.NDArray[np.float64], v: npt.NDArray[np.float64], m: npt.NDArray[np.float64],
               use: npt.NDArray[np.bool_], plane: npt.NDArray[np.float64]) -> float:
    """Least-squares m = a*u + b*v + c over the samples in `use`, into `plane`; returns the RMS
    residual, or -1 when there are too few samples or they do not fix a plane (all in one row)."""
    n = suu = suv = su = svv = sv = sum_ = svm = sm = 0.0
    for k in range(m.shape[0]):
        if use[k]:
            n += 1.0
            suu += u[k] * u[k]
            suv += u[k] * v[k]
            su += u[k]
            svv += v[k] * v[k]
            sv += v[k]
            sum_ += u[k] * m[k]
            svm += v[k] * m[k]
            sm += m[k]
    if n < 3.0:
        return -1.0
    # The normal equations [[suu suv su] [suv svv sv] [su sv n]] x = [sum_ svm sm], by cofactors.
    c00 = svv * n - sv * sv
    c01 = su * sv - suv * n
    c02 = suv * sv - su * svv
    c11 = suu * n - su * su
    c12 = su * suv - suu * sv
    c22 = suu * svv - suv * suv
    det = suu * c00 + suv * c01 + su * c02
    if det == 0.0 or abs(det) < 1e-9 * suu * svv * n:
        return -1.0
    plane[0] = (c00 * sum_ + c01 * svm + c02 * sm) / det
    plane[1] = (c01 * sum_ + c11 * svm + c12 * sm) / det
    plane[2] = (c02 * sum_ + c12 * svm + c22 * sm) / det
    squares = 0.0
    for k in range(m.shape[0]):
        if use[k]:
            residual = m[k] - plane[0] * u[k] - plane[1] * v[k] - plane[2]
            squares += residual * residual
    return np.sqrt(squares / n)


@njit(cache=True)
def _ceiling_runs(heatmaps: npt.NDArray[np.float32], threshold: np.float32) -> tuple[
        npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Per column, the first run of ceiling from the top, [start, end): it may start below the top
    row (a ceiling seen under a lintel); -1 and -1 where a column has none, end = height where it
    runs to the last row. Starts are probed every PROBE_ROWS rows and walked back (a run thinner
    than that below the top row may be missed: reading every row cost 0.3 ms a frame); ends are
    found row by row (the maps are row-major: walking down a column would touch a new cache line at
    every pixel)."""
    height, width = heatmaps.shape[1], heatmaps.shape[2]
    run_start = np.full(width, -1, np.int64)
    run_end = np.full(width, -1, np.int64)
    for i in range(0, height, PROBE_ROWS):
        for j in range(width):
            if run_start[j] < 0 and _is_ceiling(heatmaps, i, j, threshold):
                run_start[j] = i
    first_row = height
    for j in range(width):
        i = run_start[j]
        if i < 0:
            continue
        while i > 0 and _is_ceiling(heatmaps, i - 1, j, threshold):
            i -= 1
        run_start[j] = i
        first_row = min(first_row, i)
    open_columns = 0
    for j in range(width):
        open_columns += run_start[j] >= 0
    i = first_row
    while open_columns and i < height:
        for j in range(width):
            if run_start[j] < 0 or run_start[j] > i or run_end[j] >= 0:
                continue
            if not _is_ceiling(heatmaps, i, j, threshold):
                run_end[j] = i
                open_columns -= 1
        i += 1
    for j in range(width):
        if run_start[j] >= 0 and run_end[j] < 0:
            run_end[j] = height
    return run_start, run_end


@njit(cache=True, inline="always")
def _is_ceiling(heatmaps: npt.NDArray[np.float32], i: int, j: int, threshold: np.float32) -> bool:
    # the ceiling's map alone first: below the threshold it is not ceiling (one map read)
    return heatmaps[CEILING, i, j] >= threshold and _label(heatmaps, i, j, threshold) == CEILING


@njit(cache=True)
def _refine(heatmaps: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16],
            run_start: npt.NDArray[np.int64], run_end: npt.NDArray[np.int64], block_px: int,
            band_px: int, gap_rows: int, fit_rows: int, min_samples: int, threshold: np.float32,
            extend: bool, separation_sigmas: float, noise_floor: float) -> int:
    """The run's lower edge, where a wall ends it: onto the crease of the two planes."""
    height, width = depth_mm.shape
    # The net's first non-ceiling row after the run, where a wall ends it (-1 = none).
    boundary = np.full(width, -1, np.int64)
    for j in range(width):
        b = run_end[j]
        if 0 <= b < height - gap_rows - 1 and _label(heatmaps, b, j, threshold) == WALL:
            boundary[j] = b
    changed = 0
    capacity = 2 * block_px * fit_rows
    u = np.empty(capacity)
    v = np.empty(capacity)
    m = np.empty(capacity)  # 1/z, 1/m
    above = np.empty(capacity, np.bool_)  # sampled on the ceiling's side of the net's boundary
    use_ceiling = np.empty(capacity, np.bool_)
    use_wall = np.empty(capacity, np.bool_)
    ceiling_plane = np.zeros(3)
    wall_plane = np.zeros(3)
    for first in range(0, width, block_px):
        last = min(first + block_px, width)
        columns = 0
        origin_v = 0.0
        for j in range(first, last):
            if boundary[j] >= 0:
                origin_v += boundary[j]
                columns += 1
        if 2 * columns < last - first:
            continue
        origin_v /= columns  # fits in coordinates centred on the block: better conditioned
        origin_u = 0.5 * (first + last - 1)
        top, bottom = height, 0
        for j in range(first, last):
            if boundary[j] >= 0:
                top = min(top, boundary[j] - gap_rows - fit_rows)
                bottom = max(bottom, boundary[j] + gap_rows + fit_rows)
        n = 0
        for i in range(max(0, top), min(height, bottom)):  # row by row, as the maps lie in memory
            for j in range(first, last):
                b = boundary[j]
                if b < 0 or i < b - gap_rows - fit_rows or b - gap_rows <= i < b + gap_rows \
                        or i >= b + gap_rows + fit_rows:
                    continue
                z = depth_mm[i, j]
                label = _label(heatmaps, i, j, threshold)
                if 0 < z <= MAX_VALID_DEPTH_MM and (label == CEILING if i < b else label == WALL):
                    u[n], v[n], m[n], above[n] = j - origin_u, i - origin_v, 1000.0 / z, i < b
                    n += 1
        # Two planes: first from the sides of the net's boundary, then from the sides of the crease
        # they give, each a gap away from it (a boundary a few rows off puts wall pixels on the
        # ceiling's side; the pixels next to the crease fit both planes).
        for k in range(n):
            use_ceiling[k], use_wall[k] = above[k], not above[k]
        rms_ceiling = rms_wall = -1.0
        for iteration in range(FIT_ROUNDS):
            if _count(use_ceiling, n) < min_samples or _count(use_wall, n) < min_samples:
                rms_ceiling = -1.0
                break
            rms_ceiling = _fit_plane(u[:n], v[:n], m[:n], use_ceiling[:n], ceiling_plane)
            rms_wall = _fit_plane(u[:n], v[:n], m[:n], use_wall[:n], wall_plane)
            dv = ceiling_plane[1] - wall_plane[1]
            if rms_ceiling < 0.0 or rms_wall < 0.0 or dv >= 0.0 or iteration == FIT_ROUNDS - 1:
                break
            for k in range(n):
                crease_v = -((ceiling_plane[0] - wall_plane[0]) * u[k] + ceiling_plane[2] - wall_plane[2]) / dv
                use_ceiling[k], use_wall[k] = v[k] < crease_v - gap_rows, v[k] >= crease_v + gap_rows
        if rms_ceiling < 0.0 or rms_wall < 0.0:
            continue
        dv = ceiling_plane[1] - wall_plane[1]  # d(1/z)/dv of ceiling minus wall
        # The ceiling's plane must be the nearer one above the crease (dv < 0), and the two planes
        # must differ by more than the noise over the rows fitted: one plane fitted twice does not.
        noise = max(rms_ceiling, rms_wall, noise_floor)
        if dv >= 0.0 or -dv * (gap_rows + 0.5 * fit_rows) < separation_sigmas * noise:
            continue
        for j in range(first, last):
            b = boundary[j]
            run_top = run_start[j]
            if b < 0:  # a wall up to the top row: the block's crease may still cut a sliver of ceiling
                if not extend or run_start[j] >= 0 or _label(heatmaps, 0, j, threshold) != WALL:
                    continue
                b = run_top = 0
            crease_v = -((ceiling_plane[0] - wall_plane[0]) * (j - origin_u) + ceiling_plane[2]
                         - wall_plane[2]) / dv
            crease = crease_v + origin_v
            if abs(crease - b) > band_px:
                continue
            for i in range(max(run_top, b - band_px), min(height, b + band_px + 1)):
                label = _label(heatmaps, i, j, threshold)
                if label != CEILING and label != WALL:
                    continue
                want = CEILING if i < crease else WALL
                if label != want:
                    _swap_wall_ceiling(heatmaps, i, j)
                    changed += 1
    return changed


@njit(cache=True, inline="always")
def _swap_wall_ceiling(heatmaps: npt.NDArray[np.float32], i: int, j: int) -> None:
    """A pixel's wall and ceiling heat values swapped: the one label changes, the maps stay maps."""
    wall_heat = heatmaps[WALL, i, j]
    heatmaps[WALL, i, j] = heatmaps[CEILING, i, j]
    heatmaps[CEILING, i, j] = wall_heat


@njit(cache=True, inline="always")
def _count(flags: npt.NDArray[np.bool_], n: int) -> int:
    total = 0
    for k in range(n):
        total += flags[k]
    return total


@njit(cache=True, inline="always")
def _plane_at(plane: npt.NDArray[np.float64], u: float, v: float) -> float:
    return plane[0] * u + plane[1] * v + plane[2]


@njit(cache=True)
def _refine_top(heatmaps: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16],
                run_start: npt.NDArray[np.int64], run_end: npt.NDArray[np.int64], block_px: int,
                band_px: int, gap_rows: int, fit_rows: int, min_samples: int, threshold: np.float32,
                separation_sigmas: float, noise_floor: float) -> int:
    """The upper edge of a run that starts below the top row. What lies above it is nearer (a
    lintel, a soffit, a beam), so the planes' crossing says nothing; per block of columns, a plane
    of 1/z over the ceiling's first rows and one over the surface just above, then per column the
    split row in the band that agrees best with which plane each pixel's depth fits (pixels that
    fit neither count for the surface above)."""
    height, width = depth_mm.shape
    changed = 0
    capacity = 2 * block_px * fit_rows
    u = np.empty(capacity)
    v = np.empty(capacity)
    m = np.empty(capacity)
    use_ceiling = np.empty(capacity, np.bool_)
    use_upper = np.empty(capacity, np.bool_)
    ceiling_plane = np.zeros(3)
    upper_plane = np.zeros(3)
    sides = np.empty(2 * band_px + 1, np.int64)  # per row of a column's band: _side
    for first in range(0, width, block_px):
        last = min(first + block_px, width)
        columns = 0
        origin_v = 0.0
        top, bottom = height, 0
        for j in range(first, last):
            t = run_start[j]
            if t > 0:
                origin_v += t
                columns += 1
                top = min(top, t - gap_rows - fit_rows)
                bottom = max(bottom, t + gap_rows + fit_rows)
        if 2 * columns < last - first:
            continue
        origin_v /= columns
        origin_u = 0.5 * (first + last - 1)
        n = 0
        for i in range(max(0, top), min(height, bottom)):
            for j in range(first, last):
                t = run_start[j]
                z = depth_mm[i, j]
                if t <= 0 or z == 0 or z > MAX_VALID_DEPTH_MM:
                    continue
                label = _label(heatmaps, i, j, threshold)
                upper = t - gap_rows - fit_rows <= i < t - gap_rows and label != CEILING
                ceiling = t + gap_rows <= i < min(t + gap_rows + fit_rows, run_end[j]) and label == CEILING
                if upper or ceiling:
                    u[n], v[n], m[n] = j - origin_u, i - origin_v, 1000.0 / z
                    use_ceiling[n], use_upper[n] = ceiling, upper
                    n += 1
        # Fitted from the net's sides of its edge, then again from the samples each plane fits
        # better (an edge a few rows off puts ceiling pixels into the fit of the surface above).
        rms_ceiling = rms_upper = -1.0
        for iteration in range(TOP_FIT_ROUNDS):
            if _count(use_ceiling, n) < min_samples or _count(use_upper, n) < min_samples:
                rms_ceiling = -1.0
                break
            rms_ceiling = _fit_plane(u[:n], v[:n], m[:n], use_ceiling[:n], ceiling_plane)
            rms_upper = _fit_plane(u[:n], v[:n], m[:n], use_upper[:n], upper_plane)
            if rms_ceiling < 0.0 or rms_upper < 0.0 or iteration == TOP_FIT_ROUNDS - 1:
                break
            for k in range(n):
                to_ceiling = abs(m[k] - _plane_at(ceiling_plane, u[k], v[k]))
                use_ceiling[k] = to_ceiling < abs(m[k] - _plane_at(upper_plane, u[k], v[k]))
                use_upper[k] = not use_ceiling[k]
        if rms_ceiling < 0.0 or rms_upper < 0.0:
            continue
        noise = max(rms_ceiling, rms_upper, noise_floor)
        reach = gap_rows + 0.5 * fit_rows  # where the samples lie, either side of the edge
        apart = min(abs(_plane_at(ceiling_plane, 0.0, -reach) - _plane_at(upper_plane, 0.0, -reach)),
                    abs(_plane_at(ceiling_plane, 0.0, reach) - _plane_at(upper_plane, 0.0, reach)))
        if apart < separation_sigmas * noise:
            continue
        for j in range(first, last):
            t = run_start[j]
            if t <= 0:
                continue
            lo, hi = max(0, t - band_px), min(run_end[j], t + band_px + 1)
            # cost of splitting at lo: every pixel of the band on the ceiling's side
            cost = 0
            for i in range(lo, hi):
                sides[i - lo] = _side(depth_mm[i, j], ceiling_plane, upper_plane, j - origin_u, i - origin_v,
                                      separation_sigmas * noise)
                cost += sides[i - lo] < 0
            best_cost, split = cost, lo
            for i in range(lo, hi):  # split at i + 1: row i goes to the surface above
                side = sides[i - lo]
                cost += (side > 0) - (side < 0)
                if cost < best_cost or (cost == best_cost and abs(i + 1 - t) < abs(split - t)):
                    best_cost, split = cost, i + 1
            upper_label = _label(heatmaps, t - 1, j, threshold)
            for i in range(min(split, t), max(split, t)):
                label = _label(heatmaps, i, j, threshold)
                if label == FLOOR:
                    continue
                if i >= split and label != CEILING:  # into the ceiling
                    if label == WALL:
                        _swap_wall_ceiling(heatmaps, i, j)
                    else:
                        heatmaps[CEILING, i, j] = threshold
                    changed += 1
                elif i < split and label == CEILING:  # out of it, to what lies above
                    if upper_label == WALL:
                        _swap_wall_ceiling(heatmaps, i, j)
                    else:
                        heatmaps[CEILING, i, j] = min(heatmaps[CEILING, i, j], np.float32(0.5) * threshold)
                    changed += 1
    return changed


@njit(cache=True, inline="always")
def _side(z: int, ceiling_plane: npt.NDArray[np.float64], upper_plane: npt.NDArray[np.float64],
          u: float, v: float, tolerance: float) -> int:
    """+1 where a pixel's 1/z fits the ceiling's plane (better than the other and within
    `tolerance`), -1 where it does not, 0 without depth."""
    if z == 0 or z > MAX_VALID_DEPTH_MM:
        return 0
    m = 1000.0 / z
    to_ceiling = abs(m - _plane_at(ceiling_plane, u, v))
    return 1 if to_ceiling < abs(m - _plane_at(upper_plane, u, v)) and to_ceiling <= tolerance else -1
