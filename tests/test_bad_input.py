"""Bad input: each gets a clear error naming file, topic and stamp; what was readable is written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.graph import PipelineConfig, Resources
from pipeline.run import run_recording
from recordings.reader import DecodeConfig, RecordingError, RecordingReport, read_frames
from recordings.writer import RecordingWriter
from stages.log import RerunConfig
from tests.conftest import BASE_NS, SHARED_DATA, STEP_NS, color_image, depth_image, write_recording

CFG = PipelineConfig(rerun=RerunConfig(mode="off"))


def run(path: Path, out: Path):
    return run_recording(path, out, CFG, Resources(CFG))


def written_frames(out: Path) -> pl.DataFrame:
    return pl.read_parquet(out / "frames" / "**" / "*.parquet")


def test_truncated_mcap_keeps_the_readable_frames(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "h" / "cut.mcap", frames=30)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])  # mid-chunk: 30 frames make several 4 MB chunks
    result = run(path, tmp_path / "out")
    assert result.status == "failed"
    assert str(path) in result.error and "truncated or corrupt" in result.error and "stamp" in result.error
    frames = written_frames(tmp_path / "out")
    assert 5 <= frames.height < 30
    assert frames["frame"].to_list() == list(range(frames.height))


def test_truncated_mcap_keeps_every_read_frame_in_the_rrd(tmp_path: Path) -> None:
    # the logger sends rows in batches of frames: the batch under way when the recording fails is
    # still sent
    import rerun as rr

    path = write_recording(tmp_path / "h" / "cut.mcap", frames=30)
    path.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.6)])
    cfg = PipelineConfig(rerun=RerunConfig(mode="save", batch_frames=4))
    result = run_recording(path, tmp_path / "out", cfg, Resources(cfg))
    assert result.status == "failed"
    frames = written_frames(tmp_path / "out")
    assert frames.height % 4 != 0  # a batch was under way
    logged = [index for chunk in rr.chunk.RrdReader(tmp_path / "out" / "cut.rrd").stream()
              if str(chunk.entity_path) == "/world/depth_camera/depth" and not chunk.is_static
              for index in chunk.to_record_batch().column("frame").to_pylist()]
    assert sorted(logged) == frames["frame"].to_list()


def test_corrupted_chunk_is_reported_and_earlier_frames_kept(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "h" / "bad.mcap", frames=30)
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(64)
    path.write_bytes(bytes(data))
    result = run(path, tmp_path / "out")
    assert result.status == "failed" and str(path) in result.error
    assert 0 < written_frames(tmp_path / "out").height < 30


def test_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "h" / "notes.mcap"
    path.parent.mkdir()
    path.write_text("hello")
    result = run(path, tmp_path / "out")
    assert result.status == "failed" and "not an MCAP file" in result.error and str(path) in result.error


def test_missing_depth_topic_lists_what_the_recording_has(tmp_path: Path) -> None:
    path = tmp_path / "h" / "nodepth.mcap"
    path.parent.mkdir()
    with RecordingWriter(path) as writer:
        writer.write_color(color_image(0), BASE_NS)
    with pytest.raises(RecordingError) as error:
        list(read_frames(path, DecodeConfig(), RecordingReport(path)))
    message = str(error.value)
    assert "no depth topic" in message and "/kinect2/hd/image_color_rect/compressed (sensor_msgs/CompressedImage)" in message


def test_real_ros2_mcap_without_images_lists_its_topics(tmp_path: Path) -> None:
    path = SHARED_DATA / "rosbag2_talker_mcap" / "talker.mcap"
    result = run(path, tmp_path / "out")
    assert result.status == "failed"
    assert "no depth topic" in result.error and "/topic (std_msgs/String)" in result.error and "/rosout (rcl_interfaces/Log)" in result.error


def test_unsupported_depth_encoding_is_named(tmp_path: Path) -> None:
    path = tmp_path / "h" / "enc.mcap"
    path.parent.mkdir()
    with RecordingWriter(path) as writer:
        for index in range(3):
            stamp = BASE_NS + index * STEP_NS
            writer._write_image(writer.topics.depth, (424, 512), "16UC1" if index < 2 else "8UC1", 1024,
                                depth_image(index).tobytes(), stamp)
            writer.write_color(color_image(index), stamp)
    result = run(path, tmp_path / "out")
    assert result.status == "failed"
    assert "'8UC1'" in result.error and "/kinect2/sd/image_depth_rect" in result.error
    assert f"stamp {BASE_NS + 2 * STEP_NS} ns" in result.error
    assert written_frames(tmp_path / "out").height == 2


def test_stamps_out_of_order_are_warned_and_processed(tmp_path: Path) -> None:
    path = tmp_path / "h" / "order.mcap"
    path.parent.mkdir()
    stamps = [BASE_NS + i * STEP_NS for i in (0, 1, 30, 31, 2)]  # the last one 2.9 s late
    with RecordingWriter(path) as writer:
        for index, stamp in enumerate(stamps):
            writer.write_depth(depth_image(index), stamp)
            writer.write_color(color_image(index), stamp)
    report = RecordingReport(path)
    frames = list(read_frames(path, DecodeConfig(), report))
    assert len(frames) == 5 and all(f.depth_mm is not None for f in frames)
    assert any("out of order" in w and str(stamps[-1]) in w for w in report.warnings)


def test_frame_without_depth_gets_unknown_verdicts(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "h" / "gap.mcap", frames=4, skip_depth={1}, detection_counts=[1, 2, 1, 0])
    result = run(path, tmp_path / "out")
    assert result.status == "complete"
    rows = pl.read_parquet(tmp_path / "out" / "detections" / "**" / "*.parquet")
    assert rows.filter(pl.col("frame") == 1)["verdict"].to_list() == ["unknown", "unknown"]
    frames = written_frames(tmp_path / "out")
    assert frames.filter(pl.col("frame") == 1)["status"].item() == "no depth"
    assert frames["unpaired_color"].max() == 1
    assert np.isnan(rows["margin_m"].fill_null(np.nan).to_numpy()).all()


def test_a_stage_failing_on_one_recording_is_reported_and_keeps_what_was_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pipeline.graph as graph

    real_read = graph.read_frames

    def failing_after_three(path, cfg, report):
        for frame in real_read(path, cfg, report):
            if frame.index == 3:
                raise ZeroDivisionError("a stage bug")
            yield frame

    monkeypatch.setattr(graph, "read_frames", failing_after_three)
    path = write_recording(tmp_path / "h" / "r.mcap", frames=6)
    result = run(path, tmp_path / "out")
    assert result.status == "failed"
    assert "ZeroDivisionError in the pipe at frame 3: a stage bug" in result.error and str(path) in result.error
    assert written_frames(tmp_path / "out").height == 3
