"""Camera geometry shared by stages: rays, back-projection, projection. Pure numpy."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from recordings.frame import Intrinsics, Plane


@lru_cache(maxsize=16)
def pixel_rays(intrinsics: Intrinsics) -> npt.NDArray[np.float32]:
    """(H, W, 3) rays with z = 1 through each pixel center: X = ray * z."""
    u = (np.arange(intrinsics.width, dtype=np.float32) - intrinsics.cx) / intrinsics.fx  # W
    v = (np.arange(intrinsics.height, dtype=np.float32) - intrinsics.cy) / intrinsics.fy  # H
    rays = np.empty((intrinsics.height, intrinsics.width, 3), np.float32)
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    rays.setflags(write=False)
    return rays


def depth_to_points_m(
    depth_mm: npt.NDArray[np.uint16], intrinsics: Intrinsics
) -> npt.NDArray[np.float32]:
    """(H, W) depth in mm -> (H, W, 3) points in metres, depth camera frame; 0 depth -> 0 point."""
    z_m = depth_mm.astype(np.float32) * np.float32(1e-3)  # HxW
    return pixel_rays(intrinsics) * z_m[..., None]  # HxWx3


def project(
    points_m: npt.NDArray[np.floating], intrinsics: Intrinsics
) -> npt.NDArray[np.float64]:
    """(..., 3) points in a camera's frame -> (..., 2) pixel coordinates (u, v); no distortion."""
    z = points_m[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * points_m[..., 0] / z + intrinsics.cx
        v = intrinsics.fy * points_m[..., 1] / z + intrinsics.cy
    return np.stack([u, v], axis=-1)


def up_direction(planes: Sequence[Plane]) -> npt.NDArray[np.float64]:
    """The room's up direction in the camera frame: the largest floor's normal (it points toward
    the camera, i.e. up), else minus the largest ceiling's, else the camera's -y."""
    for label, sign in (("floor", 1.0), ("ceiling", -1.0)):
        found = [p for p in planes if p.label == label]
        if found:
            largest = max(found, key=lambda p: p.pixels)
            normal = np.asarray(largest.normal, np.float64)
            return sign * normal / np.linalg.norm(normal)
    return np.array([0.0, -1.0, 0.0])
