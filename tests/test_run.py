"""The pipe end to end (decode -> sinks): Parquet contract, .rrd read back through Rerun, no row lost."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pyarrow.dataset as ds
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.cli import main
from pipeline.graph import PipelineConfig, Resources
from pipeline.run import run_recording
from stages.log import RerunConfig
from tests.conftest import BASE_NS, STEP_NS, write_recording

DESIGN_DETECTION_COLUMNS = {
    "recording": pl.String, "household": pl.String, "frame": pl.Int64, "stamp_ns": pl.Int64,
    "x0": pl.Float32, "y0": pl.Float32, "x1": pl.Float32, "y1": pl.Float32, "score": pl.Float32,
    "verdict": pl.String, "margin_m": pl.Float32,
}


def rrd_entities(path: Path) -> dict[str, int]:
    """Entity path -> rows logged on the frame timeline, read back through Rerun's own API."""
    import rerun as rr

    rows: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static and "frame" in chunk.timeline_names:
            rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    return rows


def rrd_static_components(path: Path) -> dict[str, set[str]]:
    """Entity path -> the components logged static (they hold on every frame)."""
    import rerun as rr

    components: dict[str, set[str]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.is_static:
            names = {n for n in chunk.to_record_batch().schema.names if ":" in n}
            components.setdefault(str(chunk.entity_path), set()).update(names)
    return components


@pytest.fixture
def two_recordings(tmp_path: Path) -> list[Path]:
    return [
        write_recording(tmp_path / "in" / "home_a" / "a_ros2.mcap", "ros2", frames=6,
                        detection_counts=[1, 0, 2, 3, 1, 1]),
        write_recording(tmp_path / "in" / "home_b" / "b_ros1.mcap", "ros1", frames=4,
                        detection_counts=[2, 2, 0, 1], depth_encoding="compressedDepth"),
    ]


def test_run_writes_design_columns_and_rrd(tmp_path: Path, two_recordings: list[Path]) -> None:
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "in"), "--out", str(out), "--no-layout", "--no-progress"]) == 0
    detections = pl.read_parquet(out / "detections" / "**" / "*.parquet")
    for column, dtype in DESIGN_DETECTION_COLUMNS.items():
        assert detections.schema[column] == dtype, column
    assert detections.height == 8 + 5
    counts = detections.group_by("recording", "household").len().sort("recording").rows()
    assert counts == [("a_ros2", "home_a", 8), ("b_ros1", "home_b", 5)]
    assert set(detections["verdict"].unique()) == {"unknown"}  # no layout: say so, don't guess
    # The dataset reads as one through pyarrow too.
    assert ds.dataset(out / "detections", format="parquet").count_rows() == 13
    frames = pl.read_parquet(out / "frames" / "**" / "*.parquet")
    assert frames.height == 10 and frames["decode_ms"].is_not_null().all() and frames["log_ms"].is_not_null().all()
    assert set(frames.columns) >= {"recording", "frame", "stamp_ns", "status", "walls", "layout_ms", "planes_ms"}
    entities = rrd_entities(out / "a_ros2.rrd")
    assert entities["/world/color_camera/image"] == 6
    assert entities["/world/depth_camera/depth"] == 6
    assert entities["/world/color_camera/image/detections"] == 6
    assert entities["/world/points"] == 6
    static = rrd_static_components(out / "a_ros2.rrd")  # logged once, not per frame
    assert {"DepthImage:meter", "DepthImage:format"} <= static["/world/depth_camera/depth"]
    assert "Points3D:radii" in static["/world/points"]
    assert not (out / "a_ros2.rrd.tmp").exists()


def test_rerun_skips_complete_recordings_and_failures_set_exit_status(
    tmp_path: Path, two_recordings: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["run", str(tmp_path / "in"), "--out", str(out), "--no-layout", "--no-progress", "--rerun", "off"]
    assert main(args) == 0
    first = pl.read_parquet(out / "detections" / "**" / "*.parquet").sort("recording", "frame", "detection")
    broken = tmp_path / "in" / "home_c" / "broken.mcap"
    broken.parent.mkdir()
    broken.write_bytes(b"not mcap at all")
    assert main(args) == 1
    summary = capsys.readouterr().out
    assert "2 skipped as complete" in summary and "1 failed" in summary and "not an MCAP file" in summary
    again = pl.read_parquet(out / "detections" / "**" / "*.parquet").sort("recording", "frame", "detection")
    assert again.equals(first)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(counts=st.lists(st.integers(0, 4), min_size=1, max_size=8), data=st.data())
def test_one_row_per_input_detection(tmp_path_factory: pytest.TempPathFactory, counts: list[int],
                                     data: st.DataObject) -> None:
    tmp = tmp_path_factory.mktemp("prop")
    skip = set(data.draw(st.lists(st.integers(0, len(counts) - 1), max_size=3))) - {0}  # depth exists
    profile = data.draw(st.sampled_from(["ros2", "ros1"]))
    path = write_recording(tmp / "h" / "r.mcap", profile, frames=len(counts), detection_counts=counts,
                           skip_depth=skip)
    assert main(["run", str(path), "--out", str(tmp / "out"), "--no-layout", "--no-progress",
                 "--rerun", "off"]) == 0
    rows = pl.read_parquet(tmp / "out" / "detections" / "**" / "*.parquet")
    assert rows.height == sum(counts)
    assert rows.select("frame", "detection").is_duplicated().sum() == 0
    per_frame = rows.group_by("frame").len()
    expected = {i: c for i, c in enumerate(counts) if c}
    assert dict(per_frame.rows()) == expected


def test_heavy_parts_every_nth_frame_boxes_always(tmp_path: Path) -> None:
    write_recording(tmp_path / "in" / "h" / "r.mcap", frames=7, detection_counts=[1] * 7)
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "in"), "--out", str(out), "--no-layout", "--no-progress",
                 "--rerun-heavy-every", "3"]) == 0
    entities = rrd_entities(out / "r.rrd")
    assert entities["/world/color_camera/image"] == 3  # frames 0, 3, 6
    assert entities["/world/depth_camera/depth"] == 3
    assert entities["/world/color_camera/image/detections"] == 7


def test_rows_sent_in_batches_keep_their_frame_stamp_and_instances(tmp_path: Path) -> None:
    # rows go to Rerun as columns, a batch of frames at a time: every row keeps its own frame
    # index, its exact stamp and its own boxes, across batch boundaries
    import pyarrow as pa
    import rerun as rr

    counts = [1, 0, 2, 3, 1, 2, 0]
    path = write_recording(tmp_path / "in" / "h" / "r.mcap", frames=7, detection_counts=counts)
    cfg = PipelineConfig(rerun=RerunConfig(mode="save", batch_frames=3))
    run_recording(path, tmp_path / "out", cfg, Resources(cfg))
    boxes: dict[int, int] = {}
    stamps: dict[int, int] = {}
    for chunk in rr.chunk.RrdReader(tmp_path / "out" / "r.rrd").stream():
        if str(chunk.entity_path) == "/world/color_camera/image/detections" and not chunk.is_static:
            batch = chunk.to_record_batch()
            for frame, stamp, centers in zip(batch.column("frame").to_pylist(),
                                             batch.column("stamp").cast(pa.int64()).to_pylist(),
                                             batch.column("Boxes2D:centers").to_pylist()):
                boxes[frame], stamps[frame] = len(centers), stamp
    assert boxes == dict(enumerate(counts))
    assert stamps == {i: BASE_NS + i * STEP_NS + 3_000_000 for i in range(7)}  # the color stamp, to the ns


def test_rrd_holds_the_recorded_depth_and_color_bytes(tmp_path: Path) -> None:
    # per frame only the depth buffer and the JPEG bytes are logged; the depth's format and metre
    # scale are static: the two together give back the recorded depth, read through Rerun's API
    import numpy as np
    import rerun as rr

    from recordings.reader import DecodeConfig, RecordingReport, read_frames

    path = write_recording(tmp_path / "in" / "h" / "r.mcap", frames=3, detection_counts=[1, 1, 1])
    frames = list(read_frames(path, DecodeConfig(), RecordingReport(path)))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-layout", "--no-progress"]) == 0
    buffers, blobs, box_colors, depth_format = [], [], [], None
    for chunk in rr.chunk.RrdReader(out / "r.rrd").stream():
        batch = chunk.to_record_batch()
        if str(chunk.entity_path) == "/world/depth_camera/depth":
            if chunk.is_static:
                depth_format = batch.column("DepthImage:format").to_pylist()[0][0]
            else:
                buffers += batch.column("DepthImage:buffer").to_pylist()
        if str(chunk.entity_path) == "/world/color_camera/image" and not chunk.is_static:
            blobs += batch.column("EncodedImage:blob").to_pylist()
        if str(chunk.entity_path) == "/world/color_camera/image/detections":
            box_colors += batch.column("Boxes2D:colors").to_pylist()
    assert depth_format is not None and (depth_format["height"], depth_format["width"]) == frames[0].depth_mm.shape
    assert len(buffers) == len(blobs) == 3
    for frame, buffer, blob in zip(frames, buffers, blobs):
        depth = np.asarray(buffer[0], np.uint8).view(np.uint16).reshape(frames[0].depth_mm.shape)
        np.testing.assert_array_equal(depth, frame.depth_mm)
        assert bytes(blob[0]) == frame.color.data
    assert box_colors == [[0xF0C828FF]] * 3  # no layout: every box `unknown`, yellow (240, 200, 40)


def test_classify_options_reach_the_config() -> None:
    from pipeline.cli import build_parser
    from pipeline.commands.run import build_config

    def classify_of(*flags: str):
        return build_config(build_parser().parse_args(["run", "in", "--out", "out", *flags])).classify

    default = classify_of()
    assert default.rule == "extent" and default.opening_check and default.framed_picture_border
    assert default.clutter_check and default.mirror_image_check
    chosen = classify_of("--rule", "infinite", "--no-opening-check", "--no-framed-border", "--no-clutter-check",
                         "--no-mirror-image-check")
    assert chosen.rule == "infinite" and not chosen.opening_check and not chosen.framed_picture_border
    assert not chosen.clutter_check and not chosen.mirror_image_check
    planes = build_config(build_parser().parse_args(["run", "in", "--out", "out", "--no-clutter-check"])).planes
    assert planes is not None and not planes.fit_clutter
