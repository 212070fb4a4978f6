"""The classify stage: each person detection is `real`, `reflected` (behind a wall plane: a
mirror image) or `unknown` (no depth, no wall planes, too few depth points in the box).

    frames = classify(frames, ClassifyConfig())
    # Frame -> Frame + verdicts (recordings.frame.Verdicts, aligned with frame.detections)
    #          + timings_ms["classify"]

Per frame: depth pixels are registered into the color image (recordings.registration), a box's
reference point is the near depth mode of its pixels, and its signed distance to the wall planes
decides (stages.classify.core). A greedy IoU tracker gives track ids across frames and can smooth
verdicts along a track (stages.classify.tracker).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Iterator

from recordings.frame import Frame
from recordings.registration import registration_for
from stages.classify.config import ClassifyConfig
from stages.classify.core import (
    WallSet,
    behind_margin_m,
    classify_frame,
    clutter_surfaces,
    judge,
    pair_reflections,
    planes_in_boxes,
    reference_point,
    unknown_verdicts,
)
from stages.classify.tracker import CentredVote, Tracker, box_iou

__all__ = [
    "ClassifyConfig",
    "Tracker",
    "WallSet",
    "behind_margin_m",
    "box_iou",
    "classify",
    "classify_frame",
    "clutter_surfaces",
    "judge",
    "pair_reflections",
    "planes_in_boxes",
    "reference_point",
    "unknown_verdicts",
]


def _frame_problem(frame: Frame, cfg: ClassifyConfig) -> str | None:
    if frame.depth_mm is None:
        return "classify: no depth, verdicts unknown"
    if frame.planes is None:
        return "classify: no layout planes, verdicts unknown"
    if not any(p.label in cfg.plane_labels for p in frame.planes):
        return f"classify: no {'/'.join(cfg.plane_labels)} plane found, verdicts unknown"
    return None


def warm_up() -> None:
    """Compiles (or loads from numba's cache) the verdict's kernels, so the first frame is not slow."""
    import numpy as np

    from recordings.frame import Intrinsics, Transform
    from recordings.registration import registration_for
    from stages.classify.kernels import (
        box_reference_point,
        connects_in_front,
        framing,
        judge_points,
        mask_pixels_in_windows,
        surfaces_holding,
    )

    rays = np.ones((8, 8, 3), np.float32)
    rays.setflags(write=False)  # as recordings.geometry.pixel_rays
    pixel_constants = np.ones((8, 8, 8), np.float32)
    pixel_constants.setflags(write=False)  # as Registration.pixel_constants
    excluded = np.zeros((8, 8), bool)
    normals, offsets = np.zeros((1, 3)), np.zeros(1)
    for writeable in (True, False):  # decoded depth is read-only when it wraps the message's buffer
        depth = np.full((8, 8), 2000, np.uint16)
        depth.setflags(write=writeable)
        connects_in_front(depth, rays, np.array([0.0, 0.0, -1.0]), 3.0, 4, 4, 1, 2.0, 0.3, 0.01, 0.01, 0.1, 0.1, 16)
        framing(depth, 4, 4, 1, 2.0, 0.3, 0.01, 0.01, rays, np.array([0.0, 0.0, -1.0, 2.0, 0.2]), 16, 0b1100, True,
                1.0, True, False, False)
        box_reference_point(depth, excluded, normals, offsets, np.zeros((1, 4, 3)), 0.0, pixel_constants, 0.0, 0.0, 0.0,
                            0, 8, 0, 8, 1, 0.0, 0.0, 8.0, 8.0, 0.3, 15.0, 0.05, 0.6, 0.2, 8, 0.1, False,
                            1.0, 1.0, 0.0, 0.0, 1.0, 0.0)
        mask = np.zeros((8, 8), bool)
        mask.setflags(write=writeable)  # a plane's inlier mask, as the planes stage hands it over
        mask_pixels_in_windows(mask.view(np.uint8), np.array([[0, 8, 0, 8]], np.int64))
    judge_points(np.ones((1, 3)), np.ones((1, 3)), np.zeros(1), np.ones(1, bool), np.zeros((1, 3)),
                 np.zeros((1, 2, 3)), np.zeros((1, 4, 2)), np.zeros((1, 4)), 0.1, 0.05, 0.01)
    surfaces_holding(np.zeros(3), np.ones((4, 3)), np.ones((1, 3)), np.zeros(1), np.ones(1, bool), np.zeros((1, 3)),
                     np.zeros((1, 2, 3)), np.zeros((1, 4, 2)), np.zeros((1, 4)), 0.05, np.ones(6))
    kinect = registration_for(Intrinsics.kinect2_depth(), Intrinsics.kinect2_color(), Transform.kinect2_color_from_depth())
    kinect.depth_window(np.array([900.0, 500.0, 1000.0, 600.0]))  # the box-window kernel


def classify(frames: Iterable[Frame], cfg: ClassifyConfig) -> Iterator[Frame]:
    """Adds `verdicts` (one per detection, none dropped) and timings_ms["classify"]. The kernels
    are loaded (or compiled) before the first frame, outside its timing."""
    warm_up()
    vote = CentredVote(cfg.smooth_window // 2) if cfg.smooth_centred and cfg.smooth_window > 1 else None
    tracker = Tracker(cfg.track_min_iou, cfg.track_max_age_frames, cfg.smooth_window,
                      fill_unknown=cfg.track_fill, vote=vote is None)
    recording: str | None = None
    walls_key: tuple[object, ...] | None = None
    walls: WallSet | None = None
    surfaces: WallSet | None = None
    for frame in frames:
        start = time.perf_counter()
        if frame.recording != recording:
            if vote is not None:
                yield from vote.flush()
            tracker.reset()
            recording = frame.recording
        detections = frame.detections
        count = 0 if detections is None else len(detections)
        problem = _frame_problem(frame, cfg) if count else None
        track_id = tracker.update(frame.index, detections.boxes) if cfg.track and detections is not None and count else None
        if count == 0:
            verdicts = unknown_verdicts(0)
        elif problem is not None:
            verdicts = unknown_verdicts(count)
        else:
            assert frame.depth_mm is not None and frame.planes is not None and detections is not None
            if walls_key is None or walls_key[0] is not frame.planes:
                # a reused layout hands over the same planes tuple: keep its wall arrays
                walls, walls_key = WallSet.from_planes(frame.planes, cfg), (frame.planes,)
                surfaces = clutter_surfaces(frame.planes, cfg) if cfg.clutter_check else None
            registration = registration_for(
                frame.depth_intrinsics, frame.color_intrinsics, frame.color_from_depth
            )
            candidates = ~tracker.judged_before(track_id) if track_id is not None and cfg.track_fill else None
            verdicts = classify_frame(
                frame.depth_mm, detections.boxes, frame.planes, registration, cfg, walls,
                layout=frame.layout, surfaces=surfaces, image_candidates=candidates,
            )
        if track_id is not None:
            if problem is None:
                verdicts = tracker.judge(track_id, verdicts)
            else:  # a frame that was not judged (no depth, no planes) keeps `unknown`
                verdicts = dataclasses.replace(verdicts, track_id=track_id)
        problems = frame.problems + ((problem,) if problem is not None else ())
        elapsed_ms = (time.perf_counter() - start) * 1e3
        judged = dataclasses.replace(
            frame,
            verdicts=verdicts,
            problems=problems,
            timings_ms={**frame.timings_ms, "classify": elapsed_ms},
        )
        if vote is None:
            yield judged
        else:
            yield from vote.push(judged, track_id if problem is None else None)
    if vote is not None:
        yield from vote.flush()

