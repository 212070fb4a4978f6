"""The Parquet sink: one detections file and one frames file per recording, in row groups.

Rows are buffered up to `row_group_rows` and flushed, so memory stays flat for any recording length.
Files are written as `<name>.parquet.tmp` and renamed when complete (`close`), or deleted (`discard`).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from recordings.frame import Frame

STAGE_TIMINGS: tuple[str, ...] = ("decode", "detect", "layout", "planes", "classify", "log")

DETECTION_SCHEMA = pa.schema([
    ("recording", pa.string()),
    ("household", pa.string()),
    ("frame", pa.int64()),
    ("stamp_ns", pa.int64()),
    ("detection", pa.int32()),
    ("x0", pa.float32()),
    ("y0", pa.float32()),
    ("x1", pa.float32()),
    ("y1", pa.float32()),
    ("score", pa.float32()),
    ("class_id", pa.string()),
    ("verdict", pa.string()),
    ("verdict_infinite", pa.string()),
    ("margin_m", pa.float32()),
    ("plane", pa.int32()),
    ("point_x_m", pa.float32()),
    ("point_y_m", pa.float32()),
    ("point_z_m", pa.float32()),
    ("pair", pa.int32()),
    ("track", pa.int32()),
    ("verdict_from_track", pa.bool_()),
    ("verdict_smoothed", pa.bool_()),
])

FRAME_SCHEMA = pa.schema(
    [
        ("recording", pa.string()),
        ("household", pa.string()),
        ("frame", pa.int64()),
        ("stamp_ns", pa.int64()),
        ("depth_stamp_ns", pa.int64()),
        ("status", pa.string()),
        ("detections", pa.int32()),
        ("reflected", pa.int32()),
        ("unknown", pa.int32()),
        ("walls", pa.int32()),
        ("floors", pa.int32()),
        ("ceilings", pa.int32()),
        ("layout_reused", pa.bool_()),
        ("unpaired_depth", pa.int32()),
        ("unpaired_color", pa.int32()),
        ("unpaired_detections", pa.int32()),
    ]
    + [(f"{stage}_ms", pa.float32()) for stage in STAGE_TIMINGS]
)


class _TableWriter:
    def __init__(self, path: Path, schema: pa.Schema, row_group_rows: int) -> None:
        self.path, self.schema, self.row_group_rows = path, schema, row_group_rows
        self.tmp_path = path.with_name(path.name + ".tmp")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = pq.ParquetWriter(self.tmp_path, schema, compression="zstd")
        self.columns: dict[str, list[object]] = {name: [] for name in schema.names}
        self.rows = 0

    def extend(self, columns: dict[str, list[object]]) -> None:
        for name, values in columns.items():
            self.columns[name].extend(values)
        self.rows += len(next(iter(columns.values())))
        if self.rows >= self.row_group_rows:
            self.flush()

    def flush(self) -> None:
        if self.rows:
            self.writer.write_table(pa.table(self.columns, schema=self.schema))
            self.columns = {name: [] for name in self.schema.names}
            self.rows = 0

    def close(self) -> None:
        self.flush()
        self.writer.close()
        self.tmp_path.replace(self.path)

    def discard(self) -> None:
        """Close and delete the file being written (a file already renamed into place stays)."""
        if self.writer.is_open:
            self.writer.close()
        self.tmp_path.unlink(missing_ok=True)


def _nan_to_none(value: float) -> float | None:
    return None if math.isnan(value) else value


class ParquetSink:
    """Writes `out/detections/<household>/<unit>.parquet` and the frames twin."""

    def __init__(self, out_dir: Path, household: str, unit: str, row_group_rows: int = 4096) -> None:
        """`unit` names the files: the recording, or `<recording>.wNNNN` for a window of one."""
        detections_path, frames_path = self.paths(out_dir, household, unit)
        self.detections = _TableWriter(detections_path, DETECTION_SCHEMA, row_group_rows)
        self.frames = _TableWriter(frames_path, FRAME_SCHEMA, row_group_rows)
        self.detection_rows = 0

    @staticmethod
    def paths(out_dir: Path, household: str, unit: str) -> tuple[Path, Path]:
        """The unit's detections and frames files."""
        return (out_dir / "detections" / household / f"{unit}.parquet",
                out_dir / "frames" / household / f"{unit}.parquet")

    def __enter__(self) -> ParquetSink:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()

    def write(self, frame: Frame, unpaired: dict[str, int]) -> None:
        """One frame's row and one row per detection (verdict 'unknown' where no verdict was made)."""
        detections = frame.detections
        count = len(detections) if detections is not None else 0
        verdicts = frame.verdicts
        if count:
            assert detections is not None
            boxes = detections.boxes
            if verdicts is not None:
                verdict, verdict_infinite = list(verdicts.verdict), list(verdicts.verdict_infinite)
                margin = [_nan_to_none(v) for v in verdicts.margin_m.tolist()]
                plane = verdicts.plane_index.tolist()
                point = verdicts.point_m
                pair, track = verdicts.pair_index.tolist(), verdicts.track_id.tolist()
                from_track, smoothed = verdicts.from_track.tolist(), verdicts.smoothed.tolist()
            else:
                verdict = verdict_infinite = ["unknown"] * count
                margin = [None] * count
                plane = pair = track = [-1] * count
                from_track = smoothed = [False] * count
                point = np.full((count, 3), np.nan, np.float32)
            self.detections.extend({
                "recording": [frame.recording] * count,
                "household": [frame.household] * count,
                "frame": [frame.index] * count,
                "stamp_ns": [frame.stamp_ns] * count,
                "detection": list(range(count)),
                "x0": boxes[:, 0].tolist(),
                "y0": boxes[:, 1].tolist(),
                "x1": boxes[:, 2].tolist(),
                "y1": boxes[:, 3].tolist(),
                "score": detections.scores.tolist(),
                "class_id": list(detections.class_ids),
                "verdict": verdict,
                "verdict_infinite": verdict_infinite,
                "margin_m": margin,
                "plane": plane,
                "point_x_m": [_nan_to_none(v) for v in point[:, 0].tolist()],
                "point_y_m": [_nan_to_none(v) for v in point[:, 1].tolist()],
                "point_z_m": [_nan_to_none(v) for v in point[:, 2].tolist()],
                "pair": pair,
                "track": track,
                "verdict_from_track": from_track,
                "verdict_smoothed": smoothed,
            })
            self.detection_rows += count
        planes = frame.planes or ()
        labels = [plane.label for plane in planes]
        verdict_list = list(verdicts.verdict) if verdicts is not None else []
        row: dict[str, list[object]] = {
            "recording": [frame.recording],
            "household": [frame.household],
            "frame": [frame.index],
            "stamp_ns": [frame.stamp_ns],
            "depth_stamp_ns": [frame.depth_stamp_ns],
            "status": ["ok" if not frame.problems else "; ".join(frame.problems)],
            "detections": [count],
            "reflected": [verdict_list.count("reflected")],
            "unknown": [verdict_list.count("unknown") if verdicts is not None else count],
            "walls": [labels.count("wall") if frame.planes is not None else None],
            "floors": [labels.count("floor") if frame.planes is not None else None],
            "ceilings": [labels.count("ceiling") if frame.planes is not None else None],
            "layout_reused": [frame.layout_reused if frame.layout is not None else None],
            "unpaired_depth": [unpaired.get("depth", 0)],
            "unpaired_color": [unpaired.get("color", 0)],
            "unpaired_detections": [unpaired.get("detections", 0)],
        }
        for stage in STAGE_TIMINGS:
            row[f"{stage}_ms"] = [frame.timings_ms.get(stage)]
        self.frames.extend(row)

    def close(self) -> None:
        self.detections.close()
        self.frames.close()

    def discard(self) -> None:
        self.detections.discard()
        self.frames.discard()
