"""Reading what the pipe wrote (DIR/detections, DIR/frames, DIR/run.json) and the ground truth.

Contracts (DESIGN.md, issue 7): detections are one row per detection, truth is one row per person
image per frame (`*.truth.parquet`), and the two meet on (recording, stamp_ns).
"""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl

DETECTION_COLUMNS: dict[str, type[pl.DataType]] = {
    "recording": pl.String,
    "household": pl.String,
    "frame": pl.Int64,
    "stamp_ns": pl.Int64,
    "detection": pl.Int32,
    "x0": pl.Float32,
    "y0": pl.Float32,
    "x1": pl.Float32,
    "y1": pl.Float32,
    "score": pl.Float32,
    "verdict": pl.String,
    "verdict_infinite": pl.String,
    "margin_m": pl.Float32,
}
"""Columns eval needs from DIR/detections (others - plane, pair, track, point_*_m - are used when present)."""

OPTIONAL_DETECTION_COLUMNS: dict[str, type[pl.DataType]] = {
    "class_id": pl.String,
    "plane": pl.Int32,
    "pair": pl.Int32,
    "track": pl.Int32,
    "verdict_from_track": pl.Boolean,
    "verdict_smoothed": pl.Boolean,
}

TRUTH_COLUMNS: dict[str, type[pl.DataType]] = {
    "recording": pl.String,
    "household": pl.String,
    "frame": pl.Int64,
    "stamp_ns": pl.Int64,
    "person_id": pl.Int32,
    "kind": pl.String,
    "mirror_id": pl.Int32,
    "x0": pl.Float32,
    "y0": pl.Float32,
    "x1": pl.Float32,
    "y1": pl.Float32,
    "visible_fraction": pl.Float32,
}
"""Columns eval needs from the truth (mirror_kind, behind_door, pose are carried when present)."""

OPTIONAL_TRUTH_COLUMNS: dict[str, type[pl.DataType]] = {
    "mirror_kind": pl.String,
    "behind_door": pl.Boolean,
    "pose": pl.String,
}

VERDICTS = ("real", "reflected", "unknown")
TRUTH_KINDS = ("real", "reflected")


class EvalInputError(ValueError):
    """A results folder or truth file that cannot be evaluated; the message names the path."""


def _parquet_glob(folder: Path) -> str:
    return str(folder / "**" / "*.parquet")


def _check_columns(schema: pl.Schema, wanted: dict[str, type[pl.DataType]], where: Path) -> None:
    missing = [name for name in wanted if name not in schema]
    if missing:
        raise EvalInputError(f"{where}: missing columns {missing} (has {list(schema)})")


def load_detections(results_dir: Path) -> pl.DataFrame:
    """DIR/detections/**/*.parquet as one frame, columns cast to the contract's types."""
    folder = results_dir / "detections"
    if not folder.is_dir() or not any(folder.rglob("*.parquet")):
        raise EvalInputError(f"{folder}: no Parquet files (is {results_dir} a `pipeline run` output?)")
    lazy = pl.scan_parquet(_parquet_glob(folder))
    schema = lazy.collect_schema()
    _check_columns(schema, DETECTION_COLUMNS, folder)
    wanted = dict(DETECTION_COLUMNS)
    wanted.update({k: v for k, v in OPTIONAL_DETECTION_COLUMNS.items() if k in schema})
    df = lazy.select([pl.col(k).cast(v) for k, v in wanted.items()]).collect()
    for name in ("pair", "plane", "track"):
        if name not in df.columns:
            df = df.with_columns(pl.lit(-1, pl.Int32).alias(name))
    bad = df.filter(
        ~pl.col("verdict").is_in(VERDICTS).fill_null(False) | ~pl.col("verdict_infinite").is_in(VERDICTS).fill_null(False)
    )
    if bad.height:
        raise EvalInputError(
            f"{folder}: {bad.height} rows with a verdict outside {VERDICTS}, e.g. "
            f"{bad.select('recording', 'frame', 'verdict', 'verdict_infinite').row(0)}"
        )
    return df


def load_frames(results_dir: Path) -> pl.DataFrame | None:
    """DIR/frames/**/*.parquet (recording, household, frame, stamp_ns, ..., <stage>_ms), or None if absent."""
    folder = results_dir / "frames"
    if not folder.is_dir() or not any(folder.rglob("*.parquet")):
        return None
    lazy = pl.scan_parquet(_parquet_glob(folder))
    _check_columns(lazy.collect_schema(), {"recording": pl.String, "stamp_ns": pl.Int64}, folder)
    return lazy.collect()


def truth_search_dirs(results_dir: Path) -> list[Path]:
    """Where to look for truth when --gt is not given: the folders of the inputs in DIR/run.json."""
    run_json = results_dir / "run.json"
    if not run_json.is_file():
        return []
    try:
        inputs = json.loads(run_json.read_text()).get("inputs", [])
    except (json.JSONDecodeError, AttributeError) as error:
        raise EvalInputError(f"{run_json}: not a JSON object with an 'inputs' list ({error})") from error
    dirs: list[Path] = []
    for entry in inputs:
        path = Path(entry)
        if not path.is_absolute():
            path = (results_dir / path) if not path.exists() else path
        folder = path if path.is_dir() else path.parent
        if folder not in dirs:
            dirs.append(folder)
    return dirs


def find_truth_files(results_dir: Path, gt_dir: Path | None) -> list[Path]:
    """All `*.truth.parquet` under gt_dir (recursively), or beside the inputs named in DIR/run.json."""
    dirs = [gt_dir] if gt_dir is not None else truth_search_dirs(results_dir)
    if gt_dir is not None and not gt_dir.exists():
        raise EvalInputError(f"--gt {gt_dir}: no such folder")
    files = sorted({p.resolve() for d in dirs if d.is_dir() for p in d.rglob("*.truth.parquet")})
    if not files:
        where = ", ".join(str(d) for d in dirs) or f"nowhere ({results_dir / 'run.json'} is missing)"
        raise EvalInputError(f"no *.truth.parquet found (looked in: {where}); pass --gt GT")
    return files


def load_truth(files: list[Path]) -> pl.DataFrame:
    """The truth files as one frame, one row per person image per frame, kind in {real, reflected}."""
    parts = []
    for path in files:
        lazy = pl.scan_parquet(path)
        _check_columns(lazy.collect_schema(), TRUTH_COLUMNS, path)
        schema = lazy.collect_schema()
        optional = [
            pl.col(k).cast(v) if k in schema else pl.lit(None, v).alias(k) for k, v in OPTIONAL_TRUTH_COLUMNS.items()
        ]
        parts.append(lazy.select([pl.col(k).cast(v) for k, v in TRUTH_COLUMNS.items()] + optional).collect())
    truth = pl.concat(parts)
    bad = truth.filter(~pl.col("kind").is_in(TRUTH_KINDS))
    if bad.height:
        raise EvalInputError(f"truth: {bad.height} rows with kind outside {TRUTH_KINDS}: {bad.row(0)}")
    return truth
