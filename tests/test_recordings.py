"""MCAP writing and reading: encodings, round trips, an independent reader, pairing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from recordings.reader import DecodeConfig, RecordingReport, read_frames
from tests.conftest import BASE_NS, STEP_NS, color_image, depth_image, write_recording


def read_all(path: Path, cfg: DecodeConfig = DecodeConfig()) -> tuple[list, RecordingReport]:
    report = RecordingReport(path)
    return list(read_frames(path, cfg, report)), report


@pytest.mark.parametrize("profile", ["ros2", "ros1"])
@pytest.mark.parametrize("depth_encoding", ["16UC1", "32FC1", "compressedDepth", "iai_png"])
def test_depth_encodings_round_trip_exactly(tmp_path: Path, profile: str, depth_encoding: str) -> None:
    path = write_recording(tmp_path / "h" / "r.mcap", profile, frames=3, depth_encoding=depth_encoding)
    frames, report = read_all(path)
    assert [f.index for f in frames] == [0, 1, 2]
    for frame in frames:
        np.testing.assert_array_equal(frame.depth_mm, depth_image(frame.index))
    assert report.unpaired == {}


@pytest.mark.parametrize("color_encoding", ["jpeg", "png", "bgr8", "rgb8"])
def test_color_stays_encoded_and_decodes_at_scale(tmp_path: Path, color_encoding: str) -> None:
    path = write_recording(tmp_path / "h" / "r.mcap", frames=2, color_encoding=color_encoding)
    frames, _ = read_all(path)
    color = frames[1].color
    assert (color.width, color.height) == (96, 64)
    expected = color_image(1)
    pixels = color.decode()
    if color_encoding == "jpeg":
        assert color.encoding == "jpeg" and color.data[:2] == b"\xff\xd8"
        assert np.abs(pixels.astype(int) - expected).mean() < 4
    else:
        np.testing.assert_array_equal(pixels, expected)
    assert color.decode(reduce=2).shape == (32, 48, 3)


@pytest.mark.parametrize("profile", ["ros2", "ros1"])
def test_detections_calibration_and_household(tmp_path: Path, profile: str) -> None:
    path = write_recording(tmp_path / "folder" / "r.mcap", profile, frames=4, detection_counts=[0, 2, 1, 3],
                           metadata={"household": "h07"})
    frames, report = read_all(path)
    assert [len(f.detections) for f in frames] == [0, 2, 1, 3]
    np.testing.assert_allclose(frames[1].detections.boxes[1], [11, 6, 41, 60])
    assert frames[1].detections.class_ids == (("person", "person") if profile == "ros2" else ("1", "1"))
    assert frames[0].household == "h07"
    assert frames[0].stamp_ns == BASE_NS + 3_000_000 and frames[0].depth_stamp_ns == BASE_NS
    assert frames[0].color_intrinsics.width == 96 and frames[0].depth_intrinsics.fx == pytest.approx(365.456)
    np.testing.assert_allclose(frames[0].color_from_depth.translation_m, [0.052, 0, 0])
    assert report.warnings == []


def test_household_defaults_to_parent_folder_and_nominal_geometry_warns(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "kitchen" / "r.mcap", frames=2, calibration=False)
    frames, report = read_all(path)
    assert frames[0].household == "kitchen"
    assert any("nominal geometry" in w for w in report.warnings)
    assert frames[0].depth_intrinsics.width == 512


def test_independent_reader_sees_byte_identical_depth(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    path = write_recording(tmp_path / "h" / "r.mcap", "ros2", frames=3)
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == "/kinect2/sd/image_depth_rect"]
        images = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=connections)]
        assert {c.topic for c in reader.connections} >= {"/kinect2/hd/image_color_rect/compressed", "/detections",
                                                          "/tf_static", "/kinect2/sd/camera_info"}
    assert len(images) == 3
    for index, image in enumerate(images):
        assert (image.width, image.height, image.encoding) == (512, 424, "16UC1")
        assert bytes(image.data) == depth_image(index).tobytes()


def test_missing_depth_keeps_the_frame_and_counts_unpaired(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "h" / "r.mcap", frames=5, skip_depth={2}, detection_counts=[1, 1, 2, 1, 1])
    frames, report = read_all(path)
    assert len(frames) == 5
    assert frames[2].depth_mm is None and frames[2].problems == ("no depth",)
    assert len(frames[2].detections) == 2
    assert report.unpaired == {"/kinect2/hd/image_color_rect/compressed": 1}


def test_topics_found_by_type_when_defaults_are_absent(tmp_path: Path) -> None:
    from recordings.writer import Topics

    topics = Topics(depth="/cam/depth/raw", depth_info="/cam/depth/camera_info", color="/cam/rgb/jpeg",
                    color_info="/cam/rgb/camera_info", detections="/people")
    from recordings.frame import Intrinsics, Transform
    from recordings.writer import RecordingWriter
    from tests.conftest import detections_for

    path = tmp_path / "h" / "r.mcap"
    path.parent.mkdir()
    with RecordingWriter(path, topics=topics) as writer:
        writer.write_calibration(Intrinsics.kinect2_depth(), Intrinsics.kinect2_color(),
                                 Transform.kinect2_color_from_depth(), BASE_NS)
        for index in range(2):
            writer.write_depth(depth_image(index), BASE_NS + index * STEP_NS)
            writer.write_color(color_image(index), BASE_NS + index * STEP_NS)
            writer.write_detections(detections_for(index, 1), BASE_NS + index * STEP_NS)
    frames, report = read_all(path)
    assert report.topics["depth"] == "/cam/depth/raw" and report.topics["color"] == "/cam/rgb/jpeg"
    assert report.topics["depth_info"] == "/cam/depth/camera_info"
    assert report.topics["detections"] == "/people"
    assert len(frames) == 2 and all(len(f.detections) == 1 for f in frames)


def test_windows_cut_at_chunks_read_the_same_frames_as_the_whole(tmp_path: Path) -> None:
    from dataclasses import replace

    from recordings.reader import plan_windows

    path = write_recording(tmp_path / "h" / "long.mcap", frames=40, chunk_size=600_000,
                           detection_counts=[i % 4 for i in range(40)])
    whole, whole_report = read_all(path)
    windows = plan_windows(path, window_s=0.5)
    assert len(windows) >= 4
    assert windows[0].frame_offset == 0 and windows[0].start_ns <= BASE_NS
    pieces, unpaired = [], {}
    for window in windows:
        frames, report = read_all(path, replace(DecodeConfig(), window=window))
        assert all(f.depth_mm is not None for f in frames)  # pairs across the cut
        pieces += frames
        for topic, count in report.unpaired.items():
            unpaired[topic] = unpaired.get(topic, 0) + count
    assert [f.index for f in pieces] == [f.index for f in whole] == list(range(40))
    assert [f.stamp_ns for f in pieces] == [f.stamp_ns for f in whole]
    assert [len(f.detections) for f in pieces] == [len(f.detections) for f in whole]
    np.testing.assert_array_equal(pieces[17].depth_mm, whole[17].depth_mm)
    assert unpaired == whole_report.unpaired == {}
    assert pieces[0].color_intrinsics == whole[0].color_intrinsics  # calibration read for every window


def test_ros1_message_classes_are_generated_once_per_process(tmp_path: Path) -> None:
    # mcap_ros1 generates a class per schema and file, each in a new temporary directory on sys.path;
    # the reader shares them across files by schema text, so a batch of ROS 1 recordings does not
    # grow sys.path, and each file still decodes its own messages
    import sys

    first = write_recording(tmp_path / "h" / "first.mcap", "ros1", frames=3, detection_counts=[1, 2, 0])
    second = write_recording(tmp_path / "h" / "second.mcap", "ros1", frames=2, detection_counts=[3, 1])
    list(read_frames(first, DecodeConfig(), RecordingReport(first)))
    entries = len(sys.path)
    frames = list(read_frames(second, DecodeConfig(), RecordingReport(second)))
    assert len(sys.path) == entries
    assert [len(f.detections) for f in frames] == [3, 1]
    np.testing.assert_array_equal(frames[1].depth_mm, depth_image(1))
