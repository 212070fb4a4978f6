"""Training of the layout nets on depth/label shards, with augmentation, reproducible from a seed.

Shards are npz files with depth_mm (N, H, W) uint16, labels (N, H, W) uint8 (0 other, 1 wall,
2 floor, 3 ceiling) and optionally clutter (N, H, W) bool: what
`recordings.synth.training.write_training_shards` and `stages.layout.boxroom.write_box_room_shards`
write. Run it as `python -m pipeline train-layout --shards DIR ... --out W.pt`.

Each scene is pooled once to the working resolution exactly as at inference (`features.pool_depth`:
the mean valid depth and the valid fraction of each 4x4 cell); augmentation (`augment`) then works
on those cells, 16x cheaper than on pixels, per sample:
- tilt: a rotation of the camera about its centre (pitch and roll), applied exactly: cells are
  re-projected through K R K^-1 and their depth re-computed as the rotated point's z;
- range: the depth scaled by a factor (a bigger or smaller room of the same shape), then readings
  beyond a sensor range drawn per sample dropped;
- noise: extra Gaussian noise growing with z squared, like the sensor's (divided by the square root
  of the cell's valid pixels, as it is for a mean);
- holes: random elliptic blobs with no depth, and pixels dropped at random (fewer valid per cell);
- flip (off unless `flip_probability` > 0): the cells flipped left to right, with the camera's
  principal point flipped (cx -> W - 1 - cx) for the features: the view of the room mirrored.

Training runs a fixed number of steps (so a seed gives the same weights); `max_minutes` only guards.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import torch

from recordings.frame import Intrinsics
from stages.layout.features import (
    MIN_CELL_VALID_FRACTION,
    cell_rays,
    pool_depth,
    pooled_features,
    working_shape,
)
from stages.layout.loss import LayoutLoss, LossWeights
from stages.layout.model import NetConfig, build_net, parameter_count
from stages.layout.stage import save_weights


@dataclass(frozen=True, slots=True)
class AugmentConfig:
    """Per-sample augmentation ranges."""

    tilt_deg: float = 6.0
    """Pitch and roll of the camera, each uniform in +-tilt_deg."""
    range_scale: tuple[float, float] = (0.8, 1.25)
    """Depth scale factor, log-uniform in this range."""
    max_range_mm: tuple[float, float] = (4500.0, 8000.0)
    """Readings beyond a limit drawn uniformly from this range are dropped."""
    noise_gain: tuple[float, float] = (0.0, 2.0)
    """Extra noise sigma = gain * 1.5 mm * z_m**2, gain uniform in this range."""
    holes: int = 6
    """Up to this many elliptic holes per sample."""
    dropout: float = 0.04
    """Up to this fraction of pixels dropped at random."""
    flip_probability: float = 0.0
    """Chance that a sample is flipped left to right (0: never, and nothing is drawn for it, so a
    seed gives the weights it gave before the option existed)."""


@dataclass(frozen=True, slots=True)
class TrainConfig:
    """A training run of a layout net."""

    shards: tuple[str, ...]
    """npz shard files or folders of them."""
    out: str
    """Where the weights go."""
    architecture: str = "two_stage"
    """two_stage or single (the ablation)."""
    widths: tuple[int, ...] = (8, 16, 24, 32, 48)
    """U-Net channels per level."""
    features: str = "v2"
    """Input feature set (features.FEATURE_SETS): v2 (the shipped net: the 6 scale-free channels and the
    metric plane offset) or v1 (the 6 alone)."""
    steps: int = 2000
    """Optimiser steps."""
    batch_size: int = 8
    """Samples per step."""
    learning_rate: float = 4e-3
    """Peak AdamW learning rate (one-cycle schedule)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    topology_weight: float = 0.1
    """Weight of the topology-aware term (0 to train without it)."""
    seed: int = 0
    """Seed of the net's initialisation, the sampling and the augmentation."""
    threads: int = 1
    """torch threads."""
    val_scenes: int = 48
    """Scenes held out of training for the validation curve (the last ones of the last shard)."""
    val_every: int = 100
    """Validate every this many steps."""
    max_minutes: float = 60.0
    """Stop early (and say so in the log) if the run takes longer than this."""
    intrinsics: tuple[float, float, float, float] | None = None
    """fx, fy, cx, cy of the shards' depth camera; None = Kinect v2 nominal."""
    log: str | None = None
    """JSON-lines training log; default: the weights path with .log.jsonl."""
    curve: str | None = None
    """Training-curve PNG; default: the weights path with .curve.png."""
    augment: AugmentConfig = field(default_factory=AugmentConfig)


def shard_paths(shards: tuple[str, ...]) -> list[Path]:
    paths: list[Path] = []
    for item in shards:
        path = Path(item)
        if path.is_dir():
            paths.extend(sorted(path.glob("*.npz")))
        elif path.is_file():
            paths.append(path)
        else:
            raise FileNotFoundError(f"no shard file or folder: {path}")
    if not paths:
        raise FileNotFoundError(f"no .npz shards in {', '.join(shards)}")
    return paths


def load_shards(paths: list[Path]) -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint8], npt.NDArray[np.bool_]]:
    depth, labels, clutter = [], [], []
    for path in paths:
        with np.load(path) as shard:
            depth.append(shard["depth_mm"])
            labels.append(shard["labels"])
            clutter.append(shard["clutter"] if "clutter" in shard else np.zeros(shard["labels"].shape, bool))
    return np.concatenate(depth), np.concatenate(labels), np.concatenate(clutter)


def _rotation(pitch_rad: float, roll_rad: float) -> npt.NDArray[np.float64]:
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    pitch = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return roll @ pitch


@dataclass(frozen=True, slots=True)
class Sample:
    """One scene at the working resolution: what the features and the loss need."""

    z_m: npt.NDArray[np.float32]  # (h, w) mean valid depth per cell, 0 = none
    valid: npt.NDArray[np.float32]  # (h, w) fraction of valid pixels per cell
    targets: npt.NDArray[np.float32]  # (3, h, w) wall/floor/ceiling fraction per cell


def tilt(sample: Sample, rotation: npt.NDArray[np.float64], cells: Intrinsics) -> Sample:
    """The sample the camera would see rotated by `rotation` (new_from_old) about its centre:
    each new cell's ray is traced back to the old image (nearest cell for depth, bilinear for the
    targets) and its depth becomes the rotated point's z. Cells from outside the old image get no
    depth and the nearest targets."""
    rays_new = cell_rays(cells, 1)  # hxwx3
    rays_old = rays_new @ rotation  # R^T r, hxwx3
    per_unit_z = rays_old[..., 2]
    map_x = (cells.fx * rays_old[..., 0] / per_unit_z + cells.cx).astype(np.float32)
    map_y = (cells.fy * rays_old[..., 1] / per_unit_z + cells.cy).astype(np.float32)
    z_old = cv2.remap(sample.z_m, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    valid = cv2.remap(sample.valid, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    targets = np.stack([
        cv2.remap(t, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) for t in sample.targets
    ])
    # Old point X = z_old * r_old / r_old.z, and R X = z_new * r_new: z_new = z_old / r_old.z.
    return Sample((z_old / per_unit_z).astype(np.float32), valid, targets)


def augment(sample: Sample, rng: np.random.Generator, cfg: AugmentConfig, cells: Intrinsics) -> Sample:
    """One training sample -> a perturbed copy (see the module docstring). Works on the cells:
    noise of a cell's mean is the pixels' noise / sqrt(valid pixels in it)."""
    if cfg.tilt_deg > 0:
        pitch, roll = np.deg2rad(rng.uniform(-cfg.tilt_deg, cfg.tilt_deg, 2))
        sample = tilt(sample, _rotation(pitch, roll), cells)
    z = sample.z_m.copy()
    valid = sample.valid.copy()
    z *= np.float32(np.exp(rng.uniform(np.log(cfg.range_scale[0]), np.log(cfg.range_scale[1]))))
    gain = rng.uniform(*cfg.noise_gain)
    if gain > 0:
        pixels = np.maximum(valid * 16, 1)
        z += rng.standard_normal(z.shape, dtype=np.float32) * np.float32(gain * 1.5e-3) * z * z / np.sqrt(pixels)
    gone = z * 1000 > rng.uniform(*cfg.max_range_mm)
    height, width = z.shape
    holes = np.zeros((height, width), np.uint8)
    for _ in range(int(rng.integers(0, cfg.holes + 1))):
        center = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        axes = (int(rng.integers(1, 10)), int(rng.integers(1, 10)))
        cv2.ellipse(holes, center, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    gone |= holes > 0
    if cfg.dropout > 0:
        keep = rng.binomial(16, 1 - rng.uniform(0, cfg.dropout), z.shape) / 16
        valid = (valid * keep).astype(np.float32)
    gone |= valid < MIN_CELL_VALID_FRACTION
    z[gone] = 0
    valid[gone & (holes > 0)] = 0
    valid[z * 1000 > cfg.max_range_mm[1]] = 0
    return Sample(np.maximum(z, 0).astype(np.float32), valid, sample.targets)


def flipped(sample: Sample) -> Sample:
    """The sample flipped left to right: what a camera sees of the mirrored room (its features need
    the flipped principal point, `flipped_intrinsics`)."""
    return Sample(np.ascontiguousarray(sample.z_m[:, ::-1]), np.ascontiguousarray(sample.valid[:, ::-1]),
                  np.ascontiguousarray(sample.targets[:, :, ::-1]))


def flipped_intrinsics(intrinsics: Intrinsics) -> Intrinsics:
    """The camera of a left-right flipped image: cx -> width - 1 - cx."""
    return Intrinsics(intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy,
                      intrinsics.width - 1 - intrinsics.cx, intrinsics.cy)


def prepare(
    depth_mm: npt.NDArray[np.uint16], labels: npt.NDArray[np.uint8], intrinsics: Intrinsics, downsample: int
) -> Sample:
    """A full-resolution scene -> its working-resolution sample (the same pooling as inference)."""
    z_m, valid = pool_depth(depth_mm, intrinsics, downsample)
    return Sample(z_m, valid, soft_targets(labels, downsample))


def soft_targets(labels: npt.NDArray[np.uint8], downsample: int) -> npt.NDArray[np.float32]:
    """(H, W) labels -> (3, h, w) fraction of each cell that is wall, floor, ceiling."""
    height, width = labels.shape
    h, w = working_shape(height, width, downsample)
    pad_h, pad_w = h * downsample - height, w * downsample - width
    if pad_h or pad_w:
        labels = np.pad(labels, ((0, pad_h), (0, pad_w)), mode="edge")
    targets = np.empty((3, h, w), np.float32)
    for channel in range(3):
        mask = (labels == channel + 1).astype(np.float32)
        targets[channel] = cv2.resize(mask, (w, h), interpolation=cv2.INTER_AREA)
    return targets


def working_iou(probability: torch.Tensor, targets: torch.Tensor) -> list[float]:
    """IoU per class at the working resolution: argmax-with-threshold labels vs the majority label."""
    def labels_of(maps: torch.Tensor) -> torch.Tensor:
        best = maps.max(dim=1)
        return torch.where(best.values >= 0.5, best.indices + 1, 0)

    predicted, truth = labels_of(probability), labels_of(targets)
    ious = []
    for label in (1, 2, 3):
        p, t = predicted == label, truth == label
        union = int((p | t).sum())
        ious.append(float((p & t).sum()) / union if union else float("nan"))
    return ious


def train_layout(cfg: TrainConfig, progress: bool = True) -> dict[str, object]:
    """Train, write the weights, the log and the curve; returns the summary that is logged last."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    intrinsics = (
        Intrinsics(512, 424, *cfg.intrinsics) if cfg.intrinsics else Intrinsics.kinect2_depth()
    )
    out = Path(cfg.out)
    log_path = Path(cfg.log) if cfg.log else out.with_suffix(".log.jsonl")
    curve_path = Path(cfg.curve) if cfg.curve else out.with_suffix(".curve.png")
    paths = shard_paths(cfg.shards)
    net_config = NetConfig.for_features(
        cfg.features, architecture=cfg.architecture, widths=tuple(cfg.widths)
    )
    downsample = net_config.downsample
    samples: list[Sample] = []
    for path in paths:
        depth, labels, _ = load_shards([path])
        if depth.shape[1:] != (intrinsics.height, intrinsics.width):
            raise ValueError(
                f"{path}: depth is {depth.shape[2]}x{depth.shape[1]}, the intrinsics are for "
                f"{intrinsics.width}x{intrinsics.height} (give --intrinsics)"
            )
        samples.extend(prepare(d, l, intrinsics, downsample) for d, l in zip(depth, labels))
        del depth, labels
    n_val = min(cfg.val_scenes, len(samples) // 5)
    n_train = len(samples) - n_val
    net = build_net(net_config).to(memory_format=torch.channels_last)  # oneDNN's fast path
    loss_fn = LayoutLoss(LossWeights(topology=cfg.topology_weight))
    optimiser = torch.optim.AdamW(net.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser, max_lr=cfg.learning_rate, total_steps=cfg.steps, pct_start=0.15
    )

    cells = Intrinsics(
        *working_shape(intrinsics.height, intrinsics.width, downsample)[::-1],
        intrinsics.fx / downsample,
        intrinsics.fy / downsample,
        (intrinsics.cx + 0.5) / downsample - 0.5,
        (intrinsics.cy + 0.5) / downsample - 0.5,
    )

    def batch_of(indices: npt.NDArray[np.int64], augmented: bool) -> tuple[torch.Tensor, torch.Tensor]:
        features, targets = [], []
        for index in indices:
            sample, camera = samples[index], intrinsics
            if augmented:
                sample = augment(sample, rng, cfg.augment, cells)
                if cfg.augment.flip_probability > 0 and rng.random() < cfg.augment.flip_probability:
                    sample, camera = flipped(sample), flipped_intrinsics(intrinsics)
            # The features of the augmented cells: v2's plane offset follows the tilt (unchanged:
            # it does not depend on the orientation), the range scaling (scaled with it) and the noise.
            features.append(pooled_features(sample.z_m, sample.valid, camera, downsample, net_config.features))
            targets.append(sample.targets)
        return torch.from_numpy(np.stack(features)), torch.from_numpy(np.stack(targets))

    val_features, val_targets = batch_of(np.arange(n_train, n_train + n_val), augmented=False)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    records: list[dict[str, object]] = []
    started = time.perf_counter()
    header = {
        "event": "start",
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "shards": [str(p) for p in paths],
        "train_scenes": n_train,
        "val_scenes": n_val,
        "parameters": parameter_count(net),
        "torch": torch.__version__,
    }
    with open(log_path, "w") as log:
        log.write(json.dumps(header) + "\n")
        running: dict[str, float] = {}
        stopped_early = False
        for step in range(1, cfg.steps + 1):
            net.train()
            x, y = batch_of(rng.integers(0, n_train, cfg.batch_size), augmented=True)
            loss, parts = loss_fn(net(x.contiguous(memory_format=torch.channels_last)), y)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            for k, v in parts.items():
                running[k] = running.get(k, 0.0) + v
            if step % cfg.val_every == 0 or step == cfg.steps:
                net.eval()
                with torch.no_grad():
                    val_logits = torch.cat([net(val_features[i : i + 16]) for i in range(0, n_val, 16)])
                    _, val_parts = loss_fn(val_logits, val_targets)
                    ious = working_iou(torch.sigmoid(val_logits), val_targets)
                count = cfg.val_every if step % cfg.val_every == 0 else step % cfg.val_every
                record = {
                    "event": "step",
                    "step": step,
                    "minutes": round((time.perf_counter() - started) / 60, 3),
                    "lr": schedule.get_last_lr()[0],
                    **{f"train_{k}": round(v / count, 5) for k, v in running.items()},
                    **{f"val_{k}": round(v, 5) for k, v in val_parts.items()},
                    "val_iou_wall": round(ious[0], 4),
                    "val_iou_floor": round(ious[1], 4),
                    "val_iou_ceiling": round(ious[2], 4),
                }
                running = {}
                records.append(record)
                log.write(json.dumps(record) + "\n")
                log.flush()
                if progress:
                    print(
                        f"step {step}/{cfg.steps} {record['minutes']:.1f} min  train loss "
                        f"{record.get('train_loss', float('nan')):.4f}  val loss {record['val_loss']:.4f}  "
                        f"val IoU wall {ious[0]:.3f} floor {ious[1]:.3f} ceiling {ious[2]:.3f}",
                        flush=True,
                    )
                if (time.perf_counter() - started) / 60 > cfg.max_minutes:
                    stopped_early = True
                    break
        minutes = (time.perf_counter() - started) / 60
        summary = {
            "event": "end",
            "steps_done": step,
            "stopped_early": stopped_early,
            "minutes": round(minutes, 2),
            "final": records[-1] if records else None,
        }
        log.write(json.dumps(summary) + "\n")
    info = {
        "architecture": cfg.architecture,
        "features": cfg.features,
        "seed": cfg.seed,
        "steps": step,
        "topology_weight": cfg.topology_weight,
        "train_scenes": n_train,
        "shards": [p.name for p in paths],
        "minutes": round(minutes, 2),
    }
    save_weights(out, net, net_config, info)
    plot_curve(records, curve_path, f"{cfg.architecture}, seed {cfg.seed}, {n_train} scenes")
    return summary


def plot_curve(records: list[dict[str, object]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not records:
        return
    steps = [r["step"] for r in records]
    fig, (ax_loss, ax_iou) = plt.subplots(1, 2, figsize=(10, 3.6))
    ax_loss.plot(steps, [r.get("train_loss") for r in records], label="train loss")
    ax_loss.plot(steps, [r["val_loss"] for r in records], label="val loss")
    ax_loss.set_xlabel("step")
    ax_loss.set_yscale("log")
    ax_loss.legend()
    for name in ("wall", "floor", "ceiling"):
        ax_iou.plot(steps, [r[f"val_iou_{name}"] for r in records], label=f"val IoU {name}")
    ax_iou.set_xlabel("step")
    ax_iou.set_ylim(0, 1)
    ax_iou.grid(alpha=0.3)
    ax_iou.legend(loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
