"""Benchmark: the whole pipe over a synthetic batch, recorded detections (issue 8's figures).

Prints frames/s per core with and without layout reuse, the scaling from 1 to 2 workers (wall time with
start-up, and steady state from the stage times measured inside the workers), and peak RSS of a short and
a 10x longer recording (memory must stay flat in recording length).

    python tools/bench_batch.py [--households 4] [--seconds 30] [--fps 10] [--rerun off] [--no-rss]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def run_pipe(inputs: list[Path], out: Path, *extra: str) -> tuple[float, int, int]:
    """(wall seconds, frames, peak RSS kB of the child) for one `python -m pipeline run`."""
    command = [sys.executable, "-m", "pipeline", "run", *map(str, inputs), "--out", str(out), "--no-progress",
               *extra]
    started = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    completed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1"})
    elapsed = time.perf_counter() - started
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if completed.returncode != 0:
        raise SystemExit(f"run failed:\n{completed.stdout}\n{completed.stderr}")
    frames = sum(r["frames"] for r in json.loads((out / "run.json").read_text())["recordings"])
    return elapsed, frames, max(peak, before)


def stage_ms(out: Path) -> dict[str, float]:
    """Mean wall ms per frame of each stage, from the frames table (start-up excluded)."""
    import polars as pl

    frames = pl.read_parquet(out / "frames" / "**" / "*.parquet")
    return {c.removesuffix("_ms"): float(frames[c].fill_null(0.0).mean()) for c in frames.columns
            if c.endswith("_ms")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--households", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--rerun", default="off")
    parser.add_argument("--rss-fps", type=float, default=2.0,
                        help="frame rate of the 1- and 10-minute recordings of the memory check")
    parser.add_argument("--no-rss", action="store_true", help="skip the memory check (minutes)")
    args = parser.parse_args()
    from recordings.synth import generate
    from recordings.synth.household import SynthConfig

    def generate_households(out: Path, households: int, seconds: float, fps: float, seed: int) -> list[Path]:
        return generate(out, SynthConfig(households=households, seconds=seconds, fps=fps, seed=seed,
                                         recording_max_s=seconds, progress=False))

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        batch = generate_households(tmp / "batch", households=args.households, seconds=args.seconds, fps=args.fps,
                                    seed=11)
        print(f"batch: {len(batch)} recordings, {args.households} households x {args.seconds:g} s at {args.fps:g} fps")
        rerun = ["--rerun", args.rerun]
        rows = []
        steady: list[float] = []  # frames/s from the frames table's stage times, 1 worker
        for label, extra in (("layout reuse (default)", []), ("no layout reuse", ["--no-layout-reuse"])):
            out = tmp / f"out_{len(rows)}"
            elapsed, frames, _ = run_pipe(batch, out, *rerun, *extra)
            rows.append((label, "1 worker", frames / elapsed))
            stages = stage_ms(out)
            per_frame = sum(stages.values())
            steady.append(1e3 / per_frame)
            print(f"{label:>24}, 1 worker: {frames / elapsed:7.1f} frames/s ({frames} frames, {elapsed:.1f} s,"
                  f" start-up included); steady state {1e3 / per_frame:6.1f} frames/s = "
                  + " + ".join(f"{k} {v:.2f}" for k, v in stages.items() if v > 0) + " ms")
        elapsed, frames, _ = run_pipe(batch, tmp / "out_w2", *rerun, "--workers", "2")
        # Steady state with 2 workers: each frame's stage times as measured inside its worker, both
        # workers busy while units remain (the batch's units are of equal length); start-up (a worker's
        # interpreter, imports, numba's cache, the model and its trace: once per worker, seconds) is
        # what the wall time adds to that.
        per_frame_2 = sum(stage_ms(tmp / "out_w2").values())
        steady_2 = 2 * 1e3 / per_frame_2
        print(f"{'layout reuse (default)':>24}, 2 workers: {frames / elapsed:7.1f} frames/s "
              f"(x{frames / elapsed / rows[0][2]:.2f} over 1 worker, start-up included); steady state "
              f"{steady_2:6.1f} frames/s = 2 x 1000 / {per_frame_2:.2f} ms "
              f"(x{steady_2 / steady[0]:.2f} over 1 worker's steady state)")
        if args.no_rss:
            return
        short = generate_households(tmp / "short", households=1, seconds=60, fps=args.rss_fps, seed=5)
        long = generate_households(tmp / "long", households=1, seconds=600, fps=args.rss_fps, seed=5)
        rss = []
        for name, inputs in (("1-minute", short), ("10-minute", long)):
            script = (f"import resource,subprocess,sys; subprocess.run([sys.executable,'-m','pipeline','run',"
                      f"*{[str(p) for p in inputs]!r},'--out',{str(tmp / ('rss_' + name))!r},'--no-progress',"
                      f"'--rerun',{args.rerun!r}],check=True,capture_output=True);"
                      f"print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
            peak_kb = int(subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True,
                                         check=True).stdout.strip())
            rss.append(peak_kb)
            print(f"peak RSS, {name} recording at {args.rss_fps:g} fps: {peak_kb / 1024:.0f} MiB")
        print(f"peak RSS ratio 10-minute / 1-minute: {rss[1] / rss[0]:.3f}")


if __name__ == "__main__":
    main()
