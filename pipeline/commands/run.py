"""`python -m pipeline run INPUT... --out DIR`: the whole pipe over MCAP recordings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.graph import PipelineConfig
from pipeline.run import expand_inputs, plan_units, run_local, write_run_json
from recordings.reader import DecodeConfig
from stages.log import RerunConfig


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="run the pipe over MCAP files or folders of them",
                              description=__doc__)
    p.add_argument("inputs", nargs="+", type=Path, metavar="INPUT", help="MCAP files or folders of them")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--detector", default="recorded", choices=["recorded", "fasterrcnn", "retinanet"],
                   help="recorded: the recording's /detections (default); or a torchvision model")
    p.add_argument("--weights", type=Path, help="detector weights file (torchvision backends)")
    p.add_argument("--device", default="cpu", help="torch device for models (cpu, cuda)")
    p.add_argument("--classes", default="", help="keep only these detection class ids (comma separated)")
    p.add_argument("--input-size", type=int, default=540, help="detector input short side in px (torchvision backends)")
    p.add_argument("--batch-size", type=int, default=4, help="frames per detector batch (torchvision backends)")
    p.add_argument("--no-layout", action="store_true", help="skip the layout stage (and planes, verdicts)")
    p.add_argument("--layout-weights", type=Path, help="layout U-Net weights (default: the shipped ones)")
    p.add_argument("--no-layout-reuse", action="store_true",
                   help="segment every frame, even when the room's depth has not changed")
    p.add_argument("--rule", default="extent", choices=["extent", "infinite"],
                   help="extent: only wall planes the line of sight crosses within their extent count "
                        "(default); infinite: the paper's rule, every wall plane infinite")
    p.add_argument("--no-opening-check", action="store_true",
                   help="extent rule: keep 'reflected' for people whose floor continues into the room "
                        "(seen through a door), see ClassifyConfig.opening_check")
    p.add_argument("--no-clutter-check", action="store_true",
                   help="fit no planes to furniture fronts (wardrobe doors) and do not call people seen within "
                        "them reflected, see ClassifyConfig.clutter_check")
    p.add_argument("--no-framed-border", action="store_true",
                   help="framed check: never let the top, left or right border of the picture close one side of "
                        "the region behind a person (a mirror cut off by the field of view), see "
                        "ClassifyConfig.framed_picture_border")
    p.add_argument("--no-mirror-image-check", action="store_true",
                   help="leave `unknown` a box without depth where a real person's mirror image across a wall "
                        "falls, see ClassifyConfig.mirror_image_check")
    p.add_argument("--smooth-window", type=int, default=9,
                   help="smooth verdicts along each track over this many frames (majority); 0: off (default 9)")
    p.add_argument("--smooth-trailing", action="store_true",
                   help="smooth over the last --smooth-window frames only (a stream that cannot wait); by default "
                        "the window is centred on the frame and frames are held back half of it")
    p.add_argument("--no-track-fill", action="store_true",
                   help="keep `unknown` where the depth does not see a tracked detection, instead of its "
                        "track's last known verdict (ClassifyConfig.track_fill)")
    p.add_argument("--rerun", default="save", help="save (DIR/<recording>.rrd) | spawn | connect[=URL] | off")
    p.add_argument("--rerun-heavy-every", type=int, default=1,
                   help="log images and point clouds every N-th frame (and on reflected/unknown frames)")
    p.add_argument("--rerun-batch-frames", type=int, default=32,
                   help="frames gathered before they go to Rerun as columns (a viewer sees them this many "
                        "frames late); 1: each frame as it comes")
    p.add_argument("--point-budget", type=int, default=5_000, help="most points logged per frame")
    p.add_argument("--engine", default="local", choices=["local", "ray"], help="where recordings run")
    p.add_argument("--workers", type=int, default=1, help="worker processes (local engine)")
    p.add_argument("--address", default=None, help="Ray cluster address (ray engine); default: start one locally")
    p.add_argument("--threads", type=int, default=1, help="torch and OpenCV threads per worker")
    p.add_argument("--window-s", type=float, default=600.0,
                   help="cut recordings longer than this into windows at chunk boundaries, one unit of work "
                        "each (outputs <recording>.wNNNN.*); 0: never")
    p.add_argument("--pair-tolerance-ms", type=float, default=20.0, help="depth/color stamp pairing tolerance")
    for role in ("depth", "color", "depth-info", "color-info", "tf", "detections"):
        p.add_argument(f"--{role}-topic", default=None, help=f"{role} topic (default: iai_kinect2's, or found)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def build_config(args: argparse.Namespace) -> PipelineConfig:
    decode = DecodeConfig(
        depth_topic=args.depth_topic,
        color_topic=args.color_topic,
        depth_info_topic=args.depth_info_topic,
        color_info_topic=args.color_info_topic,
        tf_topic=args.tf_topic,
        detections_topic=args.detections_topic,
        read_detections=args.detector == "recorded",
        detection_classes=tuple(c for c in args.classes.split(",") if c),
        pair_tolerance_ns=int(args.pair_tolerance_ms * 1e6),
    )
    detector = None
    if args.detector != "recorded":
        from stages.detect import DetectConfig

        detector = DetectConfig(backend=args.detector, weights=args.weights, device=args.device,
                                classes=tuple(c for c in args.classes.split(",") if c),
                                input_size=args.input_size, batch_size=args.batch_size)
    layout = planes = classify = None
    if not args.no_layout:
        from stages.classify import ClassifyConfig
        from stages.layout import LayoutConfig
        from stages.planes import PlanesConfig

        layout = LayoutConfig(weights=str(args.layout_weights) if args.layout_weights else None, device=args.device,
                              reuse=not args.no_layout_reuse)
        planes = PlanesConfig(fit_clutter=not args.no_clutter_check)
        classify = ClassifyConfig(rule=args.rule, smooth_window=args.smooth_window,
                                  smooth_centred=not args.smooth_trailing, track_fill=not args.no_track_fill,
                                  opening_check=not args.no_opening_check,
                                  framed_picture_border=not args.no_framed_border,
                                  clutter_check=not args.no_clutter_check,
                                  mirror_image_check=not args.no_mirror_image_check)
    rerun = RerunConfig(mode=args.rerun, point_budget=args.point_budget, heavy_every=args.rerun_heavy_every,
                        batch_frames=args.rerun_batch_frames)
    return PipelineConfig(decode=decode, detector=detector, layout=layout, planes=planes, classify=classify,
                          rerun=rerun, threads=args.threads)


def main(args: argparse.Namespace) -> int:
    cfg = build_config(args)
    paths = expand_inputs(args.inputs)
    if not paths:
        print(f"no MCAP files in {', '.join(map(str, args.inputs))}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    units = plan_units(paths, args.window_s, cfg.decode)
    if args.engine == "ray" or args.workers > 1:
        from pipeline.engines import run_parallel

        summary = run_parallel(units, args.out, cfg, engine=args.engine, workers=args.workers,
                               address=args.address, progress=not args.no_progress)
    else:
        summary = run_local(units, args.out, cfg, progress=not args.no_progress)
    write_run_json(args.out, paths, cfg, summary)
    print(summary.text())
    print(f"results: {args.out / 'detections'}, {args.out / 'frames'}"
          + (f", {args.out}/<recording>.rrd" if cfg.rerun.mode == "save" else ""))
    return 1 if summary.failed else 0
