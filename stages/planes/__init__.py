"""The planes stage: wall, floor and ceiling planes fitted to the layout-masked depth.

The method is agglomerative hierarchical clustering (AHC) of image blocks, after Feng, Taguchi and Kamat,
"Fast Plane Extraction in Organized Point Clouds Using Agglomerative Hierarchical Clustering" (ICRA 2014),
written from the paper:

1. the organized point cloud is cut into blocks of `block_px`² pixels; a block's plane comes from its summed
   moments; blocks with missing depth, a depth jump or a fit error above a depth-dependent threshold (the way
   Kinect noise grows, ~z²) are dropped;
2. neighbouring blocks form a graph; a min-heap on fit error picks the node to grow, which merges with the
   neighbour whose union fits best, unless that fit is above the threshold or the normals differ by more
   than an angle limit, in which case the node becomes a segment (if big enough);
3. segments that are pieces of one plane (a wall cut by a pipe) are joined when their union passes the same
   threshold and angle limit;
4. refinement: each segment's boundary blocks are freed and every free pixel near a segment goes to the
   nearest plane within the noise threshold; planes are refitted on their pixels and small ones dropped.

`fit_planes` is the pure numeric core; `fit_planes_stage` wraps it over a stream of frames, once per layout
class. The heavy loops are numba kernels in `stages.planes.kernels` (see that module for why).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

import cv2
import numpy as np
import numpy.typing as npt

from recordings.frame import CLUTTER_PLANE_LABEL, LAYOUT_CLASSES, Frame, Plane
from recordings.geometry import depth_to_points_m, up_direction

__all__ = ["PlanesConfig", "fit_planes", "fit_planes_stage", "warm_up"]


@dataclass(frozen=True, slots=True)
class PlanesConfig:
    """Options of the AHC plane fit and of the planes stage."""

    block_px: int = 10
    """Side of the square blocks that start the clustering, pixels (the paper's 10x10 at 640x480)."""

    block_max_missing_fraction: float = 0.25
    """A block with more of its pixels outside the mask or without depth is rejected (the paper rejects
    any missing pixel; Kinect v2 leaves speckle holes on dark carpets and at grazing angles)."""

    fit_rms_at_1m_m: float = 3.0e-3
    """k in the fit-error threshold RMS(z) = k·z² + ε, metres at 1 m depth. A node (a block or merged
    blocks) is planar when its fit MSE is at most the mean of (k·z² + ε)² over its points, z the depth in
    metres. Twice the Kinect depth noise model (~1.5 mm at 1 m, growing as z²), so that a block of pure
    sensor noise passes with margin."""

    fit_rms_floor_m: float = 3e-3
    """ε in the threshold above: the allowance at any depth for real walls not being perfect planes, metres."""

    max_merge_angle_deg: float = 15.0
    """Two nodes whose normals differ by more than this (plus twice their normals' standard errors, which
    matter only for a few noisy blocks) never merge, degrees: it stops creases that the error threshold
    alone would let through at long range."""

    discontinuity_fraction: float = 0.02
    """A depth step between 4-neighbour pixels above this fraction of the depth, plus twice the fit-error
    threshold k·z² + ε (the noise), rejects a block. 0.02 alone still passes a surface seen at ~80°."""

    min_plane_blocks: int = 4
    """A segment needs at least this many blocks after merging to become a plane."""

    min_plane_pixels: int = 600
    """A plane with fewer inlier pixels after refinement is dropped (0.28 % of 512x424)."""

    refine_distance_factor: float = 2.0
    """In refinement a pixel joins a plane when its distance to it is at most this times k·z² + ε; two
    segments are pieces of one plane when each one's centroid is that close to the other's plane."""

    layout_threshold: float = 0.5
    """Stage only: a pixel belongs to a layout class when that class's heat map is the largest of the three
    and at least this value (as `recordings.frame.labels_from_heatmaps` and `Frame.layout_labels`)."""

    fit_clutter: bool = True
    """Stage only: also fit planes to the pixels the layout calls other (label "clutter"), keeping the
    upright, mirror-sized ones (clutter_max_tilt_deg, clutter_min_size_m): wardrobe doors, cupboard
    fronts - surfaces a mirror can be set in that are not walls (ClassifyConfig.clutter_check).
    While a layout is reused, their masks are cut to the pixels labelled other, which keeps those
    of a person who walks in front of the surface (the layout calls them other too); the clutter
    check then only leaves them out of that person's box."""

    clutter_max_tilt_deg: float = 20.0
    """See fit_clutter."""

    wall_max_tilt_deg: float = 20.0
    """Stage only: a wall plane whose normal is more than this from horizontal (up from the floor or
    ceiling found in the same frame; without either, every wall stays) is dropped: walls are upright,
    and a "wall" fitted to a sliver where the wall meets the ceiling, tilted 27 deg, would otherwise
    stand full height across the room (seed 101's h05: a real person 0.45 m "behind" it)."""

    clutter_split_gap_m: float = 1.0
    """A clutter plane whose inlier pixels form pieces this far apart in the plane (the fronts of two
    pieces of furniture that happen to be coplanar: a wardrobe's side and a chair's back across the
    room) is one surface per group of pieces: its extent rectangle would otherwise span the room
    between them, and a person seen there "within" it (seed 2525's h03, lying on a bed 4.4 m away).
    The door around a mirror stays one surface: its pieces are a mirror's width apart."""

    wall_upright_extent: bool = True
    """A wall's extent, like a clutter plane's with clutter_upright_extent, is its inliers'
    rectangle along the room's horizontal and upright directions (up from the floor or ceiling
    fitted in the same frame; without either, along the inliers' principal axes). The view frustum
    cuts a wall's visible part slantwise, so the inliers' principal axes lie off the upright and
    the rectangle along them reaches past the wall's end at a corner; the classify stage's full-height strip is
    the horizontal span of those corners, so a person seen just past a wall's end (the inner corner
    of an L-shaped room) was behind it. Session 16, on the 28 classify sets (reflections flagged /
    real people flagged): seed 3131 (made that session, 1.4 % of its real people flagged: a person
    walking out of an L's other arm past the inner corner) 99.5 / 1.4 -> 99.7 / 0.5 %, 5151 96.4 /
    0.7 -> 96.4 / 0.0, 4242 real 0.4 -> 0.1, 3535 0.4 -> 0.1, 3838 0.3 -> 0.1 (reflections 83.3 ->
    82.9), 8484 reflections 99.0 -> 99.6; 4747 98.5 -> 96.6 % (a wardrobe's mirror at 4.3-5 m whose
    image lies beyond the range, held by the wardrobe front the layout calls wall only through the
    turned rectangle: the front's part on the mirror's far side is beyond the range too); 1212 one
    real person more (0.0 -> 0.1 %); the others unchanged or within one detection."""
    clutter_upright_extent: bool = True
    """A clutter plane's extent is its inliers' rectangle along the room's horizontal and upright
    directions in the plane (furniture fronts stand upright; up from the floor or ceiling fitted in
    the same frame), not along the inliers' principal axes, which a mirror set off a door's middle
    turns by several degrees: the rectangle along them cut off a door's lower corner, where the
    reflection's box reached (seed 5757's h07). Session 12, tuning sets (reflections flagged / real
    people flagged, session 12's other changes in both): 2525 92.9 / 0.7 -> 95.6 / 0.3 %, 5757 96.1 /
    0.6 -> 97.2 / 0.5 %, 606 95.8 / 0.4 -> 96.2 / 0.3 %; 202 97.2 -> 92.9 %, 101 97.3 -> 96.3 %, 1313
    97.0 -> 96.6 % (202's h02: a second, larger box of a reflection reaching 8 cm past the door,
    which the turned rectangle held by chance; ClassifyConfig.clutter_image_tolerance_m, chosen
    after, takes those back)."""

    clutter_grow_m: float = 0.7
    """A clutter surface's inliers grow over the pixels the layout calls other that lie on its plane
    (within clutter_grow_distance_factor times the fit-error threshold), lie within two blocks of a
    hole in the depth (speckle opened away) and connect to them, up to this far (metres, at the
    plane's centre's depth; 0: not at all) past their bounding box; then (with clutter_upright_extent)
    its extent is taken again. The blocks that start the fit need most of their pixels with depth, so
    a wardrobe door's strips beside and above a mirror that returns none (narrower than a block) were
    left out, and the mirror lay past the door's extent (seed 7979's h07: 85.7 -> 95.1 % of
    reflections flagged, the other tuning sets unchanged). Only surfaces (clutter_min_size_m before
    growing) grow, and only beside holes: a person's flat body, grown past the size or over their
    legs, became a surface that held their own box (seeds 2525's h02, 606's h08: a real person
    flagged each)."""

    clutter_grow_behind_m: float = 0.3
    """Besides holes, a surface grows beside pixels that lie behind its plane by more than this
    (a region: opened as the holes are): a mirror set in a door that returns the room it shows, not
    nothing (seed 7979's h02: the strip of door right of such a mirror). 0: holes only."""

    clutter_grow_distance_factor: float = 1.0
    """See clutter_grow_m: half of refine_distance_factor, since growing goes on from pixel to pixel;
    with 2.0, 606's real people flagged went 0.4 -> 1.0 % (people in a doorway grown over)."""

    clutter_min_size_m: tuple[float, float] = (0.45, 0.7)
    """A clutter plane's extent must be at least this wide and tall (shorter and longer side, metres):
    a mirror that holds a person's image; a flat piece of a body or a chair's back is smaller."""

    reuse: bool = True
    """Stage only: while the layout stage reuses a layout (the room's depth has not changed beyond the
    sensor's noise), reuse the planes fitted when it was last segmented, each mask cut to the current
    layout (whoever walked in front of a wall is no longer its inlier). Planes are refitted whenever the
    layout is segmented anew."""


def fit_planes(
    points_m: npt.NDArray[np.float32],
    mask: npt.NDArray[np.bool_],
    label: str,
    cfg: PlanesConfig,
) -> list[Plane]:
    """Planes among the masked pixels of an organized point cloud, largest first.

    points_m (H, W, 3) metres in the depth camera's frame (z = 0 or non-finite = no depth); mask (H, W):
    pixels that may belong to a plane. Every plane gets `label`; its mask is (H, W).
    """
    from stages.planes import kernels  # numba loads here, not when the CLI imports PlanesConfig

    if points_m.ndim != 3 or points_m.shape[2] != 3:
        raise ValueError(f"points_m must be (H, W, 3), got {points_m.shape}")
    if mask.shape != points_m.shape[:2]:
        raise ValueError(f"mask {mask.shape} does not match points_m {points_m.shape[:2]}")
    if cfg.block_px < 2:
        raise ValueError(f"block_px must be at least 2, got {cfg.block_px}")
    points = np.ascontiguousarray(points_m, dtype=np.float32)  # HxWx3
    mask = np.ascontiguousarray(mask, dtype=np.bool_)  # HxW; pixels without depth are skipped by the kernels
    h, w = mask.shape
    bh, bw = h // cfg.block_px, w // cfg.block_px
    if bh == 0 or bw == 0:
        return []
    k, eps = float(cfg.fit_rms_at_1m_m), float(cfg.fit_rms_floor_m)

    # 1. blocks
    min_valid = math.ceil((1.0 - cfg.block_max_missing_fraction) * cfg.block_px**2)
    moments, usable = kernels.block_moments(
        points, mask, cfg.block_px, max(min_valid, 3), float(cfg.discontinuity_fraction), k, eps
    )  # (bh*bw)x11, (bh*bw,)
    # 2. merging
    cos_limit = math.cos(math.radians(cfg.max_merge_angle_deg))
    segment, segment_moments = kernels.merge_blocks(
        moments, usable, bh, bw, k, eps, cos_limit, cfg.min_plane_blocks
    )  # (bh*bw,) segment per block, Sx11
    if len(segment_moments) == 0:
        return []
    # 3. pieces of one plane joined
    segment, segment_moments = kernels.merge_coplanar(
        segment, segment_moments, k, eps, cos_limit, float(cfg.refine_distance_factor)
    )
    segments = len(segment_moments)
    # 4. refinement
    normals, offsets, _, _, _ = kernels.plane_parameters(segment_moments)
    planes_nd = np.concatenate([normals, offsets[:, None]], axis=1)  # Sx4: n·X + d
    labels, pixel_moments, seed, touched = kernels.refine_pixels(
        points, mask, moments, segment, bh, bw, cfg.block_px, planes_nd, k, eps, float(cfg.refine_distance_factor)
    )  # HxW int32 segment per pixel (-1 none), Sx11, (bh*bw,) whole seed blocks, (bh*bw,) looked-at blocks
    keep = np.flatnonzero(pixel_moments[:, 0] >= max(cfg.min_plane_pixels, 3))
    if len(keep) == 0:
        return []
    kept = np.full(segments, -1, np.int32)
    kept[keep] = np.arange(len(keep), dtype=np.int32)
    normals, offsets, centers, rms, axes = kernels.plane_parameters(pixel_moments[keep])  # Kx3, K, Kx3, K, Kx2x3
    full = moments[:, 0] == cfg.block_px**2
    boxes = kernels.plane_extents(points, labels, seed, full, touched, segment, bh, bw, cfg.block_px, kept, centers, axes)
    masks = kernels.plane_masks(labels, kept, len(keep))  # KxHxW
    corners_uv = np.stack([boxes[:, [0, 2]], boxes[:, [1, 2]], boxes[:, [1, 3]], boxes[:, [0, 3]]], axis=1)  # Kx4x2
    extents = centers[:, None, :] + corners_uv @ axes  # Kx4x3
    planes = [
        Plane(
            label=label,
            normal=normals[i],
            offset_m=float(offsets[i]),
            center_m=centers[i],
            pixels=int(pixel_moments[s, 0]),
            rms_m=float(rms[i]),
            mask=masks[i],
            extent_m=extents[i],
        )
        for i, s in enumerate(keep)
    ]
    planes.sort(key=lambda p: -p.pixels)
    return planes


def fit_planes_stage(frames: Iterable[Frame], cfg: PlanesConfig) -> Iterator[Frame]:
    """Adds `planes` (walls first, then floor, ceiling, then with fit_clutter the clutter planes; each
    largest first) to every frame with depth and layout heat maps, and `timings_ms["planes"]`. Frames
    without depth or layout pass through unchanged. The numba kernels are loaded (or compiled) before
    the first frame, outside its timing."""
    from stages.planes import kernels

    warm_up()
    fitted: tuple[Plane, ...] | None = None  # planes of the last segmented layout
    last: tuple[npt.NDArray[np.uint8], tuple[Plane, ...]] | None = None  # the last frame's labels, planes
    for frame in frames:
        if frame.depth_mm is None or frame.layout is None:
            yield frame
            continue
        start = time.perf_counter()
        labels = kernels.layout_labels(np.ascontiguousarray(frame.layout, np.float32), cfg.layout_threshold)  # H'xW'

        if labels.shape != frame.depth_mm.shape:
            height, width = frame.depth_mm.shape
            labels = cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST)
        if cfg.reuse and frame.layout_reused and last is not None and np.array_equal(labels, last[0]):
            planes = last[1]  # nobody moved in front of the layout: the very same planes
        elif cfg.reuse and frame.layout_reused and fitted is not None:
            class_masks = [labels == class_index for class_index in range(1, len(LAYOUT_CLASSES) + 1)]
            class_masks.append(labels == 0)  # other, for clutter planes  # 4xHxW
            planes = tuple(_cut_to_layout(plane, class_masks) for plane in fitted)
        else:
            points_m = depth_to_points_m(frame.depth_mm, frame.depth_intrinsics)  # HxWx3
            found: list[Plane] = []
            for class_index, name in enumerate(LAYOUT_CLASSES):
                found += fit_planes(points_m, labels == class_index + 1, name, cfg)
            found = _upright_walls(found, cfg)
            up = up_direction(found)  # from the floor or ceiling (the camera's -y without either)
            if cfg.wall_upright_extent and any(p.label in ("floor", "ceiling") for p in found):
                found = [_upright_extent(p, points_m, up) if p.label == "wall" else p for p in found]
            if cfg.fit_clutter:
                other = labels == 0  # HxW
                clutter = fit_planes(points_m, other, CLUTTER_PLANE_LABEL, cfg)
                if cfg.clutter_upright_extent:
                    upright = [p for p in clutter if _upright(p, up, cfg.clutter_max_tilt_deg)]
                    clutter = [_upright_extent(p, points_m, up) for p in upright]
                surfaces = _clutter_surfaces(clutter, up, cfg)
                if cfg.clutter_grow_m > 0 and surfaces:  # only surfaces grow: a person's flat body grown past the size is none
                    grown = _grown(surfaces, clutter, points_m, other, frame.depth_intrinsics.fx, cfg)
                    if cfg.clutter_upright_extent:  # the extent again where the mask grew
                        grown = [g if g is p else _upright_extent(g, points_m, up) for g, p in zip(grown, surfaces)]
                    surfaces = grown
                pieces = [piece for plane in surfaces for piece in _split_apart(plane, points_m, cfg)]
                found += _clutter_surfaces(pieces, up, cfg)
            planes = fitted = tuple(found)
        last = (labels, planes)
        ms = (time.perf_counter() - start) * 1e3
        yield replace(frame, planes=planes, timings_ms={**frame.timings_ms, "planes": ms})


def _upright_walls(planes: list[Plane], cfg: PlanesConfig) -> list[Plane]:
    """The planes less the walls tilted more than cfg.wall_max_tilt_deg, when a floor or ceiling
    says where up is."""
    if not any(p.label in ("floor", "ceiling") for p in planes):
        return planes
    up = up_direction(planes)
    return [p for p in planes if p.label != "wall" or _upright(p, up, cfg.wall_max_tilt_deg)]


def _upright(plane: Plane, up: npt.NDArray[np.float64], max_tilt_deg: float) -> bool:
    """The plane's normal is within max_tilt_deg of horizontal (the plane within it of upright)."""
    return abs(float(np.dot(plane.normal, up))) / float(np.linalg.norm(plane.normal)) <= np.sin(np.deg2rad(max_tilt_deg))


def _grown(planes: list[Plane], fitted: list[Plane], points_m: npt.NDArray[np.float32],
           free: npt.NDArray[np.bool_], fx_px: float, cfg: PlanesConfig) -> list[Plane]:
    """The planes, each with its mask grown over the `free` pixels (HxW) that lie on its plane,
    within two blocks of a hole in the depth or of pixels behind the plane (cfg.clutter_grow_behind_m),
    and connect to its inliers (8-connected), within
    cfg.clutter_grow_m of their bounding box (fx_px: the depth camera's focal length); a pixel that
    is an inlier of one of the `fitted` planes (the planes among them) stays its. Normal, offset and
    extent as they were (the caller takes the extent from the mask)."""
    taken = np.zeros_like(free)
    for plane in fitted:
        taken |= plane.mask
    z = points_m[..., 2]
    # beside a hole in the depth (speckle dropouts opened away): the strips around a mirror
    speck = np.ones((5, 5), np.uint8)
    holes = cv2.morphologyEx((z <= 0).view(np.uint8), cv2.MORPH_OPEN, speck)
    near = np.ones((2 * cfg.block_px + 1,) * 2, np.uint8)
    beside = cv2.dilate(holes, near).view(bool)
    open_px = free & ~taken & (z > 0)  # HxW: pixels a surface may grow over (if beside: below)
    height, width = free.shape
    grown = []
    for plane in planes:
        x, y, w, h = cv2.boundingRect(plane.mask.view(np.uint8))
        g = int(np.ceil(cfg.clutter_grow_m * fx_px / max(float(plane.center_m[2]), 0.1)))
        window = (slice(max(0, y - g), min(height, y + h + g)), slice(max(0, x - g), min(width, x + w + g)))
        signed = points_m[window] @ np.asarray(plane.normal, np.float32) + np.float32(plane.offset_m)  # h x w
        beside_w = beside[window]
        if cfg.clutter_grow_behind_m > 0:  # or beside what lies behind the plane (the camera's side +): a mirror's image
            behind = ((signed < -cfg.clutter_grow_behind_m) & (z[window] > 0)).view(np.uint8)
            beside_w = beside_w | cv2.dilate(cv2.morphologyEx(behind, cv2.MORPH_OPEN, speck), near).view(bool)
        rows, columns = np.nonzero(open_px[window] & beside_w)
        distance = np.abs(signed[rows, columns])
        z_m = z[window][rows, columns]
        on_plane = distance <= cfg.clutter_grow_distance_factor * (cfg.fit_rms_at_1m_m * z_m * z_m + cfg.fit_rms_floor_m)
        if not on_plane.any():
            grown.append(plane)
            continue
        own = plane.mask[window]
        candidates = own.copy()
        candidates[rows[on_plane], columns[on_plane]] = True
        count, regions = cv2.connectedComponents(candidates.view(np.uint8), connectivity=8)
        keep = np.zeros(count, bool)
        keep[np.unique(regions[own])] = True
        keep[0] = False
        mask_window = keep[regions]
        if np.count_nonzero(mask_window) == plane.pixels:
            grown.append(plane)
            continue
        mask = np.zeros_like(plane.mask)
        mask[window] = mask_window
        grown.append(replace(plane, mask=mask, pixels=int(np.count_nonzero(mask))))
    return grown


def _upright_extent(plane: Plane, points_m: npt.NDArray[np.float32], up: npt.NDArray[np.float64]) -> Plane:
    """The plane with its extent the rectangle of its inliers along the horizontal and the upright
    directions in the plane (`up`, the room's), not along their principal axes: a door's inliers
    around a mirror set off its middle have principal axes a few degrees off the upright, and the
    rectangle along them cuts off the door's corners. Only the mask's outer boundary pixels are
    read: on a plane the in-plane coordinates change monotonically along any line of pixels, so
    their extremes lie there (a wall's mask holds up to ~100 k pixels, its boundary ~2 k)."""
    normal = np.asarray(plane.normal, np.float64)
    across = np.cross(up, normal)
    length = float(np.linalg.norm(across))
    if length < 1e-6:  # a horizontal plane: its own axes stand
        return plane
    across /= length
    axes = np.stack([across, np.cross(normal, across)])  # 2x3: horizontal, upright in the plane
    contours, _ = cv2.findContours(plane.mask.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return plane
    edge = np.concatenate(contours).reshape(-1, 2)  # Nx2: x, y
    uv = (points_m[edge[:, 1], edge[:, 0]].astype(np.float64) - plane.center_m) @ axes.T  # Nx2
    return replace(plane, extent_m=_rectangle_m(plane.center_m, axes, uv))


def _rectangle_m(center_m: npt.NDArray[np.float64], axes: npt.NDArray[np.float64],
                 uv: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(4, 3): the corners of the rectangle along `axes` (2x3, unit, in the plane) about center_m
    that bounds the in-plane coordinates `uv` (Nx2)."""
    across = np.ascontiguousarray(uv.T)  # 2xN: numpy reduces a row ~10x faster than a column of Nx2
    (u0, v0), (u1, v1) = across.min(axis=1), across.max(axis=1)
    return center_m + np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]) @ axes


def _split_apart(plane: Plane, points_m: npt.NDArray[np.float32], cfg: PlanesConfig) -> list[Plane]:
    """The plane, or one plane per group of its pieces (8-connected inlier regions, closed over 2 px
    dropouts) whose in-plane bounding rectangles are more than cfg.clutter_split_gap_m apart; a
    group keeps the plane's normal and offset, its own pixels, centroid, RMS and extent."""
    x, y, width, height = cv2.boundingRect(plane.mask.view(np.uint8))
    crop = plane.mask[y:y + height, x:x + width]  # the inliers' bounding box
    count, regions = cv2.connectedComponents(cv2.dilate(crop.view(np.uint8), np.ones((5, 5), np.uint8)))
    if count <= 2:
        return [plane]
    corners = np.asarray(plane.extent_m, np.float64)
    axes = np.stack([corners[1] - corners[0], corners[3] - corners[0]])  # 2x3
    axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-12)
    window = (slice(y, y + height), slice(x, x + width))
    points = points_m[window][crop].astype(np.float64)  # Nx3, the inliers in row-major order
    uv = (points - plane.center_m) @ axes.T  # Nx2
    piece = regions[crop]  # N, region of each inlier
    order = np.argsort(piece, kind="stable")
    present, starts = np.unique(piece[order], return_index=True)  # R
    lo = np.minimum.reduceat(uv[order], starts, axis=0)  # Rx2
    hi = np.maximum.reduceat(uv[order], starts, axis=0)
    piece = np.searchsorted(present, piece)  # N, 0..R-1
    group = list(range(len(present)))  # union-find of pieces closer than the gap

    def root(i: int) -> int:
        while group[i] != i:
            i = group[i]
        return i

    for i in range(len(present)):
        for j in range(i + 1, len(present)):
            gap = np.maximum(np.maximum(lo[i] - hi[j], lo[j] - hi[i]), 0.0)
            if math.hypot(gap[0], gap[1]) <= cfg.clutter_split_gap_m:
                group[root(i)] = root(j)
    of_piece = np.array([root(i) for i in range(len(present))])
    if len(set(of_piece.tolist())) <= 1:
        return [plane]
    of_point = of_piece[piece]  # N
    split = []
    for g in sorted(set(of_piece.tolist())):
        chosen = of_point == g
        if np.count_nonzero(chosen) < cfg.min_plane_pixels:
            continue
        mask = np.zeros_like(plane.mask)
        mask[window][crop] = chosen
        group_points, extent = points[chosen], _rectangle_m(plane.center_m, axes, uv[chosen])
        rms = float(np.sqrt(np.mean((group_points @ plane.normal + plane.offset_m) ** 2)))
        split.append(replace(plane, center_m=group_points.mean(axis=0), pixels=len(group_points), rms_m=rms,
                             mask=mask, extent_m=extent))
    return sorted(split, key=lambda q: -q.pixels)


def _clutter_surfaces(planes: list[Plane], up: npt.NDArray[np.float64], cfg: PlanesConfig) -> list[Plane]:
    """The clutter planes that could hold a mirror: upright (normal within clutter_max_tilt_deg of
    horizontal; `up`, the room's, from recordings.geometry.up_direction of the layout's planes) and
    at least clutter_min_size_m in extent."""
    kept = []
    for plane in planes:
        if not _upright(plane, up, cfg.clutter_max_tilt_deg):
            continue
        corners = np.asarray(plane.extent_m, np.float64)
        sides = sorted((float(np.linalg.norm(corners[1] - corners[0])), float(np.linalg.norm(corners[2] - corners[1]))))
        if sides[0] >= cfg.clutter_min_size_m[0] and sides[1] >= cfg.clutter_min_size_m[1]:
            kept.append(plane)
    return kept


def _cut_to_layout(plane: Plane, class_masks: list[npt.NDArray[np.bool_]]) -> Plane:
    """A reused plane whose mask keeps only the pixels the current layout still gives its class
    (class_masks: per LAYOUT_CLASSES entry, the (H, W) pixels labelled so; then other's)."""
    index = len(LAYOUT_CLASSES) if plane.label == CLUTTER_PLANE_LABEL else LAYOUT_CLASSES.index(plane.label)
    mask = plane.mask & class_masks[index]  # HxW
    return replace(plane, mask=mask, pixels=int(np.count_nonzero(mask)))


def warm_up() -> None:
    """Compiles (or loads from numba's cache) every kernel, so that the first frame is not slow."""
    from stages.planes import kernels

    rays_z = np.ones((40, 40), np.float32) * 2.0
    v, u = np.mgrid[0:40, 0:40].astype(np.float32)
    points = np.stack([(u - 20) / 40 * rays_z, (v - 20) / 40 * rays_z, rays_z], axis=-1)
    fit_planes(points, np.ones((40, 40), bool), "wall", PlanesConfig(min_plane_pixels=10))
    kernels.layout_labels(np.zeros((3, 2, 2), np.float32), 0.5)
