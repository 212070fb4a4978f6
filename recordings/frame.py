"""The Frame record and the small typed records it carries.

A Frame is one synchronized depth+color moment of one recording. Stages add to it with
`dataclasses.replace`; nothing here mutates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

LAYOUT_CLASSES: tuple[str, ...] = ("wall", "floor", "ceiling")
"""Order of the layout heat-map channels; label ids are 1 + index (0 is other)."""
CLUTTER_PLANE_LABEL = "clutter"
"""Label of the planes fitted to the layout's other pixels (upright furniture fronts, doors)."""

LABEL_OTHER, LABEL_WALL, LABEL_FLOOR, LABEL_CEILING = 0, 1, 2, 3

Verdict = Literal["real", "reflected", "unknown"]


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole camera intrinsics, pixels; distortion as ROS's plumb_bob D (may be empty)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = ()

    @staticmethod
    def kinect2_depth() -> Intrinsics:
        """Kinect v2 IR/depth camera, nominal (libfreenect2 defaults)."""
        return Intrinsics(512, 424, 365.456, 365.456, 254.878, 205.395)

    @staticmethod
    def kinect2_color() -> Intrinsics:
        """Kinect v2 color camera, nominal (libfreenect2 defaults)."""
        return Intrinsics(1920, 1080, 1081.372, 1081.372, 959.5, 539.5)

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera at `factor` times the resolution (0.5 = half size)."""
        return Intrinsics(
            round(self.width * factor),
            round(self.height * factor),
            self.fx * factor,
            self.fy * factor,
            (self.cx + 0.5) * factor - 0.5,
            (self.cy + 0.5) * factor - 0.5,
            self.distortion,
        )

    def matrix(self) -> npt.NDArray[np.float64]:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)


@dataclass(frozen=True, slots=True)
class Transform:
    """Rigid transform X_to = rotation @ X_from + translation_m."""

    rotation: npt.NDArray[np.float64]  # (3, 3)
    translation_m: npt.NDArray[np.float64]  # (3,)

    @staticmethod
    def identity() -> Transform:
        return Transform(np.eye(3), np.zeros(3))

    @staticmethod
    def kinect2_color_from_depth() -> Transform:
        """Nominal Kinect v2: the color camera sits ~5.2 cm to the depth camera's left
        as seen from behind, i.e. a point's x in the color frame is x_depth + 0.052."""
        return Transform(np.eye(3), np.array([0.052, 0.0, 0.0]))

    def apply(self, points: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
        """points (..., 3) -> (..., 3)."""
        return points @ self.rotation.T + self.translation_m

    def inverse(self) -> Transform:
        r_t = self.rotation.T
        return Transform(r_t, -r_t @ self.translation_m)


ColorEncoding = Literal["jpeg", "png", "bgr8", "rgb8"]


@dataclass(frozen=True, slots=True)
class ColorImage:
    """A color image kept as it arrived; pixels are decoded only on request."""

    encoding: ColorEncoding
    data: bytes
    width: int
    height: int

    def decode(self, reduce: Literal[1, 2, 4, 8] = 1) -> npt.NDArray[np.uint8]:
        """BGR pixels (H/reduce, W/reduce, 3), using OpenCV's reduced decode for JPEG/PNG."""
        if self.encoding in ("bgr8", "rgb8"):
            pixels = np.frombuffer(self.data, np.uint8).reshape(self.height, self.width, 3)
            if self.encoding == "rgb8":
                pixels = pixels[..., ::-1]
            if reduce > 1:
                pixels = pixels[::reduce, ::reduce]
            return np.ascontiguousarray(pixels)
        flags = {
            1: cv2.IMREAD_COLOR,
            2: cv2.IMREAD_REDUCED_COLOR_2,
            4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8,
        }[reduce]
        pixels = cv2.imdecode(np.frombuffer(self.data, np.uint8), flags)
        if pixels is None:
            raise ValueError(f"cannot decode {self.encoding} color image ({len(self.data)} bytes)")
        return pixels


@dataclass(frozen=True, slots=True)
class Detections:
    """Person detections in color-image pixels."""

    boxes: npt.NDArray[np.float32]  # (N, 4) x0 y0 x1 y1, color px
    scores: npt.NDArray[np.float32]  # (N,)
    class_ids: tuple[str, ...]  # (N,) as recorded ("person", "1", ...)

    @staticmethod
    def empty() -> Detections:
        return Detections(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), ())

    def __len__(self) -> int:
        return len(self.scores)


@dataclass(frozen=True, slots=True)
class Plane:
    """A plane in the depth camera's frame (x right, y down, z forward), metres.

    normal · X + offset_m = 0 on the plane; the normal points toward the camera, so the
    camera's side has normal · X + offset_m > 0 (offset_m > 0).
    """

    label: str  # "wall" | "floor" | "ceiling"
    normal: npt.NDArray[np.float64]  # (3,) unit
    offset_m: float
    center_m: npt.NDArray[np.float64]  # (3,) centroid of the inliers
    pixels: int  # inlier count
    rms_m: float  # RMS point-to-plane distance of the inliers
    mask: npt.NDArray[np.bool_]  # (H, W) inlier pixels at depth resolution
    extent_m: npt.NDArray[np.float64]  # (4, 3) corners of the inliers' in-plane bounding rectangle

    def signed_distance_m(self, points_m: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
        """(..., 3) -> (...); positive on the camera's side, negative behind the plane."""
        return points_m @ self.normal + self.offset_m

    def to_json(self) -> dict[str, object]:
        return {
            "label": self.label,
            "normal": [float(v) for v in self.normal],
            "offset_m": float(self.offset_m),
            "center_m": [float(v) for v in self.center_m],
            "pixels": int(self.pixels),
            "rms_m": float(self.rms_m),
            "extent_m": [[float(v) for v in corner] for corner in self.extent_m],
        }


@dataclass(frozen=True, slots=True)
class Verdicts:
    """The classify stage's decision per detection, aligned with Frame.detections."""

    verdict: tuple[Verdict, ...]  # (N,) by the configured rule (extent-aware by default)
    verdict_infinite: tuple[Verdict, ...]  # (N,) by the paper's rule: every wall plane infinite
    margin_m: npt.NDArray[np.float32]  # (N,) signed distance to the deciding plane; nan if none
    plane_index: npt.NDArray[np.int32]  # (N,) index into Frame.planes, -1 if none
    point_m: npt.NDArray[np.float32]  # (N, 3) reference point, depth camera frame; nan if unknown
    pair_index: npt.NDArray[np.int32]  # (N,) index of the real detection a reflection mirrors, -1
    track_id: npt.NDArray[np.int32]  # (N,) tracker id, -1 if untracked
    from_track: npt.NDArray[np.bool_]  # (N,) verdict carried along the track (this frame's was unknown)
    smoothed: npt.NDArray[np.bool_]  # (N,) the track's majority overrode this frame's known verdict


@dataclass(frozen=True, slots=True)
class Frame:
    """One synchronized depth+color moment of one recording, plus what stages add."""

    recording: str
    household: str
    index: int
    stamp_ns: int  # the color image's stamp; detections carry it
    depth_stamp_ns: int | None  # None when the frame has no depth
    depth_mm: npt.NDArray[np.uint16] | None  # (424, 512), 0 = no return
    color: ColorImage | None
    depth_intrinsics: Intrinsics
    color_intrinsics: Intrinsics
    color_from_depth: Transform
    detections: Detections | None = None
    layout: npt.NDArray[np.float32] | None = None  # (3, H, W) heat maps, LAYOUT_CLASSES order
    layout_reused: bool = False
    planes: tuple[Plane, ...] | None = None
    verdicts: Verdicts | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)  # stage name -> wall ms
    problems: tuple[str, ...] = ()  # per-frame problems (e.g. "no depth"), in words

    def layout_labels(self, threshold: float = 0.5) -> npt.NDArray[np.uint8] | None:
        """(H, W) labels 0 other, 1 wall, 2 floor, 3 ceiling from the heat maps."""
        if self.layout is None:
            return None
        return labels_from_heatmaps(self.layout, threshold)


def labels_from_heatmaps(
    heatmaps: npt.NDArray[np.float32], threshold: float = 0.5
) -> npt.NDArray[np.uint8]:
    """(3, H, W) heat maps -> (H, W) uint8 labels; a pixel whose best map is below
    `threshold` is other (0)."""
    wall, floor, ceiling = heatmaps  # HxW each
    # Pairwise comparisons instead of argmax + take_along_axis (~8x faster); ties go to the earlier
    # class, as argmax would.
    wall_wins = wall >= floor
    best = np.where(wall_wins, wall, floor)  # HxW
    labels = np.where(wall_wins, np.uint8(LABEL_WALL), np.uint8(LABEL_FLOOR))
    ceiling_wins = ceiling > best
    best = np.where(ceiling_wins, ceiling, best)
    labels = np.where(ceiling_wins, np.uint8(LABEL_CEILING), labels)
    labels[best < threshold] = LABEL_OTHER
    return labels
