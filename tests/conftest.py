"""Shared test helpers: tiny Kinect-like recordings written by code into tmp_path."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from recordings.frame import Detections, Intrinsics, Transform  # noqa: E402
from recordings.writer import RecordingWriter  # noqa: E402

SHARED_DATA = ROOT.parent / "shared" / "data" / "real"
BASE_NS = 1_700_000_000_000_000_000
STEP_NS = 100_000_000


def depth_image(index: int) -> np.ndarray:
    """A deterministic 424x512 depth image (mm) with holes."""
    rng = np.random.default_rng(index)
    depth = rng.integers(500, 4500, (424, 512)).astype(np.uint16)
    depth[rng.random((424, 512)) < 0.05] = 0
    return depth


def heatmaps_of(labels: np.ndarray) -> np.ndarray:
    """Confident layout heat maps (wall, floor, ceiling) that give `labels` back (other: every map low)."""
    heat = np.full((3, *labels.shape), 0.05, np.float32)
    for channel in range(3):
        heat[channel][labels == channel + 1] = 0.9
    heat[:, labels == 0] = 0.1
    return heat


def color_image(index: int, size: tuple[int, int] = (96, 64)) -> np.ndarray:
    width, height = size
    image = np.zeros((height, width, 3), np.uint8)
    image[..., 0] = (np.arange(width) * 2 + index) % 256
    image[..., 1] = (np.arange(height)[:, None] * 3) % 256
    image[..., 2] = 128
    return image


def detections_for(index: int, count: int) -> Detections:
    boxes = np.array([[10 + i, 5 + index % 7, 40 + i, 60] for i in range(count)], np.float32).reshape(-1, 4)
    scores = np.linspace(0.9, 0.5, count).astype(np.float32) if count else np.zeros(0, np.float32)
    return Detections(boxes, scores, tuple("person" for _ in range(count)))


def write_recording(
    path: Path,
    profile: str = "ros2",
    frames: int = 5,
    detection_counts: list[int] | None = None,
    depth_encoding: str = "16UC1",
    color_encoding: str = "jpeg",
    color_size: tuple[int, int] = (96, 64),
    skip_depth: set[int] = frozenset(),
    metadata: dict[str, str] | None = None,
    calibration: bool = True,
    color_offset_ns: int = 3_000_000,
    chunk_size: int = 4 * 1024 * 1024,
) -> Path:
    """A small recording: depth + color (+ detections) per frame, stamps STEP_NS apart."""
    path.parent.mkdir(parents=True, exist_ok=True)
    counts = detection_counts if detection_counts is not None else [i % 3 for i in range(frames)]
    with RecordingWriter(path, profile, metadata=metadata, chunk_size=chunk_size) as writer:
        if calibration:
            writer.write_calibration(Intrinsics.kinect2_depth(), Intrinsics(color_size[0], color_size[1], 60.0, 60.0,
                                     color_size[0] / 2, color_size[1] / 2), Transform.kinect2_color_from_depth(),
                                     BASE_NS)
        for index in range(frames):
            stamp = BASE_NS + index * STEP_NS
            if index not in skip_depth:
                writer.write_depth(depth_image(index), stamp, encoding=depth_encoding)
            writer.write_color(color_image(index, color_size), stamp + color_offset_ns, encoding=color_encoding)
            writer.write_detections(detections_for(index, counts[index]), stamp + color_offset_ns)
    return path


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    return write_recording(tmp_path / "home1" / "rec_a.mcap")
