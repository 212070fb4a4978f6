"""Engines: local workers and Ray give the outputs of one process; a killed run resumes exactly."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest

from pipeline.cli import main
from tests.conftest import ROOT, write_recording


@pytest.fixture
def batch(tmp_path: Path) -> Path:
    for household in ("h01", "h02", "h03"):
        for seq in range(2):
            write_recording(tmp_path / "in" / household / f"{household}_{seq:02d}.mcap",
                            "ros2" if seq == 0 else "ros1", frames=6 + seq,
                            detection_counts=[(i + seq) % 3 for i in range(6 + seq)])
    return tmp_path / "in"


def outputs(out: Path) -> tuple[pl.DataFrame, pl.DataFrame]:
    detections = pl.read_parquet(out / "detections" / "**" / "*.parquet").sort("recording", "frame", "detection")
    frames = pl.read_parquet(out / "frames" / "**" / "*.parquet").sort("recording", "frame")
    timing = [c for c in frames.columns if c.endswith("_ms")]
    return detections, frames.drop(timing)


def run(batch: Path, out: Path, *extra: str) -> int:
    return main(["run", str(batch), "--out", str(out), "--no-layout", "--no-progress", "--rerun", "off", *extra])


def test_local_workers_match_one_process(batch: Path, tmp_path: Path) -> None:
    assert run(batch, tmp_path / "one") == 0
    assert run(batch, tmp_path / "two", "--workers", "2") == 0
    one, two = outputs(tmp_path / "one"), outputs(tmp_path / "two")
    assert one[0].equals(two[0]) and one[1].equals(two[1])
    assert sorted(p.name for p in (tmp_path / "two" / "detections").iterdir()) == ["h01", "h02", "h03"]


def test_ray_engine_matches_one_process(batch: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    assert run(batch, tmp_path / "one") == 0
    assert run(batch, tmp_path / "ray", "--engine", "ray", "--workers", "2") == 0
    one, on_ray = outputs(tmp_path / "one"), outputs(tmp_path / "ray")
    assert one[0].equals(on_ray[0]) and one[1].equals(on_ray[1])


def test_killed_run_resumes_to_identical_outputs(batch: Path, tmp_path: Path) -> None:
    assert run(batch, tmp_path / "clean") == 0
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "pipeline", "run", str(batch), "--out", str(out), "--no-layout",
               "--no-progress", "--rerun", "save"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for delay_s in (1.5, 2.5):
        process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        time.sleep(delay_s)
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert subprocess.run(command, cwd=ROOT, env=env, capture_output=True).returncode == 0
    clean, resumed = outputs(tmp_path / "clean"), outputs(out)
    assert clean[0].equals(resumed[0]) and clean[1].equals(resumed[1])
    assert not list(out.rglob("*.tmp"))


def test_windows_of_a_long_recording_give_the_rows_of_the_whole(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "in" / "h01" / "long.mcap", frames=40, chunk_size=600_000,
                           detection_counts=[i % 4 for i in range(40)])
    assert run(path.parent, tmp_path / "whole", "--window-s", "0") == 0
    assert run(path.parent, tmp_path / "windows", "--window-s", "0.5", "--workers", "2") == 0
    files = sorted(p.name for p in (tmp_path / "windows" / "detections" / "h01").iterdir())
    assert len(files) >= 4 and files[0] == "long.w0000.parquet"
    whole, windowed = outputs(tmp_path / "whole"), outputs(tmp_path / "windows")
    assert whole[0].equals(windowed[0]) and whole[1].equals(windowed[1])


@pytest.mark.parametrize(("module", "owner", "name"), [
    ("stages.log", "RerunLogger", "__init__"), ("pipeline.parquet_sink", "ParquetSink", "__init__"),
    ("pipeline.parquet_sink", "ParquetSink", "close"), ("stages.log", "RerunLogger", "close"),
    ("pipeline.run", None, "_write_atomic")])
def test_an_interrupt_just_after_any_step_of_a_unit_leaves_none_of_it(
        module: str, owner: str | None, name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C can land between any two bytecodes: after the sink opens its files, after they are
    renamed, after the manifest is written. Whichever, the unit is not done and nothing of it stays."""
    recording = write_recording(tmp_path / "in" / "h01" / "r.mcap", frames=3, detection_counts=[1, 2, 0])
    target = importlib.import_module(module)
    if owner is not None:
        target = getattr(target, owner)
    original = getattr(target, name)
    calls: list[int] = []

    def then_interrupted(*args: object, **kwargs: object) -> object:
        value = original(*args, **kwargs)
        calls.append(1)
        if len(calls) == 1:  # the first time only: cleaning up calls close again
            raise KeyboardInterrupt
        return value

    monkeypatch.setattr(target, name, then_interrupted)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        main(["run", str(recording.parent), "--out", str(out), "--no-layout", "--no-progress", "--rerun", "save"])
    assert calls and [p for p in out.rglob("*") if p.is_file()] == []


def test_an_interrupt_before_renaming_keeps_what_an_earlier_run_completed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Rerunning a unit under another configuration replaces its files only once renaming begins:
    Ctrl-C while the new run writes leaves the earlier run's files and manifest as they were."""
    import pipeline.parquet_sink as parquet_sink

    recording = write_recording(tmp_path / "in" / "h01" / "r.mcap", frames=3, detection_counts=[1, 2, 0])
    out = tmp_path / "out"
    base = ["run", str(recording.parent), "--out", str(out), "--no-layout", "--no-progress", "--rerun", "off"]
    assert main(base) == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != "run.json"}
    assert any(p.suffix == ".parquet" for p in before) and any(p.suffix == ".json" for p in before)
    original = parquet_sink.ParquetSink.write

    def interrupted(*args: object, **kwargs: object) -> None:
        original(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(parquet_sink.ParquetSink, "write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        main([*base, "--pair-tolerance-ms", "7"])  # another configuration: the unit is redone
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != "run.json"}
    assert after == before


def test_ctrl_c_keeps_finished_units_and_discards_the_partial_one(tmp_path: Path) -> None:
    # Units long enough (40 frames each) that the five after the first cannot all finish between
    # the first unit's manifest appearing and the signal landing (with 6-frame units they could).
    batch = tmp_path / "in"
    for household in ("h01", "h02", "h03"):
        for seq in range(2):
            write_recording(batch / household / f"{household}_{seq:02d}.mcap", frames=40,
                            detection_counts=[i % 3 for i in range(40)])
    out = tmp_path / "interrupted"
    command = [sys.executable, "-m", "pipeline", "run", str(batch), "--out", str(out), "--no-layout",
               "--no-progress", "--rerun", "save"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list((out / "manifest").rglob("*.json")):
        time.sleep(0.05)  # until the first unit is complete
    assert process.poll() is None, "the run ended before it could be interrupted"
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) != 0
    assert not list(out.rglob("*.tmp"))  # the partial unit left nothing behind
    done = sorted(p.stem for p in (out / "manifest").rglob("*.json"))
    assert 1 <= len(done) < 6
    written = sorted(p.stem for p in (out / "detections").rglob("*.parquet"))
    assert written == done  # every finished unit kept, and only those
