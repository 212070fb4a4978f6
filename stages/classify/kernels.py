"""Numba kernel for the per-box hot loop: register the box's depth window into the color image,
keep the pixels that land inside the box (and on no fitted plane: not excluded by mask,
not within band_m of a plane inside its band rectangle), and take the near depth
mode's median point, in one pass without temporaries.

It computes exactly what `Registration.box_points` followed by `core.reference_point` compute
(tests/test_classify.py checks the two agree); those numpy versions are the readable reference.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def box_reference_point(
    depth_mm, excluded, band_normals, band_offsets, band_extents, band_m, pixel_constants, b_u, b_v, b_w,
    r0, r1, c0, c1, stride, x0, y0, x1, y1, z_lo, z_hi,
    bin_m, mode_fraction, half_width_m, min_points, min_width_m, cut_off,
    ex_x0, ex_y0, ex_x1, ex_y1, ex_z_lo, ex_z_hi,
):  # -> (point (3,) float64, nan if too few points; number of box points)
    # pixels inside the color box ex_* with depth in [ex_z_lo, ex_z_hi] are another detection's
    # (an empty ex box: none)
    rows = (r1 - r0 + stride - 1) // stride
    cols = (c1 - c0 + stride - 1) // stride
    xs = np.empty(rows * cols, np.float64)
    ys = np.empty(rows * cols, np.float64)
    zs = np.empty(rows * cols, np.float64)
    n = 0
    for r in range(r0, r1, stride):
        for c in range(c0, c1, stride):
            z = depth_mm[r, c] * 1e-3
            if z < z_lo or z > z_hi:
                continue
            k_u, k_v, k_w = pixel_constants[r, c, 0], pixel_constants[r, c, 1], pixel_constants[r, c, 2]
            w = z * k_w + b_w
            if w <= 1e-6:
                continue
            u = (z * k_u + b_u) / w
            v = (z * k_v + b_v) / w
            if u >= x0 and u <= x1 and v >= y0 and v <= y1:
                if excluded[r, c]:  # read only for the pixels in the box: one cache line fewer per sample
                    continue
                if ex_z_lo <= z <= ex_z_hi and ex_x0 <= u <= ex_x1 and ex_y0 <= v <= ex_y1:
                    continue
                x = pixel_constants[r, c, 3] * z
                y = pixel_constants[r, c, 4] * z
                on_plane = False
                for k in range(band_offsets.shape[0]):
                    distance = (band_normals[k, 0] * x + band_normals[k, 1] * y
                                + band_normals[k, 2] * z + band_offsets[k])
                    if abs(distance) < band_m:
                        # inside the plane's band rectangle (band_extents[k]: origin, axes, half sizes)
                        ex, ey, ez = x - band_extents[k, 0, 0], y - band_extents[k, 0, 1], z - band_extents[k, 0, 2]
                        a = ex * band_extents[k, 1, 0] + ey * band_extents[k, 1, 1] + ez * band_extents[k, 1, 2]
                        b = ex * band_extents[k, 2, 0] + ey * band_extents[k, 2, 1] + ez * band_extents[k, 2, 2]
                        if abs(a) <= band_extents[k, 3, 0] and abs(b) <= band_extents[k, 3, 1]:
                            on_plane = True
                            break
                if on_plane:
                    continue
                xs[n] = x
                ys[n] = y
                zs[n] = z
                n += 1
    point = np.full(3, np.nan)
    if n < min_points:
        return point, n
    z_min = zs[:n].min()
    bins = int((zs[:n].max() - z_min) / bin_m) + 1
    counts = np.zeros(bins + 2, np.float64)  # one empty bin each side
    for i in range(n):
        counts[1 + int((zs[i] - z_min) / bin_m)] += 1.0
    smooth = np.zeros(bins, np.float64)
    top = 0.0
    for b in range(bins):
        smooth[b] = 0.25 * counts[b] + 0.5 * counts[b + 1] + 0.25 * counts[b + 2]
        top = max(top, smooth[b])
    fallback = False
    beyond_m = -np.inf  # after a thin bar: only modes past its members, strong among what lies there
    for b in range(bins):
        left = smooth[b - 1] if b > 0 else -1.0
        right = smooth[b + 1] if b + 1 < bins else -1.0
        mode_z = z_min + (b + 0.5) * bin_m
        if not (smooth[b] >= left and smooth[b] > right and smooth[b] >= mode_fraction * top and mode_z > beyond_m):
            continue
        m = 0
        for i in range(n):
            if abs(zs[i] - mode_z) <= half_width_m:
                m += 1
        if m < min_points:
            continue
        mx = np.empty(m, np.float64)
        my = np.empty(m, np.float64)
        mz = np.empty(m, np.float64)
        k = 0
        for i in range(n):
            if abs(zs[i] - mode_z) <= half_width_m:
                mx[k], my[k], mz[k] = xs[i], ys[i], zs[i]
                k += 1
        thin = np.std(mx) * 3.4641016 < min_width_m  # a thin upright bar (a mirror's frame), not a person
        if thin and fallback:
            continue
        point[0], point[1], point[2] = np.median(mx), np.median(my), np.median(mz)
        if not thin:
            return point, n
        fallback = True  # the nearest mode, kept unless a wider one follows
        beyond_m = mode_z + half_width_m
        if not cut_off:  # strong among what lies behind the bar (cut off: among all points)
            top = np.inf
            for later in range(bins):
                if z_min + (later + 0.5) * bin_m > beyond_m:
                    top = smooth[later] if top == np.inf else max(top, smooth[later])
    return point, n


@njit(cache=True, nogil=True)
def connects_in_front(
    depth_mm, rays, normal, offset_m, seed_r, seed_c, seed_radius, seed_z_m, seed_tolerance_m,
    step_fraction, step_floor_m, far_step_m, front_m, max_pixels,
):  # -> 1 reached the camera's side of the plane, 0 did not, -1 no seed pixel
    """From every depth pixel within seed_radius of (seed_r, seed_c) whose depth is within
    seed_tolerance_m of seed_z_m and which lies behind the plane n.X + d = 0 (the person's own
    surface, never the wall around them), walk 4-neighbours whose depth differs by at most
    step_fraction * z + step_floor_m, or which are farther by at most far_step_m more (one continuous
    surface: a body, the floor it stands on, seen past the front of a leg), and report whether the walk
    reaches a pixel at least front_m on the camera's side of the plane. A person beyond a door stands
    on a floor that continues into the room; a mirror image is bounded by the mirror's edge, a jump
    to a *nearer* surface. At most max_pixels are visited (then 0: undecided, the verdict stands)."""
    h, w = depth_mm.shape
    visited = np.zeros((h, w), np.bool_)
    queue = np.empty(max_pixels + (2 * seed_radius + 1) ** 2, np.int64)
    head, tail = 0, 0
    for r in range(max(seed_r - seed_radius, 0), min(seed_r + seed_radius + 1, h)):
        for c in range(max(seed_c - seed_radius, 0), min(seed_c + seed_radius + 1, w)):
            z = depth_mm[r, c] * 1e-3
            if z > 0 and abs(z - seed_z_m) <= seed_tolerance_m:
                signed = (normal[0] * rays[r, c, 0] + normal[1] * rays[r, c, 1] + normal[2] * rays[r, c, 2]) * z + offset_m
                if signed < 0.0:
                    visited[r, c] = True
                    queue[tail] = r * w + c
                    tail += 1
    if tail == 0:
        return -1
    while head < tail:
        index = queue[head]
        head += 1
        r, c = index // w, index % w
        z = depth_mm[r, c] * 1e-3
        step = step_fraction * z + step_floor_m
        for k in range(4):
            rr = r + (1 if k == 0 else -1 if k == 1 else 0)
            cc = c + (1 if k == 2 else -1 if k == 3 else 0)
            if rr < 0 or rr >= h or cc < 0 or cc >= w or visited[rr, cc]:
                continue
            zn = depth_mm[rr, cc] * 1e-3
            if zn <= 0 or z - zn > step or zn - z > step + far_step_m:
                continue
            visited[rr, cc] = True
            signed = (normal[0] * rays[rr, cc, 0] + normal[1] * rays[rr, cc, 1] + normal[2] * rays[rr, cc, 2]) * zn + offset_m
            if signed >= front_m:
                return 1
            if tail >= max_pixels:
                return 0
            queue[tail] = rr * w + cc
            tail += 1
    return 0


@njit(cache=True, nogil=True, inline="always")
def _front_z(rays, front, r, c):  # -> float
    """How near a depth reading at pixel (r, c) must be to stand in front of the person: the depth
    there of the upright plane through the person's point that faces the camera (front[:4]: its
    normal and offset, n . X + d = 0), less front[4], the margin. A frame on a tilted camera's
    picture lies deeper at the bottom than at the top; this plane follows it. 0 (nothing is in
    front) where the line of sight runs away from the plane."""
    along = front[0] * rays[r, c, 0] + front[1] * rays[r, c, 1] + front[2] * rays[r, c, 2]
    if along > -1e-6:
        return 0.0
    return -front[3] / along - front[4]


@njit(cache=True, nogil=True, inline="always")
def _touching_nearer(depth_mm, rays, front, r, c):  # -> int
    """The flat index of a 4-neighbour of (r, c) with depth in front of the person (_front_z; the
    nearest), -1 if none."""
    h, w = depth_mm.shape
    best, best_z = -1, np.inf
    for k in range(4):
        rr = r + (1 if k == 0 else -1 if k == 1 else 0)
        cc = c + (1 if k == 2 else -1 if k == 3 else 0)
        if 0 <= rr < h and 0 <= cc < w:
            zn = depth_mm[rr, cc] * 1e-3
            if 0 < zn < _front_z(rays, front, rr, cc) and zn < best_z:
                best, best_z = rr * w + cc, zn
    return best


@njit(cache=True, nogil=True, inline="always")
def _borders_allowed(mask, corner, opposite):  # -> bool
    """Whether a region may reach this 4-bit mask of image borders (top, bottom, left, right) and
    still be closed: one border, or with `corner` the bottom and one side (a mirror cut off at a
    bottom corner of the picture; its top bar must still close the region: a real person's wall
    runs on to the top or a side of the picture), or with `opposite` the top and the bottom (its
    side bars close it: a real person's floor runs on to a side of the picture as well)."""
    if mask & (mask - 1) == 0:
        return True
    return (corner and (mask == 0b0110 or mask == 0b1010)) or (opposite and mask == 0b0011)


@njit(cache=True, nogil=True, inline="always")
def _solid(depth_mm, rays, front, r, c):  # -> bool
    """Whether the nearer pixel (r, c) belongs to a surface (two of its 4-neighbours in front of the
    person as well: a frame's bar, a wall), not a lone outlier of the sensor's noise."""
    h, w = depth_mm.shape
    count = 0
    for k in range(4):
        rr = r + (1 if k == 0 else -1 if k == 1 else 0)
        cc = c + (1 if k == 2 else -1 if k == 3 else 0)
        if 0 <= rr < h and 0 <= cc < w and 0 < depth_mm[rr, cc] * 1e-3 < _front_z(rays, front, rr, cc):
            count += 1
    return count >= 2


@njit(cache=True, nogil=True)
def framing(
    depth_mm, seed_r, seed_c, seed_radius, seed_z_m, seed_tolerance_m, step_fraction, step_floor_m,
    rays, front, max_pixels, open_sides, through_no_depth, jump_steps, plug_no_depth, corner, opposite,
):  # -> (status, pixels, nearer, border, sides, frame_ahead_m, edges, no_depth): status 1 bounded, 0 not, -1 no seed
    """The region seen "behind" a person: from a depth pixel near (seed_r, seed_c) within
    seed_tolerance_m of seed_z_m, walk 4-neighbours that continue the surface (depth step at most
    step_fraction * z + step_floor_m) or lie farther (the background behind it), never onto a pixel
    nearer by more than the step, nor onto one without depth. A real person's background is the room,
    which leads everywhere: the walk exceeds max_pixels, or reaches two borders of the image (status
    0 at once; with `corner`, the bottom and one side of `open_sides` may be reached, a mirror cut off
    at a bottom corner of the picture; with `opposite`, the top and the bottom, a tall mirror near the
    camera). A mirror image is closed in by the mirror's nearer edge
    (frame, wall, wardrobe door) on every side. A reading is in front of the person when it is nearer than _front_z: the upright
    plane through the person's point facing the camera (`front`; `rays`, the depth rays (H, W, 3),
    z = 1), less a margin. Returns the number of frame pixels: blocked neighbours in front of the
    person, nearer than the region by more than jump_steps steps, with two 4-neighbours in front
    themselves (a surface, not a speck of noise); of steps off the image border; a 4-bit mask of the
    region's sides (top, bottom, left, right band of its bounding box) that have a frame pixel, and
    their mean depth less that of the person's plane there (negative: in front); `pixels` is the
    size of the region walked; `edges` the 4-bit mask of the image borders (top, bottom, left,
    right) the region reaches. Before the walk, eight straight paths from
    the seed (rows, columns, diagonals) must each meet a jump to a surface in front of the person, or
    leave through one border of the `open_sides` mask that the region then reaches.
    With `through_no_depth`, pixels without depth belong to the region too (a reflected room beyond
    the sensor's range: no return, but behind the mirror), as if infinitely far: from one, any
    neighbour in front of the person is the frame, any other joins; `pixels` counts those with depth,
    `no_depth` those without. A seed_z_m of 0 seeds the walk at the nearest pixel without depth (the
    person's image beyond the sensor's range).
    With `plug_no_depth`, a pixel without depth that touches one in front of the person is not
    walked onto (a dropout in a thin bar, the no-return edge of a person in front), and what it
    touches counts as frame as if met directly."""
    h, w = depth_mm.shape
    best_r, best_c, best_d = -1, -1, 1 << 30
    for r in range(max(seed_r - seed_radius, 0), min(seed_r + seed_radius + 1, h)):
        for c in range(max(seed_c - seed_radius, 0), min(seed_c + seed_radius + 1, w)):
            z = depth_mm[r, c] * 1e-3
            if (z == 0) if seed_z_m <= 0 else (z > 0 and abs(z - seed_z_m) <= seed_tolerance_m):
                d = (r - seed_r) * (r - seed_r) + (c - seed_c) * (c - seed_c)
                if d < best_d:
                    best_r, best_c, best_d = r, c, d
    if best_r < 0:
        return -1, 0, 0, 0, 0, np.nan, 0, 0
    # A region closed in by the frame keeps every straight path from the seed to the image border
    # crossing a frame pixel: one path up, down, left, right or along a diagonal without one rules
    # the frame out (the common case, a real person, costs eight rays instead of a walk over the
    # room), unless it leaves through a border of `open_sides` (all such paths through the same one).
    open_mask = 0
    for k in range(8):
        dr = (1, -1, 0, 0, 1, 1, -1, -1)[k]
        dc = (0, 0, 1, -1, 1, -1, 1, -1)[k]
        r, c, blocked, last = best_r + dr, best_c + dc, False, depth_mm[best_r, best_c] * 1e-3
        while 0 <= r < h and 0 <= c < w:
            zp = depth_mm[r, c] * 1e-3
            if zp > 0:
                if zp < _front_z(rays, front, r, c) and (last <= 0 or zp < last - jump_steps * (
                        step_fraction * last + step_floor_m)):
                    # a jump to a nearer surface (the next pixel on the path nearer too: not noise)
                    rn, cn = r + dr, c + dc
                    zn = depth_mm[rn, cn] * 1e-3 if 0 <= rn < h and 0 <= cn < w else 0.0
                    if zn <= 0 or zn < _front_z(rays, front, rn, cn):
                        blocked = True
                        break
                else:
                    last = zp
            elif plug_no_depth and through_no_depth:
                touched = _touching_nearer(depth_mm, rays, front, r, c)
                if touched >= 0 and (last <= 0 or depth_mm[touched // w, touched % w] * 1e-3 < last - jump_steps * (
                        step_fraction * last + step_floor_m)):
                    blocked = True  # a dropout in the frame: the walk stops there too
                    break
            r += dr
            c += dc
        if not blocked:
            side = 1 if r < 0 else 2 if r >= h else 4 if c < 0 else 8
            if side & open_sides == 0 or not _borders_allowed(open_mask | side, corner, opposite):
                return 0, 0, 0, 0, 0, np.nan, 0, 0
            open_mask |= side
    visited = np.zeros((h, w), np.bool_)
    queue = np.empty(max_pixels, np.int64)
    near_r = np.empty(4 * max_pixels, np.int32)
    near_c = np.empty(4 * max_pixels, np.int32)
    queue[0] = best_r * w + best_c
    visited[best_r, best_c] = True
    head, tail, nearer, border, near_sum, edges, no_depth = 0, 1, 0, 0, 0.0, 0, 0
    r_min, r_max, c_min, c_max = best_r, best_r, best_c, best_c
    while head < tail:
        index = queue[head]
        head += 1
        r, c = index // w, index % w
        r_min, r_max, c_min, c_max = min(r_min, r), max(r_max, r), min(c_min, c), max(c_max, c)
        z = depth_mm[r, c] * 1e-3
        step = step_fraction * z + step_floor_m
        for k in range(4):
            rr = r + (1 if k == 0 else -1 if k == 1 else 0)
            cc = c + (1 if k == 2 else -1 if k == 3 else 0)
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                border += 1
                edges |= 1 if rr < 0 else 2 if rr >= h else 4 if cc < 0 else 8
                if not _borders_allowed(edges, corner, opposite) or (edges & (edges - 1) != 0 and edges & ~open_sides):
                    return 0, tail, nearer, border, 0, np.nan, edges, no_depth  # two borders: the open room
                continue
            if visited[rr, cc]:
                continue
            zn = depth_mm[rr, cc] * 1e-3
            if zn <= 0:
                if not through_no_depth:
                    continue
                if plug_no_depth:
                    touched = _touching_nearer(depth_mm, rays, front, rr, cc)
                    if touched >= 0:
                        # a pixel without depth against something in front of the person (a dropout
                        # in a thin bar, the edge of a person in front) belongs to what it touches
                        tr, tc = touched // w, touched % w
                        zt = depth_mm[tr, tc] * 1e-3
                        if (z <= 0 or zt < z - jump_steps * step) and _solid(depth_mm, rays, front, tr, tc):
                            near_r[nearer], near_c[nearer] = tr, tc
                            nearer += 1
                            near_sum += zt - (_front_z(rays, front, tr, tc) + front[4])  # less the person's plane
                        continue
                no_depth += 1
            elif (zn < _front_z(rays, front, rr, cc)) if z <= 0 else (zn < z - step):
                # a nearer neighbour blocks the walk; it is frame when it is in front of the person,
                # a clear jump (from a pixel without depth: any), and part of a surface
                front_z = _front_z(rays, front, rr, cc)
                jump = z <= 0 or zn < z - jump_steps * step
                if zn < front_z and jump and _solid(depth_mm, rays, front, rr, cc):
                    near_r[nearer], near_c[nearer] = rr, cc
                    nearer += 1
                    near_sum += zn - (front_z + front[4])  # less the person's plane there
                continue
            visited[rr, cc] = True
            if tail >= max_pixels:
                return 0, tail, nearer, border, 0, np.nan, edges, no_depth
            queue[tail] = rr * w + cc
            tail += 1
    if open_mask & ~edges:
        return 0, tail, nearer, border, 0, np.nan, edges, no_depth
    band_r = max(2, (r_max - r_min) // 8)
    band_c = max(2, (c_max - c_min) // 8)
    sides = 0
    for i in range(nearer):
        if near_r[i] <= r_min + band_r:
            sides |= 1
        if near_r[i] >= r_max - band_r:
            sides |= 2
        if near_c[i] <= c_min + band_c:
            sides |= 4
        if near_c[i] >= c_max - band_c:
            sides |= 8
    return 1, tail - no_depth, nearer, border, sides, near_sum / nearer if nearer else np.nan, edges, no_depth


@njit(cache=True, nogil=True, inline="always")
def _in_extent(px, py, pz, j, origins, basis, edge_normals, edge_offsets, tolerance_m):  # -> bool
    """Whether the point (px, py, pz) on plane j lies inside its extent polygon grown by tolerance_m."""
    hx, hy, hz = px - origins[j, 0], py - origins[j, 1], pz - origins[j, 2]
    a = hx * basis[j, 0, 0] + hy * basis[j, 0, 1] + hz * basis[j, 0, 2]
    b = hx * basis[j, 1, 0] + hy * basis[j, 1, 1] + hz * basis[j, 1, 2]
    for e in range(4):
        if a * edge_normals[j, e, 0] + b * edge_normals[j, e, 1] + edge_offsets[j, e] < -tolerance_m:
            return False
    return True


@njit(cache=True, nogil=True)
def judge_points(
    points, normals, offsets, has_extent, origins, basis, edge_normals, edge_offsets,
    extent_tolerance_m, margin_base_m, margin_per_m2,
):  # -> (deciding_ext, margin_ext, deciding_inf, margin_inf, behind margin) per point
    """core.judge's arithmetic for N points and K walls in one loop (the numpy version in core.py
    is the readable reference; tests check they agree): per point the wall with the smallest signed
    distance n.X + d (paper's rule), and the smallest among the walls the camera ray meets inside
    their extent grown by extent_tolerance_m (extent rule); -1 and nan where none."""
    n, k = points.shape[0], normals.shape[0]
    deciding_ext = np.full(n, -1, np.intp)
    deciding_inf = np.full(n, -1, np.intp)
    margin_ext = np.full(n, np.nan)
    margin_inf = np.full(n, np.nan)
    behind = np.empty(n)
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        behind[i] = margin_base_m + margin_per_m2 * z * z
        best_inf, best_ext = np.inf, np.inf
        for j in range(k):
            along = x * normals[j, 0] + y * normals[j, 1] + z * normals[j, 2]
            signed = along + offsets[j]
            if signed < best_inf:
                best_inf, deciding_inf[i] = signed, j
            if along == 0.0:
                continue  # the ray runs parallel to the plane
            t = -offsets[j] / along
            if not (np.isfinite(t) and t > 0):
                continue
            if has_extent[j]:
                if not _in_extent(x * t, y * t, z * t, j, origins, basis, edge_normals, edge_offsets,
                                  extent_tolerance_m):
                    continue
            if signed < best_ext:
                best_ext, deciding_ext[i] = signed, j
        if deciding_inf[i] >= 0:
            margin_inf[i] = best_inf
        if deciding_ext[i] >= 0:
            margin_ext[i] = best_ext
    return deciding_ext, margin_ext, deciding_inf, margin_inf, behind


@njit(cache=True, nogil=True)
def mask_pixels_in_windows(mask, windows):  # -> int
    """How many nonzero pixels of the (H, W) uint8 mask (a bool mask viewed as uint8) lie in the
    union of the (M, 4) windows (r0, r1, c0, c1), each pixel counted once: row by row over the
    merged column intervals of the windows that cover the row."""
    m = windows.shape[0]
    starts = np.empty(m, np.int64)
    ends = np.empty(m, np.int64)
    if m == 0:
        return 0
    height, width = mask.shape
    top, bottom = max(windows[:, 0].min(), 0), min(windows[:, 1].max(), height)
    total = 0
    for r in range(top, bottom):
        k = 0
        for w in range(m):
            if windows[w, 0] <= r < windows[w, 1] and windows[w, 2] < windows[w, 3]:
                # insertion by start column
                j = k
                while j > 0 and starts[j - 1] > windows[w, 2]:
                    starts[j], ends[j] = starts[j - 1], ends[j - 1]
                    j -= 1
                starts[j], ends[j] = windows[w, 2], windows[w, 3]
                k += 1
        covered_to = 0
        row = mask[r]
        for j in range(k):
            c0, c1 = max(starts[j], covered_to), min(ends[j], width)
            if c1 > c0:
                total += np.sum(row[c0:c1])  # uint8 slices: ~3x faster than a loop over mask[r, c]
            covered_to = max(covered_to, ends[j])
    return total


@njit(cache=True, nogil=True)
def surfaces_holding(
    center, directions, normals, offsets, has_extent, origins, basis, edge_normals, edge_offsets, tolerance_m,
    depth_k,
):  # -> (K,) bool
    """For each of K planes with an extent polygon: whether all rays center + s * directions[c]
    (s > 0) meet the plane inside the polygon grown by tolerance_m (core.surfaces_holding_box).
    A ray that meets the plane where the depth camera does not see (depth_k: fx, fy, cx, cy,
    width, height; the point projects outside the depth image) is not held against the extent,
    which is only what the depth saw; at least one ray must meet it inside."""
    k = normals.shape[0]
    held = np.zeros(k, np.bool_)
    fx, fy, cx, cy, width, height = depth_k[0], depth_k[1], depth_k[2], depth_k[3], depth_k[4], depth_k[5]
    for j in range(k):
        if not has_extent[j]:
            continue
        ok = True
        seen = 0
        center_side = normals[j, 0] * center[0] + normals[j, 1] * center[1] + normals[j, 2] * center[2] + offsets[j]
        for c in range(directions.shape[0]):
            along = normals[j, 0] * directions[c, 0] + normals[j, 1] * directions[c, 1] + normals[j, 2] * directions[c, 2]
            if along == 0.0:
                ok = False
                break
            reach = -center_side / along
            if not (reach > 0.0 and np.isfinite(reach)):
                ok = False
                break
            px = center[0] + reach * directions[c, 0]
            py = center[1] + reach * directions[c, 1]
            pz = center[2] + reach * directions[c, 2]
            if pz <= 0.0:
                continue  # behind the depth camera: unseen
            u = fx * px / pz + cx
            v = fy * py / pz + cy
            if u < 0.0 or u >= width or v < 0.0 or v >= height:
                continue  # outside the depth image: unseen
            if not _in_extent(px, py, pz, j, origins, basis, edge_normals, edge_offsets, tolerance_m):
                ok = False
                break
            seen += 1
        held[j] = ok and seen > 0
    return held
