"""Benchmark of the planes stage: ms per 512x424 frame on one core, masked to walls and unmasked.

    python tools/bench_planes.py [--repeats 50] [--synth DIR] [--stage MCAP ...]

Frames: the ray-cast living room of the tests (Kinect v2 intrinsics, noise 1 mm at 1 m growing as z²) and
the real Kinect v2 room corner (ESANet sample). "walls" masks the synthetic frame by its wall labels (54 % of
the pixels) and the real one by the walls of an unmasked fit (no labels exist for it); "6 % walls" keeps a
band of wall pixels the size of the study's homes' walls (~6 % of the image). Numba is warmed up (and its
cache loaded) before timing; each figure is the median over the repeats of wall time, with the minimum, and
the median CPU time of this thread (robust to a shared machine). `fit` is `fit_planes` on precomputed
points; `frame` adds `depth_to_points_m` (what the stage does once per frame). Then prints, for the real
frames, the angles between the dominant planes and their RMS errors. With `--synth DIR` (households written
by `python -m pipeline synth`, with their `.layout.parquet` truth), also fits walls, floor and ceiling on
the truth labels of up to `--synth-frames` frames per recording and compares with the truth planes.
With `--stage MCAP ...`, also times the planes stage itself (walls, floor, ceiling, then the clutter
surfaces) on every 4th frame of those recordings, segmented by the shipped layout net (reuse off: every
frame fitted anew): as shipped, with the clutter surfaces growing beside holes only
(PlanesConfig.clutter_grow_behind_m = 0) and without growth (clutter_grow_m = 0), alternating in
blocks so that the host's swings hit all three alike.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from recordings.frame import Intrinsics  # noqa: E402
from recordings.geometry import depth_to_points_m  # noqa: E402
from stages.planes import PlanesConfig, fit_planes, warm_up  # noqa: E402
from stages.planes.scenes import living_room  # noqa: E402

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")


def timed(fn, repeats: int) -> tuple[float, float, float]:
    """-> (median wall ms, min wall ms, median thread CPU ms)."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        cpu, wall = time.thread_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.thread_time() - cpu)
    return float(np.median(walls) * 1e3), float(np.min(walls) * 1e3), float(np.median(cpus) * 1e3)


def esanet_depth_mm() -> np.ndarray:
    raw = cv2.imread(str(REAL / "esanet_kinect2" / "sample_depth.png"), cv2.IMREAD_UNCHANGED)
    return np.where((raw > 0) & (raw < 65535), np.round(raw / 10.0), 0).astype(np.uint16)  # 0.1 mm units


def band(mask: np.ndarray, share: float) -> np.ndarray:
    """The top rows of `mask` holding `share` of the image's pixels."""
    rows = np.cumsum(mask.sum(axis=1))
    out = mask.copy()
    out[np.searchsorted(rows, share * mask.size) + 1:] = False
    return out


def angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a.normal @ b.normal), 0.0, 1.0))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--synth", type=Path, default=None, metavar="DIR", help="synthesized households")
    parser.add_argument("--synth-frames", type=int, default=4, help="frames per recording (default %(default)s)")
    parser.add_argument("--stage", type=Path, nargs="*", default=[], metavar="MCAP",
                        help="recordings to time the planes stage on")
    args = parser.parse_args()
    cfg = PlanesConfig()
    intrinsics = Intrinsics.kinect2_depth()
    start = time.perf_counter()
    warm_up()
    print(f"warm-up (numba compile or cache load): {(time.perf_counter() - start) * 1e3:.0f} ms")

    room = living_room(noise_rms_at_1m_m=1e-3)
    frames = {"synthetic room": (room.depth_mm, room.labels == 1)}
    if REAL.is_dir():
        depth = esanet_depth_mm()
        points = depth_to_points_m(depth, intrinsics)
        everything = fit_planes(points, np.ones(depth.shape, bool), "unknown", cfg)
        walls = np.zeros(depth.shape, bool)
        for plane in everything:
            if abs(plane.normal[1]) < 0.35 and plane.pixels > 0.02 * depth.size:
                walls |= plane.mask
        frames["real corner (ESANet)"] = (depth, walls)

    print(f"{'frame':22s} {'mask':10s} {'px %':>5s} {'planes':>6s}   {'fit ms (min, cpu)':>22s}   "
          f"{'frame ms (min, cpu)':>22s}")
    for name, (depth, walls) in frames.items():
        points = depth_to_points_m(depth, intrinsics)
        for mask_name, mask in (("unmasked", np.ones(depth.shape, bool)), ("walls", walls),
                                ("6 % walls", band(walls, 0.06))):
            planes = fit_planes(points, mask, "wall", cfg)
            fit = timed(lambda: fit_planes(points, mask, "wall", cfg), args.repeats)
            frame = timed(lambda: fit_planes(depth_to_points_m(depth, intrinsics), mask, "wall", cfg), args.repeats)
            print(f"{name:22s} {mask_name:10s} {100 * mask.mean():5.1f} {len(planes):6d}   "
                  f"{fit[0]:6.2f} ({fit[1]:5.2f}, {fit[2]:5.2f})       {frame[0]:6.2f} ({frame[1]:5.2f}, {frame[2]:5.2f})")
    points_ms = timed(lambda: depth_to_points_m(room.depth_mm, intrinsics), args.repeats)
    print(f"depth_to_points_m alone: {points_ms[0]:.2f} ms (min {points_ms[1]:.2f})")
    if REAL.is_dir():
        report_real(cfg)
    if args.synth is not None:
        report_synth(args.synth, args.synth_frames, cfg)
    if args.stage:
        report_stage(args.stage, cfg)
    return 0


def report_stage(paths: list[Path], cfg: PlanesConfig) -> None:
    """The planes stage's ms per frame (every frame fitted anew) on layouts of recorded frames."""
    from dataclasses import replace

    from recordings.reader import DecodeConfig, RecordingReport, read_frames
    from stages.layout import LayoutConfig, LayoutModel, segment_layout
    from stages.planes import fit_planes_stage

    layout_cfg = replace(LayoutConfig(), reuse=False)
    model = LayoutModel.from_config(layout_cfg)
    frames = []
    for path in paths:
        decoded = read_frames(path, DecodeConfig(), RecordingReport(path))
        frames += [f for i, f in enumerate(segment_layout(decoded, model, layout_cfg)) if i % 4 == 0]
    variants = {"shipped": replace(cfg, reuse=False),
                "growth beside holes only": replace(cfg, reuse=False, clutter_grow_behind_m=0.0),
                "without growth": replace(cfg, reuse=False, clutter_grow_m=0.0)}
    times: dict[str, list[float]] = {name: [] for name in variants}
    for name, variant in variants.items():  # warm up
        list(fit_planes_stage(iter(frames[:2]), variant))
    for _ in range(3):
        for name, variant in variants.items():
            times[name] += [f.timings_ms["planes"] for f in fit_planes_stage(iter(frames), variant)]
    for name, ms in times.items():
        print(f"planes stage, {name}: median {np.median(ms):.2f} ms, mean {np.mean(ms):.2f} ms per frame "
              f"({len(frames)} frames x 3)")


def report_synth(root: Path, frames_per_recording: int, cfg: PlanesConfig) -> None:
    """Truth-label fits on synthesized households against their truth planes (those over 2 % of the pixels)."""
    import json

    import pyarrow.parquet as pq

    from recordings.reader import DecodeConfig, RecordingReport, read_frames

    angles, offsets, cpu_ms, rows_out = [], [], [], []
    missing = spurious = 0
    for path in sorted(root.rglob("*.mcap")):
        truth_path = path.with_suffix(".layout.parquet")
        if not truth_path.exists():
            continue
        truth_rows = {r["frame"]: r for r in pq.read_table(truth_path).to_pylist()}
        seen = 0
        for frame in read_frames(path, DecodeConfig(), RecordingReport(path)):
            if frame.index not in truth_rows or frame.depth_mm is None:
                continue
            row = truth_rows[frame.index]
            labels = cv2.imdecode(np.frombuffer(row["labels_png"], np.uint8), cv2.IMREAD_UNCHANGED)
            truth = json.loads(row["planes_json"])
            points = depth_to_points_m(frame.depth_mm, frame.depth_intrinsics)
            start = time.thread_time()
            planes = [p for c, name in enumerate(("wall", "floor", "ceiling"))
                      for p in fit_planes(points, labels == c + 1, name, cfg)]
            cpu_ms.append((time.thread_time() - start) * 1e3)
            for t in truth:
                if t["pixels"] <= 0.02 * labels.size:
                    continue
                normal = np.array(t["normal"])
                same = [p for p in planes if p.label == t["label"]]
                if not same:
                    missing += 1
                    continue
                best = min(same, key=lambda p: np.degrees(np.arccos(min(1.0, p.normal @ normal)))
                           + 100 * abs(p.offset_m - t["offset_m"]))
                angles.append(float(np.degrees(np.arccos(min(1.0, best.normal @ normal)))))
                offsets.append(abs(best.offset_m - t["offset_m"]) * 100)
            for p in planes:
                if p.pixels > 0.02 * labels.size and not any(
                        np.degrees(np.arccos(min(1.0, p.normal @ np.array(t["normal"])))) < 2
                        and abs(p.offset_m - t["offset_m"]) < 0.03 for t in truth):
                    spurious += 1
            rows_out.append(frame.index)
            seen += 1
            if seen >= frames_per_recording:
                break
    if not angles:
        print(f"\nsynth: no recordings with .layout.parquet truth under {root}")
        return
    a, o = np.array(angles), np.array(offsets)
    print(f"\nsynthesized households under {root}: {len(rows_out)} frames, {len(a)} truth planes over 2 % "
          f"matched, {missing} with no plane of their label, {spurious} fitted planes over 2 % matching no truth")
    print(f"  normal error deg: median {np.median(a):.2f}, 90th pct {np.percentile(a, 90):.2f}, max {a.max():.2f};"
          f" offset error cm: median {np.median(o):.2f}, 90th pct {np.percentile(o, 90):.2f}, max {o.max():.2f}")
    print(f"  three classes per frame, fit only: {np.median(cpu_ms):.1f} ms CPU (median)")


def report_real(cfg: PlanesConfig) -> None:
    """Angles between the dominant planes of the real frames, and their RMS errors."""
    print("\nreal frames: dominant planes (pixels, RMS mm, offset m) and the angles between them")
    nyu = Intrinsics(608, 456, 518.8579, 519.4696, 309.5824, 241.7362)
    cases = []
    depth = esanet_depth_mm()
    cases.append(("ESANet Kinect v2 corner, unmasked", depth_to_points_m(depth, Intrinsics.kinect2_depth()),
                  [("unknown", np.ones(depth.shape, bool))]))
    for index in (46, 687):
        depth = cv2.imread(str(REAL / "nyu_mirror3d" / "depth" / f"{index - 1}.png"), cv2.IMREAD_UNCHANGED)
        labels = cv2.imread(str(REAL / "nyu_labels13_ankurhanda" / "labels13" / f"new_nyu_class13_{index:04d}.png"),
                            cv2.IMREAD_UNCHANGED)[12:468, 16:624]
        cases.append((f"NYU #{index}, 13-class labels", depth_to_points_m(depth, nyu),
                      [("wall", labels == 12), ("floor", labels == 5)]))
    pcl = Intrinsics(640, 480, 525.0, 525.0, 320.0, 240.0)
    for path in sorted((REAL / "pcl_grabber_sequence").glob("*_depth.tiff")):
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        cases.append((f"PCL {path.name[6:28]}, unmasked", depth_to_points_m(depth, pcl),
                      [("unknown", np.ones(depth.shape, bool))]))
    for name, points, masks in cases:
        planes = [p for label, mask in masks for p in fit_planes(points, mask, label, cfg)]
        big = sorted((p for p in planes if p.pixels > 3000), key=lambda p: -p.pixels)[:5]
        print(f"  {name}: {len(planes)} planes")
        for i, p in enumerate(big):
            n = p.normal
            print(f"    [{i}] {p.label:7s} {p.pixels:6d} px  rms {p.rms_m * 1e3:5.1f} mm  d {p.offset_m:.2f} m  "
                  f"n ({n[0]:+.2f},{n[1]:+.2f},{n[2]:+.2f})")
        pairs = [f"{i}-{j} {angle_deg(a, b):.1f}" for (i, a), (j, b) in itertools.combinations(enumerate(big), 2)
                 if angle_deg(a, b) > 45]
        print("    angles > 45 deg: " + ", ".join(pairs))


if __name__ == "__main__":
    raise SystemExit(main())
