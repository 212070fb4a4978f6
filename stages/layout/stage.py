"""The layout stage: depth -> wall, floor, ceiling heat maps, with reuse for fixed cameras.

    model = LayoutModel.load()                       # the shipped two-stage weights, CPU, 1 thread
    frames = segment_layout(frames, model, LayoutConfig())
    # each frame: .layout (3, 424, 512) float32 in LAYOUT_CLASSES order, .layout_reused,
    #             .timings_ms["layout"]

Reuse: a fixed camera's room does not change, so the stage keeps the last *segmented* frame's
layout and a subsampled copy of its depth, and reuses the layout while the depth of that frame's
layout pixels (wall/floor/ceiling) has not changed beyond the sensor's noise (`layout_changed`).
A change is asymmetric: a person walking in front of a wall only makes some layout pixels *nearer*
(an occlusion, tolerated up to `reuse_max_nearer_fraction` of them), while a layout surface cannot
get *farther* unless the camera or the room changed (a small `reuse_max_farther_fraction`).
Comparing with the last segmented frame, not the previous frame, means slow drift (a slow pan)
adds up until it triggers; `reuse_max_frames` bounds the age of a reused layout regardless. A
reused layout is zeroed where the depth is now nearer than in the segmented frame (`occluders`):
a person who walked in front of a wall is not wall.

Where a person stood when the layout was segmented is "other" in it; when they leave, the surface
behind shows (`revealed_fraction`) and the frame is segmented again. Successive segmentations of the
same room are merged (`reuse_merge`): per pixel, the heat maps are averaged over the segmentations
that saw the same surface there (the pixel's background), a pixel that a person covers in the new
frame keeps what earlier frames saw behind them, and a pixel whose surface lies farther now (the
person left), or nearer and is layout in the new frame (the view moved), starts again from the new
frame. A camera that moved (layout pixels farther, most of them nearer or without depth) starts a new
layout.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F

from recordings.frame import Frame, Intrinsics, labels_from_heatmaps
from stages.layout.crease import CreaseConfig, refine_ceiling_crease
from stages.layout.facing import FacingConfig, relabel_upright_ceiling
from stages.layout.features import batch_features, working_shape
from stages.layout.model import NetConfig, build_net, fuse_for_inference

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "layout_two_stage.pt"
WEIGHTS_FORMAT = "mirage-layout-v1"

Device = Literal["cpu", "cuda"]


@dataclass(frozen=True, slots=True)
class LayoutConfig:
    """Options of the layout stage."""

    weights: str | None = None
    """Path of layout weights (a file written by train-layout); None = the shipped two-stage ones."""
    device: Device = "cpu"
    """cpu or cuda."""
    threads: int = 1
    """torch CPU threads (set explicitly; the per-frame budget is for one core)."""
    batch_size: int = 16
    """Frames per forward pass when reuse is off (useful on cuda); with reuse, one at a time."""
    reuse: bool = True
    """Reuse the last layout while the depth of its layout pixels has not changed (fixed cameras)."""
    reuse_step_px: int = 8
    """Depth is compared on every reuse_step_px-th pixel in each axis."""
    reuse_noise_mm_at_1m: float = 1.5
    """Depth noise sigma at 1 m (Kinect v2 about 1.5 mm); it grows with z squared."""
    reuse_noise_sigmas: float = 4.0
    """A pixel has changed when its depth moved by more than this many sigmas of the difference
    of two readings, plus reuse_noise_floor_mm."""
    reuse_noise_floor_mm: float = 10.0
    """Added to the noise threshold: quantisation, multipath and edge pixels."""
    reuse_max_farther_fraction: float = 0.05
    """Re-segment when more than this fraction of compared layout pixels got farther."""
    reuse_max_nearer_fraction: float = 0.5
    """Re-segment when more than this fraction got nearer (more than people occlude)."""
    reuse_max_shifted_fraction: float = 0.02
    """Re-segment when more than this fraction of compared layout pixels got nearer by less than
    reuse_occluder_min_m: the same surfaces seen from a camera that turned, not something in front
    of them. A slow pan makes most of the layout a little nearer frame by frame, under
    reuse_max_farther_fraction's and reuse_max_nearer_fraction's limits for seconds (seed 101's h05,
    a 19 deg pan: 39 % of the layout nearer, 23 % of it by under 0.1 m, and the reused planes
    0.2-0.4 m off the wall); people walking past a fixed camera leave at most 1.2 % so (the 33
    fixed households of seeds 101, 202, 505, 4242 and 7979). 0: off."""
    reuse_occluder_min_m: float = 0.1
    """A layout pixel nearer by at least this is occluded (a person stands in front of it); nearer
    by less (and beyond the noise), it shifted (reuse_max_shifted_fraction)."""
    reuse_min_compared_fraction: float = 0.5
    """Re-segment when fewer than this fraction of the layout pixels still have depth."""
    reuse_max_revealed_fraction: float = 0.02
    """Re-segment when more than this fraction of the (subsampled) pixels shows what the segmented
    frame did not see: pixels it called other (a person, furniture) that are now farther by more
    than reuse_revealed_jump_m, or that now return no depth over a region (a mirror or a doorway
    the person stood in front of). The reused layout has no label there (a person-shaped hole of
    `other` in a wall). 0: off."""
    reuse_merge: bool = True
    """Merge a re-segmented frame of the same room into the reused layout (module docstring): the
    net's answers are averaged over the frames that saw each static pixel, so one frame's mistakes
    and the people in it do not decide the layout."""
    reuse_merge_frames: int = 8
    """The average weighs at most this many segmentations (then it is a moving average)."""
    reuse_revealed_jump_m: float = 0.25
    """A pixel of other is revealed when it got farther by more than this (an occluder left; noise
    at an edge moves a few centimetres)."""
    reuse_max_frames: int = 300
    """Re-segment at least every this many frames (10 s at 30 fps)."""
    ceiling_crease: bool = True
    """Move the net's ceiling/wall boundary onto the crease that depth shows (crease.py)."""
    ceiling_facing: bool = True
    """Relabel wall the ceiling whose depth is an upright surface, e.g. a lintel's face (facing.py)."""


class LayoutModel:
    """A trained layout net with its input conventions; predicts heat maps from depth."""

    def __init__(
        self,
        net: torch.nn.Module,
        net_config: NetConfig,
        device: Device = "cpu",
        threads: int | None = 1,
        info: dict[str, object] | None = None,
        freeze_after: int = 3,
        crease: CreaseConfig | None = CreaseConfig(),
        facing: FacingConfig | None = FacingConfig(),
    ) -> None:
        """`crease`: the ceiling-crease refinement of the heat maps, `facing` the check that a ceiling
        faces down, run after it (None = without it; both None = the net's maps as they are)."""
        if device == "cuda" and not torch.cuda.is_available():
            raise RuntimeError("layout device 'cuda' was asked for but torch sees no CUDA device")
        if threads is not None:
            torch.set_num_threads(threads)
        self.net_config = net_config
        self.device = torch.device(device)
        self.info = info or {}
        self.crease = crease
        self.facing = facing
        self.net = fuse_for_inference(net.eval()).to(self.device)
        if self.device.type == "cpu":
            # channels_last is the fast path of oneDNN's small convs (about 2x here).
            self.net = self.net.to(memory_format=torch.channels_last)
        # Per input shape, a traced and frozen copy of the net (same outputs, ~25% less CPU: the
        # per-op overhead dominates a net this small); built at the freeze_after-th call with that
        # shape, so that a one-frame command does not pay the tracing (seconds); the pipe (from_config)
        # traces when the model is built, for Kinect v2's depth size (other sizes at their first call),
        # so that the one-time cost (~1 s, ~60 MiB) is start-up, not part of a recording's frames.
        self.freeze_after = freeze_after
        self._frozen: dict[tuple[int, ...], torch.nn.Module] = {}
        self._calls: dict[tuple[int, ...], int] = {}

    @staticmethod
    def load(
        path: str | Path | None = None, device: Device = "cpu", threads: int | None = 1, freeze_after: int = 3,
        crease: CreaseConfig | None = CreaseConfig(), facing: FacingConfig | None = FacingConfig(),
    ) -> LayoutModel:
        """Weights written by `save_weights` (train-layout); None = the shipped two-stage ones."""
        path = Path(path) if path is not None else DEFAULT_WEIGHTS
        if not path.is_file():
            raise FileNotFoundError(f"layout weights not found: {path}")
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or blob.get("format") != WEIGHTS_FORMAT:
            raise ValueError(f"{path} is not a layout weights file ({WEIGHTS_FORMAT})")
        net_config = NetConfig.from_dict(blob["config"])
        net = build_net(net_config)
        net.load_state_dict(blob["state_dict"])
        return LayoutModel(net, net_config, device, threads, dict(blob.get("info", {})), freeze_after, crease,
                           facing)

    @staticmethod
    def from_config(cfg: LayoutConfig) -> LayoutModel:
        model = LayoutModel.load(cfg.weights, cfg.device, cfg.threads, freeze_after=1,
                                 crease=CreaseConfig() if cfg.ceiling_crease else None,
                                 facing=FacingConfig() if cfg.ceiling_facing else None)
        depth = Intrinsics.kinect2_depth()
        model.predict(np.zeros((1, depth.height, depth.width), np.uint16), depth)  # traces the net now
        return model

    def predict_working(
        self, depth_mm: npt.NDArray[np.integer], intrinsics: Intrinsics | None = None
    ) -> torch.Tensor:
        """(B, H, W) depth mm -> (B, 3, h, w) probabilities at the working resolution, on the
        model's device."""
        intrinsics = intrinsics or Intrinsics.kinect2_depth()
        features = torch.from_numpy(
            batch_features(depth_mm, intrinsics, self.net_config.downsample, self.net_config.features)
        ).to(self.device)
        if self.device.type == "cpu":
            features = features.contiguous(memory_format=torch.channels_last)
        net = self._frozen_for(features)
        with torch.inference_mode():
            return torch.sigmoid(net(features))

    def _frozen_for(self, features: torch.Tensor) -> torch.nn.Module:
        key = tuple(features.shape)
        self._calls[key] = self._calls.get(key, 0) + 1
        if key not in self._frozen and self._calls[key] < self.freeze_after:
            return self.net
        if key not in self._frozen:
            import warnings

            with torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore", torch.jit.TracerWarning)  # shape branches: per-shape trace
                warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit is deprecated, still works
                try:
                    self._frozen[key] = torch.jit.freeze(torch.jit.trace(self.net, features))
                except Exception:  # noqa: BLE001 - a torch without jit: the eager net, same outputs
                    self._frozen[key] = self.net
        return self._frozen[key]

    def predict(
        self,
        depth_mm: npt.NDArray[np.integer],
        intrinsics: Intrinsics | None = None,
        batch_size: int = 16,
    ) -> npt.NDArray[np.float32]:
        """(B, H, W) (or (H, W)) depth in mm, 0 = no return -> (B, 3, H, W) float32 heat maps in
        LAYOUT_CLASSES order (wall, floor, ceiling). Intrinsics default to Kinect v2's nominal
        depth camera; they must match the depth's size."""
        depth_mm = np.asarray(depth_mm)
        if depth_mm.ndim == 2:
            depth_mm = depth_mm[None]
        if depth_mm.ndim != 3:
            raise ValueError(f"depth must be (B, H, W) or (H, W), got shape {depth_mm.shape}")
        intrinsics = intrinsics or Intrinsics.kinect2_depth()
        count, height, width = depth_mm.shape
        downsample = self.net_config.downsample
        h, w = working_shape(height, width, downsample)
        out = np.empty((count, 3, height, width), np.float32)
        for first in range(0, count, batch_size):
            probability = self.predict_working(depth_mm[first : first + batch_size], intrinsics)
            if self.device.type == "cpu":
                maps = probability.numpy()  # bx3xhxw
                exact = (h * downsample, w * downsample) == (height, width)
                for i in range(maps.shape[0]):
                    for c in range(3):
                        cell_map = np.ascontiguousarray(maps[i, c])
                        if exact:  # straight into the output, no copy
                            cv2.resize(cell_map, (width, height), dst=out[first + i, c],
                                       interpolation=cv2.INTER_LINEAR)
                        else:
                            upsampled = cv2.resize(
                                cell_map, (w * downsample, h * downsample), interpolation=cv2.INTER_LINEAR
                            )
                            out[first + i, c] = upsampled[:height, :width]
            else:
                upsampled = F.interpolate(
                    probability, size=(h * downsample, w * downsample), mode="bilinear"
                )
                out[first : first + len(probability)] = (
                    upsampled[..., :height, :width].float().cpu().numpy()
                )
        for i in range(count):
            if self.crease is not None:
                refine_ceiling_crease(out[i], depth_mm[i], self.crease)
            if self.facing is not None:
                relabel_upright_ceiling(out[i], depth_mm[i], intrinsics, self.facing)
        return out

    def labels(
        self, depth_mm: npt.NDArray[np.integer], intrinsics: Intrinsics | None = None
    ) -> npt.NDArray[np.uint8]:
        """(H, W) depth mm -> (H, W) labels 0 other, 1 wall, 2 floor, 3 ceiling."""
        return labels_from_heatmaps(self.predict(depth_mm, intrinsics)[0])


def save_weights(
    path: Path, net: torch.nn.Module, net_config: NetConfig, info: dict[str, object]
) -> None:
    """Write weights as torch.load(weights_only=True) reads them: a state dict plus plain values."""
    blob = {
        "format": WEIGHTS_FORMAT,
        "config": net_config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "info": info,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)


# ---- reuse ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ReuseCheck:
    """How the depth of the reference frame's layout pixels changed."""

    compared: int  # layout pixels with depth in both frames
    compared_fraction: float  # of the reference's layout pixels with depth
    farther_fraction: float  # of compared
    nearer_fraction: float  # of compared
    shifted_fraction: float  # of compared: nearer by less than reuse_occluder_min_m
    revealed_fraction: float  # of all pixels: other in the reference, now farther or without depth
    changed: bool


def layout_changed(
    reference_depth_mm: npt.NDArray[np.uint16],
    reference_layout_mask: npt.NDArray[np.bool_],
    depth_mm: npt.NDArray[np.uint16],
    cfg: LayoutConfig,
) -> ReuseCheck:
    """Subsampled (h, w) depths and the reference's layout pixels -> whether the layout changed.

    The threshold per pixel is reuse_noise_sigmas * sqrt(2) * sigma(z) + reuse_noise_floor_mm,
    sigma(z) = reuse_noise_mm_at_1m * z_m**2: the spread of the difference of two noisy readings.
    """
    reference = reference_depth_mm.astype(np.float32)
    current = depth_mm.astype(np.float32)
    layout_with_depth = reference_layout_mask & (reference > 0)
    both = layout_with_depth & (current > 0)
    n_layout = int(layout_with_depth.sum())
    n_both = int(both.sum())
    if n_layout == 0:
        # Nothing to compare with (no layout seen): segment again.
        return ReuseCheck(0, 0.0, 0.0, 0.0, 0.0, 0.0, True)
    threshold_mm = _noise_mm(reference_depth_mm, cfg)[both]
    difference_mm = current[both] - reference[both]  # + farther
    farther = float((difference_mm > threshold_mm).sum()) / max(n_both, 1)
    nearer_mask = difference_mm < -threshold_mm
    nearer = float(nearer_mask.sum()) / max(n_both, 1)
    shifted = float((nearer_mask & (difference_mm > -1e3 * cfg.reuse_occluder_min_m)).sum()) / max(n_both, 1)
    compared_fraction = n_both / n_layout
    revealed = revealed_fraction(reference_depth_mm, reference_layout_mask, depth_mm, cfg)
    check = ReuseCheck(n_both, compared_fraction, farther, nearer, shifted, revealed, False)
    changed = _scene_changed(check, cfg) or (
        cfg.reuse_max_revealed_fraction > 0 and revealed > cfg.reuse_max_revealed_fraction
    )
    return replace(check, changed=changed)


def _scene_changed(check: ReuseCheck, cfg: LayoutConfig) -> bool:
    """The camera or the room changed (not only a revealed surface or the age limit): too little of
    the layout left with depth, too much of it farther or nearer, or a little nearer (turned)."""
    return (check.compared_fraction < cfg.reuse_min_compared_fraction
            or check.farther_fraction > cfg.reuse_max_farther_fraction
            or check.nearer_fraction > cfg.reuse_max_nearer_fraction
            or (cfg.reuse_max_shifted_fraction > 0 and check.shifted_fraction > cfg.reuse_max_shifted_fraction))


def revealed_fraction(
    reference_depth_mm: npt.NDArray[np.uint16],
    reference_layout_mask: npt.NDArray[np.bool_],
    depth_mm: npt.NDArray[np.uint16],
    cfg: LayoutConfig,
) -> float:
    """Fraction of the (h, w) subsampled pixels that the reference labelled other with depth and
    that are now farther by more than reuse_revealed_jump_m, or without depth in a 3x3
    neighbourhood of subsampled pixels (a region, not dropouts)."""
    other = ~reference_layout_mask & (reference_depth_mm > 0)
    jump_mm = int(cfg.reuse_revealed_jump_m * 1000)
    farther = depth_mm.astype(np.int32) > reference_depth_mm.astype(np.int32) + jump_mm
    no_return = cv2.erode((depth_mm == 0).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return float((other & (farther | no_return)).sum()) / max(depth_mm.size, 1)


def nearer_limit_mm(reference_depth_mm: npt.NDArray[np.uint16], cfg: LayoutConfig) -> npt.NDArray[np.int32]:
    """(H, W) the depth below which a pixel counts as nearer than the reference (an occluder):
    reference - (reuse_noise_sigmas sqrt(2) sigma(z) + reuse_noise_floor_mm). Where the reference
    had no depth over a region (not a single dropout), any return now is an occluder: something
    stands where nothing answered before (a person in a doorway, or in front of a surface beyond
    range); keeping the reused layout there would let the planes stage fit "walls" to that person."""
    limit = reference_depth_mm.astype(np.int32) - np.ceil(_noise_mm(reference_depth_mm, cfg)).astype(np.int32)
    no_depth = (reference_depth_mm == 0).astype(np.uint8)
    limit[no_depth.astype(bool)] = -1  # an isolated dropout that answers now is noise, not a person
    # Regions without depth (every pixel of a 5x5 neighbourhood), not single dropouts:
    no_depth_region = cv2.erode(no_depth, np.ones((5, 5), np.uint8)).astype(bool)
    limit[no_depth_region] = np.iinfo(np.uint16).max + 1
    return limit


def _noise_mm(depth_mm: npt.NDArray[np.uint16], cfg: LayoutConfig) -> npt.NDArray[np.float32]:
    """(H, W) how far a reading may move between frames as noise: reuse_noise_sigmas sqrt(2)
    sigma(z) + reuse_noise_floor_mm, sigma(z) = reuse_noise_mm_at_1m z_m^2."""
    z_m = depth_mm.astype(np.float32) * np.float32(1e-3)
    threshold_mm = np.float32(cfg.reuse_noise_sigmas * np.sqrt(2) * cfg.reuse_noise_mm_at_1m) * z_m * z_m
    threshold_mm += np.float32(cfg.reuse_noise_floor_mm)
    return threshold_mm


def occluders(
    reference_depth_mm: npt.NDArray[np.uint16], depth_mm: npt.NDArray[np.uint16], cfg: LayoutConfig
) -> npt.NDArray[np.bool_]:
    """(H, W) pixels now nearer than in the reference beyond the noise threshold: something (a
    person) stands in front of the reused layout there."""
    return _occluders(nearer_limit_mm(reference_depth_mm, cfg), depth_mm)


def _occluders(limit_mm: npt.NDArray[np.int32], depth_mm: npt.NDArray[np.uint16]) -> npt.NDArray[np.bool_]:
    return (depth_mm < limit_mm) & (depth_mm > 0)  # uint16 vs int32 compares exactly


@dataclass(frozen=True, slots=True)
class _Reference:
    nearer_limit_mm: npt.NDArray[np.int32]  # (H, W) occluder limit of the background's depth
    depth_mm: npt.NDArray[np.uint16]  # (h, w) the background's depth, subsampled
    layout_mask: npt.NDArray[np.bool_]  # (h, w) wall/floor/ceiling at the subsampled pixels
    layout: npt.NDArray[np.float32]  # (3, H, W) heat maps averaged over `count` segmentations
    age: int  # frames since the last segmentation
    background_mm: npt.NDArray[np.uint16]  # (H, W) the surface each pixel's heat was seen on
    count: npt.NDArray[np.uint16]  # (H, W) segmentations averaged at each pixel


def _reference(layout: npt.NDArray[np.float32], background_mm: npt.NDArray[np.uint16],
               count: npt.NDArray[np.uint16], cfg: LayoutConfig) -> _Reference:
    labels = labels_from_heatmaps(_subsample(layout, cfg.reuse_step_px))
    return _Reference(nearer_limit_mm(background_mm, cfg), _subsample(background_mm, cfg.reuse_step_px).copy(),
                      labels > 0, layout, 1, background_mm, count)


def _regions(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """The mask less what is not part of a 5x5 region (dropouts, flying pixels, noise at far range):
    a merge decided pixel by pixel mixes two segmentations into speckle."""
    return cv2.morphologyEx(mask.view(np.uint8), cv2.MORPH_OPEN, np.ones((5, 5), np.uint8)).view(bool)


def _merged(reference: _Reference, heat: npt.NDArray[np.float32], depth_mm: npt.NDArray[np.uint16],
            cfg: LayoutConfig) -> _Reference:
    """A new segmentation of the same room merged into the reference, per pixel: nearer than the
    background now and not layout in the new segmentation (a person in front) keeps the reference; a
    background that lies farther now or returns no depth (whoever stood there left), or a nearer
    surface that the new segmentation calls layout (the view moved), starts again from the new frame;
    the same surface averages the heat maps over at most reuse_merge_frames segmentations. Occluded
    and restarted pixels count in regions only (`_regions`)."""
    background = reference.background_mm
    nearer = _occluders(reference.nearer_limit_mm, depth_mm)  # HxW
    layout_now = labels_from_heatmaps(heat) > 0  # HxW
    occluded = nearer & ~layout_now
    farther_limit = background.astype(np.float32) + _noise_mm(background, cfg)
    restart = _regions(((background > 0) & ((depth_mm == 0) | (depth_mm > farther_limit))) | (nearer & layout_now))
    same = ~restart & ~_regions(occluded)  # HxW
    count = np.where(restart, 1, np.where(same, np.minimum(reference.count + 1, cfg.reuse_merge_frames),
                                          reference.count)).astype(np.uint16)
    weight = np.where(same, 1.0 / count, 0.0).astype(np.float32)
    weight[restart] = 1.0
    layout = reference.layout + (heat - reference.layout) * weight  # 3xHxW
    return _reference(layout.astype(np.float32, copy=False), np.where(restart, depth_mm, background), count, cfg)


def _without_occluders(reference: _Reference, depth_mm: npt.NDArray[np.uint16]) -> npt.NDArray[np.float32]:
    """The reference's layout for a frame of the same room: whoever now stands in front of it (nearer
    than its background) is not layout."""
    occluded = _occluders(reference.nearer_limit_mm, depth_mm)  # HxW
    return reference.layout * ~occluded if occluded.any() else reference.layout


def _subsample(image: npt.NDArray, step: int) -> npt.NDArray:
    return image[..., step // 2 :: step, step // 2 :: step]


def segment_layout(
    frames: Iterable[Frame], model: LayoutModel, cfg: LayoutConfig
) -> Iterator[Frame]:
    """Frames -> frames with `layout` (3, H, W) float32 heat maps at depth resolution,
    `layout_reused` and timings_ms["layout"]. Frames without depth pass with layout None."""
    if not cfg.reuse and cfg.batch_size > 1:
        yield from _segment_batched(frames, model, cfg)
        return
    reference: _Reference | None = None
    for frame in frames:
        start = time.perf_counter()
        if frame.depth_mm is None:
            yield replace(
                frame,
                layout=None,
                layout_reused=False,
                timings_ms={**frame.timings_ms, "layout": (time.perf_counter() - start) * 1e3},
            )
            continue
        check = None
        if cfg.reuse and reference is not None and reference.background_mm.shape == frame.depth_mm.shape:
            depth_sub = _subsample(frame.depth_mm, cfg.reuse_step_px)
            check = layout_changed(reference.depth_mm, reference.layout_mask, depth_sub, cfg)
        reused = False
        if reference is not None and check is not None and not check.changed and reference.age < cfg.reuse_max_frames:
            reference = replace(reference, age=reference.age + 1)
            layout = _without_occluders(reference, frame.depth_mm)
            reused = True
        else:
            layout = model.predict(frame.depth_mm[None], frame.depth_intrinsics)[0]
            if cfg.reuse:
                if reference is not None and check is not None and cfg.reuse_merge and not _scene_changed(check, cfg):
                    reference = _merged(reference, layout, frame.depth_mm, cfg)
                    layout = _without_occluders(reference, frame.depth_mm)
                else:
                    reference = _reference(layout, frame.depth_mm, np.ones(frame.depth_mm.shape, np.uint16), cfg)
        yield replace(
            frame,
            layout=layout,
            layout_reused=reused,
            timings_ms={**frame.timings_ms, "layout": (time.perf_counter() - start) * 1e3},
        )


def _segment_batched(
    frames: Iterable[Frame], model: LayoutModel, cfg: LayoutConfig
) -> Iterator[Frame]:
    """No reuse: frames with depth go through the net cfg.batch_size at a time (same order out)."""
    pending: list[Frame] = []

    def flush() -> Iterator[Frame]:
        with_depth = [f for f in pending if f.depth_mm is not None]
        start = time.perf_counter()
        groups: dict[tuple[Intrinsics, tuple[int, int]], list[Frame]] = {}
        for f in with_depth:
            groups.setdefault((f.depth_intrinsics, f.depth_mm.shape), []).append(f)  # type: ignore[union-attr]
        layouts: dict[int, npt.NDArray[np.float32]] = {}
        for (intrinsics, _), group in groups.items():
            maps = model.predict(np.stack([f.depth_mm for f in group]), intrinsics, cfg.batch_size)
            for f, m in zip(group, maps):
                layouts[id(f)] = m
        per_frame_ms = (time.perf_counter() - start) * 1e3 / max(len(with_depth), 1)
        for f in pending:
            layout = layouts.get(id(f))
            yield replace(
                f,
                layout=layout,
                layout_reused=False,
                timings_ms={**f.timings_ms, "layout": per_frame_ms if layout is not None else 0.0},
            )
        pending.clear()

    for frame in frames:
        pending.append(frame)
        if len(pending) >= cfg.batch_size:
            yield from flush()
    if pending:
        yield from flush()
