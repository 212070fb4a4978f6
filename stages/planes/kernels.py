"""numba kernels of the AHC plane extraction (Feng, Taguchi, Kamat, ICRA 2014), written from the paper.

Everything here loops over pixels, blocks or graph nodes with data-dependent control (validity, early
exits, a heap, a graph, nearest-plane choice), where numpy would need Python loops or a dozen full-image
temporaries: block moments (one pass over the image), the merge loop, pixel refinement with per-plane
sums, extents, masks and the layout masks. Shapes and units are said per function; points are metres in
the depth camera's frame, float32 in, float64 sums. Helpers that take arrays are inlined: a numba call
passing arrays pays atomic reference counts, which cost more than the work of a per-pixel helper.

Moments of a point set, one row of 11 float64 (``MOMENT_COLUMNS``):
n, Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz, Σz⁴. The last one gives the mean of the depth-dependent
noise threshold (k z² + ε)² over the set without revisiting its points.
"""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

MOMENT_COLUMNS = 11
_JIT = dict(cache=True, nogil=True)


@nb.njit(inline="always", **_JIT)  # inlined: a call passing arrays costs reference counts
def _fit(mom, i, j, use_j):
    """Plane of the moments mom[i] (plus mom[j] when use_j), mom (N, 11), closed form, no allocation
    -> (MSE m², nx, ny, nz, normal's standard error in radians): the smallest eigenvalue of the
    covariance, its unit eigenvector, and sqrt(λ_min / (n λ_mid)), the tilt error of a least-squares
    plane whose residual variance is λ_min over points spread λ_mid along their narrower in-plane axis.

    Eigenvalues by the trigonometric method; the eigenvector is the largest cross product of two rows
    of (C - λI), which is orthogonal to both and so spans its null space.
    """
    # 2-D indexing throughout: a row slice in a numba loop costs a reference count, atomically
    n, sx, sy, sz = mom[i, 0], mom[i, 1], mom[i, 2], mom[i, 3]
    sxx, sxy, sxz, syy, syz, szz = mom[i, 4], mom[i, 5], mom[i, 6], mom[i, 7], mom[i, 8], mom[i, 9]
    if use_j:
        n, sx, sy, sz = n + mom[j, 0], sx + mom[j, 1], sy + mom[j, 2], sz + mom[j, 3]
        sxx, sxy, sxz = sxx + mom[j, 4], sxy + mom[j, 5], sxz + mom[j, 6]
        syy, syz, szz = syy + mom[j, 7], syz + mom[j, 8], szz + mom[j, 9]
    mx, my, mz = sx / n, sy / n, sz / n
    c00, c01, c02 = sxx / n - mx * mx, sxy / n - mx * my, sxz / n - mx * mz
    c11, c12, c22 = syy / n - my * my, syz / n - my * mz, szz / n - mz * mz
    p1 = c01 * c01 + c02 * c02 + c12 * c12
    q = (c00 + c11 + c22) / 3.0
    p2 = (c00 - q) ** 2 + (c11 - q) ** 2 + (c22 - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    if p < 1e-300:
        return max(q, 0.0), 0.0, 0.0, 1.0, math.pi
    b00, b11, b22 = (c00 - q) / p, (c11 - q) / p, (c22 - q) / p
    b01, b02, b12 = c01 / p, c02 / p, c12 / p
    det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    r = min(max(det_b / 2.0, -1.0), 1.0)
    phi = math.acos(r) / 3.0
    lam = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    lam_mid = 3.0 * q - lam - (q + 2.0 * p * math.cos(phi))
    tilt = math.sqrt(max(lam, 0.0) / (n * lam_mid)) if lam_mid > 0 else math.pi
    a00, a11, a22 = c00 - lam, c11 - lam, c22 - lam
    # cross products of the rows r0 = (a00, c01, c02), r1 = (c01, a11, c12), r2 = (c02, c12, a22)
    x0, y0, z0 = c01 * c12 - c02 * a11, c02 * c01 - a00 * c12, a00 * a11 - c01 * c01
    x1, y1, z1 = c01 * a22 - c02 * c12, c02 * c02 - a00 * a22, a00 * c12 - c01 * c02
    x2, y2, z2 = a11 * a22 - c12 * c12, c12 * c02 - c01 * a22, c01 * c12 - a11 * c02
    n0, n1, n2 = x0 * x0 + y0 * y0 + z0 * z0, x1 * x1 + y1 * y1 + z1 * z1, x2 * x2 + y2 * y2 + z2 * z2
    if n0 >= n1 and n0 >= n2:
        vx, vy, vz, nn = x0, y0, z0, n0
    elif n1 >= n2:
        vx, vy, vz, nn = x1, y1, z1, n1
    else:
        vx, vy, vz, nn = x2, y2, z2, n2
    if nn < 1e-300:
        return max(lam, 0.0), 0.0, 0.0, 1.0, math.pi
    inv = 1.0 / math.sqrt(nn)
    return max(lam, 0.0), vx * inv, vy * inv, vz * inv, tilt


@nb.njit(inline="always", **_JIT)  # inlined: a call passing arrays costs reference counts
def _variance_along(mom, i, j, nx, ny, nz):
    """Variance of the union of the moment sets mom[i] and mom[j] along the unit direction n: an upper
    bound of the union's fit MSE (the Rayleigh quotient), tight when n is close to the union's normal."""
    n = mom[i, 0] + mom[j, 0]
    s = nx * (mom[i, 1] + mom[j, 1]) + ny * (mom[i, 2] + mom[j, 2]) + nz * (mom[i, 3] + mom[j, 3])
    ss = (nx * nx * (mom[i, 4] + mom[j, 4]) + ny * ny * (mom[i, 7] + mom[j, 7])
          + nz * nz * (mom[i, 9] + mom[j, 9])
          + 2.0 * (nx * ny * (mom[i, 5] + mom[j, 5]) + nx * nz * (mom[i, 6] + mom[j, 6])
                   + ny * nz * (mom[i, 8] + mom[j, 8])))
    mean = s / n
    return ss / n - mean * mean


@nb.njit(inline="always", **_JIT)  # inlined: a call passing arrays costs reference counts
def _threshold_mse(mom, i, j, use_j, rms_at_1m_m, rms_floor_m):
    """Mean over the moment set mom[i] (+ mom[j]) of (k z² + ε)², the largest acceptable fit MSE (m²)."""
    n, z2, z4 = mom[i, 0], mom[i, 9], mom[i, 10]
    if use_j:
        n, z2, z4 = n + mom[j, 0], z2 + mom[j, 9], z4 + mom[j, 10]
    k, e = rms_at_1m_m, rms_floor_m
    return k * k * z4 / n + 2.0 * k * e * z2 / n + e * e


@nb.njit(fastmath={"reassoc", "contract", "nsz", "arcp"}, **_JIT)
def _full_block_sums(points, y0, x0, block_px, jump):
    """Sums over a block whose pixels all have depth, relative to its first pixel, in float32 (exact
    enough: relative coordinates are centimetres, and the reassociation this allows vectorises the loop)
    -> (Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz relative, Σz⁴ absolute, number of depth steps > jump)."""
    rx, ry, rz = points[y0, x0, 0], points[y0, x0, 1], points[y0, x0, 2]
    sx = sy = sz = sxx = sxy = sxz = syy = syz = szz = z4 = np.float32(0.0)
    for y in range(y0, y0 + block_px):
        for x in range(x0, x0 + block_px):
            z = points[y, x, 2]
            px, py, pz = points[y, x, 0] - rx, points[y, x, 1] - ry, z - rz
            sx += px
            sy += py
            sz += pz
            sxx += px * px
            sxy += px * py
            sxz += px * pz
            syy += py * py
            syz += py * pz
            szz += pz * pz
            z2 = z * z
            z4 += z2 * z2
    steps = 0
    for y in range(y0, y0 + block_px):
        for x in range(x0, x0 + block_px - 1):
            steps += abs(points[y, x + 1, 2] - points[y, x, 2]) > jump
    for y in range(y0, y0 + block_px - 1):
        for x in range(x0, x0 + block_px):
            steps += abs(points[y + 1, x, 2] - points[y, x, 2]) > jump
    return sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, z4, steps


@nb.njit(inline="always", **_JIT)  # inlined: a call passing arrays costs reference counts
def _store_moments(moments, b, n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, z4, ref_x, ref_y, ref_z):
    """moments[b] = raw moments of n points from sums taken relative to the reference point (which keeps
    the float sums small and exact enough), plus the sum of z^4."""
    moments[b, 0] = n
    moments[b, 1] = sx + n * ref_x
    moments[b, 2] = sy + n * ref_y
    moments[b, 3] = sz + n * ref_z
    moments[b, 4] = sxx + 2.0 * ref_x * sx + n * ref_x * ref_x
    moments[b, 5] = sxy + ref_x * sy + ref_y * sx + n * ref_x * ref_y
    moments[b, 6] = sxz + ref_x * sz + ref_z * sx + n * ref_x * ref_z
    moments[b, 7] = syy + 2.0 * ref_y * sy + n * ref_y * ref_y
    moments[b, 8] = syz + ref_y * sz + ref_z * sy + n * ref_y * ref_z
    moments[b, 9] = szz + 2.0 * ref_z * sz + n * ref_z * ref_z
    moments[b, 10] = z4


@nb.njit(**_JIT)
def _full_block(points, moments, usable, b, y0, x0, block_px, discontinuity_fraction, rms_at_1m_m, rms_floor_m):
    """block_moments for a block whose pixels all have depth (the common case), into moments[b]."""
    ref_x, ref_y, ref_z = np.float64(points[y0, x0, 0]), np.float64(points[y0, x0, 1]), np.float64(points[y0, x0, 2])
    jump = np.float32(discontinuity_fraction * ref_z + 2.0 * (rms_at_1m_m * ref_z * ref_z + rms_floor_m))
    sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, z4, steps = _full_block_sums(points, y0, x0, block_px, jump)
    if steps > 0:
        return
    n = np.float64(block_px * block_px)
    _store_moments(moments, b, n, np.float64(sx), np.float64(sy), np.float64(sz), sxx, sxy, sxz, syy, syz, szz,
                   z4, ref_x, ref_y, ref_z)
    usable[b] = True


@nb.njit(**_JIT)
def block_moments(points, mask, block_px, min_valid, discontinuity_fraction, rms_at_1m_m, rms_floor_m):
    """Moments of each block of `block_px`² pixels, row-major blocks.

    points (H, W, 3) float32, mask (H, W) bool -> moments (bh*bw, 11) float64 of the block's valid pixels
    (in the mask, z > 0), usable (bh*bw,) bool: at least `min_valid` valid pixels, and no depth step
    between valid 4-neighbours above `discontinuity_fraction` · z + 2 (k z² + ε), a fraction of the depth
    plus twice the noise threshold.
    """
    h, w = mask.shape
    bh, bw = h // block_px, w // block_px
    moments = np.zeros((bh * bw, MOMENT_COLUMNS))
    usable = np.zeros(bh * bw, np.bool_)
    max_missing = block_px * block_px - min_valid
    for by in range(bh):
        for bx in range(bw):
            y0, x0 = by * block_px, bx * block_px
            count = 0
            missing = 0
            ry = rx = -1
            for y in range(y0, y0 + block_px):
                for x in range(x0, x0 + block_px):
                    if mask[y, x] and points[y, x, 2] > 0:  # nan > 0 is False
                        count += 1
                        if ry < 0:
                            ry, rx = y, x
                    else:
                        missing += 1
                if missing > max_missing:  # most blocks of a masked fit are outside the mask
                    break
            if missing > max_missing:
                continue
            if count == block_px * block_px:
                _full_block(points, moments, usable, by * bw + bx, y0, x0, block_px, discontinuity_fraction,
                            rms_at_1m_m, rms_floor_m)
                continue
            # sums relative to a reference pixel of the block, exact in float64 whatever the range
            ref_x, ref_y = np.float64(points[ry, rx, 0]), np.float64(points[ry, rx, 1])
            ref_z = np.float64(points[ry, rx, 2])
            jump = discontinuity_fraction * ref_z + 2.0 * (rms_at_1m_m * ref_z * ref_z + rms_floor_m)
            good = True
            sx = sy = sz = sxx = sxy = sxz = syy = syz = szz = szzzz = 0.0
            for y in range(y0, y0 + block_px):
                for x in range(x0, x0 + block_px):
                    z32 = points[y, x, 2]
                    if not (mask[y, x] and z32 > 0):
                        continue
                    if x + 1 < x0 + block_px and mask[y, x + 1] and points[y, x + 1, 2] > 0:
                        good &= abs(points[y, x + 1, 2] - z32) <= jump
                    if y + 1 < y0 + block_px and mask[y + 1, x] and points[y + 1, x, 2] > 0:
                        good &= abs(points[y + 1, x, 2] - z32) <= jump
                    px = np.float64(points[y, x, 0]) - ref_x
                    py = np.float64(points[y, x, 1]) - ref_y
                    pz = np.float64(z32) - ref_z
                    sx += px
                    sy += py
                    sz += pz
                    sxx += px * px
                    sxy += px * py
                    sxz += px * pz
                    syy += py * py
                    syz += py * pz
                    szz += pz * pz
                    z2 = np.float64(z32) * np.float64(z32)
                    szzzz += z2 * z2
                if not good:
                    break
            if not good:
                continue
            b = by * bw + bx
            _store_moments(moments, b, np.float64(count), sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, szzzz,
                           ref_x, ref_y, ref_z)
            usable[b] = True
    return moments, usable


@nb.njit(inline="always", **_JIT)  # inlined: a call passing arrays costs reference counts
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@nb.njit(**_JIT)
def merge_blocks(moments, complete, bh, bw, rms_at_1m_m, rms_floor_m, cos_angle_limit, min_blocks):
    """Agglomerative hierarchical clustering of the block graph.

    moments (bh*bw, 11), complete (bh*bw,) -> segment id per block (bh*bw,) int32 (-1 = none),
    segment moments (S, 11).

    A complete block whose own fit MSE passes the threshold is a node; 4-neighbouring nodes are joined by
    an edge. A min-heap on node MSE gives the node v to process. Among v's neighbours u whose normal is
    within the angle limit of v's (widened by twice the two normals' standard errors, so that small
    nodes far away, whose normals noise tilts, can still merge), the one whose union fits best is merged into v if the union's MSE
    passes the union's threshold, and the merged node goes back on the heap; otherwise v leaves the
    graph, and becomes a segment when it has `min_blocks` blocks. Each merge removes a node, so there are
    at most n merges, each costing a heap operation (O(log n)), a scan of v's neighbour list (which the
    scan compacts; its length is v's boundary, so a plane grown block by block costs the sum of its
    boundary lengths) and appending u's list to v's (amortised like a growing vector).

    The best neighbour is chosen by the union's variance along the normal of the larger of the two nodes
    (an upper bound of the union's MSE, and a tight one since the larger node's normal dominates); only
    the chosen union gets the exact eigen-fit that the threshold is checked on. This keeps the cost of
    re-scanning a large node's long boundary at a few multiplications per neighbour.
    """
    n = bh * bw
    mom = moments.copy()
    parent = np.arange(n)
    alive = np.zeros(n, np.bool_)
    was_node = np.zeros(n, np.bool_)
    version = np.zeros(n, np.int64)
    blocks = np.ones(n, np.int64)
    normals = np.zeros((n, 3))
    tilts = np.zeros(n)  # standard error of each node's normal, radians
    angle_limit = math.acos(cos_angle_limit)
    segment_of_node = np.full(n, -1, np.int32)
    start = np.zeros(n, np.int64)
    pool = np.empty(0, np.int64)
    total = 0
    for b in range(n):
        if complete[b]:
            lam, nx, ny, nz, tilt = _fit(mom, b, b, False)
            if lam <= _threshold_mse(mom, b, b, False, rms_at_1m_m, rms_floor_m):
                alive[b] = True
                was_node[b] = True
                normals[b, 0], normals[b, 1], normals[b, 2] = nx, ny, nz
                tilts[b] = tilt
    # 2x2 groups of blocks that fit one plane start as one node: a quarter of the nodes and half the
    # boundary length to rescan, for merges that the heap would make first in a flat region anyway
    group = np.zeros((1, MOMENT_COLUMNS))
    for gy in range(0, bh - 1, 2):
        for gx in range(0, bw - 1, 2):
            b0 = gy * bw + gx
            quad = (b0, b0 + 1, b0 + bw, b0 + bw + 1)
            if not (alive[quad[0]] and alive[quad[1]] and alive[quad[2]] and alive[quad[3]]):
                continue
            for c in range(MOMENT_COLUMNS):
                group[0, c] = mom[quad[0], c] + mom[quad[1], c] + mom[quad[2], c] + mom[quad[3], c]
            lam, nx, ny, nz, tilt = _fit(group, 0, 0, False)
            if lam > _threshold_mse(group, 0, 0, False, rms_at_1m_m, rms_floor_m):
                continue
            agree = True
            for q in quad:
                cos_q = abs(normals[q, 0] * nx + normals[q, 1] * ny + normals[q, 2] * nz)
                if cos_q < cos_angle_limit and math.acos(min(cos_q, 1.0)) > angle_limit + 2.0 * tilts[q]:
                    agree = False
            if not agree:
                continue
            for c in range(MOMENT_COLUMNS):
                mom[b0, c] = group[0, c]
            for q in quad[1:]:
                alive[q] = False
                parent[q] = b0
            blocks[b0] = 4
            normals[b0, 0], normals[b0, 1], normals[b0, 2] = nx, ny, nz
            tilts[b0] = tilt
    # neighbour lists (CSR in a pool that merged nodes append to), duplicates dropped at scan time
    length = np.zeros(n, np.int64)
    for phase in range(2):
        if phase == 1:
            total = 0
            for b in range(n):
                start[b] = total
                total += length[b]
                length[b] = 0
            pool = np.empty(2 * total + 16, np.int64)
        for b in range(n):
            if not was_node[b]:
                continue
            r = parent[b]  # groups are one level deep here
            by, bx = b // bw, b % bw
            for c in (b - 1 if bx > 0 else -1, b + 1 if bx + 1 < bw else -1,
                      b - bw if by > 0 else -1, b + bw if by + 1 < bh else -1):
                if c < 0 or not was_node[c] or parent[c] == r:
                    continue
                if phase == 1:
                    pool[start[r] + length[r]] = parent[c]
                length[r] += 1
    capacity = length.copy()
    used = total
    heap = [(0.0, np.int64(0), np.int64(0))]
    heap.pop()
    for b in range(n):
        if alive[b]:
            heap.append((_fit(mom, b, b, False)[0], np.int64(b), np.int64(0)))
    heapq.heapify(heap)
    stamp = np.zeros(n, np.int64)
    tick = 0
    segments = 0
    while len(heap) > 0:
        _, v, ver = heapq.heappop(heap)
        if not alive[v] or ver != version[v]:
            continue  # stale entry
        tick += 1
        stamp[v] = tick
        best, best_bound = -1, np.inf
        vx, vy, vz = normals[v, 0], normals[v, 1], normals[v, 2]
        kept = start[v]  # the scan also compacts v's list to its distinct living neighbours
        for k in range(start[v], start[v] + length[v]):
            u = _find(parent, pool[k])
            if stamp[u] == tick or not alive[u]:
                continue
            stamp[u] = tick
            pool[kept] = u
            kept += 1
            ux, uy, uz = normals[u, 0], normals[u, 1], normals[u, 2]
            cos_uv = abs(ux * vx + uy * vy + uz * vz)
            if cos_uv < cos_angle_limit and (
                math.acos(min(cos_uv, 1.0)) > angle_limit + 2.0 * (tilts[u] + tilts[v])
            ):
                continue
            if mom[u, 0] > mom[v, 0]:
                bound = _variance_along(mom, v, u, ux, uy, uz)
            else:
                bound = _variance_along(mom, v, u, vx, vy, vz)
            if bound < best_bound:
                best, best_bound = u, bound
        length[v] = kept - start[v]
        lam = np.inf
        if best >= 0:
            lam, nx, ny, nz, tilt = _fit(mom, v, best, True)
            if lam > _threshold_mse(mom, v, best, True, rms_at_1m_m, rms_floor_m):
                best = -1
        if best < 0:
            alive[v] = False
            if blocks[v] >= min_blocks:
                segment_of_node[v] = segments
                segments += 1
            continue
        u = best
        for j in range(MOMENT_COLUMNS):
            mom[v, j] += mom[u, j]
        blocks[v] += blocks[u]
        normals[v, 0], normals[v, 1], normals[v, 2] = nx, ny, nz
        tilts[v] = tilt
        alive[u] = False
        parent[u] = v
        version[v] += 1
        # v's list gets u's appended; duplicates and dead entries go at v's next scan
        need = length[v] + length[u]
        if need > capacity[v]:
            if used + 2 * need > pool.size:
                grown = np.empty(2 * (used + 2 * need), np.int64)
                grown[:used] = pool[:used]
                pool = grown
            pool[used:used + length[v]] = pool[start[v]:start[v] + length[v]]
            start[v] = used
            capacity[v] = 2 * need
            used += 2 * need
        pool[start[v] + length[v]:start[v] + need] = pool[start[u]:start[u] + length[u]]
        length[v] = need
        heapq.heappush(heap, (lam, v, version[v]))
    segment = np.full(n, -1, np.int32)
    segment_moments = np.zeros((segments, MOMENT_COLUMNS))
    for b in range(n):
        if was_node[b]:
            root = _find(parent, b)
            s = segment_of_node[root]
            segment[b] = s
            if s >= 0 and root == b:
                segment_moments[s] = mom[b]
    return segment, segment_moments


@nb.njit(**_JIT)
def refine_pixels(points, mask, moments, segment, bh, bw, block_px, planes, rms_at_1m_m, rms_floor_m,
                  distance_factor):
    """Refinement: pixel labels and per-plane moments from the block segments.

    points (H, W, 3) float32, mask (H, W) bool, moments (bh*bw, 11) of the blocks, segment (bh*bw,) int32,
    planes (S, 4) n·X + d -> labels (H, W) int32 (-1 = none), moments (S, 11), seed (bh*bw,) bool.

    A segment keeps its interior blocks (all four neighbour blocks in the same segment) whole, as seeds;
    a segment with no interior block keeps all its blocks. Every other pixel in the mask with depth (the
    segments' boundary blocks, rejected blocks, the image's right and bottom margins that no block covers)
    goes to the nearest of the planes of the 3x3 blocks around it, if it lies within
    `distance_factor` · (k z² + ε) of that plane.
    """
    h, w = mask.shape
    s_count = planes.shape[0]
    labels = np.full((h, w), -1, np.int32)
    plane_moments = np.zeros((s_count, MOMENT_COLUMNS))
    interior_blocks = np.zeros(s_count, np.int64)
    seed = np.zeros(bh * bw, np.bool_)
    for b in range(bh * bw):
        s = segment[b]
        if s < 0:
            continue
        by, bx = b // bw, b % bw
        inner = not (
            (bx > 0 and segment[b - 1] != s) or (bx + 1 < bw and segment[b + 1] != s)
            or (by > 0 and segment[b - bw] != s) or (by + 1 < bh and segment[b + bw] != s)
        )
        seed[b] = inner
        if inner:
            interior_blocks[s] += 1
    for b in range(bh * bw):
        s = segment[b]
        if s >= 0 and interior_blocks[s] == 0:
            seed[b] = True
    candidates = np.empty(9, np.int64)
    touched = np.zeros(bh * bw, np.bool_)  # blocks whose pixels were looked at one by one
    for by in range(bh):
        for bx in range(bw):
            b = by * bw + bx
            y0, x0 = by * block_px, bx * block_px
            y_end = h if by == bh - 1 else y0 + block_px
            x_end = w if bx == bw - 1 else x0 + block_px
            s_seed = segment[b] if seed[b] else -1
            if s_seed >= 0:
                for j in range(MOMENT_COLUMNS):
                    plane_moments[s_seed, j] += moments[b, j]
                full = moments[b, 0] == block_px * block_px
                if full and y_end == y0 + block_px and x_end == x0 + block_px:
                    labels[y0:y_end, x0:x_end] = s_seed
                    continue
            n_cand = 0
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    ny_, nx_ = by + dy, bx + dx
                    if ny_ < 0 or ny_ >= bh or nx_ < 0 or nx_ >= bw:
                        continue
                    c = segment[ny_ * bw + nx_]
                    if c < 0:
                        continue
                    known = False
                    for i in range(n_cand):
                        if candidates[i] == c:
                            known = True
                    if not known:
                        candidates[n_cand] = c
                        n_cand += 1
            if n_cand == 0:
                continue
            touched[b] = True
            for y in range(y0, y_end):
                for x in range(x0, x_end):
                    z = points[y, x, 2]
                    if not (mask[y, x] and z > 0):
                        continue
                    if s_seed >= 0 and y < y0 + block_px and x < x0 + block_px:
                        labels[y, x] = s_seed  # counted in the block's moments
                        continue
                    px, py = points[y, x, 0], points[y, x, 1]
                    best, best_e = -1, distance_factor * (rms_at_1m_m * z * z + rms_floor_m)
                    for i in range(n_cand):
                        c = candidates[i]
                        e = abs(planes[c, 0] * px + planes[c, 1] * py + planes[c, 2] * z + planes[c, 3])
                        if e <= best_e:
                            best, best_e = c, e
                    if best < 0:
                        continue
                    labels[y, x] = best
                    m, c = plane_moments, best
                    fx, fy, fz = np.float64(px), np.float64(py), np.float64(z)
                    z2 = fz * fz
                    m[c, 0] += 1.0
                    m[c, 1] += fx
                    m[c, 2] += fy
                    m[c, 3] += fz
                    m[c, 4] += fx * fx
                    m[c, 5] += fx * fy
                    m[c, 6] += fx * fz
                    m[c, 7] += fy * fy
                    m[c, 8] += fy * fz
                    m[c, 9] += z2
                    m[c, 10] += z2 * z2
    return labels, plane_moments, seed, touched


@nb.njit(**_JIT)
def plane_extents(points, labels, seed, seed_full, touched, segment, bh, bw, block_px, kept, centers, axes):
    """In-plane bounding rectangles of the kept planes.

    points (H, W, 3), labels (H, W) int32, seed (bh*bw,) and segment (bh*bw,) from the refinement,
    seed_full (bh*bw,) blocks with all pixels valid, touched (bh*bw,) from the refinement, kept (S,) int32 index among the kept planes or -1,
    centers (K, 3), axes (K, 2, 3)
    -> (K, 4) min/max of the two in-plane coordinates (a0 min, a0 max, a1 min, a1 max), metres.
    A full seed block is planar, so its extremes along any in-plane direction are at its corner pixels.
    """
    h, w = labels.shape
    k_count = centers.shape[0]
    box = np.empty((k_count, 4))
    box[:, 0] = np.inf
    box[:, 1] = -np.inf
    box[:, 2] = np.inf
    box[:, 3] = -np.inf
    last = block_px - 1
    for by in range(bh):
        for bx in range(bw):
            b = by * bw + bx
            y0, x0 = by * block_px, bx * block_px
            y_end = h if by == bh - 1 else y0 + block_px
            x_end = w if bx == bw - 1 else x0 + block_px
            whole = seed[b] and seed_full[b] and kept[segment[b]] >= 0
            if not (seed[b] or touched[b]):
                continue  # no labelled pixel
            for y in range(y0, y_end):
                for x in range(x0, x_end):
                    if whole and y < y0 + block_px and x < x0 + block_px:
                        if not ((y == y0 or y == y0 + last) and (x == x0 or x == x0 + last)):
                            continue
                    s = labels[y, x]
                    if s < 0:
                        continue
                    s = kept[s]
                    if s < 0:
                        continue
                    dx = points[y, x, 0] - centers[s, 0]
                    dy = points[y, x, 1] - centers[s, 1]
                    dz = points[y, x, 2] - centers[s, 2]
                    a = dx * axes[s, 0, 0] + dy * axes[s, 0, 1] + dz * axes[s, 0, 2]
                    c = dx * axes[s, 1, 0] + dy * axes[s, 1, 1] + dz * axes[s, 1, 2]
                    if a < box[s, 0]:
                        box[s, 0] = a
                    if a > box[s, 1]:
                        box[s, 1] = a
                    if c < box[s, 2]:
                        box[s, 2] = c
                    if c > box[s, 3]:
                        box[s, 3] = c
    return box


@nb.njit(**_JIT)
def plane_parameters(moments):
    """moments (K, 11) -> normals (K, 3) toward the camera at the origin, offsets (K,) > 0,
    centers (K, 3), RMS (K,), in-plane axes (K, 2, 3) (largest spread first; axis1 = normal x axis0)."""
    k_count = moments.shape[0]
    normals = np.empty((k_count, 3))
    offsets = np.empty(k_count)
    centers = np.empty((k_count, 3))
    rms = np.empty(k_count)
    axes = np.empty((k_count, 2, 3))
    cov = np.empty((3, 3))
    for i in range(k_count):
        n = moments[i, 0]
        cx, cy, cz = moments[i, 1] / n, moments[i, 2] / n, moments[i, 3] / n
        cov[0, 0] = moments[i, 4] / n - cx * cx
        cov[0, 1] = cov[1, 0] = moments[i, 5] / n - cx * cy
        cov[0, 2] = cov[2, 0] = moments[i, 6] / n - cx * cz
        cov[1, 1] = moments[i, 7] / n - cy * cy
        cov[1, 2] = cov[2, 1] = moments[i, 8] / n - cy * cz
        cov[2, 2] = moments[i, 9] / n - cz * cz
        values, vectors = np.linalg.eigh(cov)  # ascending
        nx, ny, nz = vectors[0, 0], vectors[1, 0], vectors[2, 0]
        d = -(nx * cx + ny * cy + nz * cz)
        if d < 0:
            nx, ny, nz, d = -nx, -ny, -nz, -d
        ax, ay, az = vectors[0, 2], vectors[1, 2], vectors[2, 2]
        normals[i, 0], normals[i, 1], normals[i, 2] = nx, ny, nz
        offsets[i] = d
        centers[i, 0], centers[i, 1], centers[i, 2] = cx, cy, cz
        rms[i] = math.sqrt(max(values[0], 0.0))
        axes[i, 0, 0], axes[i, 0, 1], axes[i, 0, 2] = ax, ay, az
        axes[i, 1, 0], axes[i, 1, 1], axes[i, 1, 2] = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    return normals, offsets, centers, rms, axes


@nb.njit(**_JIT)
def plane_masks(labels, kept, k_count):
    """labels (H, W) int32, kept (S,) int32 index among the kept planes or -1 -> masks (K, H, W) bool."""
    h, w = labels.shape
    masks = np.zeros((k_count, h, w), np.bool_)
    for y in range(h):
        for x in range(w):
            s = labels[y, x]
            if s >= 0 and kept[s] >= 0:
                masks[kept[s], y, x] = True
    return masks


@nb.njit(inline="always", **_JIT)  # inlined: a call passing arrays costs reference counts
def _near_plane(mom, normals, i, j, rms_at_1m_m, rms_floor_m, distance_factor):
    """Whether the centroid of set j lies within distance_factor · (k z² + ε) of the plane of set i."""
    ci = mom[i, 1] / mom[i, 0], mom[i, 2] / mom[i, 0], mom[i, 3] / mom[i, 0]
    cj = mom[j, 1] / mom[j, 0], mom[j, 2] / mom[j, 0], mom[j, 3] / mom[j, 0]
    e = abs(normals[i, 0] * (cj[0] - ci[0]) + normals[i, 1] * (cj[1] - ci[1]) + normals[i, 2] * (cj[2] - ci[2]))
    return e <= distance_factor * (rms_at_1m_m * cj[2] * cj[2] + rms_floor_m)


@nb.njit(**_JIT)
def merge_coplanar(segment, segment_moments, rms_at_1m_m, rms_floor_m, cos_angle_limit, distance_factor):
    """Joins segments that are pieces of one plane, e.g. a wall cut in two by a pipe or a lamp.

    segment (bh*bw,) int32, segment_moments (S, 11) -> segment (bh*bw,) renumbered, moments (S', 11).
    Greedily, the pair of segments whose union fits best is joined while that fit passes the union's
    threshold, their normals are within the angle limit, and each one's centroid lies within the
    refinement's inlier distance, distance_factor · (k z² + ε), of the other's plane (so that two parallel
    tops at different heights, which a tilted plane could fit, stay apart); AHC only joins neighbours.
    """
    s_count = segment_moments.shape[0]
    mom = segment_moments.copy()
    alive = np.ones(s_count, np.bool_)
    target = np.arange(s_count)
    normals = np.zeros((s_count, 3))
    for i in range(s_count):
        _, normals[i, 0], normals[i, 1], normals[i, 2], _ = _fit(mom, i, i, False)
    # a merged segment's centroid moves; this checks pieces against each other's current planes
    while True:
        best_i, best_j, best_mse = -1, -1, np.inf
        for i in range(s_count):
            if not alive[i]:
                continue
            for j in range(i + 1, s_count):
                if not alive[j]:
                    continue
                cos_ij = abs(normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1]
                             + normals[i, 2] * normals[j, 2])
                if cos_ij < cos_angle_limit:
                    continue
                if not (_near_plane(mom, normals, i, j, rms_at_1m_m, rms_floor_m, distance_factor)
                        and _near_plane(mom, normals, j, i, rms_at_1m_m, rms_floor_m, distance_factor)):
                    continue
                lam = _fit(mom, i, j, True)[0]
                if lam < best_mse and lam <= _threshold_mse(mom, i, j, True, rms_at_1m_m, rms_floor_m):
                    best_i, best_j, best_mse = i, j, lam
        if best_i < 0:
            break
        for c in range(MOMENT_COLUMNS):
            mom[best_i, c] += mom[best_j, c]
        alive[best_j] = False
        target[best_j] = best_i
        _, normals[best_i, 0], normals[best_i, 1], normals[best_i, 2], _ = _fit(mom, best_i, best_i, False)
    for i in range(s_count):  # follow chains of joins
        t = i
        while target[t] != t:
            t = target[t]
        target[i] = t
    new_index = np.full(s_count, -1, np.int32)
    count = 0
    for i in range(s_count):
        if alive[i]:
            new_index[i] = count
            count += 1
    merged = np.zeros((count, MOMENT_COLUMNS))
    for i in range(s_count):
        if alive[i]:
            merged[new_index[i]] = mom[i]
    out = segment.copy()
    for b in range(segment.shape[0]):
        if segment[b] >= 0:
            out[b] = new_index[target[segment[b]]]
    return out, merged


@nb.njit(**_JIT)
def layout_labels(heatmaps, threshold):
    """(C=3, H, W) heat maps -> (H, W) uint8 labels 1 + argmax (ties to the lower class), 0 where the
    best map is below `threshold`; the same as `recordings.frame.labels_from_heatmaps`, in one
    branch-free pass over rows (~0.2 ms at 512x424 instead of ~1.5 ms with a loop over classes)."""
    _, h, w = heatmaps.shape
    labels = np.zeros((h, w), np.uint8)
    for y in range(h):
        wall, floor, ceiling, out = heatmaps[0, y], heatmaps[1, y], heatmaps[2, y], labels[y]
        for x in range(w):
            a, b, c = wall[x], floor[x], ceiling[x]
            best_bc = max(b, c)
            label = np.uint8(1) if a >= best_bc else (np.uint8(2) if b >= c else np.uint8(3))
            out[x] = label if max(a, best_bc) >= threshold else np.uint8(0)
    return labels
