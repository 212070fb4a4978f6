"""`python -m pipeline train-layout --shards DIR --out W.pt`: train a layout net.

Trains the two-stage layout U-Net (or, with `--arch single`, the one-U-Net ablation) on npz
shards of depth and layout labels (the synthetic living-lab's training shards, or box rooms made
here with `--boxrooms N`), with tilt/range/noise/holes augmentation, reproducibly from `--seed`
(a fixed number of steps). Writes the weights (torch.load(weights_only=True)), a JSON-lines log
(W.log.jsonl) and a training curve (W.curve.png).

Example (the shipped weights' exact commands are in docs/layout_README.md):
    python -m pipeline synth --training 1536 --seed 7 --out shards
    python -m pipeline train-layout --shards shards --out stages/weights/layout_two_stage.pt --steps 2400
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stages.layout.features import FEATURE_SETS
from stages.layout.training import AugmentConfig, TrainConfig

_DEFAULTS = TrainConfig(shards=(), out="")


def add_parser(subparsers) -> None:
    """Add the `train-layout` subcommand."""
    p = subparsers.add_parser(
        "train-layout",
        help="train the layout U-Net (two-stage or single) on depth/label shards",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--shards", nargs="*", default=[], metavar="PATH", help="npz shard files or folders")
    p.add_argument("--boxrooms", type=int, default=0, metavar="N",
                   help="first render N random box rooms into --boxroom-dir and train on them too")
    p.add_argument("--boxroom-dir", type=Path, default=Path("boxrooms"), metavar="DIR",
                   help="where --boxrooms shards go (reused if already complete; default %(default)s)")
    p.add_argument("--boxroom-seed", type=int, default=1, help="seed of the box rooms (default %(default)s)")
    p.add_argument("--out", type=Path, required=True, metavar="W.pt", help="weights to write")
    p.add_argument("--arch", choices=["two_stage", "single"], default=_DEFAULTS.architecture)
    p.add_argument("--features", choices=list(FEATURE_SETS), default=_DEFAULTS.features,
                   help="input feature set: v1, the 6 scale-free channels; v2, those plus the metric "
                        "plane offset |n.X| (default %(default)s)")
    p.add_argument("--widths", default=",".join(map(str, _DEFAULTS.widths)), metavar="W0,W1,...",
                   help="U-Net channels per level (default %(default)s)")
    p.add_argument("--steps", type=int, default=_DEFAULTS.steps, help="default %(default)s")
    p.add_argument("--batch-size", type=int, default=_DEFAULTS.batch_size, help="default %(default)s")
    p.add_argument("--lr", type=float, default=_DEFAULTS.learning_rate, help="peak learning rate (default %(default)s)")
    p.add_argument("--topology-weight", type=float, default=_DEFAULTS.topology_weight,
                   help="weight of the topology-aware loss term, 0 = off (default %(default)s)")
    p.add_argument("--seed", type=int, default=_DEFAULTS.seed, help="default %(default)s")
    p.add_argument("--threads", type=int, default=_DEFAULTS.threads, help="torch threads (default %(default)s)")
    p.add_argument("--val-scenes", type=int, default=_DEFAULTS.val_scenes, help="default %(default)s")
    p.add_argument("--val-every", type=int, default=_DEFAULTS.val_every, help="default %(default)s")
    p.add_argument("--max-minutes", type=float, default=_DEFAULTS.max_minutes, help="default %(default)s")
    p.add_argument("--tilt-deg", type=float, default=AugmentConfig().tilt_deg, help="default %(default)s")
    p.add_argument("--flip", type=float, default=AugmentConfig().flip_probability, metavar="P",
                   help="chance that a sample is flipped left to right (default %(default)s)")
    p.add_argument("--no-augment", action="store_true", help="train without augmentation")
    p.add_argument("--intrinsics", default=None, metavar="fx,fy,cx,cy",
                   help="the shards' depth camera (default: Kinect v2 nominal)")
    p.add_argument("--log", type=Path, default=None, help="training log (default: OUT with .log.jsonl)")
    p.add_argument("--curve", type=Path, default=None, help="curve PNG (default: OUT with .curve.png)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    shards = [str(s) for s in args.shards]
    if args.boxrooms > 0:
        from stages.layout.boxroom import write_box_room_shards

        existing = sorted(args.boxroom_dir.glob(f"boxrooms_{args.boxroom_seed}_*.npz"))
        expected = -(-args.boxrooms // 256)
        if len(existing) != expected:
            print(f"rendering {args.boxrooms} box rooms into {args.boxroom_dir} ...", flush=True)
            write_box_room_shards(args.boxroom_dir, args.boxrooms, args.boxroom_seed)
        shards.extend(str(p) for p in sorted(args.boxroom_dir.glob(f"boxrooms_{args.boxroom_seed}_*.npz")))
    if not shards:
        print("train-layout: give --shards and/or --boxrooms", file=sys.stderr)
        return 2
    try:
        widths = tuple(int(w) for w in args.widths.split(","))
        intrinsics = tuple(float(v) for v in args.intrinsics.split(",")) if args.intrinsics else None
        if intrinsics is not None and len(intrinsics) != 4:
            raise ValueError
    except ValueError:
        print("train-layout: --widths must be integers and --intrinsics four numbers", file=sys.stderr)
        return 2
    augment = AugmentConfig(tilt_deg=args.tilt_deg, flip_probability=args.flip)
    if args.no_augment:
        augment = AugmentConfig(tilt_deg=0, range_scale=(1.0, 1.0), max_range_mm=(1e9, 1e9),
                                noise_gain=(0.0, 0.0), holes=0, dropout=0.0)
    cfg = TrainConfig(
        shards=tuple(shards),
        out=str(args.out),
        architecture=args.arch,
        widths=widths,
        features=args.features,
        steps=args.steps,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        topology_weight=args.topology_weight,
        seed=args.seed,
        threads=args.threads,
        val_scenes=args.val_scenes,
        val_every=args.val_every,
        max_minutes=args.max_minutes,
        intrinsics=intrinsics,  # type: ignore[arg-type]
        log=str(args.log) if args.log else None,
        curve=str(args.curve) if args.curve else None,
        augment=augment,
    )
    try:
        from stages.layout.training import train_layout

        summary = train_layout(cfg)
    except (FileNotFoundError, ValueError) as error:
        print(f"train-layout: {error}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({summary['steps_done']} steps, {summary['minutes']} min)")
    return 0
