"""The Rerun logger: streams each frame's images, layout, boxes, planes, points and series.

The only module that imports rerun. One `RerunLogger` per recording; `mode` is save (to
`DIR/<recording>.rrd`), spawn (a viewer), connect[=URL] (a running viewer) or off (not built at all).
Per-frame rows are gathered per entity and sent as columns every `batch_frames` frames (one
`send_columns` per entity instead of one `log` per entity and frame); what holds on every frame is
logged once, static.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from recordings.frame import LABEL_CEILING, LABEL_FLOOR, LABEL_WALL, Frame, Intrinsics
from recordings.geometry import pixel_rays

WORLD = "world"  # the depth camera's frame: x right, y down, z forward
DEPTH_CAMERA = "world/depth_camera"
DEPTH_IMAGE = "world/depth_camera/depth"
LAYOUT_IMAGE = "world/depth_camera/layout"
COLOR_CAMERA = "world/color_camera"
COLOR_IMAGE = "world/color_camera/image"
BOXES = "world/color_camera/image/detections"
POINTS = "world/points"
PLANES = "world/planes"
PERSONS = "world/persons"
PAIRS = "world/pairs"
SERIES_MARGIN = "series/margin_m"
SERIES_MS = "series/ms"

VERDICT_COLORS = {"real": (40, 200, 80), "reflected": (230, 40, 40), "unknown": (240, 200, 40)}
POINT_GRAY = (110, 110, 110)  # points on no plane
PAIR_COLOR = (230, 40, 230)
POINT_RADIUS_M = 0.01
PERSON_RADIUS_M = 0.05
LINE_RADIUS_M = 0.01
PLANE_COLORS = {"wall": (90, 140, 255), "floor": (140, 110, 70), "ceiling": (200, 200, 200)}
ANNOTATIONS = [
    (0, "other", (0, 0, 0, 0)),
    (LABEL_WALL, "wall", (90, 140, 255, 255)),
    (LABEL_FLOOR, "floor", (140, 110, 70, 255)),
    (LABEL_CEILING, "ceiling", (200, 200, 200, 255)),
]


def _rgba(rgb: tuple[int, int, int]) -> int:
    """0xRRGGBBAA, opaque: Rerun's colour component as is (its fast path; tuples are converted
    one by one in Python)."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


VERDICT_RGBA = {verdict: _rgba(rgb) for verdict, rgb in VERDICT_COLORS.items()}
PLANE_RGBA = {label: _rgba(rgb) for label, rgb in PLANE_COLORS.items()}
OTHER_PLANE_RGBA = _rgba((255, 0, 255))
POINT_RGBA = _rgba(POINT_GRAY)
PAIR_RGBA = _rgba(PAIR_COLOR)


@dataclass(frozen=True, slots=True)
class RerunConfig:
    """What goes to Rerun."""

    mode: str = "save"
    """save | spawn | connect[=URL] | off."""
    point_budget: int = 5_000
    """Most points in the logged (decimated) point cloud per frame. The viewer also back-projects the
    depth image itself; this cloud is the one coloured by plane."""
    heavy_every: int = 1
    """Log images and point clouds only every N-th frame and on frames with a reflected or unknown
    verdict; boxes, planes and series are logged on every frame."""
    layout_threshold: float = 0.5
    """Heat-map threshold for the logged segmentation image."""
    batch_frames: int = 32
    """Frames gathered before their rows go to Rerun, as columns: one call per entity per batch
    instead of one per entity per frame (Rerun's Python layer costs ~0.1 ms a call). A viewer
    (spawn, connect) sees frames up to this many frames late; 1 sends each frame as it comes."""


def blueprint() -> rrb.Blueprint:
    """Color with boxes, depth and layout beside the 3D scene, series below."""
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial2DView(name="color + detections", origin=COLOR_IMAGE),
                    rrb.Horizontal(
                        rrb.Spatial2DView(name="depth", origin=DEPTH_IMAGE),
                        rrb.Spatial2DView(name="layout", origin=LAYOUT_IMAGE),
                    ),
                ),
                rrb.Spatial3DView(name="3D", origin=WORLD),
                column_shares=[1, 1],
            ),
            rrb.Horizontal(
                rrb.TimeSeriesView(name="margin (m)", origin=SERIES_MARGIN),
                rrb.TimeSeriesView(name="stage ms", origin=SERIES_MS),
            ),
            row_shares=[3, 1],
        ),
        collapse_panels=True,
    )


@lru_cache(maxsize=8)
def _decimated_rays(intrinsics: Intrinsics, stride: int) -> npt.NDArray[np.float32]:
    """(n, 3) rays of every stride-th pixel in both directions, row-major; read-only (cached)."""
    rays = np.ascontiguousarray(pixel_rays(intrinsics)[::stride, ::stride].reshape(-1, 3))
    rays.setflags(write=False)
    return rays


def _rect_outline(corners: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
    return np.vstack([corners, corners[:1]]).astype(np.float32)


@dataclass
class _Rows:
    """One entity's rows not yet sent: each row's frame and stamp and, per component, its value.
    `partitioned`: a row holds a list of instances (boxes, points) whose count is in `lengths`;
    otherwise a row holds one instance (an image, a scalar)."""

    archetype: Any
    partitioned: bool
    frames: list[int] = field(default_factory=list)
    stamps_ns: list[int] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    values: dict[str, list[Any]] = field(default_factory=dict)

    def add(self, frame: Frame, components: dict[str, Any]) -> None:
        self.frames.append(frame.index)
        self.stamps_ns.append(frame.stamp_ns)
        if self.partitioned:
            self.lengths.append(len(next(iter(components.values()))))
        for name, value in components.items():
            self.values.setdefault(name, []).append(value)

    def columns(self) -> Any:
        """The rows as Rerun component columns."""
        if not self.partitioned:
            return self.archetype.columns(**self.values)
        joined = {name: np.concatenate(rows) if isinstance(rows[0], np.ndarray) else list(itertools.chain(*rows))
                  for name, rows in self.values.items()}
        return self.archetype.columns(**joined).partition(self.lengths)


class RerunLogger:
    """Logs frames of one recording to one Rerun recording stream."""

    def __init__(self, cfg: RerunConfig, recording: str, rrd_path: Path | None) -> None:
        """`rrd_path` is the file that mode save writes (a window of a long recording gets its own);
        windows share the recording's id, so the viewer shows the files it opens together as one
        recording. The file is written as `<rrd_path>.tmp` and renamed by `close`."""
        if cfg.batch_frames < 1:
            raise ValueError(f"rerun batch_frames must be at least 1, got {cfg.batch_frames}")
        self.cfg = cfg
        self.stream = rr.RecordingStream("mirage", recording_id=recording)
        self.path: Path | None = None
        self.tmp_path: Path | None = None
        mode, _, url = cfg.mode.partition("=")
        if mode == "save":
            if rrd_path is None:
                raise ValueError("rerun mode save needs the .rrd file to write")
            self.path = rrd_path
            self.tmp_path = rrd_path.with_name(rrd_path.name + ".tmp")
            rrd_path.parent.mkdir(parents=True, exist_ok=True)
            self.stream.save(self.tmp_path, default_blueprint=blueprint())
        elif mode == "spawn":
            self.stream.spawn(default_blueprint=blueprint())
        elif mode == "connect":
            self.stream.connect_grpc(url or None, default_blueprint=blueprint())
        else:
            raise ValueError(f"unknown rerun mode {cfg.mode!r}: save, spawn, connect[=URL] or off")
        self.stream.log("/", rr.ViewCoordinates.RDF, static=True)
        self.stream.log(LAYOUT_IMAGE, rr.AnnotationContext(ANNOTATIONS), static=True)
        self._calibrated = False
        self._depth_shape: tuple[int, int] | None = None
        self._stages: tuple[str, ...] | None = None
        self._rows: dict[str, _Rows] = {}
        self._frames_gathered = 0

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(keep=exc_type is None)

    def close(self, keep: bool = True) -> None:
        """Send the gathered rows (`keep`), flush and end the stream; the saved file is renamed into
        place (`keep`) or deleted (a file already renamed into place stays)."""
        if keep:
            self._send()
        self.stream.flush()
        self.stream.disconnect()
        if self.tmp_path is not None and self.path is not None:
            if keep:
                self.tmp_path.replace(self.path)
            else:
                self.tmp_path.unlink(missing_ok=True)

    def log(self, frame: Frame) -> Frame:
        """Log one frame; returns it with timings_ms["log"] set (on a frame that ends a batch, it
        includes sending the batch)."""
        started = time.perf_counter()
        s = self.stream
        if not self._calibrated:
            self._log_calibration(frame)
            self._calibrated = True
        verdicts = list(frame.verdicts.verdict) if frame.verdicts is not None else []
        heavy = (frame.index % max(1, self.cfg.heavy_every) == 0 or "reflected" in verdicts
                 or "unknown" in verdicts)
        if heavy:
            self._log_images(frame)
        self._log_boxes(frame)
        self._log_planes(frame)
        self._log_persons(frame)
        if self._stages is None:
            # One entity, one series per stage: a single row per frame.
            self._stages = tuple(frame.timings_ms)
            s.log(SERIES_MS, rr.SeriesLines(names=list(self._stages)), static=True)
        self._row(frame, SERIES_MS, rr.Scalars,
                  scalars=np.array([frame.timings_ms.get(stage, math.nan) for stage in self._stages]))
        self._frames_gathered += 1
        if self._frames_gathered >= self.cfg.batch_frames:
            self._send()
        elapsed_ms = (time.perf_counter() - started) * 1e3
        return _with_log_time(frame, elapsed_ms)

    def _row(self, frame: Frame, entity: str, archetype: Any, partitioned: bool = True, **components: Any) -> None:
        """Gather one row of `entity` on `frame`: per component a sequence of instances
        (`partitioned`, all of one length) or a single instance."""
        rows = self._rows.get(entity)
        if rows is None:
            rows = self._rows[entity] = _Rows(archetype, partitioned)
        rows.add(frame, components)

    def _send(self) -> None:
        """Send every gathered row, one `send_columns` per entity, on both timelines."""
        for entity, rows in self._rows.items():
            indexes = [rr.TimeColumn("frame", sequence=rows.frames),
                       rr.TimeColumn("stamp", timestamp=np.array(rows.stamps_ns, dtype="datetime64[ns]"))]
            self.stream.send_columns(entity, indexes=indexes, columns=rows.columns())
        self._rows = {}
        self._frames_gathered = 0

    def _log_calibration(self, frame: Frame) -> None:
        s = self.stream
        d, c = frame.depth_intrinsics, frame.color_intrinsics
        s.log(DEPTH_CAMERA, rr.Pinhole(focal_length=[d.fx, d.fy], principal_point=[d.cx, d.cy],
                                       width=d.width, height=d.height, image_plane_distance=0.3), static=True)
        depth_from_color = frame.color_from_depth.inverse()
        s.log(COLOR_CAMERA, rr.Transform3D(translation=depth_from_color.translation_m,
                                           mat3x3=depth_from_color.rotation), static=True)
        s.log(COLOR_IMAGE, rr.Pinhole(focal_length=[c.fx, c.fy], principal_point=[c.cx, c.cy],
                                      width=c.width, height=c.height, image_plane_distance=0.3), static=True)
        # What is the same on every frame is logged once, static (it then holds on every frame):
        # the depth image's size, type and metre scale, the cloud's point size. Per frame only what
        # changes (each static component costs ~0.1-0.2 ms a frame in Rerun's Python layer).
        depth_format = rr.components.ImageFormat(width=d.width, height=d.height, channel_datatype="U16")
        s.log(DEPTH_IMAGE, rr.DepthImage.from_fields(format=depth_format, meter=1000.0), static=True)
        self._depth_shape = (d.height, d.width)
        s.log(POINTS, rr.Points3D.from_fields(radii=POINT_RADIUS_M), static=True)
        s.log(PERSONS, rr.Points3D.from_fields(radii=PERSON_RADIUS_M), static=True)
        s.log(PLANES, rr.LineStrips3D.from_fields(radii=LINE_RADIUS_M), static=True)
        s.log(PAIRS, rr.LineStrips3D.from_fields(radii=LINE_RADIUS_M, colors=np.array([PAIR_RGBA], np.uint32)),
              static=True)

    def _log_images(self, frame: Frame) -> None:
        if frame.color is not None:
            if frame.color.encoding in ("jpeg", "png"):
                # the bytes as recorded; the viewer tells JPEG from PNG by their first bytes
                self._row(frame, COLOR_IMAGE, rr.EncodedImage, partitioned=False, blob=frame.color.data)
            else:
                bgr = frame.color.decode()
                self._row(frame, COLOR_IMAGE, rr.Image, partitioned=False, buffer=bgr.tobytes(),
                          format=_image_format(bgr, color_model="BGR"))
        if frame.depth_mm is not None:
            # format and metre scale are static (calibration); a depth image that does not match
            # its camera_info's size cannot be drawn with them and is left out of the log
            if frame.depth_mm.shape == self._depth_shape:
                self._row(frame, DEPTH_IMAGE, rr.DepthImage, partitioned=False, buffer=frame.depth_mm.tobytes())
            self._log_points(frame)
        labels = frame.layout_labels(self.cfg.layout_threshold)
        if labels is not None:
            self._row(frame, LAYOUT_IMAGE, rr.SegmentationImage, partitioned=False, buffer=labels.tobytes(),
                      format=_image_format(labels))

    def _log_points(self, frame: Frame) -> None:
        assert frame.depth_mm is not None
        height, width = frame.depth_mm.shape
        stride = max(1, math.ceil(math.sqrt(height * width / max(1, self.cfg.point_budget))))
        depth = frame.depth_mm[::stride, ::stride].ravel()  # n
        valid = np.flatnonzero(depth)  # k
        rays = _decimated_rays(frame.depth_intrinsics, stride)[valid]  # kx3
        points = rays * (depth[valid] * np.float32(1e-3))[:, None]  # kx3, float32
        grid = np.full(depth.shape, POINT_RGBA, np.uint32)  # n
        for plane in frame.planes or ():
            grid[plane.mask[::stride, ::stride].ravel()] = PLANE_RGBA.get(plane.label, OTHER_PLANE_RGBA)
        self._row(frame, POINTS, rr.Points3D, positions=points, colors=grid[valid])  # radius: static

    def _log_boxes(self, frame: Frame) -> None:
        detections = frame.detections
        if detections is None:
            return
        verdicts = frame.verdicts
        labels, colors = [], []
        for index in range(len(detections)):
            verdict = verdicts.verdict[index] if verdicts is not None else "unknown"
            margin = float(verdicts.margin_m[index]) if verdicts is not None else float("nan")
            if verdicts is not None and verdicts.from_track[index]:  # carried along the track: no margin
                labels.append(f"{verdict} {detections.scores[index]:.2f} (track)")
            elif verdicts is not None and verdicts.smoothed[index]:  # the track's majority, not this frame's
                labels.append(f"{verdict} {detections.scores[index]:.2f} {margin:+.2f} m (smoothed)")
            else:
                labels.append(f"{verdict} {detections.scores[index]:.2f} {margin:+.2f} m")
            colors.append(VERDICT_RGBA[verdict])
        xyxy = detections.boxes.reshape(-1, 4)
        self._row(frame, BOXES, rr.Boxes2D, centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                  half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2, labels=labels, colors=np.array(colors, np.uint32))

    def _log_planes(self, frame: Frame) -> None:
        if frame.planes is None:
            return
        strips = [_rect_outline(plane.extent_m) for plane in frame.planes]
        colors = np.array([PLANE_RGBA.get(plane.label, OTHER_PLANE_RGBA) for plane in frame.planes], np.uint32)
        labels = [f"{plane.label} {i}" for i, plane in enumerate(frame.planes)]
        self._row(frame, PLANES, rr.LineStrips3D, strips=strips, colors=colors, labels=labels)  # radius: static

    def _log_persons(self, frame: Frame) -> None:
        verdicts = frame.verdicts
        if verdicts is None:
            return
        points = verdicts.point_m.reshape(-1, 3)
        known = ~np.isnan(points).any(axis=1)
        colors = np.array([VERDICT_RGBA[v] for v in verdicts.verdict], np.uint32)
        labels = [f"d{i} {v}" for i, v in enumerate(verdicts.verdict)]
        self._row(frame, PERSONS, rr.Points3D, positions=points[known], colors=colors[known],
                  labels=[labels[i] for i in np.flatnonzero(known)])  # radius: static
        links = [np.stack([points[i], points[j]]) for i, j in enumerate(verdicts.pair_index.tolist())
                 if j >= 0 and known[i] and known[j]]
        self._row(frame, PAIRS, rr.LineStrips3D, strips=links)  # colour and radius: static
        for index, margin in enumerate(verdicts.margin_m.tolist()):
            if not math.isnan(margin):
                track = int(verdicts.track_id[index])
                name = f"track{track}" if track >= 0 else f"d{index}"
                self._row(frame, f"{SERIES_MARGIN}/{name}", rr.Scalars, partitioned=False, scalars=margin)


def _image_format(image: npt.NDArray[Any], color_model: str | None = None) -> rr.components.ImageFormat:
    """Rerun's description of an (H, W) or (H, W, C) array's buffer."""
    height, width = image.shape[:2]
    return rr.components.ImageFormat(width=width, height=height, color_model=color_model,
                                     channel_datatype=rr.encodings.ChannelDatatype.from_np_dtype(image.dtype))


def _with_log_time(frame: Frame, ms: float) -> Frame:
    return replace(frame, timings_ms={**frame.timings_ms, "log": ms})
