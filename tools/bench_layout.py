"""Layout stage speed: ms per frame for both stages of the net on one CPU core.

    python tools/bench_layout.py [--weights W.pt] [--frames 100] [--threads 1] [--device cpu]

Times `LayoutModel.predict` on real-looking depth (box rooms rendered here, Kinect v2 512x424),
end to end: features (pooling, normals), stage one and stage two, the bilinear upsampling of
the three heat maps to 424x512, the ceiling-crease refinement and the ceiling-facing check; then the
same without the upsampling, the net alone, the features alone, the crease alone, the facing check
alone, and the reuse check of
`segment_layout` on a still camera. Prints wall-clock medians and 90th percentiles
and the process's CPU time per call (on a shared machine the wall time includes waiting for a
core; the CPU time is the work one core does), with the load average at the start.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from recordings.frame import Frame, Intrinsics, Transform  # noqa: E402
from stages.layout.boxroom import random_room, render  # noqa: E402
from stages.layout.crease import refine_ceiling_crease  # noqa: E402
from stages.layout.facing import relabel_upright_ceiling  # noqa: E402
from stages.layout.features import batch_features  # noqa: E402
from stages.layout.stage import LayoutConfig, LayoutModel, segment_layout  # noqa: E402


CPU_MS: list[list[float]] = []  # CPU time of the calls last timed


def timed(fn, repeats: int) -> list[float]:
    """Wall ms per call; the CPU ms of this process per call go to CPU_MS (on a machine shared
    with other work, CPU time is the better measure of what one core spends)."""
    times, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
        cpu.append((time.process_time() - start_cpu) * 1e3)
    CPU_MS.append(cpu)
    return times


def report(name: str, times_ms: list[float], cpu_ms: list[float] | None = None) -> None:
    q90 = statistics.quantiles(times_ms, n=10)[-1] if len(times_ms) > 2 else max(times_ms)
    cpu = f"   CPU median {statistics.median(cpu_ms):6.2f} ms" if cpu_ms else ""
    print(f"{name:<46} wall median {statistics.median(times_ms):6.2f} ms   p90 {q90:6.2f} ms{cpu}   ({len(times_ms)} runs)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=Path, default=None)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    parser.add_argument("--batch", type=int, default=1, help="frames per predict call (cuda)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)  # the upsampling: one core means one thread
    model = LayoutModel.load(args.weights, args.device, args.threads)
    intrinsics = Intrinsics.kinect2_depth()
    rng = np.random.default_rng(0)
    depths = np.stack([render(random_room(rng), intrinsics, rng)[0] for _ in range(8)])
    print(f"load average: {' '.join(f'{v:.1f}' for v in __import__('os').getloadavg())}  "
          f"weights: {args.weights or 'shipped'}  architecture: {model.net_config.architecture}  "
          f"widths: {model.net_config.widths}  features: {model.net_config.features}  threads: {torch.get_num_threads()}  device: {args.device}")
    for _ in range(10):  # warm up
        model.predict(depths[:1], intrinsics)
    count = args.frames
    wall = timed(lambda: model.predict(depths[: args.batch], intrinsics, args.batch), count)
    report(f"predict, batch {args.batch} (per frame, all of it)", [t / args.batch for t in wall],
           [t / args.batch for t in CPU_MS[-1]])
    report("predict at working resolution (no upsampling)",
           timed(lambda: model.predict_working(depths[:1], intrinsics), count), CPU_MS[-1])
    feature_set = model.net_config.features
    features = torch.from_numpy(batch_features(depths[:1], intrinsics, feature_set=feature_set)).to(model.device)
    if model.device.type == "cpu":
        features = features.contiguous(memory_format=torch.channels_last)

    frozen = model._frozen_for(features)  # what predict runs: traced, frozen

    def net_only() -> None:
        with torch.inference_mode():
            frozen(features)

    def net_eager() -> None:
        with torch.inference_mode():
            model.net(features)

    report("net alone (both stages, frozen as in predict)", timed(net_only, count), CPU_MS[-1])
    report("net alone (both stages, eager)", timed(net_eager, count), CPU_MS[-1])
    report("features alone", timed(lambda: batch_features(depths[:1], intrinsics, feature_set=feature_set), count), CPU_MS[-1])
    heatmaps = model.predict(depths[:1], intrinsics)[0]  # refined once: the repeats find nothing to move
    report("ceiling crease alone (the same work)", timed(lambda: refine_ceiling_crease(heatmaps, depths[0]), count),
           CPU_MS[-1])
    report("ceiling facing alone (the same work)",
           timed(lambda: relabel_upright_ceiling(heatmaps, depths[0], intrinsics), count), CPU_MS[-1])
    frame = Frame("bench", "bench", 0, 0, 0, depths[0], None, intrinsics, Intrinsics.kinect2_color(), Transform.identity())
    frames = [frame] * (count + 1)
    out = list(segment_layout(frames, model, LayoutConfig(threads=args.threads)))
    reused = [f.timings_ms["layout"] for f in out[1:] if f.layout_reused]
    if reused:
        report("segment_layout, reused frame (still camera)", reused)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
