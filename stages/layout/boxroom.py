"""A small ray-cast room generator: depth, layout labels and a planar-clutter mask. Pure numpy.

For tests of the layout stage, and the fallback training set when the synthetic living-lab's
shards (`recordings.synth.training.write_training_shards`) are not there. Rooms are boxes with an
optional notch (an L-shaped room: the notch's faces are walls), furniture as oriented boxes against
walls and free-standing (wardrobes, bookshelves, doors and pictures are the "planar clutter": flat
faces parallel and near to a wall, labelled other), people as boxes, and mirrors on walls that fold
the ray (labelled as the wall they hang on; their depth is the folded path). The camera is a fixed
home-monitoring camera, 1.4-2.2 m high, near a wall, tilted down.

Shard format, the same as the synthetic living-lab's: npz with depth_mm (N, H, W) uint16,
labels (N, H, W) uint8 0 other / 1 wall / 2 floor / 3 ceiling, clutter (N, H, W) bool.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import numpy.typing as npt

from recordings.frame import LABEL_OTHER, LABEL_WALL, Intrinsics
from recordings.geometry import pixel_rays

@dataclass(frozen=True, slots=True)
class Box:
    """An oriented box: centre (x, y, z) m in the room frame (z up), half sizes m, yaw rad."""

    center_m: tuple[float, float, float]
    half_m: tuple[float, float, float]
    yaw_rad: float
    label: int  # LABEL_* of its faces
    clutter: bool = False  # a planar-clutter object (bookshelf front, wardrobe, door, picture)
    mirror: bool = False  # its largest face reflects (a mirror panel)


@dataclass(frozen=True, slots=True)
class Room:
    size_m: tuple[float, float, float]  # x, y extent and ceiling height; the room is [0, size]
    boxes: tuple[Box, ...]
    camera_from_room: npt.NDArray[np.float64]  # (3, 3) rotation, room -> camera axes
    camera_position_m: npt.NDArray[np.float64]  # (3,)


@numba.njit(cache=True)
def _trace(ox, oy, oz, dx, dy, dz, size, centers, halves, yaws, enabled):
    """One ray from inside the room -> (t, box index or -1 for the room shell, shell label,
    face axis in the box frame, normal x, y, z in the room frame)."""
    t_best = np.inf
    shell_label = 0
    best_box = -1
    best_axis = -1
    nx, ny, nz = 0.0, 0.0, 0.0
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    for axis in range(3):
        if d[axis] > 0:
            t = (size[axis] - o[axis]) / d[axis]
        elif d[axis] < 0:
            t = -o[axis] / d[axis]
        else:
            continue
        if 0 < t < t_best:
            t_best = t
            if axis < 2:
                shell_label = 1
            elif d[axis] < 0:
                shell_label = 2
            else:
                shell_label = 3
            nx = 1.0 if axis == 0 else 0.0
            ny = 1.0 if axis == 1 else 0.0
            nz = 1.0 if axis == 2 else 0.0
    for k in range(centers.shape[0]):
        if not enabled[k]:
            continue
        c, s = np.cos(yaws[k]), np.sin(yaws[k])
        px, py, pz = ox - centers[k, 0], oy - centers[k, 1], oz - centers[k, 2]
        lo = (c * px + s * py, -s * px + c * py, pz)
        ld = (c * dx + s * dy, -s * dx + c * dy, dz)
        t_near, t_far, near_axis = -np.inf, np.inf, -1
        for axis in range(3):
            h = halves[k, axis]
            if ld[axis] == 0:
                if lo[axis] < -h or lo[axis] > h:
                    t_near = np.inf
                continue
            t1 = (-h - lo[axis]) / ld[axis]
            t2 = (h - lo[axis]) / ld[axis]
            if t1 > t2:
                t1, t2 = t2, t1
            if t1 > t_near:
                t_near, near_axis = t1, axis
            if t2 < t_far:
                t_far = t2
        if t_near <= t_far and 1e-4 < t_near < t_best:
            t_best, best_box, best_axis = t_near, k, near_axis
            if near_axis == 0:
                nx, ny, nz = c, s, 0.0
            elif near_axis == 1:
                nx, ny, nz = -s, c, 0.0
            else:
                nx, ny, nz = 0.0, 0.0, 1.0
    return t_best, best_box, shell_label, best_axis, nx, ny, nz


@numba.njit(cache=True)
def _cast_all(origin, dirs, size, centers, halves, yaws, labels, clutter, mirror, mirror_axis):
    n = dirs.shape[0]
    t_out = np.empty(n, np.float32)
    label_out = np.empty(n, np.uint8)
    clutter_out = np.zeros(n, np.bool_)
    cos_out = np.empty(n, np.float32)
    all_boxes = np.ones(centers.shape[0], np.bool_)
    no_mirrors = ~mirror
    for i in range(n):
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        norm = np.sqrt(dx * dx + dy * dy + dz * dz)
        t, k, shell, axis, nx, ny, nz = _trace(
            origin[0], origin[1], origin[2], dx, dy, dz, size, centers, halves, yaws, all_boxes
        )
        if k >= 0 and mirror[k] and axis == mirror_axis[k]:
            # Fold the ray at the mirror: the time of flight is the whole path.
            hx, hy, hz = origin[0] + dx * t, origin[1] + dy * t, origin[2] + dz * t
            dot = dx * nx + dy * ny + dz * nz
            rx, ry, rz = dx - 2 * dot * nx, dy - 2 * dot * ny, dz - 2 * dot * nz
            t2, k2, shell2, axis2, mx, my, mz = _trace(
                hx + rx * 1e-4, hy + ry * 1e-4, hz + rz * 1e-4, rx, ry, rz,
                size, centers, halves, yaws, no_mirrors,
            )
            t_out[i] = t + t2
            label_out[i] = 1  # a mirror is labelled as the wall it hangs on
            cos_out[i] = abs(rx * mx + ry * my + rz * mz) / norm
        else:
            t_out[i] = t
            if k >= 0:
                label_out[i] = labels[k]
                clutter_out[i] = clutter[k]
            else:
                label_out[i] = shell
            cos_out[i] = abs(dx * nx + dy * ny + dz * nz) / norm
    return t_out, label_out, clutter_out, cos_out


def cast(
    origin_m: npt.NDArray[np.floating], dirs: npt.NDArray[np.floating], room: Room
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8], npt.NDArray[np.bool_], npt.NDArray[np.float32]]:
    """Rays (N, 3) from one origin in the room frame -> t (path length in units of |dir|, mirrors
    folded once), label of the first surface, its clutter flag, |cos| of the incidence angle."""
    boxes = room.boxes
    k = len(boxes)
    centers = np.array([b.center_m for b in boxes], np.float64).reshape(k, 3)
    halves = np.array([b.half_m for b in boxes], np.float64).reshape(k, 3)
    return _cast_all(
        np.asarray(origin_m, np.float64),
        np.ascontiguousarray(dirs, np.float64),
        np.asarray(room.size_m, np.float64),
        centers,
        halves,
        np.array([b.yaw_rad for b in boxes], np.float64),
        np.array([b.label for b in boxes], np.uint8),
        np.array([b.clutter for b in boxes], np.bool_),
        np.array([b.mirror for b in boxes], np.bool_),
        np.array([int(np.argmin(b.half_m)) for b in boxes], np.int64),
    )


def random_room(rng: np.random.Generator) -> Room:
    """A random room, furnished, with a fixed camera near a wall looking in and down."""
    size = (float(rng.uniform(2.8, 6.0)), float(rng.uniform(2.8, 6.0)), float(rng.uniform(2.3, 2.8)))
    sx, sy, sz = size
    boxes: list[Box] = []
    # L-shaped rooms: a floor-to-ceiling notch in the far corner, whose faces are walls.
    if rng.random() < 0.35:
        nx, ny = rng.uniform(0.25, 0.45) * sx, rng.uniform(0.25, 0.45) * sy
        boxes.append(Box((sx - nx / 2, sy - ny / 2, sz / 2), (nx / 2, ny / 2, sz / 2 + 0.01), 0.0, LABEL_WALL))

    def against_wall(width: float, depth: float, height: float, gap: float, z0: float = 0.0) -> tuple[tuple[float, float, float], float]:
        wall = int(rng.integers(0, 4))
        along = rng.uniform(0.1, 0.9)
        if wall == 0:  # y = 0 wall
            return (float(along * sx), gap + depth / 2, z0 + height / 2), 0.0
        if wall == 1:  # y = sy
            return (float(along * sx), sy - gap - depth / 2, z0 + height / 2), 0.0
        if wall == 2:  # x = 0
            return (gap + depth / 2, float(along * sy), z0 + height / 2), np.pi / 2
        return (sx - gap - depth / 2, float(along * sy), z0 + height / 2), np.pi / 2

    kinds = ["sofa", "bed", "table", "chair", "wardrobe", "bookshelf", "tv", "door", "picture", "person", "mirror"]
    for _ in range(int(rng.integers(1, 10))):
        kind = kinds[int(rng.integers(0, len(kinds)))]
        if kind in ("sofa", "bed", "wardrobe", "bookshelf", "tv", "door", "picture", "mirror"):
            w, d, h, z0, gap = {
                "sofa": (rng.uniform(1.4, 2.2), rng.uniform(0.8, 1.0), rng.uniform(0.7, 0.9), 0.0, 0.02),
                "bed": (rng.uniform(1.4, 2.0), rng.uniform(1.9, 2.1), rng.uniform(0.45, 0.6), 0.0, 0.0),
                "wardrobe": (rng.uniform(0.8, 2.0), rng.uniform(0.5, 0.65), rng.uniform(1.8, 2.2), 0.0, 0.01),
                "bookshelf": (rng.uniform(0.6, 1.2), rng.uniform(0.25, 0.4), rng.uniform(1.2, 2.1), 0.0, 0.01),
                "tv": (rng.uniform(0.8, 1.4), rng.uniform(0.05, 0.1), rng.uniform(0.5, 0.8), rng.uniform(0.6, 1.2), 0.03),
                "door": (rng.uniform(0.8, 0.95), 0.04, 2.05, 0.0, rng.uniform(0.005, 0.03)),
                "picture": (rng.uniform(0.3, 1.0), 0.03, rng.uniform(0.3, 0.8), rng.uniform(1.1, 1.6), 0.0),
                "mirror": (rng.uniform(0.4, 1.0), 0.02, rng.uniform(0.6, 1.8), rng.uniform(0.2, 0.9), 0.0),
            }[kind]
            center, yaw = against_wall(float(w), float(d), float(h), float(gap), float(z0))
            if kind == "door" and rng.random() < 0.5:  # an open door swung into the room
                yaw += float(rng.uniform(0.3, 1.4))
            boxes.append(
                Box(
                    center,
                    (float(w) / 2, float(d) / 2, float(h) / 2),
                    float(yaw),
                    LABEL_OTHER,
                    clutter=kind in ("wardrobe", "bookshelf", "tv", "door", "picture"),
                    mirror=kind == "mirror",
                )
            )
        else:
            w, d, h = {
                "table": (rng.uniform(0.8, 1.6), rng.uniform(0.6, 1.0), rng.uniform(0.7, 0.78)),
                "chair": (0.45, 0.45, rng.uniform(0.8, 1.0)),
                "person": (rng.uniform(0.35, 0.5), rng.uniform(0.2, 0.3), rng.uniform(1.5, 1.9)),
            }[kind]
            center = (float(rng.uniform(0.5, sx - 0.5)), float(rng.uniform(0.5, sy - 0.5)), float(h) / 2)
            boxes.append(Box(center, (float(w) / 2, float(d) / 2, float(h) / 2), float(rng.uniform(0, np.pi)), LABEL_OTHER))

    # Camera: near a corner or a wall, 1.4-2.2 m high, looking into the room and down.
    margin = 0.25
    corner = rng.random() < 0.6
    if corner:
        position = np.array([margin, margin, rng.uniform(1.4, 2.2)])
    else:
        position = np.array([rng.uniform(0.3, 0.7) * sx, margin, rng.uniform(1.4, 2.2)])
    target = np.array([sx * rng.uniform(0.35, 0.8), sy * rng.uniform(0.5, 0.9)])
    yaw = np.arctan2(target[1] - position[1], target[0] - position[0]) + rng.normal(0, 0.1)
    pitch = rng.uniform(np.deg2rad(8), np.deg2rad(35))  # down
    roll = rng.normal(0, np.deg2rad(1.5))
    # Room axes (x, y, z up) -> camera axes (x right, y down, z forward).
    forward = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    down = np.cross(forward, right)
    camera_from_room = np.stack([right, down, forward])
    c, s = np.cos(roll), np.sin(roll)
    camera_from_room = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ camera_from_room
    # Keep boxes off the camera.
    boxes = [
        b for b in boxes if np.linalg.norm(np.asarray(b.center_m[:2]) - position[:2]) > max(b.half_m[:2]) + 0.4
    ]
    return Room(size, tuple(boxes), camera_from_room, position)


def render(
    room: Room, intrinsics: Intrinsics, rng: np.random.Generator | None = None
) -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint8], npt.NDArray[np.bool_]]:
    """Room -> depth_mm (H, W) uint16 (Kinect-like noise and drop-outs when rng is given), labels
    (H, W) uint8, clutter (H, W) bool."""
    rays_cam = pixel_rays(intrinsics).reshape(-1, 3)  # N x 3, z = 1
    dirs = rays_cam @ room.camera_from_room  # camera -> room: R^T
    t, label, clutter, cos_incidence = cast(room.camera_position_m, dirs, room)
    z_m = t  # rays have z = 1 in the camera, so t is the depth (mirror paths folded)
    if rng is not None:
        # Kinect v2-like: sigma 1.5 mm at 1 m, growing with z^2; grazing and random drop-outs.
        z_m = z_m + rng.standard_normal(z_m.shape, dtype=np.float32) * np.float32(0.0015) * z_m * z_m
        drop = (z_m > 4.5) | (z_m < 0.5)
        chance = rng.random(z_m.shape, dtype=np.float32)
        drop |= ((cos_incidence < 0.15) & (chance < 0.7)) | (chance < 0.01)
    else:
        drop = (z_m > 4.5) | (z_m < 0.5)
    depth_mm = np.where(drop | ~np.isfinite(z_m), 0, np.round(z_m * 1000)).astype(np.uint16)
    shape = (intrinsics.height, intrinsics.width)
    return depth_mm.reshape(shape), label.reshape(shape), clutter.reshape(shape)


def write_box_room_shards(
    out_dir: Path, n_scenes: int, seed: int, shard_size: int = 256, intrinsics: Intrinsics | None = None
) -> list[Path]:
    """Render n_scenes random rooms into npz shards (the living-lab's shard format)."""
    intrinsics = intrinsics or Intrinsics.kinect2_depth()
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for first in range(0, n_scenes, shard_size):
        count = min(shard_size, n_scenes - first)
        depth = np.zeros((count, intrinsics.height, intrinsics.width), np.uint16)
        labels = np.zeros(depth.shape, np.uint8)
        clutter = np.zeros(depth.shape, bool)
        for i in range(count):
            depth[i], labels[i], clutter[i] = render(random_room(rng), intrinsics, rng)
        path = out_dir / f"boxrooms_{seed}_{first // shard_size:04d}.npz"
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, depth_mm=depth, labels=labels, clutter=clutter)
        tmp.rename(path)
        paths.append(path)
    return paths
