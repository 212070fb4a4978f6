"""Depth-to-color registration: where each depth pixel falls in the color image, and the
depth pixels that fall inside a color-image box.

The Kinect v2's depth and color cameras differ in position (~5 cm apart) and field of view, so a
color box is not a depth box: a depth pixel with depth z at (u, v) is the point
X_depth = z * ray(u, v); the color camera sees it at X_color = R X_depth + t
(`Frame.color_from_depth`), projected with the color intrinsics. Everything that depends only on
the two cameras is precomputed once per (depth intrinsics, color intrinsics, transform) and
cached; per frame only a few multiply-adds per depth pixel remain, and `box_points` touches only
the depth window that can project into the box.

Distortion is ignored: the topics Mirage reads (`image_depth_rect`, `image_color_rect`) are
rectified, i.e. already undistorted to the pinhole K.

Numpy, and one small numba kernel for a box's depth window (a few points: plain float arithmetic,
which Python would run ~3x slower); `load_iai_kinect2_calib` reads iai_kinect2's calibration folder (OpenCV YAML).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
from numba import njit

from recordings.frame import Intrinsics, Transform
from recordings.geometry import pixel_rays

DEPTH_RANGE_M: tuple[float, float] = (0.3, 15.0)
"""Depths outside this range are treated as no return (Kinect v2 reads 0.5-8 m)."""


@dataclass(frozen=True, slots=True)
class Registration:
    """Per-camera-pair constants for projecting depth pixels into the color image.

    For a depth pixel with depth z: u_color = (z * a_u + b_u) / (z * a_w + b_w), likewise v,
    where a_* are per-pixel (R @ ray folded with the color K) and b_* are scalars (from t).
    """

    depth_intrinsics: Intrinsics
    color_intrinsics: Intrinsics
    color_from_depth: Transform
    rays: npt.NDArray[np.float32]  # (H, W, 3) depth rays, z = 1
    a_u: npt.NDArray[np.float32]  # (H, W)
    a_v: npt.NDArray[np.float32]  # (H, W)
    a_w: npt.NDArray[np.float32]  # (H, W)
    b_u: float
    b_v: float
    b_w: float
    box_constants: npt.NDArray[np.float64]
    """(22,) color fx fy cx cy, depth fx fy cx cy width height, then the depth-from-color rotation
    (row-major) and translation: what `_box_window` needs to map a color box into the depth image."""
    pixel_constants: npt.NDArray[np.float32]
    """(H, W, 8) per depth pixel a_u, a_v, a_w, ray x, ray y and three zeros, interleaved: a kernel
    that samples a box's window (every n-th pixel) then reads one cache line per pixel, not five."""

    def color_pixels(
        self, depth_mm: npt.NDArray[np.uint16]
    ) -> npt.NDArray[np.float32]:
        """(H, W) depth, mm -> (H, W, 2) color-image (u, v) of every depth pixel; nan where
        the depth is outside DEPTH_RANGE_M or the point is behind the color camera."""
        z_m = depth_mm.astype(np.float32) * np.float32(1e-3)  # HxW
        return self._project(z_m, self.a_u, self.a_v, self.a_w)

    def _project(
        self,
        z_m: npt.NDArray[np.float32],
        a_u: npt.NDArray[np.float32],
        a_v: npt.NDArray[np.float32],
        a_w: npt.NDArray[np.float32],
    ) -> npt.NDArray[np.float32]:
        w = z_m * a_w + np.float32(self.b_w)  # ... depth of the point in the color frame
        valid = (z_m >= DEPTH_RANGE_M[0]) & (z_m <= DEPTH_RANGE_M[1]) & (w > 1e-6)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_w = np.where(valid, np.float32(1.0) / w, np.float32(np.nan))
        uv = np.empty((*z_m.shape, 2), np.float32)
        uv[..., 0] = (z_m * a_u + np.float32(self.b_u)) * inv_w
        uv[..., 1] = (z_m * a_v + np.float32(self.b_v)) * inv_w
        return uv

    def depth_window(
        self, box: npt.NDArray[np.floating]
    ) -> tuple[int, int, int, int] | None:
        """Color box (x0, y0, x1, y1) -> depth-image window (r0, r1, c0, c1), half-open, that
        holds every depth pixel whose color projection can fall in the box for a depth in
        DEPTH_RANGE_M; None if the box is degenerate (nan, empty) or sees no depth pixel.

        Each box corner's preimage over depth is a segment of its epipolar line, so the
        bounding rectangle of the segments' end points bounds the whole preimage."""
        window = _box_window(self.box_constants, *_box_floats(box), DEPTH_RANGE_M[0], DEPTH_RANGE_M[1], 1, 2)
        if window[0] == -2:
            return self._whole_image()
        return None if window[0] < 0 else window

    def depth_box(
        self, box: npt.NDArray[np.floating], z_m: float
    ) -> tuple[int, int, int, int] | None:
        """Color box -> the depth-image window (r0, r1, c0, c1) it covers if the scene were at
        depth z_m (for boxes whose own depth is missing); None if degenerate or outside."""
        window = _box_window(self.box_constants, *_box_floats(box), float(z_m), float(z_m), 0, 1)
        return None if window[0] < 0 else window

    def color_corner_rays(
        self, box: npt.NDArray[np.floating]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Color box -> (the color camera's center (3,), the directions (4, 3) of the rays through
        the box's corners x0y0, x1y0, x0y1, x1y1), in the depth camera's frame."""
        k = self.box_constants
        x0, y0, x1, y1 = _box_floats(box)
        corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]], np.float64)
        rays = np.column_stack([(corners[:, 0] - k[2]) / k[0], (corners[:, 1] - k[3]) / k[1], np.ones(4)])
        return k[19:22].copy(), np.ascontiguousarray(rays @ k[10:19].reshape(3, 3).T)

    def _whole_image(self) -> tuple[int, int, int, int]:
        return 0, self.depth_intrinsics.height, 0, self.depth_intrinsics.width

    def box_points(
        self,
        depth_mm: npt.NDArray[np.uint16],
        box: npt.NDArray[np.floating],
        max_pixels: int = 0,
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.intp]]:
        """Depth pixels whose color projection falls inside the color box.

        Returns (points_m (N, 3) in the depth camera's frame, flat_index (N,) into the
        (H, W) depth image). With max_pixels > 0 the depth window is sampled every n-th row
        and column, n the smallest stride that leaves at most max_pixels window pixels."""
        window = self.depth_window(box)
        if window is None:
            return np.zeros((0, 3), np.float32), np.zeros(0, np.intp)
        r0, r1, c0, c1 = window
        stride = window_stride(r1 - r0, c1 - c0, max_pixels)
        rows, cols = slice(r0, r1, stride), slice(c0, c1, stride)
        z_m = depth_mm[rows, cols].astype(np.float32) * np.float32(1e-3)  # hxw
        uv = self._project(z_m, self.a_u[rows, cols], self.a_v[rows, cols], self.a_w[rows, cols])
        x0, y0, x1, y1 = (float(v) for v in box)
        inside = (
            (uv[..., 0] >= x0) & (uv[..., 0] <= x1) & (uv[..., 1] >= y0) & (uv[..., 1] <= y1)
        )  # hxw, False where uv is nan
        local_r, local_c = np.nonzero(inside)  # N
        z = z_m[local_r, local_c]  # N
        rr = r0 + local_r * stride
        cc = c0 + local_c * stride
        points_m = self.rays[rr, cc] * z[:, None]  # Nx3
        flat_index = rr * self.depth_intrinsics.width + cc
        return points_m, flat_index


def _box_constants(color: Intrinsics, depth: Intrinsics, depth_from_color_rotation: npt.NDArray[np.float64],
                   depth_from_color_translation_m: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    constants = np.array([color.fx, color.fy, color.cx, color.cy, depth.fx, depth.fy, depth.cx, depth.cy,
                          depth.width, depth.height, *depth_from_color_rotation.ravel(),
                          *depth_from_color_translation_m], np.float64)
    constants.setflags(write=False)
    return constants


def _box_floats(box: npt.NDArray[np.floating]) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = np.asarray(box, np.float64).tolist()
    return x0, y0, x1, y1


@njit(cache=True, nogil=True)
def _box_window(k, x0, y0, x1, y1, z_near_m, z_far_m, pad_low, pad_high):
    """The depth-image window (r0, r1, c0, c1), half-open, of the color box's four corners seen at
    depths z_near_m and z_far_m along their rays (the bounding rectangle of the end points of the
    corners' epipolar segments bounds every depth pixel that can project into the box), widened by
    pad_low / pad_high pixels. (-1, ...) for a degenerate box (nan, empty) or an empty window,
    (-2, ...) when a corner lands behind the depth camera (the caller takes the whole image)."""
    if not (math.isfinite(x0 + y0 + x1 + y1) and x1 > x0 and y1 > y0):
        return -1, 0, 0, 0
    cfx, cfy, ccx, ccy, dfx, dfy, dcx, dcy, width, height = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9]
    u_min, u_max, v_min, v_max = math.inf, -math.inf, math.inf, -math.inf
    for z_m in (z_near_m, z_far_m):
        for corner in range(4):
            x = x0 if corner % 2 == 0 else x1
            y = y0 if corner < 2 else y1
            px, py = (x - ccx) / cfx * z_m, (y - ccy) / cfy * z_m
            dz = k[16] * px + k[17] * py + k[18] * z_m + k[21]
            if dz <= 1e-6:
                return -2, 0, 0, 0
            u = dfx * (k[10] * px + k[11] * py + k[12] * z_m + k[19]) / dz + dcx
            v = dfy * (k[13] * px + k[14] * py + k[15] * z_m + k[20]) / dz + dcy
            u_min, u_max = min(u_min, u), max(u_max, u)
            v_min, v_max = min(v_min, v), max(v_max, v)
    c0 = max(math.floor(u_min) - pad_low, 0)
    c1 = min(math.ceil(u_max) + pad_high, int(width))
    r0 = max(math.floor(v_min) - pad_low, 0)
    r1 = min(math.ceil(v_max) + pad_high, int(height))
    if r1 <= r0 or c1 <= c0:
        return -1, 0, 0, 0
    return r0, r1, c0, c1


def window_stride(rows: int, cols: int, max_pixels: int) -> int:
    """The smallest row/column stride that samples a rows x cols window with at most
    max_pixels pixels (1 when max_pixels <= 0)."""
    stride = 1
    if max_pixels > 0:
        while -(-rows // stride) * -(-cols // stride) > max_pixels:
            stride += 1
    return stride


_CACHE: dict[tuple[object, ...], Registration] = {}


def registration_for(
    depth_intrinsics: Intrinsics, color_intrinsics: Intrinsics, color_from_depth: Transform
) -> Registration:
    """The (cached) Registration for this camera pair; X_color = R X_depth + t."""
    key = (
        depth_intrinsics,
        color_intrinsics,
        np.asarray(color_from_depth.rotation, np.float64).tobytes(),
        np.asarray(color_from_depth.translation_m, np.float64).tobytes(),
    )
    cached = _CACHE.get(key)
    if cached is not None:
        return cached
    rotation = np.asarray(color_from_depth.rotation, np.float64)  # 3x3
    translation = np.asarray(color_from_depth.translation_m, np.float64)  # 3
    if rotation.shape != (3, 3) or translation.shape != (3,):
        raise ValueError(
            f"color_from_depth must be a 3x3 rotation and a 3-vector, got {rotation.shape} "
            f"and {translation.shape}"
        )
    rays = pixel_rays(depth_intrinsics)  # HxWx3
    rotated = rays.astype(np.float64) @ rotation.T  # HxWx3: R @ ray
    ci = color_intrinsics
    a_u = (ci.fx * rotated[..., 0] + ci.cx * rotated[..., 2]).astype(np.float32)  # HxW
    a_v = (ci.fy * rotated[..., 1] + ci.cy * rotated[..., 2]).astype(np.float32)  # HxW
    a_w = rotated[..., 2].astype(np.float32)  # HxW
    pixel_constants = np.zeros((*a_u.shape, 8), np.float32)
    for channel, array in enumerate((a_u, a_v, a_w, rays[..., 0], rays[..., 1])):
        pixel_constants[..., channel] = array
    for array in (a_u, a_v, a_w, pixel_constants):
        array.setflags(write=False)
    registration = Registration(
        depth_intrinsics=depth_intrinsics,
        color_intrinsics=color_intrinsics,
        color_from_depth=Transform(rotation.copy(), translation.copy()),
        rays=rays,
        a_u=a_u,
        a_v=a_v,
        a_w=a_w,
        b_u=float(ci.fx * translation[0] + ci.cx * translation[2]),
        b_v=float(ci.fy * translation[1] + ci.cy * translation[2]),
        b_w=float(translation[2]),
        box_constants=_box_constants(color_intrinsics, depth_intrinsics, rotation.T, -rotation.T @ translation),
        pixel_constants=pixel_constants,
    )
    if len(_CACHE) >= 16:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = registration
    return registration


def _read_matrix(path: Path, name: str) -> npt.NDArray[np.float64]:
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not storage.isOpened():
            raise FileNotFoundError(f"cannot open calibration file {path}")
        matrix = storage.getNode(name).mat()
    finally:
        storage.release()
    if matrix is None:
        raise ValueError(f"{path}: no matrix named {name!r}")
    return np.asarray(matrix, np.float64)


def load_iai_kinect2_calib(
    folder: str | Path,
    depth_size: tuple[int, int] = (512, 424),
    color_size: tuple[int, int] = (1920, 1080),
) -> tuple[Intrinsics, Intrinsics, Transform]:
    """iai_kinect2 calibration folder (calib_ir.yaml, calib_color.yaml, calib_pose.yaml) ->
    (depth intrinsics, color intrinsics, color_from_depth).

    calib_pose's R, t come from cv::stereoCalibrate(color points, ir points), so they map the
    color frame into the IR frame: X_ir = R X_color + t. Mirage wants X_color = R' X_ir + t',
    the inverse: R' = R^T, t' = -R^T t."""
    folder = Path(folder)

    def intrinsics(name: str, size: tuple[int, int]) -> Intrinsics:
        k = _read_matrix(folder / f"calib_{name}.yaml", "cameraMatrix")
        distortion = _read_matrix(folder / f"calib_{name}.yaml", "distortionCoefficients")
        return Intrinsics(
            size[0], size[1], k[0, 0], k[1, 1], k[0, 2], k[1, 2],
            tuple(float(v) for v in distortion.ravel()),
        )

    rotation = _read_matrix(folder / "calib_pose.yaml", "rotation")  # ir_from_color
    translation = _read_matrix(folder / "calib_pose.yaml", "translation").ravel()
    ir_from_color = Transform(rotation, translation)
    return intrinsics("ir", depth_size), intrinsics("color", color_size), ir_from_color.inverse()
