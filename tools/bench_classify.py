"""Benchmark: registration + verdict (the classify stage) per frame, one core.

    python tools/bench_classify.py [--frames 400] [--people 2] [--set FIELD=VALUE ...]

Scenes are the hand-built Kinect v2 rooms of stages/classify/scenes.py (512x424 depth, 1080p
color boxes): a wall with a mirror, real people in front and their reflections. Prints ms per
frame for
- `core`: classify_frame with the frame's walls already prepared (a reused layout),
- `core+walls`: the same, preparing the walls from the planes every frame (planes refitted),
- `stage`: the classify() generator (adds the tracker and the Frame bookkeeping),
- `numpy`: the numpy reference path instead of the numba kernel, for comparison.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from recordings.frame import Detections, Frame  # noqa: E402
from pipeline.cli_args import with_overrides  # noqa: E402
from recordings.registration import registration_for  # noqa: E402
from stages.classify import ClassifyConfig, WallSet, classify, classify_frame  # noqa: E402
from stages.classify.scenes import build_scene, wall_z  # noqa: E402


def mirror_scene(people: int, seed: int):
    """A wall at 3.2 m with a 3.2 m wide mirror; `people` (1 or 2) real people near the camera,
    left and right, each with its reflection visible in the mirror (not occluded by them)."""
    rng = np.random.default_rng(seed)
    wall_m, (x0, x1, y0, y1) = 3.2, (-1.6, 1.6, -1.0, 0.6)
    quads = [
        wall_z(wall_m, (-4, 4), (-1.6, y0)), wall_z(wall_m, (-4, 4), (y1, 1.6)),
        wall_z(wall_m, (-4, x0), (y0, y1)), wall_z(wall_m, (x1, 4), (y0, y1)),
        wall_z(2 * wall_m + 0.5, (-8, 8), (-4, 4), "other"),
    ]
    real = [(side * float(rng.uniform(0.7, 0.9)), 0.2, float(rng.uniform(1.4, 1.8)))
            for side in (-1, 1)[:people]]
    reflected = [(x, y, 2 * wall_m - z) for x, y, z in real]
    return build_scene(quads, [[0, 1, 2, 3]], real + reflected)


def time_per_frame(run, frames: int) -> tuple[float, float, float]:
    """-> (median wall ms, p90 wall ms, median thread-CPU ms); on a shared machine the CPU time
    is the steadier figure (it leaves out time spent waiting for a core)."""
    wall, cpu = [], []
    for i in range(frames):
        start, start_cpu = time.perf_counter(), time.thread_time()
        run(i)
        wall.append((time.perf_counter() - start) * 1e3)
        cpu.append((time.thread_time() - start_cpu) * 1e3)
    wall.sort()
    return statistics.median(wall), wall[int(0.9 * (len(wall) - 1))], statistics.median(cpu)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--people", type=int, default=2, choices=(1, 2),
                        help="real people (each also reflected)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a ClassifyConfig field (e.g. opening_check=False), repeatable")
    args = parser.parse_args()
    cfg = with_overrides(ClassifyConfig(), args.set)
    scenes = [mirror_scene(args.people, seed) for seed in range(8)]
    scene = scenes[0]
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    walls = [WallSet.from_planes(s.planes, cfg) for s in scenes]
    classify_frame(scene.depth_mm, scene.boxes, scene.planes, registration, cfg)  # compile the kernel

    def core(i: int) -> None:
        s = scenes[i % len(scenes)]
        classify_frame(s.depth_mm, s.boxes, s.planes, registration, cfg, walls[i % len(scenes)])

    def core_walls(i: int) -> None:
        s = scenes[i % len(scenes)]
        classify_frame(s.depth_mm, s.boxes, s.planes, registration, cfg)

    def numpy_path(i: int) -> None:
        s = scenes[i % len(scenes)]
        classify_frame(s.depth_mm, s.boxes, s.planes, registration, cfg, walls[i % len(scenes)], kernel=False)

    frames = [
        Frame("bench", "bench", i, i, i, s.depth_mm, None, s.depth_intrinsics, s.color_intrinsics,
              s.color_from_depth, Detections(s.boxes, np.ones(len(s.boxes), np.float32),
                                             ("person",) * len(s.boxes)), planes=s.planes)
        for i, s in enumerate(scenes[i % len(scenes)] for i in range(args.frames))
    ]
    start = time.perf_counter()
    out = list(classify(iter(frames), cfg))
    stage_ms = (time.perf_counter() - start) * 1e3 / len(frames)
    stage_timings = sorted(f.timings_ms["classify"] for f in out)

    boxes = len(scene.boxes)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"classify, {boxes} boxes per frame ({args.people} real + {args.people} reflected), "
          f"512x424 depth, one core, {args.frames} frames")
    for name, run in (("core", core), ("core+walls", core_walls), ("numpy", numpy_path)):
        median, p90, cpu = time_per_frame(run, args.frames)
        print(f"  {name:11s} {median:6.3f} ms/frame median wall, {p90:6.3f} p90; "
              f"{cpu:6.3f} ms CPU median")
    print(f"  {'stage':11s} {statistics.median(stage_timings):6.3f} ms/frame median "
          f"(timings_ms), {stage_ms:6.3f} mean wall incl. generator")
    correct = sum(v == ("real",) * args.people + ("reflected",) * args.people
                  for v in (f.verdicts.verdict for f in out))
    print(f"  verdicts as built (real first, then reflections): {correct}/{len(out)} frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
