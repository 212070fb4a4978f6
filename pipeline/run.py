"""Running the graph over recordings: units of work, sinks, manifest, summary.

A unit is a recording, or a window of a long one (cut at chunk boundaries, `--window-s`). Each unit has
its own outputs (Parquet files, `.rrd`), written under temporary names and renamed when complete, then
recorded in `DIR/manifest/`. A rerun skips units whose manifest entry is complete for the same
configuration.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from pathlib import Path
from typing import Any

from pipeline.graph import PipelineConfig, Resources, build_frames
from pipeline.parquet_sink import ParquetSink
from recordings.reader import (
    DecodeConfig,
    RecordingError,
    RecordingReport,
    Window,
    household_of,
    plan_windows,
    read_metadata,
)

MANIFEST = "manifest"


@dataclass(frozen=True, slots=True)
class Unit:
    """One unit of work: a recording, or one window of it."""

    path: Path
    window: Window | None = None

    @property
    def name(self) -> str:
        return self.path.stem if self.window is None else f"{self.path.stem}.w{self.window.index:04d}"


def plan_units(paths: list[Path], window_s: float, decode: DecodeConfig = DecodeConfig()) -> list[Unit]:
    """Recordings longer than `window_s` (0: never) become one unit per window."""
    units = []
    for path in paths:
        windows = plan_windows(path, window_s, decode) if window_s > 0 else []
        if len(windows) > 1:
            units += [Unit(path, window) for window in windows]
        else:
            units.append(Unit(path))
    return units


@dataclass
class RecordingResult:
    """The outcome of one unit, as the manifest and the summary keep it."""

    recording: str
    household: str
    path: str
    status: str  # "complete" | "failed"
    unit: str = ""
    frames: int = 0
    detections: int = 0
    verdicts: dict[str, int] = field(default_factory=dict)
    unpaired: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    topics: dict[str, str] = field(default_factory=dict)
    config: str = ""
    skipped: bool = False


def expand_inputs(inputs: Iterable[Path]) -> list[Path]:
    """MCAP files, and folders searched recursively for *.mcap, in sorted order, each once."""
    found: list[Path] = []
    for item in inputs:
        item = Path(item)
        if item.is_dir():
            found.extend(sorted(item.rglob("*.mcap")))
        else:
            found.append(item)
    unique: dict[Path, None] = {}
    for path in found:
        unique.setdefault(path.resolve(), None)
    return list(unique)


def _plain(value: Any) -> Any:
    if is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in asdict(value).items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


def config_fingerprint(cfg: PipelineConfig) -> str:
    """A short hash of what determines outputs (Rerun mode aside)."""
    plain = _plain(cfg)
    plain.pop("threads", None)
    text = json.dumps(plain, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _manifest_path(out_dir: Path, household: str, recording: str) -> Path:
    return out_dir / MANIFEST / household / f"{recording}.json"


@dataclass(frozen=True)
class _UnitOutputs:
    """Every file a unit writes, each first as `<name>.tmp`, so that an interrupted unit leaves
    none of its own behind wherever it was stopped (opening a sink, writing, renaming, writing
    its manifest)."""

    detections: Path
    frames: Path
    rrd: Path | None  # mode save only
    manifest: Path

    def remove(self, finals: bool) -> None:
        """Delete the temporary files; with `finals` also the files in place and the manifest
        (once renaming has begun they are this run's, or an older run's that no longer match)."""
        for final in (self.detections, self.frames, self.rrd, self.manifest):
            if final is None:
                continue
            final.with_name(final.name + ".tmp").unlink(missing_ok=True)
            if finals:
                final.unlink(missing_ok=True)


def _unit_outputs(out_dir: Path, household: str, unit: str, rerun_mode: str) -> _UnitOutputs:
    detections, frames = ParquetSink.paths(out_dir, household, unit)
    rrd = out_dir / f"{unit}.rrd" if rerun_mode == "save" else None
    return _UnitOutputs(detections, frames, rrd, _manifest_path(out_dir, household, unit))


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    tmp.replace(path)


def completed_result(out_dir: Path, unit: Unit, cfg: PipelineConfig) -> RecordingResult | None:
    """The manifest's result for `unit` if it is complete under this configuration."""
    household = household_of(unit.path, [_Meta(read_metadata(unit.path))])
    entry = _manifest_path(out_dir, household, unit.name)
    if not entry.exists():
        return None
    result = RecordingResult(**json.loads(entry.read_text()))
    if result.status != "complete" or result.config != config_fingerprint(cfg):
        return None
    result.skipped = True
    return result


@dataclass(frozen=True, slots=True)
class _Meta:
    metadata: dict[str, str]


def run_recording(
    path: Path | Unit,
    out_dir: Path,
    cfg: PipelineConfig,
    resources: Resources,
    on_frame: Callable[[], None] | None = None,
) -> RecordingResult:
    """Run the graph over one unit (a recording, or a window of one) and write its outputs. Never
    raises for bad input: a unit that fails keeps what was readable (Parquet and .rrd) and reports
    its error."""
    unit = path if isinstance(path, Unit) else Unit(Path(path))
    path = unit.path
    if unit.window is not None:
        cfg = replace(cfg, decode=replace(cfg.decode, window=unit.window))
    report = RecordingReport(path)
    household = household_of(path, [_Meta(read_metadata(path))])
    result = RecordingResult(recording=path.stem, household=household, path=str(path), status="complete",
                             unit=unit.name, config=config_fingerprint(cfg))
    verdicts: Counter[str] = Counter()
    outputs = _unit_outputs(out_dir, household, unit.name, cfg.rerun.mode)
    logger = None
    sink = None
    committing = False  # renaming the unit's files into place has begun
    try:
        if cfg.rerun.mode != "off":
            from stages.log import RerunLogger

            logger = RerunLogger(cfg.rerun, path.stem, outputs.rrd)
        sink = ParquetSink(out_dir, household, unit.name, cfg.row_group_rows)
        try:
            for frame in build_frames(path, cfg, resources, report):
                if logger is not None:
                    frame = logger.log(frame)
                unpaired = {role: report.unpaired.get(topic, 0) for role, topic in report.topics.items()}
                sink.write(frame, unpaired)
                result.frames += 1
                if frame.detections is not None:
                    result.detections += len(frame.detections)
                    if frame.verdicts is not None:
                        verdicts.update(frame.verdicts.verdict)
                    else:
                        verdicts["unknown"] += len(frame.detections)
                if on_frame is not None:
                    on_frame()
        except RecordingError as error:
            result.status, result.error = "failed", str(error)
        except Exception as error:  # a stage failing on this unit's data: report it, keep what was written
            where = f"frame {result.frames}" if result.frames else "before the first frame"
            result.status = "failed"
            result.error = f"{path}: {type(error).__name__} in the pipe at {where}: {error}"
        committing = True
        sink.close()
        if logger is not None:
            logger.close(keep=True)
        result.verdicts = dict(verdicts)
        result.unpaired = dict(report.unpaired)
        result.warnings = list(report.warnings)
        result.topics = dict(report.topics)
        _write_atomic(outputs.manifest, json.dumps(asdict(result), indent=1))
    except BaseException:  # Ctrl-C, SystemExit, a sink failing: the unit is not done
        # What an earlier run completed stays until this one starts to replace it.
        if sink is not None:
            sink.discard()
        if logger is not None:
            logger.close(keep=False)
        outputs.remove(finals=committing)
        raise
    return result


@dataclass
class RunSummary:
    results: list[RecordingResult]

    @property
    def failed(self) -> list[RecordingResult]:
        return [r for r in self.results if r.status != "complete"]

    def text(self) -> str:
        verdicts: Counter[str] = Counter()
        unpaired: Counter[str] = Counter()
        for r in self.results:
            verdicts.update(r.verdicts)
            unpaired.update(r.unpaired)
        recordings = {r.path for r in self.results}
        lines = [
            f"recordings: {len(recordings)} in {len(self.results)} units ({len(self.failed)} failed, "
            f"{sum(r.skipped for r in self.results)} skipped as complete)",
            f"frames: {sum(r.frames for r in self.results)}",
            f"detections: {sum(r.detections for r in self.results)} "
            f"({', '.join(f'{k} {v}' for k, v in sorted(verdicts.items())) or 'none'})",
            f"unpaired messages: {', '.join(f'{k} {v}' for k, v in sorted(unpaired.items())) or 'none'}",
        ]
        warnings = [w for r in self.results for w in r.warnings]
        if warnings:
            lines.append(f"warnings ({len(warnings)}):")
            lines += [f"  {w}" for w in warnings[:20]]
            if len(warnings) > 20:
                lines.append(f"  ... and {len(warnings) - 20} more (see run.json)")
        if self.failed:
            lines.append(f"errors ({len(self.failed)}):")
            lines += [f"  {r.error}" for r in self.failed]
        return "\n".join(lines)


def run_local(
    units: list[Unit], out_dir: Path, cfg: PipelineConfig, progress: bool = True
) -> RunSummary:
    """One process, units in order."""
    from tqdm import tqdm

    set_threads(cfg.threads)
    resources = Resources(cfg)
    results = []
    with tqdm(unit="frame", disable=not progress, file=sys.stderr, dynamic_ncols=True) as bar:
        for unit in units:
            done = completed_result(out_dir, unit, cfg)
            if done is None:
                bar.set_postfix_str(unit.name)
                done = run_recording(unit, out_dir, cfg, resources, on_frame=lambda: bar.update(1))
            results.append(done)
    return RunSummary(results)


def set_threads(threads: int) -> None:
    """Torch and OpenCV threads for this process, so workers do not oversubscribe cores (the numba
    kernels are single-threaded)."""
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    import cv2

    cv2.setNumThreads(threads)
    try:
        import torch

        torch.set_num_threads(threads)
    except ImportError:
        pass


def write_run_json(out_dir: Path, inputs: list[Path], cfg: PipelineConfig, summary: RunSummary) -> None:
    payload = {
        "inputs": [str(p) for p in inputs],
        "config": _plain(cfg),
        "config_fingerprint": config_fingerprint(cfg),
        "recordings": [asdict(r) for r in summary.results],
    }
    _write_atomic(out_dir / "run.json", json.dumps(payload, indent=1, default=str))
