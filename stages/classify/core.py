"""The verdict's numerics, pure functions: a box's reference point, the wall tests, pairing.

- `reference_point(points_m, cfg)`: the dominant near depth mode of a box's points (the person,
  not the background seen through the legs or arms), its median 3D point.
- `WallSet.from_planes(planes, cfg)`: the wall planes as arrays, with each plane's extent as a
  convex polygon in its own 2D basis.
- `judge(points, walls, cfg)`: per reference point, the verdict by both rules, the deciding
  plane and the signed margin.
- `pair_reflections(...)`: a reflected point mirrored across its plane, matched to a real one.
- `mirror_images(...)`: boxes without depth explained as a real person's image across a wall.
- `classify_frame(...)`: all of it for one frame's boxes -> Verdicts (track ids left at -1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
import numpy.typing as npt

from recordings.frame import (
    CLUTTER_PLANE_LABEL,
    Intrinsics,
    LABEL_WALL,
    LAYOUT_CLASSES,
    Plane,
    Verdict,
    Verdicts,
    labels_from_heatmaps,
)
from recordings.geometry import project, up_direction
from recordings.registration import DEPTH_RANGE_M, Registration, window_stride
from stages.classify.config import ClassifyConfig
from stages.classify.tracker import box_iou
from stages.classify.kernels import (
    box_reference_point,
    connects_in_front,
    framing,
    judge_points,
    mask_pixels_in_windows,
    surfaces_holding,
)


def sampled_min_points(cfg: ClassifyConfig, stride: int) -> int:
    """cfg.min_points counts depth pixels; sampled every stride-th row and column, each sample
    stands for stride**2 of them (at least 8 samples)."""
    return max(8, -(-cfg.min_points // (stride * stride))) if stride > 1 else cfg.min_points


def reference_point(
    points_m: npt.NDArray[np.floating], cfg: ClassifyConfig, min_points: int | None = None,
    cut_off: bool = False,
) -> npt.NDArray[np.float32] | None:
    """(N, 3) points of one box -> (3,) the median point of the nearest strong depth mode, or
    None when there are too few finite points (fewer than min_points, default cfg.min_points).

    A mode narrower than cfg.mode_min_width_m (a mirror frame's bar) gives way to the next mode
    that is strong among the points behind it; `cut_off` (the box runs past the side of the depth
    image, so a person's visible strip may be that thin): only to a mode strong among all points."""
    min_points = cfg.min_points if min_points is None else min_points
    points_m = np.asarray(points_m, np.float32)
    finite = np.isfinite(points_m).all(axis=1) & (points_m[:, 2] > 0) if len(points_m) else None
    if finite is None or finite.sum() < min_points:
        return None
    points_m = points_m[finite]  # Nx3
    z = points_m[:, 2]  # N
    z_min = float(z.min())
    bins = ((z - z_min) * np.float32(1.0 / cfg.bin_m)).astype(np.intp)  # N
    counts = np.bincount(bins).astype(np.float32)  # B
    padded = np.concatenate([[0.0], counts, [0.0]]).astype(np.float32)  # B+2
    smooth = 0.25 * padded[:-2] + 0.5 * padded[1:-1] + 0.25 * padded[2:]  # B
    # a mode: not lower than its left neighbour, higher than its right (plateaus count once)
    left = np.concatenate([[-1.0], smooth[:-1]])
    right = np.concatenate([smooth[1:], [-1.0]])
    peaks = np.nonzero((smooth >= left) & (smooth > right))[0]
    centres_m = z_min + (np.arange(len(smooth)) + 0.5) * cfg.bin_m  # B
    top = float(smooth.max())
    nearest = None
    beyond_m = -np.inf  # after a thin bar: only modes past its members, strong among what lies there
    for peak in peaks:  # nearest first
        mode_z = float(centres_m[peak])
        if mode_z <= beyond_m or smooth[peak] < cfg.mode_fraction * top:
            continue
        member = np.abs(z - mode_z) <= cfg.mode_half_width_m
        if member.sum() < min_points:
            continue
        point = np.median(points_m[member], axis=0).astype(np.float32)
        if np.std(points_m[member, 0].astype(np.float64)) * np.sqrt(12.0) >= cfg.mode_min_width_m:
            return point
        if nearest is None:
            nearest = point  # a thin bar: kept unless a wider mode follows
            beyond_m = mode_z + cfg.mode_half_width_m
            if not cut_off:
                rest = smooth[centres_m > beyond_m]
                top = float(rest.max()) if rest.size else np.inf
    return nearest


@dataclass(frozen=True, slots=True)
class WallSet:
    """The planes a person can be behind, as arrays (K planes)."""

    plane_index: npt.NDArray[np.int32]  # (K,) index into Frame.planes
    normals: npt.NDArray[np.float64]  # (K, 3) unit, toward the camera
    offsets_m: npt.NDArray[np.float64]  # (K,)
    has_extent: npt.NDArray[np.bool_]  # (K,) False: extent unknown, treated as infinite
    origins_m: npt.NDArray[np.float64]  # (K, 3) a point of the polygon (its centroid)
    basis: npt.NDArray[np.float64]  # (K, 2, 3) in-plane unit axes
    edge_normals: npt.NDArray[np.float64]  # (K, 4, 2) inward unit normals of the polygon edges
    edge_offsets: npt.NDArray[np.float64]  # (K, 4) inside: edge_normal . q + offset >= 0
    plane_pixels: npt.NDArray[np.bool_] | None  # (H, W) inliers of any plane (all labels)
    all_normals: npt.NDArray[np.float64]  # (P, 3) every plane (all labels), for the band test
    all_offsets_m: npt.NDArray[np.float64]  # (P,)
    all_extents: npt.NDArray[np.float64]  # (P, 4, 3) origin, two in-plane unit axes, half sizes (inf: none)

    @staticmethod
    def from_planes(
        planes: tuple[Plane, ...], cfg: ClassifyConfig, dropped: frozenset[int] = frozenset(),
        pixels: bool = True,
    ) -> WallSet:
        """`dropped`: indices into planes left out entirely (walls, pixel mask and band test);
        plane_index still indexes the full tuple. `pixels`: build the plane-pixel mask (else None)."""
        chosen = [i for i, p in enumerate(planes) if p.label in cfg.plane_labels and i not in dropped]
        k = len(chosen)
        normals = np.zeros((k, 3))
        offsets = np.zeros(k)
        has_extent = np.zeros(k, bool)
        origins = np.zeros((k, 3))
        basis = np.zeros((k, 2, 3))
        edge_normals = np.zeros((k, 4, 2))
        edge_offsets = np.zeros((k, 4))
        up = up_direction(planes)
        for row, index in enumerate(chosen):
            normal, polygon = _plane_geometry(planes[index], up, cfg.walls_full_height)
            normals[row], offsets[row] = normal, float(planes[index].offset_m)
            if polygon is None:
                continue
            origin, axes, inward, offset = polygon
            has_extent[row] = True
            origins[row], basis[row] = origin, axes
            edge_normals[row], edge_offsets[row] = inward, offset
        plane_pixels = None
        # the pixel mask and the band test: the layout's planes, and clutter planes only when they
        # are among plane_labels (a person's own pixels must not vanish into a furniture plane)
        kept = [p for i, p in enumerate(planes) if i not in dropped
                and (p.label in LAYOUT_CLASSES or p.label in cfg.plane_labels)]
        masks = [p.mask for p in kept if p.mask is not None and p.mask.ndim == 2] if pixels else []
        if masks:
            shape = masks[0].shape
            plane_pixels = np.zeros(shape, bool)
            for mask in masks:
                if mask.shape == shape:
                    plane_pixels |= mask
        all_normals = np.array([np.asarray(p.normal, np.float64) for p in kept]).reshape(-1, 3)
        all_normals /= np.maximum(np.sqrt((all_normals**2).sum(axis=1, keepdims=True)), 1e-12)
        all_offsets = np.array([float(p.offset_m) for p in kept], np.float64)
        all_extents = _band_rectangles(kept, cfg)
        return WallSet(
            np.asarray(chosen, np.int32), normals, offsets, has_extent, origins, basis,
            edge_normals, edge_offsets, plane_pixels, all_normals, all_offsets, all_extents,
        )

    def __len__(self) -> int:
        return len(self.plane_index)


def _band_rectangles(planes: list[Plane], cfg: ClassifyConfig) -> npt.NDArray[np.float64]:
    """(P, 4, 3): each plane's extent rectangle for the band test, as origin, two in-plane unit axes
    and (half width, half height, 0), grown by cfg.plane_band_extent_tolerance_m; half sizes inf
    where a plane has no extent, or cfg.plane_band_in_extent is off (the band then runs along the
    infinite plane)."""
    rectangles = np.zeros((len(planes), 4, 3))
    rectangles[:, 3, :2] = np.inf
    if not cfg.plane_band_in_extent:
        return rectangles
    with_extent = [i for i, p in enumerate(planes) if p.extent_m is not None and np.shape(p.extent_m) == (4, 3)]
    if not with_extent:
        return rectangles
    corners = np.array([planes[i].extent_m for i in with_extent], np.float64)  # (E, 4, 3)
    u, v = corners[:, 1] - corners[:, 0], corners[:, 3] - corners[:, 0]
    width, height = np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1)
    ok = (width > 1e-6) & (height > 1e-6)
    rows = np.asarray(with_extent)[ok]
    rectangles[rows, 0] = corners[ok].mean(axis=1)
    rectangles[rows, 1] = u[ok] / width[ok, None]
    rectangles[rows, 2] = v[ok] / height[ok, None]
    grow_m = cfg.plane_band_extent_tolerance_m
    rectangles[rows, 3, 0] = width[ok] / 2 + grow_m
    rectangles[rows, 3, 1] = height[ok] / 2 + grow_m
    return rectangles


def on_a_plane(points_m: npt.NDArray[np.floating], walls: WallSet, band_m: float) -> npt.NDArray[np.bool_]:
    """(M, 3) -> (M,): points within band_m of a plane of walls.all_* and inside its band rectangle."""
    points = np.asarray(points_m, np.float64)
    near = np.abs(points @ walls.all_normals.T + walls.all_offsets_m) < band_m  # MxP
    rel = points[:, None, :] - walls.all_extents[None, :, 0, :]  # MxPx3
    inside = ((np.abs((rel * walls.all_extents[None, :, 1, :]).sum(axis=2)) <= walls.all_extents[None, :, 3, 0])
              & (np.abs((rel * walls.all_extents[None, :, 2, :]).sum(axis=2)) <= walls.all_extents[None, :, 3, 1]))
    return (near & inside).any(axis=1)


_Polygon = tuple[npt.NDArray[np.float64], ...]
_GEOMETRY: dict[tuple[int, int, bytes, bool], tuple[object, object, npt.NDArray[np.float64], _Polygon | None]] = {}
"""Memo of _plane_geometry by the identity of a plane's normal and extent arrays (held in the value,
so the ids stay theirs): a reused layout hands the same planes, re-masked, to every frame."""
_GEOMETRY_MAX = 256


def _plane_geometry(
    plane: Plane, up: npt.NDArray[np.float64], walls_full_height: bool
) -> tuple[npt.NDArray[np.float64], _Polygon | None]:
    """A plane's unit normal and extent polygon (origin, axes, inward edge normals, offsets): a
    vertical wall's full-height strip (walls_full_height) or its inliers' rectangle; None if
    degenerate."""
    key = (id(plane.normal), id(plane.extent_m), up.tobytes(), walls_full_height and plane.label == "wall")
    hit = _GEOMETRY.get(key)
    if hit is not None:
        return hit[2], hit[3]
    normal = np.asarray(plane.normal, np.float64)
    normal = normal / math.sqrt(float(normal @ normal))
    corners = np.asarray(plane.extent_m, np.float64)
    polygon = None
    if key[3] and abs(normal @ up) < 0.5:
        polygon = _vertical_strip(corners, normal, up)
    if polygon is None:
        polygon = _extent_polygon(corners, normal)
    if len(_GEOMETRY) >= _GEOMETRY_MAX:
        _GEOMETRY.clear()
    _GEOMETRY[key] = (plane.normal, plane.extent_m, normal, polygon)
    return normal, polygon


Vec = tuple[float, float, float]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec) -> Vec | None:
    length = math.sqrt(_dot(a, a))
    return None if length < 1e-6 else (a[0] / length, a[1] / length, a[2] / length)


def _corners(corners_m: npt.NDArray[np.float64]) -> list[Vec] | None:
    """(4, 3) corners as float tuples; None if not 4 finite corners. (A handful of corners per
    plane: plain floats are several times faster than numpy calls here.)"""
    if corners_m.shape != (4, 3):
        return None
    corners = [tuple(row) for row in corners_m.tolist()]
    if not all(math.isfinite(v) for row in corners for v in row):
        return None
    return corners  # type: ignore[return-value]


def _vertical_strip(
    corners_m: npt.NDArray[np.float64], normal: npt.NDArray[np.float64],
    up: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], ...] | None:
    """A wall's extent as its corners' horizontal span, unbounded up and down: the same
    (origin, axes, inward edge normals (4, 2), offsets (4,)) as _extent_polygon, with the two
    horizontal edges always satisfied; None if degenerate."""
    corners = _corners(corners_m)
    if corners is None:
        return None
    n, u = tuple(normal.tolist()), tuple(up.tolist())
    along = _dot(u, n)
    vertical = _unit((u[0] - along * n[0], u[1] - along * n[1], u[2] - along * n[2]))
    if vertical is None:
        return None
    horizontal = _cross(vertical, n)  # unit: vertical and normal are orthonormal
    origin = tuple(sum(c[k] for c in corners) / 4.0 for k in range(3))
    h = [_dot((c[0] - origin[0], c[1] - origin[1], c[2] - origin[2]), horizontal) for c in corners]
    if max(h) - min(h) < 1e-6:
        return None
    inward = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    offsets = np.array([-min(h), max(h), 1e9, 1e9])
    return np.array(origin), np.array([horizontal, vertical]), inward, offsets


def _extent_polygon(
    corners_m: npt.NDArray[np.float64], normal: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], ...] | None:
    """(4, 3) corners -> (origin (3,), axes (2, 3), inward edge normals (4, 2), offsets (4,)),
    the corners ordered counter-clockwise around their centroid; None if degenerate."""
    corners = _corners(corners_m)
    if corners is None:
        return None
    n = tuple(normal.tolist())
    origin = tuple(sum(c[k] for c in corners) / 4.0 for k in range(3))
    first = tuple(corners[0][k] - origin[k] for k in range(3))
    along = _dot(first, n)
    e1 = _unit((first[0] - along * n[0], first[1] - along * n[1], first[2] - along * n[2]))
    if e1 is None:
        return None
    e2 = _cross(n, e1)
    q = []
    for c in corners:
        d = (c[0] - origin[0], c[1] - origin[1], c[2] - origin[2])
        q.append((_dot(d, e1), _dot(d, e2)))
    q.sort(key=lambda point: math.atan2(point[1], point[0]))  # counter-clockwise
    inward, offsets = [], []
    for k in range(4):
        (ax, ay), (bx, by) = q[k], q[(k + 1) % 4]
        length = math.hypot(bx - ax, by - ay)
        if length < 1e-6:
            return None
        nx, ny = -(by - ay) / length, (bx - ax) / length  # left of a counter-clockwise edge
        inward.append((nx, ny))
        offsets.append(-(nx * ax + ny * ay))
    return np.array(origin), np.array([e1, e2]), np.array(inward), np.array(offsets)


@dataclass(frozen=True, slots=True)
class Judgement:
    """Per reference point (N), the outcome of both rules."""

    reflected: npt.NDArray[np.bool_]  # (N,) by cfg.rule
    reflected_infinite: npt.NDArray[np.bool_]  # (N,)
    margin_m: npt.NDArray[np.float64]  # (N,) signed distance to the deciding plane (cfg.rule)
    deciding: npt.NDArray[np.intp]  # (N,) row into WallSet, -1 if none
    margin_infinite_m: npt.NDArray[np.float64]  # (N,)
    deciding_infinite: npt.NDArray[np.intp]  # (N,)


def behind_margin_m(z_m: npt.NDArray[np.floating], cfg: ClassifyConfig) -> npt.NDArray[np.float64]:
    """Depth (metres) -> how far behind a wall a point must be to count as behind it."""
    z = np.asarray(z_m, np.float64)
    return cfg.margin_base_m + cfg.margin_per_m2 * z * z


def _behind_margin(z_m: float, cfg: ClassifyConfig) -> float:
    """behind_margin_m for one depth, in Python floats (the same arithmetic, without numpy's
    per-call cost)."""
    return cfg.margin_base_m + cfg.margin_per_m2 * z_m * z_m


def judge(
    points_m: npt.NDArray[np.floating], walls: WallSet, cfg: ClassifyConfig, kernel: bool = True
) -> Judgement:
    """(N, 3) finite reference points -> both rules' verdicts against K walls.

    Signed distance s = n.X + d (negative: behind). Paper's rule: the deciding plane is the wall
    with the smallest s; behind it by more than the margin -> reflected. Extent rule: only walls
    that the ray from the camera (the origin) through X meets, at a point inside the wall's
    extent polygon (grown by cfg.extent_tolerance_m), are candidates. `kernel`: one numba loop
    (kernels.judge_points); False: the numpy below, the readable reference (same results)."""
    points = np.asarray(points_m, np.float64).reshape(-1, 3)  # Nx3
    n, k = len(points), len(walls)
    if k == 0 or n == 0:
        none = np.full(n, -1, np.intp)
        return Judgement(np.zeros(n, bool), np.zeros(n, bool), np.full(n, np.nan), none,
                         np.full(n, np.nan), none.copy())
    if kernel:
        deciding_ext, margin_ext, deciding_inf, margin_inf, margin = judge_points(
            np.ascontiguousarray(points), walls.normals, walls.offsets_m, walls.has_extent, walls.origins_m,
            walls.basis, walls.edge_normals, walls.edge_offsets, cfg.extent_tolerance_m, cfg.margin_base_m,
            cfg.margin_per_m2,
        )
        return _judgement(deciding_ext, margin_ext, deciding_inf, margin_inf, margin, cfg)
    along = points @ walls.normals.T  # NxK, n.X
    signed = along + walls.offsets_m[None, :]  # NxK
    margin = behind_margin_m(points[:, 2], cfg)  # N
    # where the ray t*X (t > 0) meets each plane: t = -d / (n.X)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = -walls.offsets_m[None, :] / along  # NxK; inf/nan: ray parallel to the plane
        hit = points[:, None, :] * t[..., None]  # NxKx3
        local = np.einsum("nkc,kac->nka", hit - walls.origins_m[None], walls.basis)  # NxKx2
        inside_edges = (
            np.einsum("nka,kea->nke", local, walls.edge_normals) + walls.edge_offsets[None]
        )  # NxKx4
        in_extent = np.all(inside_edges >= -cfg.extent_tolerance_m, axis=2)  # NxK
    crossed = np.isfinite(t) & (t > 0) & np.where(walls.has_extent[None, :], in_extent, True)

    def decide(candidate: npt.NDArray[np.bool_]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]]:
        masked = np.where(candidate, signed, np.inf)  # NxK
        best = np.argmin(masked, axis=1)  # N
        best_signed = masked[np.arange(n), best]
        found = np.isfinite(best_signed)
        return np.where(found, best, -1), np.where(found, best_signed, np.nan)

    deciding_inf, margin_inf = decide(np.ones((n, k), bool))
    deciding_ext, margin_ext = decide(crossed)
    return _judgement(deciding_ext, margin_ext, deciding_inf, margin_inf, margin, cfg)


def _judgement(
    deciding_ext: npt.NDArray[np.intp], margin_ext: npt.NDArray[np.float64], deciding_inf: npt.NDArray[np.intp],
    margin_inf: npt.NDArray[np.float64], behind_m: npt.NDArray[np.float64], cfg: ClassifyConfig,
) -> Judgement:
    reflected_inf = margin_inf < -behind_m  # nan compares False
    reflected_ext = margin_ext < -behind_m
    if cfg.rule == "infinite":
        return Judgement(reflected_inf, reflected_inf, margin_inf, deciding_inf, margin_inf,
                         deciding_inf)
    return Judgement(reflected_ext, reflected_inf, margin_ext, deciding_ext, margin_inf,
                     deciding_inf)


def pair_reflections(
    points_m: npt.NDArray[np.floating],
    reflected: npt.NDArray[np.bool_],
    real: npt.NDArray[np.bool_],
    deciding_normals: npt.NDArray[np.floating],
    signed_m: npt.NDArray[np.floating],
    max_distance_m: float,
) -> npt.NDArray[np.int32]:
    """For each reflected point, mirror it across its deciding plane (X - 2 s n) and return the
    index of the nearest real point within max_distance_m, else -1 (N,)."""
    points = np.asarray(points_m, np.float64).tolist()  # N x 3 floats: a handful of people
    pairs = np.full(len(points), -1, np.int32)
    real_index = np.flatnonzero(real).tolist()
    if not real_index:
        return pairs
    normals = np.asarray(deciding_normals, np.float64).tolist()
    signed = np.asarray(signed_m, np.float64).tolist()
    for i in np.flatnonzero(reflected).tolist():
        twice = 2.0 * signed[i]
        mirrored = [points[i][k] - twice * normals[i][k] for k in range(3)]
        distance = []
        for j in real_index:
            dx, dy, dz = (points[j][k] - mirrored[k] for k in range(3))
            distance.append(math.sqrt(dx * dx + dy * dy + dz * dz))
        nearest = min(range(len(distance)), key=distance.__getitem__)  # the first of equals, as argmin
        if distance[nearest] <= max_distance_m:
            pairs[i] = real_index[nearest]
    return pairs


@dataclass(frozen=True, slots=True)
class MirrorImage:
    """An unknown box explained as the image of real detection `real` across wall row `wall`."""

    real: int
    wall: int
    point_m: npt.NDArray[np.float64]  # (3,) the image: the person's point mirrored across the wall
    behind_m: float  # how far behind the wall the image is (the person's distance in front of it)


def _seen_by_depth(point_m: npt.NDArray[np.float64], registration: Registration) -> bool:
    """Whether the depth camera's image holds this point's projection (depth camera frame)."""
    if point_m[2] <= 0:
        return False
    d = registration.depth_intrinsics
    u, v = project(point_m, d)
    return bool(0 <= u < d.width and 0 <= v < d.height)


def _cut_sides(box: npt.NDArray[np.floating], color: Intrinsics) -> tuple[bool, bool, bool, bool]:
    """Per side of a color box (x0, y0, x1, y1), whether it lies on the image's border (the box is
    cut off there)."""
    return (float(box[0]) <= 1.0, float(box[1]) <= 1.0, float(box[2]) >= color.width - 1.0,
            float(box[3]) >= color.height - 1.0)


def _image_box(
    box: npt.NDArray[np.float64], depth_m: float, normal: npt.NDArray[np.float64], offset_m: float,
    registration: Registration,
) -> tuple[tuple[float, float, float, float], tuple[bool, bool, bool, bool]]:
    """A real person's color box, its corners put at the person's depth (color camera frame) and
    mirrored across the plane n.X + d = 0 (depth camera frame) -> the image's box (x0, y0, x1, y1),
    clipped to the color image, and per side whether the person's box was cut off by the image's
    border there (the image's extent on that side is then unknown). A mirror flips left and right:
    each side of the image's box comes from the person's side that projects there."""
    color = registration.color_intrinsics
    center, directions = registration.color_corner_rays(box)  # x0y0, x1y0, x0y1, x1y1
    in_depth = center + depth_m * directions  # 4x3: the corners at the person's depth (color frame z)
    mirrored = in_depth - 2.0 * (in_depth @ normal + offset_m)[:, None] * normal[None, :]
    uv = project(registration.color_from_depth.apply(mirrored), color)  # 4x2
    from_x0, from_x1 = uv[[0, 2], 0].mean(), uv[[1, 3], 0].mean()
    from_y0, from_y1 = uv[[0, 1], 1].mean(), uv[[2, 3], 1].mean()
    cut = _cut_sides(box, color)
    left_cut, right_cut = (cut[0], cut[2]) if from_x0 <= from_x1 else (cut[2], cut[0])
    top_cut, bottom_cut = (cut[1], cut[3]) if from_y0 <= from_y1 else (cut[3], cut[1])
    image = (max(0.0, float(uv[:, 0].min())), max(0.0, float(uv[:, 1].min())),
             min(float(color.width), float(uv[:, 0].max())), min(float(color.height), float(uv[:, 1].max())))
    return image, (left_cut, top_cut, right_cut, bottom_cut)


def _overhang(box: npt.NDArray[np.floating], image: list[float]) -> float:
    """How far the box reaches above or below the predicted image box (x0, y0, x1, y1), as a fraction
    of the image box's height. Only up and down: a mirror in an upright wall keeps heights, while the
    image's sides depend on the body's depth and the border's clipping."""
    height = max(image[3] - image[1], 1.0)
    return max((image[1] - float(box[1])) / height, (float(box[3]) - image[3]) / height, 0.0)


def _holds(box: npt.NDArray[np.floating], u: float, v: float, color: Intrinsics) -> bool:
    """Whether (u, v) lies in the box, a side of it on the image's border reaching past the border
    (the point may project outside the picture, where the box is cut off)."""
    cut = _cut_sides(box, color)
    x0, y0 = (-math.inf if cut[0] else float(box[0])), (-math.inf if cut[1] else float(box[1]))
    x1, y1 = (math.inf if cut[2] else float(box[2])), (math.inf if cut[3] else float(box[3]))
    return x0 <= u <= x1 and y0 <= v <= y1


def mirror_images(
    boxes: npt.NDArray[np.float64],
    points_m: npt.NDArray[np.float64],
    verdict: list[Verdict],
    walls: WallSet,
    registration: Registration,
    cfg: ClassifyConfig,
    kernel: bool = True,
    candidates: npt.NDArray[np.bool_] | None = None,
) -> dict[int, MirrorImage]:
    """Unknown boxes (N, 4 color; among `candidates`, None: all) -> the real person whose image
    across a wall each one is.

    For every real detection with a point P and every wall it stands in front of (signed distance
    s >= cfg.mirror_image_min_front_m), the image P' = P - 2 s n, which must project into the unknown
    box; the line of sight to P' must meet that wall inside its extent (the extent rule's deciding
    wall) or where the depth camera does not see (outside its image: the extent there is unknown).
    The image's box is the person's box mirrored at their depth (`_image_box`); where the person's
    box is cut off by the image's border, that side of the image's box is left to the unknown box.
    Greedy by IoU (>= cfg.mirror_image_min_iou): a box is one image, a person has one per wall."""
    unknown = [i for i, v in enumerate(verdict) if v == "unknown" and (candidates is None or candidates[i])]
    real = [j for j, v in enumerate(verdict) if v == "real" and np.isfinite(points_m[j]).all()]
    if not unknown or not real or len(walls) == 0:
        return {}
    to_color, color = registration.color_from_depth, registration.color_intrinsics
    matches: list[tuple[float, int, int, int, npt.NDArray[np.float64], float]] = []
    for j in real:
        point = points_m[j]
        depth_m = float(to_color.apply(point)[2])
        if depth_m <= 0:
            continue
        signed = walls.normals @ point + walls.offsets_m  # (K,)
        for w in np.flatnonzero(signed >= cfg.mirror_image_min_front_m).tolist():
            image = point - 2.0 * signed[w] * walls.normals[w]
            image_color = to_color.apply(image)
            if image_color[2] <= DEPTH_RANGE_M[0]:
                continue
            along = float(walls.normals[w] @ image)
            crossing = image * (-walls.offsets_m[w] / along) if along != 0.0 else image
            if judge(image[None], walls, cfg, kernel).deciding[0] != w and _seen_by_depth(crossing, registration):
                continue  # the line of sight meets the wall outside its seen extent
            u, v = project(image_color, color)
            predicted, cut = _image_box(boxes[j], depth_m, walls.normals[w], float(walls.offsets_m[w]), registration)
            for i in unknown:
                box = boxes[i]
                if not _holds(box, u, v, color):
                    continue
                sides = [float(box[k]) if cut[k] else predicted[k] for k in range(4)]
                iou = float(box_iou(np.array(sides), boxes[i])[0, 0])
                if iou >= cfg.mirror_image_min_iou and _overhang(box, sides) <= cfg.mirror_image_max_overhang:
                    matches.append((iou, i, j, w, image, float(signed[w])))
    found: dict[int, MirrorImage] = {}
    used: set[tuple[int, int]] = set()
    for _, i, j, w, image, behind_m in sorted(matches, key=lambda c: -c[0]):
        if i in found or (j, w) in used:
            continue
        found[i] = MirrorImage(j, w, image, behind_m)
        used.add((j, w))
    return found


def unknown_verdicts(count: int) -> Verdicts:
    """Verdicts for `count` detections that cannot be judged (no depth, no layout)."""
    return Verdicts(
        verdict=("unknown",) * count,
        verdict_infinite=("unknown",) * count,
        margin_m=np.full(count, np.nan, np.float32),
        plane_index=np.full(count, -1, np.int32),
        point_m=np.full((count, 3), np.nan, np.float32),
        pair_index=np.full(count, -1, np.int32),
        track_id=np.full(count, -1, np.int32),
        from_track=np.zeros(count, bool),
        smoothed=np.zeros(count, bool),
    )


def wall_fraction(
    layout: npt.NDArray[np.float32],
    window: tuple[int, int, int, int] | None,
    depth_mm: npt.NDArray[np.uint16],
    no_depth_only: bool = False,
) -> float:
    """Fraction of a depth-image window (r0, r1, c0, c1) that the (3, h, w) layout heat maps
    label wall (the window is scaled when the layout has another resolution), counting with
    no_depth_only only wall pixels without a depth return; 0 if no window."""
    if window is None:
        return 0.0
    r0, r1, c0, c1 = window
    sy, sx = layout.shape[1] / depth_mm.shape[0], layout.shape[2] / depth_mm.shape[1]
    rows = slice(int(r0 * sy), max(int(r0 * sy) + 1, int(round(r1 * sy))))
    cols = slice(int(c0 * sx), max(int(c0 * sx) + 1, int(round(c1 * sx))))
    wall = labels_from_heatmaps(layout[:, rows, cols]) == LABEL_WALL  # hxw at layout size
    if wall.size == 0:
        return 0.0
    if no_depth_only:
        no_return = depth_mm[r0:r1, c0:c1] == 0
        if no_return.shape != wall.shape:
            no_return = cv2.resize(no_return.astype(np.uint8), (wall.shape[1], wall.shape[0]),
                                   interpolation=cv2.INTER_NEAREST).astype(bool)
        wall &= no_return
    return float(wall.mean())


NOMINAL_DEPTH_M = 3.0
"""Depth at which a box without depth is mapped into the depth image (parallax error ~2 px)."""


def planes_in_boxes(
    planes: tuple[Plane, ...],
    boxes: npt.NDArray[np.floating],
    registration: Registration,
    cfg: ClassifyConfig,
    shape: tuple[int, int],
) -> frozenset[int]:
    """Indices of the planes of cfg.plane_labels with at least cfg.max_wall_in_boxes_fraction of
    their (H, W) inlier mask inside the union of the (N, 4) color boxes mapped into the depth
    image at NOMINAL_DEPTH_M: a person's body fitted as a wall (empty if the option is off)."""
    if cfg.max_wall_in_boxes_fraction <= 0 or len(boxes) == 0:
        return frozenset()
    candidates = [i for i, p in enumerate(planes) if p.label in cfg.plane_labels
                  and p.mask is not None and p.mask.shape == shape]
    if not candidates:
        return frozenset()
    windows = [w for w in (registration.depth_box(box, NOMINAL_DEPTH_M)
                           for box in np.asarray(boxes, np.float64).reshape(-1, 4))
               if w is not None]
    if not windows:
        return frozenset()
    window_array = np.array(windows, np.int64).reshape(-1, 4)
    union_bound = sum(window_area(w) for w in windows)  # the union is at most this
    dropped = set()
    for i in candidates:
        mask = planes[i].mask
        needed = cfg.max_wall_in_boxes_fraction * np.count_nonzero(mask)
        if 0 < needed <= union_bound and mask_pixels_in_windows(mask.view(np.uint8), window_array) >= needed:
            dropped.add(i)
    return frozenset(dropped)

_NO_EXCLUSION: dict[tuple[int, int], npt.NDArray[np.bool_]] = {}


def _kernel_point(
    depth_mm: npt.NDArray[np.uint16],
    box: npt.NDArray[np.float64],
    excluded: npt.NDArray[np.bool_] | None,
    walls: WallSet,
    registration: Registration,
    cfg: ClassifyConfig,
    claimed: tuple[npt.NDArray[np.float64], float] | None = None,
) -> tuple[npt.NDArray[np.float64], int]:
    """One box's reference point by the numba kernel, nan (3,) if unknown; and how many depth
    pixels support it (box pixels left after the plane exclusion, stride undone). `claimed`:
    (another box, its reference depth): its pixels within mode_half_width_m of that depth are left out."""
    window = registration.depth_window(box)
    if window is None:
        return np.full(3, np.nan), 0
    r0, r1, c0, c1 = window
    stride = window_stride(r1 - r0, c1 - c0, cfg.max_window_pixels)
    if excluded is None:
        excluded = _NO_EXCLUSION.get(depth_mm.shape)
        if excluded is None:
            excluded = _NO_EXCLUSION.setdefault(depth_mm.shape, np.zeros(depth_mm.shape, bool))
    band_m = cfg.plane_band_m if cfg.exclude_plane_pixels else 0.0
    r = registration
    point, n = box_reference_point(
        depth_mm, excluded, walls.all_normals, walls.all_offsets_m, walls.all_extents, band_m,
        r.pixel_constants, r.b_u, r.b_v, r.b_w,
        r0, r1, c0, c1, stride, float(box[0]), float(box[1]), float(box[2]), float(box[3]),
        DEPTH_RANGE_M[0], DEPTH_RANGE_M[1],
        cfg.bin_m, cfg.mode_fraction, cfg.mode_half_width_m, sampled_min_points(cfg, stride), cfg.mode_min_width_m,
        _cut_off(window, depth_mm.shape), *_claim_args(claimed, cfg),
    )
    return point, int(n) * stride * stride


def _cut_off(window: tuple[int, int, int, int], shape: tuple[int, ...]) -> bool:
    """The box's depth window reaches the left or right side of the depth image (the box runs past
    the depth camera's field of view: what it shows of a person may be a strip)."""
    return window[2] <= 0 or window[3] >= shape[1]


def _claim_args(claimed: tuple[npt.NDArray[np.float64], float] | None, cfg: ClassifyConfig) -> tuple[float, ...]:
    """(x0, y0, x1, y1, z_lo, z_hi) of a claimed box's pixels for the kernel; an empty box if none."""
    if claimed is None:
        return 1.0, 1.0, 0.0, 0.0, 1.0, 0.0
    box, z_m = claimed
    return (float(box[0]), float(box[1]), float(box[2]), float(box[3]),
            z_m - cfg.mode_half_width_m, z_m + cfg.mode_half_width_m)


def _boxes_overlap(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether two (x0, y0, x1, y1) boxes share some area."""
    return min(a[2], b[2]) > max(a[0], b[0]) and min(a[3], b[3]) > max(a[1], b[1])


def overlapping_claims(
    boxes: npt.NDArray[np.float64], points: npt.NDArray[np.float64], depth_mm: npt.NDArray[np.uint16],
    registration: Registration, cfg: ClassifyConfig,
) -> dict[int, int]:
    """cfg.claim_overlaps: for overlapping boxes whose reference points lie within
    mode_half_width_m in depth (one surface, two boxes), the box where that surface is the
    smaller share of its pixels -> the box that owns it (the larger share)."""
    def share(i: int, z_m: float) -> float:
        box_points, _ = registration.box_points(depth_mm, boxes[i], cfg.max_window_pixels)
        valid = box_points[:, 2] > 0
        on_surface = np.abs(box_points[:, 2] - z_m) <= cfg.mode_half_width_m
        return float(on_surface.sum() / max(1, valid.sum()))

    claims: dict[int, int] = {}
    finite = np.isfinite(points).all(axis=1).tolist()
    depth_m = points[:, 2].tolist()
    corners = boxes.tolist()  # plain floats: a handful of boxes, many comparisons
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            if not (finite[i] and finite[j]) or abs(depth_m[i] - depth_m[j]) > cfg.mode_half_width_m:
                continue
            if not _boxes_overlap(corners[i], corners[j]):
                continue
            z_m = depth_m[i]
            owner, other = (i, j) if share(i, z_m) >= share(j, z_m) else (j, i)
            claims.setdefault(other, owner)
    return claims


def _numpy_point(
    depth_mm: npt.NDArray[np.uint16],
    box: npt.NDArray[np.float64],
    excluded: npt.NDArray[np.bool_] | None,
    walls: WallSet,
    registration: Registration,
    cfg: ClassifyConfig,
    claimed: tuple[npt.NDArray[np.float64], float] | None = None,
) -> tuple[npt.NDArray[np.float64], int]:
    """_kernel_point in numpy: the readable reference (tests check they agree)."""
    window = registration.depth_window(box)
    stride = 1 if window is None else window_stride(window[1] - window[0], window[3] - window[2],
                                                    cfg.max_window_pixels)
    box_points, flat_index = registration.box_points(depth_mm, box, cfg.max_window_pixels)
    keep = np.ones(len(box_points), bool)
    if excluded is not None and len(flat_index):
        keep &= ~excluded.reshape(-1)[flat_index]
    if claimed is not None and len(flat_index):
        claimed_box, z_m = claimed
        _, in_claimed = registration.box_points(depth_mm, claimed_box)
        keep &= ~(np.isin(flat_index, in_claimed) & (np.abs(box_points[:, 2] - z_m) <= cfg.mode_half_width_m))
    box_points = box_points[keep]
    if cfg.exclude_plane_pixels and cfg.plane_band_m > 0 and len(walls.all_offsets_m):
        box_points = box_points[~on_a_plane(box_points, walls, cfg.plane_band_m)]
    point = reference_point(box_points, cfg, sampled_min_points(cfg, stride),
                            window is not None and _cut_off(window, depth_mm.shape))
    return (np.full(3, np.nan) if point is None else point.astype(np.float64)), len(box_points) * stride * stride


def window_area(window: tuple[int, int, int, int] | None) -> int:
    """Pixels of a depth window (r0, r1, c0, c1) from Registration.depth_box; 0 for None."""
    return 0 if window is None else (window[1] - window[0]) * (window[3] - window[2])


def box_depth_area(box: npt.NDArray[np.floating], registration: Registration) -> float:
    """A color box's area in depth pixels (the two cameras' focal lengths), whether or not the depth
    image covers it: a box past the side of the depth camera's narrower view keeps its size."""
    color, depth = registration.color_intrinsics, registration.depth_intrinsics
    x0, y0, x1, y1 = (float(b) for b in box)
    return max(x1 - x0, 0.0) * max(y1 - y0, 0.0) * depth.fx * depth.fy / (color.fx * color.fy)


def _seed_pixel(point_m: npt.NDArray[np.float64], registration: Registration) -> tuple[int, int] | None:
    """The depth pixel (row, col) a depth-frame point projects to; None if behind or outside."""
    di = registration.depth_intrinsics
    x, y, z = point_m.tolist()
    if not z > 0:
        return None
    col, line = int(round(di.fx * x / z + di.cx)), int(round(di.fy * y / z + di.cy))
    return (line, col) if 0 <= line < di.height and 0 <= col < di.width else None


def seen_through_opening(
    depth_mm: npt.NDArray[np.uint16],
    point_m: npt.NDArray[np.float64],
    walls: WallSet,
    row: int,
    registration: Registration,
    cfg: ClassifyConfig,
) -> bool:
    """Whether the surface of the person at point_m (behind wall `row`) continues without a depth
    jump to the camera's side of that wall (cfg.opening_check): an opening, not a mirror."""
    seed = _seed_pixel(point_m, registration)
    if seed is None:
        return False
    z = float(point_m[2])
    reached = connects_in_front(
        depth_mm, registration.rays, walls.normals[row], float(walls.offsets_m[row]), seed[0], seed[1], 4, z,
        cfg.mode_half_width_m, cfg.opening_step_fraction, cfg.opening_step_floor_m, cfg.opening_far_step_m,
        _behind_margin(z, cfg), cfg.opening_max_pixels,
    )
    return bool(reached == 1)


def framed_margin_m(
    depth_mm: npt.NDArray[np.uint16],
    point_m: npt.NDArray[np.float64],
    registration: Registration,
    cfg: ClassifyConfig,
    min_pixels: int = 1,
    up: npt.NDArray[np.float64] | None = None,
    seen: bool = True,
    needs_border: bool = False,
) -> float | None:
    """cfg.framed_check for one reference point: how far the frame stands in front of the person
    (its mean depth less that of the person's plane at its pixels; negative) when the region behind
    them is closed in on all four sides by a nearer surface that stands in front of them by more
    than cfg.framed_margin_fraction of the behind-the-wall margin; None otherwise. The person's plane
    (cfg.framed_upright_plane, given the room's `up`): upright through the point, facing the camera,
    so a frame's bottom bar, deeper than its top on a tilted camera, is judged where it stands; else
    the plane of constant depth. A region under `min_pixels` (the person's own minimal support: a
    speck of a body cut out by nearer furniture) is no mirror. `seen`: the depth camera sees enough
    of the person's box (cfg.framed_min_seen_fraction) for two borders of the picture to close the
    region (cfg.framed_picture_corner, cfg.framed_picture_opposite). `needs_border`: part of the
    box lies beyond the depth camera's view (cfg.framed_min_seen_closed_fraction), so a region that
    reaches no border of the picture, closed by the frame on every side, is not the box's image."""
    seed = _seed_pixel(point_m, registration)
    if seed is None:
        return None
    z = float(point_m[2])
    front = _level_front(z, cfg)
    if cfg.framed_upright_plane and up is not None:
        toward = -point_m + float(point_m @ up) * up  # horizontal, from the point toward the camera
        length = math.sqrt(float(toward @ toward))
        if length > 1e-6:
            normal = toward / length
            front[:4] = (*normal, -float(normal @ point_m))
    return _framed(depth_mm, seed, 4, z, front, registration, cfg, seen, min_pixels, needs_border=needs_border)


def _level_front(z_m: float, cfg: ClassifyConfig) -> npt.NDArray[np.float64]:
    """kernels.framing's `front` for a person at depth z_m: the plane of constant depth (n . X + d
    = 0 with n = (0, 0, -1), d = z_m) and the framed check's margin there."""
    return np.array([0.0, 0.0, -1.0, z_m, cfg.framed_margin_fraction * _behind_margin(z_m, cfg)])


def framed_beyond_range(
    depth_mm: npt.NDArray[np.uint16],
    window: tuple[int, int, int, int],
    registration: Registration,
    cfg: ClassifyConfig,
    seen: bool = True,
) -> bool:
    """cfg.framed_beyond_range for a box's depth window that mostly returns no depth: whether the
    region without depth there (from the pixel without depth nearest the window's centre) is closed
    in as cfg.framed_check asks, the person put at cfg.sensor_range_m (their image lies beyond
    it), the region holding at least cfg.min_support_fraction of the window and returning depth in
    cfg.framed_beyond_range_far_fraction of its pixels."""
    r0, r1, c0, c1 = window
    front = _level_front(cfg.sensor_range_m, cfg)
    min_pixels = max(1, int(cfg.min_support_fraction * window_area(window)))
    return _framed(depth_mm, ((r0 + r1) // 2, (c0 + c1) // 2), max(r1 - r0, c1 - c0) // 2, 0.0, front,
                   registration, cfg, seen, min_pixels, cfg.framed_beyond_range_far_fraction) is not None


def _framed(
    depth_mm: npt.NDArray[np.uint16], seed: tuple[int, int], seed_radius: int, z_m: float,
    front: npt.NDArray[np.float64], registration: Registration, cfg: ClassifyConfig, seen: bool,
    min_pixels: int, min_with_depth_fraction: float = 0.0, needs_border: bool = False,
) -> float | None:
    """The framing walk from `seed` (kernels.framing; z_m 0: from a pixel without depth, which then
    count towards min_pixels) and the closure of its region: how far the frame stands in front of
    the person's plane `front`, or None when the region is open, under min_pixels, returns depth
    in under min_with_depth_fraction of its pixels, or reaches no border of the picture although
    `needs_border`."""
    max_pixels = max(1, int(cfg.framed_max_fraction * depth_mm.size))
    open_borders = 0b1101 if cfg.framed_picture_border else 0  # top, left, right (bits: top, bottom, left, right)
    if cfg.framed_picture_border and cfg.framed_picture_bottom:
        open_borders |= 0b0010
    status, pixels, nearer, border, sides, frame_ahead_m, edges, no_depth = framing(
        depth_mm, seed[0], seed[1], seed_radius, z_m, cfg.mode_half_width_m, cfg.opening_step_fraction,
        cfg.opening_step_floor_m, registration.rays, front, max_pixels, open_borders,
        cfg.framed_through_no_depth, cfg.framed_jump_steps, cfg.framed_plug_no_depth,
        cfg.framed_picture_border and cfg.framed_picture_corner and seen,
        cfg.framed_picture_border and cfg.framed_picture_bottom and cfg.framed_picture_opposite and seen,
    )
    walked = pixels + (no_depth if z_m <= 0 or (cfg.framed_count_no_depth and seen) else 0)
    if status != 1 or walked < min_pixels or pixels < min_with_depth_fraction * walked or (needs_border and not edges):
        return None
    closed = sides == 0b1111 and border * 10 <= nearer
    if not closed and edges and edges & ~open_borders == 0:
        # a border of the picture (two at a corner) stands in for the sides of the frame cut off by
        # the field of view (the kernel has checked which borders may be reached together)
        closed = (sides | edges) == 0b1111
    if not closed:
        return None
    return float(frame_ahead_m)


def surfaces_holding_box(
    box: npt.NDArray[np.float64], surfaces: WallSet, registration: Registration, tolerance_m: float
) -> list[int]:
    """Rows of `surfaces` (planes with extents) that the color box's four corners, seen from the
    color camera, all meet inside the extent polygon grown by tolerance_m: a mirror's image lies
    within the surface that holds the mirror; a person behind a table's front or a sofa's back
    rises above it, a person beside a wardrobe reaches past its side. A corner whose line of sight
    meets the surface outside the depth camera's view (the color camera sees wider) is not held
    against the extent (the surface may go on where the depth does not see it); one must be seen."""
    center, directions = registration.color_corner_rays(box)
    held = surfaces_holding(center, directions, surfaces.normals, surfaces.offsets_m, surfaces.has_extent,
                            surfaces.origins_m, surfaces.basis, surfaces.edge_normals, surfaces.edge_offsets,
                            float(tolerance_m), registration.box_constants[4:10])
    return np.flatnonzero(held).tolist()


def clutter_surfaces(
    planes: tuple[Plane, ...], cfg: ClassifyConfig, dropped: frozenset[int] = frozenset()
) -> WallSet:
    """The planes stage's clutter planes (PlanesConfig.fit_clutter: upright, mirror-sized) as a
    WallSet for the clutter check. Its band test takes every plane, clutter too; its pixel mask is
    made only when a box needs it (`_judge_in_surfaces`)."""
    return WallSet.from_planes(planes, replace(cfg, plane_labels=(CLUTTER_PLANE_LABEL,)), dropped, pixels=False)


def _judge_in_surfaces(
    depth_mm: npt.NDArray[np.uint16], boxes: npt.NDArray[np.float64], points: npt.NDArray[np.float64],
    known: npt.NDArray[np.bool_], verdict: list[Verdict], margin_m: npt.NDArray[np.float64],
    plane_index: npt.NDArray[np.int32], deciding: npt.NDArray[np.intp], planes: tuple[Plane, ...],
    surfaces: WallSet, walls_excluded: npt.NDArray[np.bool_] | None, registration: Registration,
    cfg: ClassifyConfig, kernel: bool,
) -> None:
    """cfg.clutter_check, in place: a box judged real that lies within an upright clutter surface
    (a wardrobe door) and whose point, taken again without that surface's own pixels (else the door
    is the near mode), is behind the surface by more than the margin, the line of sight crossing it
    within its extent: the image in a mirror set in that surface, `reflected`. `walls_excluded`: the
    frame's plane-pixel exclusion (None: none). The person in front is looked past only while their
    box is not judged an image itself (a detector's second, larger box of one image takes in the door
    around the mirror); a box that looked past one judged an image later in the loop goes once more."""
    if len(surfaces) == 0:
        return
    tight = replace(cfg, extent_tolerance_m=cfg.clutter_extent_tolerance_m)
    surfaces_excluded: npt.NDArray[np.bool_] | None = None
    find_point = _kernel_point if kernel else _numpy_point

    def judge_one(i: int) -> int | None:
        """Box i, in place; the overlapping box whose person it looked past, if any."""
        nonlocal surfaces_excluded
        holding = surfaces_holding_box(boxes[i], surfaces, registration, tight.extent_tolerance_m)
        if not holding and cfg.clutter_image_tolerance_m > cfg.clutter_extent_tolerance_m:
            holding = [row for row in surfaces_holding_box(boxes[i], surfaces, registration,
                                                           cfg.clutter_image_tolerance_m)
                       if _within_surface_image(boxes[i], planes[surfaces.plane_index[row]], registration)]
        if not holding:
            return None
        if surfaces_excluded is None and walls_excluded is not None:
            # the surfaces' inliers besides the walls' (the band test alone leaves a door's pixels
            # that lie off its plane by more than the band, at range)
            surfaces_excluded = walls_excluded.copy()
            for index in surfaces.plane_index.tolist():
                mask = planes[index].mask
                if mask is not None and mask.shape == surfaces_excluded.shape:
                    surfaces_excluded |= mask
        point = find_point(depth_mm, boxes[i], surfaces_excluded, surfaces, registration, cfg)[0]
        owner = None if not cfg.claim_overlaps else _overlapping_owner(
            point, i, boxes, points, known, cfg.mode_half_width_m)
        if owner is not None and verdict[owner] == "reflected":
            owner = None  # an image judged in the mirror already: the surface is this box's too
        if owner is not None:  # without the door, the near mode is a person in front: look past them
            point = find_point(depth_mm, boxes[i], surfaces_excluded, surfaces, registration, cfg,
                               (boxes[owner], float(points[owner, 2])))[0]
        if not np.isfinite(point).all():
            hidden_z_m = None if owner is None else float(points[owner, 2])
            row = _door_without_depth(depth_mm, boxes[i], points[i], surfaces, holding, registration, cfg, hidden_z_m)
            if row is not None:  # the "person" was the door, around a mirror that returns nothing
                verdict[i], margin_m[i], points[i] = "reflected", np.nan, np.nan
                plane_index[i], deciding[i], known[i] = surfaces.plane_index[row], -1, False
            return owner
        behind = judge(point[None], surfaces, tight, kernel)
        row = int(behind.deciding[0])
        if behind.reflected[0] and row in holding:
            verdict[i], margin_m[i], points[i] = "reflected", behind.margin_m[0], point
            plane_index[i], deciding[i] = surfaces.plane_index[row], -1
        return owner

    pending = [i for i in np.flatnonzero(known).tolist() if verdict[i] == "real"]
    for _ in range(2):  # once more for a box that looked past an image judged after it
        looked_past = {i: owner for i in pending if (owner := judge_one(i)) is not None}
        pending = [i for i, owner in looked_past.items() if verdict[i] == "real" and verdict[owner] == "reflected"]
        if not pending:
            break


def _within_surface_image(box: npt.NDArray[np.float64], plane: Plane, registration: Registration) -> bool:
    """Whether the box's depth window, at the depth where its centre's line of sight meets the
    plane, lies within the bounding box of the plane's inlier pixels (2 px slack)."""
    if plane.mask is None or not plane.mask.any():
        return False
    window = _window_on_surface(box, np.asarray(plane.normal, np.float64), float(plane.offset_m), registration)
    if window is None:
        return False
    x, y, width, height = cv2.boundingRect(plane.mask.view(np.uint8))
    r0, r1, c0, c1 = window
    return r0 >= y - 2 and r1 <= y + height + 2 and c0 >= x - 2 and c1 <= x + width + 2


def _overlapping_owner(
    point_m: npt.NDArray[np.float64], i: int, boxes: npt.NDArray[np.float64], points: npt.NDArray[np.float64],
    known: npt.NDArray[np.bool_], half_width_m: float,
) -> int | None:
    """Another box overlapping box i whose own reference point lies within half_width_m of point_m
    in depth (the surface box i found is that person's), or None."""
    if not np.isfinite(point_m).all():
        return None
    for j in np.flatnonzero(known).tolist():
        if j == i or not _boxes_overlap(boxes[i], boxes[j]):
            continue
        if abs(float(points[j, 2]) - float(point_m[2])) <= half_width_m:
            return j
    return None


def _door_without_depth(
    depth_mm: npt.NDArray[np.uint16], box: npt.NDArray[np.float64], point_m: npt.NDArray[np.float64],
    surfaces: WallSet, holding: list[int], registration: Registration, cfg: ClassifyConfig,
    hidden_z_m: float | None = None,
) -> int | None:
    """cfg.no_depth_in_surface: the row of the holding surface that `point_m` (the box's first
    reference point) lies on, within plane_band_m, when at least cfg.no_depth_on_wall_fraction of
    the box's depth window returns no depth; else None. The box's own points were the door around
    a mirror, and the mirror returns nothing (the room it shows lies beyond the sensor's range).
    `hidden_z_m`: the depth of a person in front who hides part of the box (an overlapping box's
    point); their pixels are left out of the window."""
    if not cfg.no_depth_in_surface or cfg.no_depth_on_wall_fraction <= 0:
        return None
    window = registration.depth_box(box, float(point_m[2]))
    if not _mostly_without_depth(depth_mm, window, cfg, hidden_z_m):
        return None
    for row in holding:
        if abs(float(surfaces.normals[row] @ point_m + surfaces.offsets_m[row])) < cfg.plane_band_m:
            return row
    return None


def _mostly_without_depth(
    depth_mm: npt.NDArray[np.uint16], window: tuple[int, int, int, int] | None, cfg: ClassifyConfig,
    hidden_z_m: float | None = None,
) -> bool:
    """Whether at least cfg.no_depth_on_wall_fraction of a depth window returns no depth; with
    `hidden_z_m`, of the window less its pixels within cfg.mode_half_width_m of that depth (a
    person in front)."""
    area = window_area(window)
    if window is None or area == 0:
        return False
    r0, r1, c0, c1 = window
    patch = depth_mm[r0:r1, c0:c1]
    if hidden_z_m is not None:
        area -= np.count_nonzero(np.abs(patch * 1e-3 - hidden_z_m) <= cfg.mode_half_width_m)
    return area > 0 and np.count_nonzero(patch == 0) >= cfg.no_depth_on_wall_fraction * area


def _door_around_no_depth(
    depth_mm: npt.NDArray[np.uint16], box: npt.NDArray[np.float64], surfaces: WallSet,
    registration: Registration, cfg: ClassifyConfig,
) -> int | None:
    """cfg.no_depth_in_surface for a box without depth of its own: the row of a clutter surface
    that holds the box (cfg.clutter_extent_tolerance_m) when at least cfg.no_depth_on_wall_fraction
    of the box's depth window, at the depth where its centre's line of sight meets that surface,
    returns no depth; else None. A narrow mirror in a wardrobe door, showing a room beyond the
    sensor's range: the box holds the mirror alone, the door the depth sees around it."""
    if not cfg.no_depth_in_surface or cfg.no_depth_on_wall_fraction <= 0 or len(surfaces) == 0:
        return None
    for row in surfaces_holding_box(box, surfaces, registration, cfg.clutter_extent_tolerance_m):
        window = _window_on_surface(box, surfaces.normals[row], float(surfaces.offsets_m[row]), registration)
        if _mostly_without_depth(depth_mm, window, cfg):
            return row
    return None


def _window_on_surface(
    box: npt.NDArray[np.float64], normal: npt.NDArray[np.float64], offset_m: float, registration: Registration,
) -> tuple[int, int, int, int] | None:
    """The box's depth window at the depth where its centre's line of sight meets the plane
    n.X + d = 0 (depth camera frame); None if the line of sight runs along it or meets it behind."""
    center, directions = registration.color_corner_rays(box)
    ray = directions.mean(axis=0)  # the box centre's line of sight, depth frame
    along = float(normal @ ray)
    if abs(along) < 1e-9:
        return None
    reach = -(offset_m + float(normal @ center)) / along
    return None if reach <= 0 else registration.depth_box(box, float((center + reach * ray)[2]))


def classify_frame(
    depth_mm: npt.NDArray[np.uint16],
    boxes: npt.NDArray[np.floating],
    planes: tuple[Plane, ...],
    registration: Registration,
    cfg: ClassifyConfig,
    walls: WallSet | None = None,
    kernel: bool = True,
    layout: npt.NDArray[np.float32] | None = None,
    surfaces: WallSet | None = None,
    image_candidates: npt.NDArray[np.bool_] | None = None,
) -> Verdicts:
    """One frame: (N, 4) color boxes, depth, planes -> Verdicts (track_id all -1).

    `walls`: WallSet.from_planes(planes, cfg), when the caller keeps it across frames (rebuilt
    here without the planes that lie inside the person boxes, `planes_in_boxes`); `surfaces`
    likewise, clutter_surfaces(planes, cfg), for cfg.clutter_check;
    `kernel`: the fused numba loop (False: the numpy reference, same results);
    `layout`: the frame's (3, h, w) layout heat maps: a box with little depth of its own
    (cfg.min_support_fraction) whose area is mostly wall without depth return
    (cfg.no_depth_on_wall_fraction), and whose corners' lines of sight all meet one wall plane
    inside its extent, is on that wall, a mirror that returns no depth: `reflected`, plane that
    wall, margin and point unknown.
    `image_candidates`: (N,) the boxes that cfg.mirror_image_check may explain as a real person's
    mirror image if nothing else judged them (None: all); the stage leaves out boxes whose track was
    judged in earlier frames (its fill carries that verdict: what the depth saw of this person beats
    a coincidence of boxes).

    A box with too few valid depth points gets `unknown`; with no wall plane at all every box is
    `unknown` (nothing to be behind: no layout, no judgement)."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    count = len(boxes)
    dropped = planes_in_boxes(planes, boxes, registration, cfg, depth_mm.shape)
    if dropped or walls is None:
        walls = WallSet.from_planes(planes, cfg, dropped)
    if count == 0 or len(walls) == 0:
        return unknown_verdicts(count)
    excluded = walls.plane_pixels if cfg.exclude_plane_pixels else None
    if excluded is not None and excluded.shape != depth_mm.shape:
        excluded = None
    points = np.full((count, 3), np.nan, np.float64)  # Nx3
    support = np.zeros(count, np.int64)  # (N,) depth pixels behind each reference point
    find_point = _kernel_point if kernel else _numpy_point
    for i, box in enumerate(boxes):
        points[i], support[i] = find_point(depth_mm, box, excluded, walls, registration, cfg)
    own_points, own_support = points.copy(), support.copy()
    looked_past = np.full(count, -1, np.intp)  # (N,) the box whose person the reference point looked past
    claims = overlapping_claims(boxes, points, depth_mm, registration, cfg) if cfg.claim_overlaps and count > 1 else {}

    def own_point(i: int) -> None:  # the box's first reference point, its depth its own
        points[i], support[i], looked_past[i] = own_points[i], own_support[i], -1

    def look_past(other: int, owner: int) -> None:
        claimed = (boxes[owner], float(points[owner, 2]))  # as it stands: it may have looked past a third
        point, n = find_point(depth_mm, boxes[other], excluded, walls, registration, cfg, claimed)
        if np.isfinite(point).all():
            points[other], support[other], looked_past[other] = point, n, owner

    for other, owner in claims.items():
        look_past(other, owner)
    judged = _judged(depth_mm, boxes, planes, registration, cfg, walls, kernel, layout, surfaces,
                     image_candidates, dropped, excluded, points.copy(), support, looked_past)
    handed = _handovers(claims, judged.verdict, own_points, boxes, depth_mm, registration, cfg)
    taken_back = _taken_back(judged.verdict, looked_past, points, support, boxes, registration, cfg)
    if not handed and not taken_back:
        return judged
    for i in taken_back:
        own_point(i)
    for holder, box in handed:  # the holder's person is its own again; the other box looks past it
        own_point(holder)
        own_point(box)
        look_past(box, holder)
    return _judged(depth_mm, boxes, planes, registration, cfg, walls, kernel, layout, surfaces,
                   image_candidates, dropped, excluded, points, support, looked_past)


def _handovers(
    claims: dict[int, int], verdict: tuple[Verdict, ...], points: npt.NDArray[np.float64],
    boxes: npt.NDArray[np.float64], depth_mm: npt.NDArray[np.uint16], registration: Registration,
    cfg: ClassifyConfig,
) -> list[tuple[int, int]]:
    """cfg.claim_handover: the (holder, box) pairs of overlapping_claims' (other, owner) where both
    were judged `real` and the other box holds more of the surface by cfg.claim_handover_margin of
    its pixels in either box: a loose box of a real person holding their whole body, and a
    reflection's box over part of it that kept the body as its point. The surface goes to the
    holder; the other box looks past it. (Two boxes of one image: the holder is judged `reflected`
    and nothing changes.)"""
    if not cfg.claim_handover:
        return []
    handed = []
    for other, owner in claims.items():
        if verdict[other] != "real" or verdict[owner] != "real":
            continue
        z_m = float(points[owner, 2])
        on = []
        for i in (other, owner):
            box_points, flat = registration.box_points(depth_mm, boxes[i])
            on.append(flat[np.abs(box_points[:, 2] - z_m) <= cfg.mode_half_width_m])
        both = np.union1d(on[0], on[1]).size
        if both and on[0].size - on[1].size >= cfg.claim_handover_margin * both:
            handed.append((other, owner))
    return handed


def _taken_back(
    verdict: tuple[Verdict, ...], looked_past: npt.NDArray[np.intp], points: npt.NDArray[np.float64],
    support: npt.NDArray[np.int64], boxes: npt.NDArray[np.float64], registration: Registration,
    cfg: ClassifyConfig,
) -> list[int]:
    """cfg.claim_take_back: the boxes judged `real` that looked past a box judged `reflected` and
    whose reference point there rests on under cfg.min_support_fraction of their depth window."""
    if not cfg.claim_take_back:
        return []
    taken = []
    for i in np.flatnonzero(looked_past >= 0):
        if verdict[i] != "real" or verdict[looked_past[i]] != "reflected":
            continue
        window = registration.depth_box(boxes[i], float(points[i, 2]))
        if support[i] < cfg.min_support_fraction * window_area(window):
            taken.append(int(i))
    return taken


def _judged(
    depth_mm: npt.NDArray[np.uint16], boxes: npt.NDArray[np.float64], planes: tuple[Plane, ...],
    registration: Registration, cfg: ClassifyConfig, walls: WallSet, kernel: bool,
    layout: npt.NDArray[np.float32] | None, surfaces: WallSet | None, image_candidates: npt.NDArray[np.bool_] | None,
    dropped: frozenset[int], excluded: npt.NDArray[np.bool_] | None, points: npt.NDArray[np.float64],
    support: npt.NDArray[np.int64], looked_past: npt.NDArray[np.intp],
) -> Verdicts:
    """classify_frame's verdicts from the boxes' reference points (N, 3; changed in place), their
    support and the boxes they looked past."""
    count = len(boxes)
    known = np.isfinite(points).all(axis=1)  # N
    # a box that is mostly a wall returning no depth (a mirror) and has little depth of its own
    # (none, or an occluder in front) is judged by the layout: on the wall
    on_wall = np.zeros(count, bool)
    on_wall_row = np.full(count, -1, np.intp)  # the wall (row of walls) that holds the box
    if layout is not None and cfg.no_depth_on_wall_fraction > 0:
        for i in range(count):
            z_m = points[i, 2] if known[i] else NOMINAL_DEPTH_M
            window = registration.depth_box(boxes[i], float(z_m))
            if window is None:
                continue
            area = window_area(window)
            if known[i] and support[i] >= cfg.min_support_fraction * area:
                continue
            if wall_fraction(layout, window, depth_mm, no_depth_only=True) < cfg.no_depth_on_wall_fraction:
                continue
            # the wall must be one the depth sees around the box: a far wall beyond the sensor's
            # range (the other arm of an L-shaped room) also returns nothing, and has no plane
            held = surfaces_holding_box(boxes[i], walls, registration, cfg.no_depth_wall_tolerance_m)
            if held:
                on_wall[i], on_wall_row[i] = True, held[0]
    points[on_wall] = np.nan
    known &= ~on_wall
    judgement = judge(points[known], walls, cfg, kernel)

    verdict: list[Verdict] = ["unknown"] * count
    verdict_inf: list[Verdict] = ["unknown"] * count
    margin_m = np.full(count, np.nan)
    plane_index = np.full(count, -1, np.int32)
    deciding = np.full(count, -1, np.intp)
    for row, i in enumerate(np.nonzero(known)[0]):
        verdict[i] = "reflected" if judgement.reflected[row] else "real"
        verdict_inf[i] = "reflected" if judgement.reflected_infinite[row] else "real"
        margin_m[i] = judgement.margin_m[row]
        deciding[i] = judgement.deciding[row]
        if deciding[i] >= 0:
            plane_index[i] = walls.plane_index[deciding[i]]
    if cfg.opening_check and cfg.rule == "extent":
        for i in np.nonzero(deciding >= 0)[0]:
            if verdict[i] == "reflected" and seen_through_opening(
                depth_mm, points[i], walls, int(deciding[i]), registration, cfg
            ):
                verdict[i] = "real"
    if cfg.framed_check and cfg.rule == "extent":
        up = up_direction(planes)
        # boxes that looked past another's person last: whether that one is an image is known then
        for i in sorted(np.nonzero(known)[0], key=lambda i: looked_past[i] >= 0):
            if verdict[i] == "real":
                window = registration.depth_box(boxes[i], float(points[i, 2]))
                area = window_area(window)
                min_pixels = max(1, int(cfg.min_support_fraction * area))
                # two borders of the picture may close the region only for a box the depth camera
                # sees, whose depth is its own or was left it by an image (a second box of it): the
                # body of a real person in front would close a side like a frame's bar
                whole_area = box_depth_area(boxes[i], registration)
                seen = (looked_past[i] < 0 or verdict[looked_past[i]] == "reflected") and (
                    area >= cfg.framed_min_seen_fraction * whole_area)
                partly_unseen = area < cfg.framed_min_seen_closed_fraction * whole_area
                frame_margin_m = framed_margin_m(depth_mm, points[i], registration, cfg, min_pixels, up, seen,
                                                 needs_border=partly_unseen)
                if frame_margin_m is not None:
                    verdict[i], margin_m[i], plane_index[i], deciding[i] = "reflected", frame_margin_m, -1, -1
                elif (cfg.framed_beyond_range and support[i] < min_pixels and window is not None
                      and points[i, 2] >= cfg.framed_beyond_range_min_m
                      and _mostly_without_depth(depth_mm, window, cfg)
                      and framed_beyond_range(depth_mm, window, registration, cfg, seen)):
                    # the point is a frame's bar in the box; the image beyond the range returns nothing
                    verdict[i], margin_m[i], plane_index[i], deciding[i] = "reflected", np.nan, -1, -1
                    points[i], known[i] = np.nan, False
    if cfg.clutter_check and cfg.rule == "extent":
        if surfaces is None or dropped:
            surfaces = clutter_surfaces(planes, cfg, dropped)
        _judge_in_surfaces(depth_mm, boxes, points, known, verdict, margin_m, plane_index, deciding, planes,
                           surfaces, excluded, registration, cfg, kernel)
        for i in [i for i in range(count) if verdict[i] == "unknown" and not on_wall[i]]:
            row = _door_around_no_depth(depth_mm, boxes[i], surfaces, registration, cfg)
            if row is not None:
                verdict[i], plane_index[i] = "reflected", surfaces.plane_index[row]
    for i in np.nonzero(on_wall)[0]:
        verdict[i] = verdict_inf[i] = "reflected"
        plane_index[i] = walls.plane_index[on_wall_row[i]]
    if cfg.mirror_image_check and cfg.rule == "extent":
        images = mirror_images(boxes, points, verdict, walls, registration, cfg, kernel, image_candidates)
        for i, image in images.items():
            verdict[i], margin_m[i], deciding[i] = "reflected", -image.behind_m, image.wall
            plane_index[i], points[i], known[i] = walls.plane_index[image.wall], image.point_m, True
    reflected = np.array([v == "reflected" for v in verdict]) & known
    real = np.array([v == "real" for v in verdict])
    normals = np.where(deciding[:, None] >= 0, walls.normals[np.maximum(deciding, 0)], np.nan)
    pairs = pair_reflections(points, reflected, real, normals, margin_m, cfg.pair_distance_m)
    return Verdicts(
        verdict=tuple(verdict),
        verdict_infinite=tuple(verdict_inf),
        margin_m=margin_m.astype(np.float32),
        plane_index=plane_index,
        point_m=points.astype(np.float32),
        pair_index=pairs,
        track_id=np.full(count, -1, np.int32),
        from_track=np.zeros(count, bool),
        smoothed=np.zeros(count, bool),
    )
