"""Layout accuracy: IoU of wall, floor and ceiling on held-out synthetic households and real NYU frames.

    python tools/eval_layout.py --households DIR [--weights A.pt B.pt ...] [--nyu] [--images docs/]
                                [--no-crease] [--no-facing]

- Households: every `<recording>.layout.parquet` under DIR (the synthetic living-lab's truth, written
  by `python -m pipeline synth`), with the depth of the same frame read from `<recording>.mcap`.
  IoU per class summed over all frames, over the pixels with depth (what the plane fit uses) and over
  all pixels; and wall IoU "near planar clutter": within --near-px pixels of a clutter pixel (doors,
  bookshelf and wardrobe fronts, pictures, table sides), where walls and clutter are hard to tell apart.
- NYU (--nyu): the two labelled NYU Depth V2 frames of ../shared/data/real (Mirror3D's 608x456 crop,
  filled depth in mm, NYU colour intrinsics for the crop; 13-class labels cropped [12:468, 16:624];
  wall 12, floor 5, ceiling 3, unlabelled pixels ignored). Kinect v1, another field of view and
  real clutter: reported as it comes out, no tuning.
- --images DIR: prediction images (depth | truth | prediction) for NYU, the real Kinect v2 ESANet
  frame (no labels) and a few household frames.

The layout stage's ceiling-crease refinement (stages/layout/crease.py) and its check that a ceiling
faces down (stages/layout/facing.py) are on, as in the pipe; --no-crease and --no-facing leave each
out (both: the nets' heat maps as they are).

Prints one table per weights file and writes --json if given.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from recordings.frame import Intrinsics, labels_from_heatmaps  # noqa: E402
from recordings.reader import DecodeConfig, RecordingReport, read_frames  # noqa: E402
from stages.layout.crease import CreaseConfig  # noqa: E402
from stages.layout.facing import FacingConfig  # noqa: E402
from stages.layout.stage import LayoutConfig, LayoutModel, segment_layout  # noqa: E402

REAL = ROOT.parent / "shared" / "data" / "real"
NYU_INTRINSICS = Intrinsics(608, 456, 518.8579, 519.4696, 309.5824, 241.7362)
NYU_FRAMES = {"45": "new_nyu_class13_0046.png", "686": "new_nyu_class13_0687.png"}
NYU_TO_LAYOUT = {12: 1, 5: 2, 3: 3}  # wall, floor, ceiling; other labelled classes -> 0
CLASSES = ("wall", "floor", "ceiling")
PALETTE = np.array([[70, 70, 70], [200, 130, 40], [50, 170, 50], [60, 60, 220]], np.uint8)  # BGR


class Tally:
    """Summed intersections and unions per class over frames."""

    def __init__(self) -> None:
        self.intersection = np.zeros(3)
        self.union = np.zeros(3)
        self.truth = np.zeros(3)
        self.predicted = np.zeros(3)

    def add(self, predicted: npt.NDArray[np.uint8], truth: npt.NDArray[np.uint8], where: npt.NDArray[np.bool_]) -> None:
        for c in range(3):
            p = (predicted == c + 1) & where
            t = (truth == c + 1) & where
            self.intersection[c] += (p & t).sum()
            self.union[c] += (p | t).sum()
            self.truth[c] += t.sum()
            self.predicted[c] += p.sum()

    def iou(self) -> list[float | None]:
        """IoU per class; None where the truth has none of the class (see false_positive_px)."""
        return [float(i / u) if t > 0 else None for i, u, t in zip(self.intersection, self.union, self.truth)]

    def false_positive_px(self) -> dict[str, int]:
        """Pixels predicted as a class the truth does not have at all."""
        return {CLASSES[c]: int(self.predicted[c]) for c in range(3) if self.truth[c] == 0}


def household_frames(folder: Path):
    """Yield (recording, frame index, depth_mm, labels, clutter) for every layout-truth frame."""
    for layout_path in sorted(folder.rglob("*.layout.parquet")):
        mcap = layout_path.with_name(layout_path.name.replace(".layout.parquet", ".mcap"))
        table = pq.read_table(layout_path).to_pylist()
        wanted = {row["frame"]: row for row in table}
        cfg = DecodeConfig(read_detections=False)
        for frame in read_frames(mcap, cfg, RecordingReport(mcap)):
            row = wanted.get(frame.index)
            if row is None or frame.depth_mm is None:
                continue
            labels = cv2.imdecode(np.frombuffer(row["labels_png"], np.uint8), cv2.IMREAD_UNCHANGED)
            clutter = cv2.imdecode(np.frombuffer(row["clutter_png"], np.uint8), cv2.IMREAD_UNCHANGED) > 0
            yield mcap.stem, frame.index, frame.depth_mm, frame.depth_intrinsics, labels, clutter


def nyu_frames():
    for mirror3d_id, label_name in NYU_FRAMES.items():
        depth = cv2.imread(str(REAL / "nyu_mirror3d" / "depth" / f"{mirror3d_id}.png"), cv2.IMREAD_UNCHANGED)
        color = cv2.imread(str(REAL / "nyu_mirror3d" / "color" / f"{mirror3d_id}.jpg"))
        label13 = cv2.imread(str(REAL / "nyu_labels13_ankurhanda" / "labels13" / label_name), cv2.IMREAD_UNCHANGED)
        label13 = label13[12:468, 16:624]
        truth = np.zeros(label13.shape, np.uint8)
        for nyu, ours in NYU_TO_LAYOUT.items():
            truth[label13 == nyu] = ours
        yield mirror3d_id, depth, color, truth, label13 > 0


def colorize_depth(depth_mm: npt.NDArray[np.uint16], max_mm: float = 6000) -> npt.NDArray[np.uint8]:
    image = cv2.applyColorMap((np.clip(depth_mm / max_mm, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    image[depth_mm == 0] = 0
    return image


def panel(images: list[npt.NDArray[np.uint8]], titles: list[str]) -> npt.NDArray[np.uint8]:
    tiles = []
    for image, title in zip(images, titles):
        tile = image.copy()
        cv2.putText(tile, title, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 2, cv2.LINE_AA)
        tiles.append(tile)
    return np.hstack(tiles)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--households", type=Path, default=None, help="folder of synthetic households")
    parser.add_argument("--weights", type=Path, nargs="*", default=[None], help="weights files (default: shipped)")
    parser.add_argument("--nyu", action="store_true", help="also the real NYU labelled frames")
    parser.add_argument("--near-px", type=int, default=8, help="'near clutter' radius in pixels (default 8)")
    parser.add_argument("--images", type=Path, default=None, help="write prediction images here")
    parser.add_argument("--image-weights", type=Path, default=None, help="weights for the images (default: first)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    parser.add_argument("--reuse", action="store_true",
                        help="also run the stage with reuse over every frame of each household recording: "
                             "reuse rate, and IoU of the (possibly reused) layouts on the truth frames")
    parser.add_argument("--no-crease", action="store_true", help="without the ceiling-crease refinement")
    parser.add_argument("--no-facing", action="store_true", help="without the check that a ceiling faces down")
    args = parser.parse_args()

    crease = None if args.no_crease else CreaseConfig()
    facing = None if args.no_facing else FacingConfig()
    models = {str(w) if w else "shipped": LayoutModel.load(w, crease=crease, facing=facing) for w in args.weights}
    results: dict[str, dict[str, object]] = {name: {} for name in models}
    image_model_name = str(args.image_weights) if args.image_weights else next(iter(models))
    if args.image_weights and image_model_name not in models:
        models[image_model_name] = LayoutModel.load(args.image_weights, crease=crease, facing=facing)
    if args.images:
        args.images.mkdir(parents=True, exist_ok=True)

    if args.households:
        tallies = {name: {"valid": Tally(), "all": Tally(), "near_clutter": Tally()} for name in models}
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * args.near_px + 1, 2 * args.near_px + 1))
        count = 0
        shown: list[npt.NDArray[np.uint8]] = []
        for recording, index, depth, intrinsics, truth, clutter in household_frames(args.households):
            count += 1
            valid = depth > 0
            near = (cv2.dilate(clutter.astype(np.uint8), kernel) > 0) & ~clutter & valid
            for name, model in models.items():
                predicted = labels_from_heatmaps(model.predict(depth[None], intrinsics)[0])
                tallies[name]["valid"].add(predicted, truth, valid)
                tallies[name]["all"].add(predicted, truth, np.ones_like(valid))
                # near clutter: the clutter pixels themselves and the walls around them
                tallies[name]["near_clutter"].add(predicted, truth, near | (clutter & valid))
                if args.images and name == image_model_name and count % 7 == 1 and len(shown) < 4:
                    shown.append(panel([colorize_depth(depth), PALETTE[truth], PALETTE[predicted]],
                                       [f"{recording} #{index} depth", "truth", "prediction"]))
        for name in models:
            results[name]["households"] = {
                "frames": count,
                "iou_valid_depth": dict(zip(CLASSES, tallies[name]["valid"].iou())),
                "iou_all_pixels": dict(zip(CLASSES, tallies[name]["all"].iou())),
                "wall_iou_near_clutter": tallies[name]["near_clutter"].iou()[0],
            }
        if args.images and shown:
            cv2.imwrite(str(args.images / "layout_households.png"), cv2.resize(np.vstack(shown), None, fx=0.6, fy=0.6))

    if args.households and args.reuse:
        for name, model in models.items():
            tally, frames_total, reused_total, per_recording = Tally(), 0, 0, {}
            for layout_path in sorted(args.households.rglob("*.layout.parquet")):
                mcap = layout_path.with_name(layout_path.name.replace(".layout.parquet", ".mcap"))
                truth_rows = {row["frame"]: row for row in pq.read_table(layout_path).to_pylist()}
                frames = read_frames(mcap, DecodeConfig(read_detections=False), RecordingReport(mcap))
                count = reused = 0
                for frame in segment_layout(frames, model, LayoutConfig()):
                    count += 1
                    reused += frame.layout_reused
                    row = truth_rows.get(frame.index)
                    if row is not None and frame.layout is not None:
                        truth = cv2.imdecode(np.frombuffer(row["labels_png"], np.uint8), cv2.IMREAD_UNCHANGED)
                        tally.add(labels_from_heatmaps(frame.layout), truth, frame.depth_mm > 0)
                per_recording[mcap.stem] = {"frames": count, "reused": reused}
                frames_total += count
                reused_total += reused
            results[name]["reuse"] = {
                "frames": frames_total,
                "reuse_rate": reused_total / max(frames_total, 1),
                "iou_valid_depth_with_reuse": dict(zip(CLASSES, tally.iou())),
                "per_recording": per_recording,
            }

    if args.nyu:
        for name, model in models.items():
            per_frame = {}
            tally = Tally()
            for mirror3d_id, depth, color, truth, labelled in nyu_frames():
                predicted = labels_from_heatmaps(model.predict(depth[None], NYU_INTRINSICS)[0])
                frame_tally = Tally()
                frame_tally.add(predicted, truth, labelled)
                tally.add(predicted, truth, labelled)
                per_frame[f"nyu_{int(mirror3d_id) + 1}"] = {
                    **dict(zip(CLASSES, frame_tally.iou())),
                    "predicted_px_of_absent_classes": frame_tally.false_positive_px(),
                    "labelled_px": int(labelled.sum()),
                }
                if args.images and name == image_model_name:
                    truth_image = PALETTE[truth].copy()
                    truth_image[~labelled] = 0
                    image = panel([color, colorize_depth(depth, 8000), truth_image, PALETTE[predicted]],
                                  [f"NYU #{int(mirror3d_id) + 1} colour", "depth", "truth (black: unlabelled)", "prediction"])
                    cv2.imwrite(str(args.images / f"layout_nyu_{int(mirror3d_id) + 1}.png"), cv2.resize(image, None, fx=0.5, fy=0.5))
            results[name]["nyu"] = {"per_frame": per_frame, "both_frames": dict(zip(CLASSES, tally.iou()))}
        if args.images:
            model = models[image_model_name]
            esanet = cv2.imread(str(REAL / "esanet_kinect2" / "sample_depth.png"), cv2.IMREAD_UNCHANGED)
            esanet_mm = np.where(esanet == 65535, 0, np.round(esanet / 10.0)).astype(np.uint16)  # 0.1 mm units
            esanet_k = Intrinsics(512, 424, 366.0, 366.0, 256.0, 212.0)
            predicted = labels_from_heatmaps(model.predict(esanet_mm[None], esanet_k)[0])
            rgb = cv2.imread(str(REAL / "esanet_kinect2" / "sample_rgb.png"))
            cv2.imwrite(str(args.images / "layout_esanet_kinect2.png"),
                        panel([rgb, colorize_depth(esanet_mm), PALETTE[predicted]],
                              ["real Kinect v2 (ESANet)", "depth", "prediction (no labels)"]))

    for name, figures in results.items():
        print(f"== {name}")
        print(json.dumps(figures, indent=1))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
