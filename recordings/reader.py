"""Reading Kinect v2 recordings from MCAP (ROS 2 CDR or ROS 1) into Frames.

`read_frames(path, cfg, report)` streams one recording: it finds the topics (defaults, overrides, or by
message type and resolution), decodes depth, color (kept encoded), camera infos, /tf_static and recorded
detections, pairs depth and color by stamp, and yields Frames in stamp order with flat memory.
Problems go to the `RecordingReport`; a problem that ends the recording raises `RecordingError`, after
every frame that could be read has been yielded.
"""

from __future__ import annotations

import bisect
import itertools
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np
import numpy.typing as npt
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.stream_reader import StreamReader
from mcap.records import Schema
from mcap_ros1.decoder import DecoderFactory as Ros1DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from recordings.frame import ColorImage, Detections, Frame, Intrinsics, Transform
from recordings.writer import Topics

IMAGE = "sensor_msgs/Image"
COMPRESSED_IMAGE = "sensor_msgs/CompressedImage"
CAMERA_INFO = "sensor_msgs/CameraInfo"
TF_MESSAGE = "tf2_msgs/TFMessage"
DETECTION_2D_ARRAY = "vision_msgs/Detection2DArray"
DEPTH_SIZE = (512, 424)
COLOR_SIZE = (1920, 1080)


class RecordingError(Exception):
    """A problem that stops reading a recording; names the file, topic and stamp."""

    def __init__(self, path: Path, message: str, topic: str | None = None, stamp_ns: int | None = None):
        where = str(path)
        if topic is not None:
            where += f", topic {topic}"
        if stamp_ns is not None:
            where += f", stamp {stamp_ns} ns"
        super().__init__(f"{where}: {message}")
        self.path, self.topic, self.stamp_ns = path, topic, stamp_ns


@dataclass(frozen=True, slots=True)
class DecodeConfig:
    """How recordings are read."""

    depth_topic: str | None = None
    """Depth topic; None: the iai_kinect2 default, else found by message type and resolution."""
    color_topic: str | None = None
    """Color topic; None: the default, else found by type and resolution."""
    depth_info_topic: str | None = None
    """Depth CameraInfo topic; None: the default, else the one beside the depth topic."""
    color_info_topic: str | None = None
    """Color CameraInfo topic; None: the default, else the one beside the color topic."""
    tf_topic: str | None = None
    """Static transforms; None: /tf_static."""
    detections_topic: str | None = None
    """Recorded detections; None: /detections, else any vision_msgs/Detection2DArray topic."""
    read_detections: bool = True
    """Attach the recording's detections to frames (the `recorded` detector)."""
    detection_classes: tuple[str, ...] = ()
    """Keep only detections of these class ids (strings; ints are compared as text); empty: keep all."""
    pair_tolerance_ns: int = 20_000_000
    """Depth and color (and detections) closer than this in stamp belong to one frame."""
    horizon_ns: int = 1_000_000_000
    """How far behind the newest stamp a frame is completed; later arrivals count as out of order."""
    window: Window | None = None
    """Read only the frames of this window of the recording (see `plan_windows`); None: all."""


@dataclass(frozen=True, slots=True)
class Window:
    """A unit of a long recording: the frames whose anchor (color) message was logged in
    [start_ns, end_ns), numbered from `frame_offset` (the color messages logged before start_ns)."""

    index: int
    start_ns: int
    end_ns: int
    frame_offset: int


@dataclass
class RecordingReport:
    """What happened while reading one recording, for the frames table and the run summary."""

    path: Path
    topics: dict[str, str] = field(default_factory=dict)  # role -> topic used
    messages: dict[str, int] = field(default_factory=dict)  # topic -> messages read
    unpaired: dict[str, int] = field(default_factory=dict)  # topic -> messages with no partner
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    frames: int = 0

    def warn(self, message: str) -> None:
        if message not in self.warnings:
            self.warnings.append(message)

    def count_unpaired(self, topic: str) -> None:
        self.unpaired[topic] = self.unpaired.get(topic, 0) + 1


def _normal_type(schema: Schema | None) -> str:
    return schema.name.replace("/msg/", "/") if schema is not None else ""


def stamp_of(message: Any) -> int:
    """Header stamp in ns, ROS 2 (sec, nanosec) or ROS 1 (genpy Time)."""
    stamp = message.header.stamp
    if hasattr(stamp, "nanosec"):
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)


# -- payload decoding -----------------------------------------------------------------------------------

def decode_depth(message: Any, type_name: str) -> npt.NDArray[np.uint16]:
    """A depth message -> (H, W) uint16 mm. Raises ValueError naming an unsupported encoding."""
    if type_name == IMAGE:
        encoding = message.encoding
        height, width, step = int(message.height), int(message.width), int(message.step)
        big = bool(message.is_bigendian)
        if encoding in ("16UC1", "mono16"):
            dtype = np.dtype(">u2" if big else "<u2")
            rows = np.frombuffer(message.data, dtype, count=height * step // 2).reshape(height, step // 2)
            return rows[:, :width].astype(np.uint16, copy=False)
        if encoding == "32FC1":
            dtype = np.dtype(">f4" if big else "<f4")
            metres = np.frombuffer(message.data, dtype, count=height * step // 4).reshape(height, step // 4)
            return _metres_to_mm(metres[:, :width])
        raise ValueError(f"unsupported depth encoding {encoding!r} (supported: 16UC1, mono16, 32FC1)")
    fmt = str(message.format)
    data = bytes(message.data)
    if "compressedDepth" in fmt:
        # compressed_depth_image_transport: int32 format, float32 depthParam[2], then PNG.
        _, quant_a, quant_b = struct.unpack("<iff", data[:12])
        image = cv2.imdecode(np.frombuffer(data[12:], np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ValueError(f"compressedDepth payload is not a PNG (format {fmt!r})")
        if fmt.startswith("32FC1"):
            # Quantised inverse depth: z = a / (v - b), 0 = no return.
            values = image.astype(np.float32)
            with np.errstate(divide="ignore"):
                metres = np.where(values > 0, quant_a / (values - quant_b), np.nan)
            return _metres_to_mm(metres)
        return image.astype(np.uint16, copy=False)
    if fmt.startswith("16UC1") and "png" in fmt:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None or image.dtype != np.uint16:
            raise ValueError(f"depth payload is not a 16-bit PNG (format {fmt!r})")
        return image
    raise ValueError(f"unsupported compressed depth format {fmt!r}")


def _metres_to_mm(metres: npt.NDArray[np.floating]) -> npt.NDArray[np.uint16]:
    mm = np.nan_to_num(metres.astype(np.float32) * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(mm), 0, 65535).astype(np.uint16)


def _encoded_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG header, without decoding pixels."""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        width, height = struct.unpack(">II", data[16:24])
        return width, height
    if data[:2] == b"\xff\xd8":
        offset = 2
        while offset + 9 < len(data):
            if data[offset] != 0xFF:
                offset += 1
                continue
            marker = data[offset + 1]
            if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
                height, width = struct.unpack(">HH", data[offset + 5:offset + 9])
                return width, height
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                offset += 2
                continue
            (length,) = struct.unpack(">H", data[offset + 2:offset + 4])
            offset += 2 + length
    return None


def decode_color(message: Any, type_name: str) -> ColorImage:
    """A color message -> ColorImage, still encoded for JPEG/PNG."""
    if type_name == IMAGE:
        encoding = message.encoding
        if encoding not in ("bgr8", "rgb8"):
            raise ValueError(f"unsupported color encoding {encoding!r} (supported: bgr8, rgb8, JPEG, PNG)")
        height, width, step = int(message.height), int(message.width), int(message.step)
        rows = np.frombuffer(message.data, np.uint8, count=height * step).reshape(height, step)
        data = rows[:, : 3 * width].tobytes() if step != 3 * width else bytes(message.data)
        return ColorImage(encoding, data, width, height)
    data = bytes(message.data)
    fmt = str(message.format).lower()
    size = _encoded_size(data)
    if size is None:
        raise ValueError(f"unsupported color format {message.format!r}: not JPEG or PNG data")
    encoding = "png" if data[:4] == b"\x89PNG" else "jpeg"
    if "16uc1" in fmt or "compresseddepth" in fmt:
        raise ValueError(f"color topic carries depth (format {message.format!r})")
    return ColorImage(encoding, data, size[0], size[1])


def intrinsics_from_camera_info(message: Any) -> Intrinsics:
    k = list(getattr(message, "k", None) or getattr(message, "K"))
    d = list(getattr(message, "d", None) or getattr(message, "D", None) or [])
    return Intrinsics(int(message.width), int(message.height), float(k[0]), float(k[4]), float(k[2]),
                      float(k[5]), tuple(float(v) for v in d))


def _rotation_from_quaternion(x: float, y: float, z: float, w: float) -> npt.NDArray[np.float64]:
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def color_from_depth_transform(
    transforms: list[Any], color_frame: str, depth_frame: str
) -> Transform | None:
    """The X_color = R X_depth + t transform from TransformStamped messages (either direction)."""
    for item in transforms:
        translation, rotation = item.transform.translation, item.transform.rotation
        transform = Transform(
            _rotation_from_quaternion(rotation.x, rotation.y, rotation.z, rotation.w),
            np.array([translation.x, translation.y, translation.z], np.float64),
        )
        parent, child = item.header.frame_id.lstrip("/"), item.child_frame_id.lstrip("/")
        if (parent, child) == (color_frame, depth_frame):
            return transform
        if (parent, child) == (depth_frame, color_frame):
            return transform.inverse()
    return None


def decode_detections(message: Any, classes: tuple[str, ...]) -> Detections:
    """Detection2DArray (humble or noetic) -> Detections; each box's best hypothesis is its class."""
    boxes, scores, class_ids = [], [], []
    for item in message.detections:
        bbox = item.bbox
        center = bbox.center.position if hasattr(bbox.center, "position") else bbox.center
        half_w, half_h = float(bbox.size_x) / 2.0, float(bbox.size_y) / 2.0
        best_score, best_class = 0.0, ""
        for result in item.results:
            hypothesis = getattr(result, "hypothesis", result)
            class_id = str(getattr(hypothesis, "class_id", getattr(hypothesis, "id", "")))
            if float(hypothesis.score) >= best_score:
                best_score, best_class = float(hypothesis.score), class_id
        if classes and best_class not in classes:
            continue
        boxes.append((center.x - half_w, center.y - half_h, center.x + half_w, center.y + half_h))
        scores.append(best_score)
        class_ids.append(best_class)
    if not boxes:
        return Detections.empty()
    return Detections(np.asarray(boxes, np.float32), np.asarray(scores, np.float32), tuple(class_ids))


# -- topic discovery ------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class _Resolved:
    depth: str
    color: str
    depth_info: str | None
    color_info: str | None
    tf: str | None
    detections: str | None


def _describe(channels: dict[str, str]) -> str:
    return ", ".join(f"{topic} ({type_name})" for topic, type_name in sorted(channels.items())) or "none"


def _sibling(topic: str, name: str) -> str:
    return topic.rsplit("/", 2)[0] + "/" + name if topic.count("/") >= 2 else name


def resolve_topics(
    path: Path, channels: dict[str, str], cfg: DecodeConfig, peek: Any
) -> _Resolved:
    """Pick the topics for each role. `channels`: topic -> message type; `peek(topic)` returns the first
    decoded message of a topic (or None), used to tell depth from color and sd from hd by content."""
    defaults = Topics()

    def chosen(override: str | None, role: str) -> str | None:
        if override is None:
            return None
        if override not in channels:
            raise RecordingError(path, f"{role} topic {override} not in recording; it has: {_describe(channels)}",
                                 topic=override)
        return override

    def image_kind(topic: str) -> tuple[str, tuple[int, int]] | None:
        message = peek(topic)
        if message is None:
            return None
        if channels[topic] == IMAGE:
            kind = "depth" if message.encoding in ("16UC1", "mono16", "32FC1") else "color"
            return kind, (int(message.width), int(message.height))
        fmt = str(message.format)
        if "compressedDepth" in fmt or fmt.startswith("16UC1"):
            image = cv2.imdecode(np.frombuffer(bytes(message.data)[12 if "compressedDepth" in fmt else 0:],
                                               np.uint8), cv2.IMREAD_UNCHANGED)
            size = (image.shape[1], image.shape[0]) if image is not None else (0, 0)
            return "depth", size
        size = _encoded_size(bytes(message.data)) or (0, 0)
        return "color", size

    def find_image(role: str, default_topics: list[str], wanted: tuple[int, int]) -> str:
        for topic in default_topics:
            if topic in channels:
                return topic
        candidates = [t for t, ty in channels.items() if ty in (IMAGE, COMPRESSED_IMAGE)]
        scored = []
        for topic in candidates:
            kind = image_kind(topic)
            if kind is not None and kind[0] == role:
                scored.append((kind[1] != wanted, topic))
        if not scored:
            raise RecordingError(path, f"no {role} topic: looked for {default_topics[0]} and any image topic with "
                                 f"{role} content; the recording has: {_describe(channels)}")
        return sorted(scored)[0][1]

    depth = chosen(cfg.depth_topic, "depth") or find_image(
        "depth", [defaults.depth, defaults.depth + "/compressedDepth", defaults.depth + "/compressed"], DEPTH_SIZE)
    color = chosen(cfg.color_topic, "color") or find_image(
        "color", [defaults.color, defaults.color.removesuffix("/compressed")], COLOR_SIZE)

    def find_info(override: str | None, default: str, image_topic: str, role: str) -> str | None:
        found = chosen(override, role)
        if found:
            return found
        infos = [t for t, ty in channels.items() if ty == CAMERA_INFO]
        base = image_topic.removesuffix("/compressedDepth").removesuffix("/compressed")
        for topic in (_sibling(base, "camera_info"), base.rsplit("/", 1)[0] + "/camera_info", default):
            if topic in infos:
                return topic
        return None

    depth_info = find_info(cfg.depth_info_topic, defaults.depth_info, depth, "depth camera_info")
    color_info = find_info(cfg.color_info_topic, defaults.color_info, color, "color camera_info")
    tf = chosen(cfg.tf_topic, "tf") or next(
        (t for t in (defaults.tf_static, "/tf") if channels.get(t) == TF_MESSAGE), None)
    detections = None
    if cfg.read_detections:
        detections = chosen(cfg.detections_topic, "detections") or (
            defaults.detections if channels.get(defaults.detections) == DETECTION_2D_ARRAY
            else next((t for t, ty in sorted(channels.items()) if ty == DETECTION_2D_ARRAY), None))
    return _Resolved(depth, color, depth_info, color_info, tf, detections)


# -- pairing --------------------------------------------------------------------------------------------

@dataclass(slots=True)
class _Pending:
    stamp_ns: int
    payload: Any  # decoded (depth array, ColorImage, Detections)
    decode_ms: float
    in_window: bool = True  # logged inside the window being read (only those count as unpaired)
    seen: bool = False  # survived one completion pass: late depth waits for its color once


class _Pairer:
    """Pairs depth, color and detections by stamp within a tolerance, in stamp order.

    A frame is anchored on a color image (or, lacking one, on a detections message: no detection is
    lost). Depth with no color partner is counted unpaired. Items are completed once the newest stamp is
    `horizon_ns` past them.
    """

    def __init__(self, tolerance_ns: int, horizon_ns: int, report: RecordingReport, topics: _Resolved):
        self.tolerance_ns, self.horizon_ns = tolerance_ns, horizon_ns
        self.report, self.topics = report, topics
        self.depth: list[_Pending] = []
        self.color: list[_Pending] = []
        self.detections: list[_Pending] = []
        self.newest_ns = -(2**62)
        self.completed_ns = -(2**62)
        self.newest_by_role: dict[str, int] = {}

    def add(self, role: str, stamp_ns: int, payload: Any, decode_ms: float, in_window: bool = True) -> None:
        topic = getattr(self.topics, role)
        newest_on_topic = self.newest_by_role.get(role, stamp_ns)
        if stamp_ns < newest_on_topic - self.tolerance_ns:
            self.report.warn(f"{self.report.path}, topic {topic}, stamp {stamp_ns} ns: stamp out of order "
                             f"({(newest_on_topic - stamp_ns) / 1e6:.0f} ms behind the topic's newest)")
        self.newest_by_role[role] = max(newest_on_topic, stamp_ns)
        queue: list[_Pending] = getattr(self, role)
        keys = [p.stamp_ns for p in queue]
        queue.insert(bisect.bisect_right(keys, stamp_ns), _Pending(stamp_ns, payload, decode_ms, in_window))
        self.newest_ns = max(self.newest_ns, stamp_ns)

    def ready(self, final: bool = False) -> Iterator[tuple[int, Any, Any, Any, float, bool]]:
        """Yields (stamp_ns, color, depth, detections, decode_ms, in_window) for completed frames; any of
        the three parts may be None; decode_ms is the time spent decoding the parts; in_window whether
        the frame's anchor was logged inside the window being read."""
        limit = 2**62 if final else self.newest_ns - self.horizon_ns
        while True:
            anchors = [q[0].stamp_ns for q in (self.color, self.detections) if q]
            if not anchors or min(anchors) > limit:
                break
            stamp = min(anchors)
            color = self._take(self.color, stamp)
            if color is not None:
                stamp = color.stamp_ns
            detections = self._take(self.detections, stamp)
            depth = self._take(self.depth, stamp)
            anchor = color if color is not None else detections
            assert anchor is not None
            if color is None and anchor.in_window:
                self.report.count_unpaired(self.topics.detections or "/detections")
            if depth is None and color is not None and anchor.in_window:
                self.report.count_unpaired(self.topics.color)
            self.completed_ns = max(self.completed_ns, stamp)
            parts = (color, depth, detections)
            yield (stamp, color and color.payload, depth and depth.payload,
                   detections and detections.payload, sum(p.decode_ms for p in parts if p is not None),
                   anchor.in_window)
        # Depth that no remaining color can claim is unpaired.
        # (A depth message survives one pass, so late depth still meets the color sent after it.)
        while self.depth and (final or self.depth[0].stamp_ns < limit - self.tolerance_ns):
            if not final and not self.depth[0].seen:
                self.depth[0].seen = True
                break
            nearest_anchor = min((q[0].stamp_ns for q in (self.color, self.detections) if q), default=None)
            if nearest_anchor is not None and abs(nearest_anchor - self.depth[0].stamp_ns) <= self.tolerance_ns:
                break
            if self.depth.pop(0).in_window:
                self.report.count_unpaired(self.topics.depth)

    def _take(self, queue: list[_Pending], stamp_ns: int) -> _Pending | None:
        best_index, best_gap = -1, self.tolerance_ns + 1
        for index, item in enumerate(queue):
            gap = abs(item.stamp_ns - stamp_ns)
            if gap < best_gap:
                best_index, best_gap = index, gap
            if item.stamp_ns > stamp_ns + self.tolerance_ns:
                break
        return queue.pop(best_index) if best_index >= 0 else None


# -- the reader -----------------------------------------------------------------------------------------

class _Ros1Decoders(Ros1DecoderFactory):
    """mcap_ros1's factory, with the message classes it generates shared by every file of the process
    whose schema has the same name and text. mcap_ros1 generates a class per schema and file (genpy
    writes it to a new temporary directory and appends that to sys.path, ~35 ms a schema); iai_kinect2
    recordings are ROS 1, and a batch of hundreds of them grew sys.path by five entries a recording."""

    _generated: ClassVar[dict[tuple[str, bytes], type]] = {}

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Any:
        if schema is not None and schema.id not in self._types:
            known = self._generated.get((schema.name, schema.data))
            if known is not None:
                self._types[schema.id] = known
        decoder = super().decoder_for(message_encoding, schema)
        if decoder is not None and schema is not None:
            self._generated.setdefault((schema.name, schema.data), self._types[schema.id])
        return decoder


def _decoders() -> list[Any]:
    """Fresh factories per file: they cache decoders by schema id, which is only unique within a file."""
    return [Ros2DecoderFactory(), _Ros1Decoders()]


def household_of(path: Path, metadata: list[Any]) -> str:
    for record in metadata:
        if "household" in record.metadata:
            return str(record.metadata["household"])
    return path.parent.name


def read_metadata(path: Path) -> dict[str, str]:
    """All metadata records' key/values merged ({} for a file without a readable summary)."""
    try:
        with open(path, "rb") as stream:
            merged: dict[str, str] = {}
            for record in SeekingReader(stream).iter_metadata():
                merged.update(record.metadata)
            return merged
    except (McapError, OSError, ValueError, struct.error, AssertionError):
        return {}


def read_frames(path: Path, cfg: DecodeConfig, report: RecordingReport) -> Iterator[Frame]:
    """Stream the Frames of one recording. Raises RecordingError (after yielding every frame that was
    readable) for a file that is not MCAP, truncated or corrupt, lacks topics, or has bad encodings."""
    path = Path(path)
    try:
        stream = open(path, "rb")
    except OSError as error:
        raise RecordingError(path, f"cannot open: {error.strerror}") from error
    with stream:
        yield from _read_open(path, stream, cfg, report)


def _read_open(path: Path, stream: Any, cfg: DecodeConfig, report: RecordingReport) -> Iterator[Frame]:
    head = stream.read(8)
    stream.seek(0)
    if head != b"\x89MCAP0\r\n":
        raise RecordingError(path, "not an MCAP file (bad magic bytes)")
    decoders = _decoders()
    seeking = SeekingReader(stream, validate_crcs=True, decoder_factories=decoders)
    try:
        summary = seeking.get_summary()
        metadata = list(seeking.iter_metadata())
    except (McapError, struct.error, ValueError, AssertionError, EOFError) as error:
        summary, metadata = None, []
        report.warn(f"{path}: no readable summary ({type(error).__name__}: {error}); reading it as a stream")
    household = household_of(path, metadata)
    if summary is not None and summary.channels:
        channels = {c.topic: _normal_type(summary.schemas.get(c.schema_id)) for c in summary.channels.values()}
        reader: Any = seeking
    else:
        channels = _scan_channels(stream)
        reader = None

    def peek(topic: str) -> Any:
        if reader is None:
            stream.seek(0)
        local = seeking if reader is seeking else NonSeekingReader(stream, decoder_factories=_decoders())
        try:
            for _, _, _, message in local.iter_decoded_messages(topics=[topic], log_time_order=False):
                return message
        except (McapError, struct.error, ValueError, EOFError):
            pass
        return None

    topics = resolve_topics(path, channels, cfg, peek)
    report.topics = {k: v for k, v in (("depth", topics.depth), ("color", topics.color),
                                        ("depth_info", topics.depth_info), ("color_info", topics.color_info),
                                        ("tf", topics.tf), ("detections", topics.detections)) if v}
    # Whole recordings are streamed in file order, chunk by chunk, so that a corrupt chunk ends the
    # recording after every earlier message was read (the seeking reader gives up on the whole file).
    stream.seek(0)
    streaming = NonSeekingReader(stream, validate_crcs=True, decoder_factories=decoders)
    roles = {topics.depth: "depth", topics.color: "color"}
    if topics.detections:
        roles[topics.detections] = "detections"
    for role, topic in (("depth_info", topics.depth_info), ("color_info", topics.color_info), ("tf", topics.tf)):
        if topic:
            roles[topic] = role

    depth_intrinsics: Intrinsics | None = None
    color_intrinsics: Intrinsics | None = None
    depth_frame_id, color_frame_id = "", ""
    tf_items: list[Any] = []
    color_from_depth: Transform | None = None
    pairer = _Pairer(cfg.pair_tolerance_ns, cfg.horizon_ns, report, topics)
    index = cfg.window.frame_offset if cfg.window is not None else 0
    missing_calibration_warned = False

    def frames_from(items: Iterator[tuple[int, Any, Any, Any, float, bool]]) -> Iterator[Frame]:
        nonlocal index, color_from_depth, missing_calibration_warned
        for stamp, color, depth, detections, decode_ms, in_window in items:
            if not in_window:
                continue  # a neighbouring window's frame, read only to pair across the cut
            if color_from_depth is None and tf_items:
                color_from_depth = color_from_depth_transform(tf_items, color_frame_id, depth_frame_id)
            problems = []
            if depth is None:
                problems.append("no depth")
            if color is None:
                problems.append("no color")
            if depth_intrinsics is None or color_intrinsics is None or color_from_depth is None:
                if not missing_calibration_warned:
                    missing = [name for name, value in (("depth camera_info", depth_intrinsics),
                                                        ("color camera_info", color_intrinsics),
                                                        ("color-from-depth tf", color_from_depth)) if value is None]
                    report.warn(f"{path}: no {', '.join(missing)}; using Kinect v2's nominal geometry")
                    missing_calibration_warned = True
            if cfg.read_detections and detections is None:
                detections = Detections.empty()
            frame = Frame(
                recording=path.stem,
                household=household,
                index=index,
                stamp_ns=stamp,
                depth_stamp_ns=depth[0] if depth is not None else None,
                depth_mm=depth[1] if depth is not None else None,
                color=color,
                depth_intrinsics=depth_intrinsics or Intrinsics.kinect2_depth(),
                color_intrinsics=color_intrinsics or Intrinsics.kinect2_color(),
                color_from_depth=color_from_depth or Transform.kinect2_color_from_depth(),
                detections=detections if cfg.read_detections else None,
                timings_ms={"decode": decode_ms},
                problems=tuple(problems),
            )
            index += 1
            report.frames += 1
            yield frame

    window = cfg.window
    if window is None:
        messages = streaming.iter_decoded_messages(topics=list(roles), log_time_order=False)  # file order
    else:
        if reader is None or summary is None:
            raise RecordingError(path, "windows need an MCAP summary (chunk index); this file has none")
        # Calibration is usually logged once at the start: read it first, then the window (with a margin
        # of one horizon on each side, so frames at the cut still pair).
        calibration = [t for t in (topics.depth_info, topics.color_info, topics.tf) if t]
        messages = itertools.chain(
            _first_of_each(seeking, calibration),
            seeking.iter_decoded_messages(topics=list(roles), starting_at=max(0, window.start_ns - cfg.horizon_ns),
                                          ending_before=window.end_ns + cfg.horizon_ns, log_time_order=False))
    last_stamp: int | None = None
    last_topic: str | None = None
    try:
        while True:
            started = time.perf_counter()
            try:
                schema, channel, record, message = next(messages)
            except StopIteration:
                break
            topic = channel.topic
            type_name = _normal_type(schema)
            role = roles[topic]
            report.messages[topic] = report.messages.get(topic, 0) + 1
            stamp = stamp_of(message) if role != "tf" else record.log_time
            last_stamp, last_topic = stamp, topic
            in_window = window is None or window.start_ns <= record.log_time < window.end_ns
            try:
                if role == "depth":
                    depth_frame_id = depth_frame_id or message.header.frame_id.lstrip("/")
                    depth_mm = decode_depth(message, type_name)
                    pairer.add("depth", stamp, (stamp, depth_mm), _ms_since(started), in_window)
                elif role == "color":
                    color_frame_id = color_frame_id or message.header.frame_id.lstrip("/")
                    pairer.add("color", stamp, decode_color(message, type_name), _ms_since(started), in_window)
                elif role == "detections":
                    detections = decode_detections(message, cfg.detection_classes)
                    pairer.add("detections", stamp, detections, _ms_since(started), in_window)
                elif role == "depth_info" and depth_intrinsics is None:
                    depth_intrinsics = intrinsics_from_camera_info(message)
                    depth_frame_id = depth_frame_id or message.header.frame_id.lstrip("/")
                elif role == "color_info" and color_intrinsics is None:
                    color_intrinsics = intrinsics_from_camera_info(message)
                    color_frame_id = color_frame_id or message.header.frame_id.lstrip("/")
                elif role == "tf":
                    tf_items.extend(message.transforms)
            except ValueError as error:
                raise RecordingError(path, str(error), topic=topic, stamp_ns=stamp) from error
            yield from frames_from(pairer.ready())
    except RecordingError:
        yield from frames_from(pairer.ready(final=True))
        raise
    except (McapError, struct.error, EOFError, AssertionError, ValueError, KeyError) as error:
        yield from frames_from(pairer.ready(final=True))
        after = f"after topic {last_topic}, stamp {last_stamp} ns" if last_stamp is not None else "before any message"
        raise RecordingError(path, f"unreadable {after}: {type(error).__name__}: {error} "
                             f"(truncated or corrupt); {report.frames} frames were read",
                             topic=last_topic, stamp_ns=last_stamp) from error
    yield from frames_from(pairer.ready(final=True))


def _first_of_each(reader: SeekingReader, topics: list[str]) -> Iterator[Any]:
    """The first decoded message of each topic (stops reading once every topic was seen)."""
    wanted = set(topics)
    if not wanted:
        return
    for item in reader.iter_decoded_messages(topics=topics, log_time_order=False):
        if item[1].topic in wanted:
            wanted.discard(item[1].topic)
            yield item
        if not wanted:
            return


def plan_windows(path: Path, window_s: float, cfg: DecodeConfig = DecodeConfig()) -> list[Window]:
    """Cut a recording into windows of about `window_s` seconds at chunk boundaries (from the chunk
    index, without decompressing anything). Each window's frame offset counts the color messages
    logged before it, from the message indexes. One window when the file is short or has no summary."""
    with open(path, "rb") as stream:
        try:
            reader = SeekingReader(stream)
            summary = reader.get_summary()
        except (McapError, struct.error, ValueError, AssertionError, EOFError):
            return []
        if summary is None or not summary.chunk_indexes:
            return []
        channels = {c.topic: _normal_type(summary.schemas.get(c.schema_id)) for c in summary.channels.values()}
        topics = resolve_topics(path, channels, cfg, lambda topic: None) if cfg.color_topic is None else None
        color_topic = cfg.color_topic or (topics.color if topics else None)
        color_ids = [c.id for c in summary.channels.values() if c.topic == color_topic]
        chunks = sorted(summary.chunk_indexes, key=lambda c: c.message_start_time)
        cuts = [chunks[0].message_start_time]
        for chunk in chunks[1:]:
            if chunk.message_start_time - cuts[-1] >= window_s * 1e9:
                cuts.append(chunk.message_start_time)
        end = max(c.message_end_time for c in chunks) + 1
        color_log_times: list[int] = []
        for chunk in chunks:
            for channel_id in color_ids:
                offset = chunk.message_index_offsets.get(channel_id)
                if offset is not None:
                    stream.seek(offset)
                    record = next(iter(StreamReader(stream, skip_magic=True).records))
                    color_log_times.extend(log_time for log_time, _ in record.records)
        color_log_times.sort()
    bounds = cuts + [end]
    return [Window(k, bounds[k], bounds[k + 1], bisect.bisect_left(color_log_times, bounds[k]))
            for k in range(len(cuts))]


def _ms_since(started: float) -> float:
    return (time.perf_counter() - started) * 1e3


def _scan_channels(stream: Any) -> dict[str, str]:
    """Topic -> type for a file without a summary, by streaming its records as far as they go."""
    stream.seek(0)
    channels: dict[str, str] = {}
    try:
        for schema, channel, _ in NonSeekingReader(stream).iter_messages(log_time_order=False):
            channels.setdefault(channel.topic, _normal_type(schema))
    except (McapError, struct.error, EOFError, AssertionError, ValueError):
        pass
    return channels
