"""Where the chain breaks between the layout U-Net and the verdicts: the real pipe and the oracle
(the generator's truth layout, same planes and classify stages) side by side, per detection.

    python -m pipeline synth --households 6 --seconds 20 --fps 5 --seed 101 --layout-every 1 --out SYNTH
    python tools/diagnose_verdicts.py SYNTH --out DIAG.parquet [--set no_depth_on_wall_fraction=0 ...]

Runs, per recording, decode -> layout U-Net -> planes -> classify (the pipe) and decode -> truth
layout -> planes -> classify (the oracle) in lockstep, matches the detections to the truth
(eval.matching, the paper's protocol) and writes one row per detection:

- truth (real / reflection / duplicate / background / ignored), mirror_kind of a reflection;
- for p_ (pipe) and o_ (oracle): verdict, margin_m, plane index, the deciding plane's label,
  pixels, rms_m, and which fraction of its inlier pixels the truth labels wall / planar clutter;
  `p_on_wall_rule`: the verdict came from the no-depth-on-wall rule (no reference point);
- at the pipe's reference point's depth pixel: the U-Net's label and the truth's label (and
  whether the truth calls it planar clutter), and the box's support (pixels with depth).

and prints flag rates per truth category and mirror kind for both chains, then the pipe/oracle
disagreements grouped by a cause (see `cause`). `--set FIELD=VALUE` overrides ClassifyConfig
fields for both chains, `--planes-set` PlanesConfig fields, to try a change before making it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

from bench_classify_oracle import truth_layout, with_truth_layout  # noqa: E402
from eval.matching import match  # noqa: E402
from pipeline.cli_args import with_overrides  # noqa: E402
from recordings.frame import Frame, labels_from_heatmaps  # noqa: E402
from recordings.geometry import project  # noqa: E402
from recordings.reader import DecodeConfig, RecordingReport, read_frames  # noqa: E402
from stages.classify import ClassifyConfig, classify  # noqa: E402
from stages.planes import PlanesConfig, fit_planes_stage  # noqa: E402

LABEL_NAMES = {0: "none", 1: "wall", 2: "floor", 3: "ceiling"}


def _plane_rows(frame: Frame, prefix: str, truth_labels: np.ndarray | None,
                truth_clutter: np.ndarray | None) -> list[dict[str, object]]:
    """Per detection of one frame, the verdict and its deciding plane's description."""
    assert frame.verdicts is not None and frame.detections is not None
    v = frame.verdicts
    planes = frame.planes or ()
    rows = []
    for i in range(len(frame.detections)):
        index = int(v.plane_index[i])
        plane = planes[index] if 0 <= index < len(planes) else None
        row: dict[str, object] = {
            f"{prefix}verdict": v.verdict[i],
            f"{prefix}verdict_infinite": v.verdict_infinite[i],
            f"{prefix}margin_m": float(v.margin_m[i]),
            f"{prefix}plane": index,
            f"{prefix}z_m": float(v.point_m[i, 2]),
            f"{prefix}on_wall_rule": v.verdict[i] == "reflected" and not np.isfinite(v.point_m[i]).all(),
            f"{prefix}walls": sum(p.label == "wall" for p in planes),
            f"{prefix}plane_label": None if plane is None else plane.label,
            f"{prefix}plane_pixels": None if plane is None else int(plane.pixels),
            f"{prefix}plane_rms_m": None if plane is None else float(plane.rms_m),
            f"{prefix}plane_truth_wall": None,
            f"{prefix}plane_truth_clutter": None,
        }
        if plane is not None and plane.mask is not None and truth_labels is not None:
            mask = plane.mask
            if mask.shape == truth_labels.shape and mask.any():
                row[f"{prefix}plane_truth_wall"] = float((truth_labels[mask] == 1).mean())
                if truth_clutter is not None and truth_clutter.shape == mask.shape:
                    row[f"{prefix}plane_truth_clutter"] = float(truth_clutter[mask].mean())
        rows.append(row)
    return rows


def _pixel_label(labels: np.ndarray | None, point_m: np.ndarray, frame: Frame) -> int | None:
    if labels is None or not np.isfinite(point_m).all():
        return None
    u, v = project(np.asarray(point_m, np.float64), frame.depth_intrinsics)
    h, w = frame.depth_mm.shape if frame.depth_mm is not None else labels.shape
    row, col = int(v * labels.shape[0] / h), int(u * labels.shape[1] / w)
    if 0 <= row < labels.shape[0] and 0 <= col < labels.shape[1]:
        return int(labels[row, col])
    return None


def diagnose_recording(path: Path, cfg: ClassifyConfig, planes_cfg: PlanesConfig) -> list[dict[str, object]]:
    from stages.layout import LayoutConfig, LayoutModel, segment_layout

    layouts = truth_layout(path)
    layout_cfg = LayoutConfig()
    pipe = classify(fit_planes_stage(segment_layout(
        read_frames(path, DecodeConfig(), RecordingReport(path)), LayoutModel.from_config(layout_cfg),
        layout_cfg), planes_cfg), cfg)
    oracle = classify(with_truth_layout(read_frames(path, DecodeConfig(), RecordingReport(path)), layouts,
                                        False), cfg)
    rows: list[dict[str, object]] = []
    for p, o in zip(pipe, oracle, strict=True):
        if p.detections is None or len(p.detections) == 0 or p.verdicts is None or o.verdicts is None:
            continue
        truth = layouts.get(p.index)
        truth_labels = None if truth is None else labels_from_heatmaps(truth[0])
        truth_clutter = None if truth is None else truth[1]
        unet_labels = p.layout_labels()
        p_rows = _plane_rows(p, "p_", truth_labels, truth_clutter)
        o_rows = _plane_rows(o, "o_", truth_labels, truth_clutter)
        for i in range(len(p.detections)):
            point = p.verdicts.point_m[i]
            unet = _pixel_label(unet_labels, point, p)
            gt = _pixel_label(truth_labels, point, p)
            clutter = _pixel_label(None if truth_clutter is None else truth_clutter.astype(np.uint8), point, p)
            x0, y0, x1, y1 = (float(c) for c in p.detections.boxes[i])
            rows.append({
                "recording": p.recording, "frame": p.index, "stamp_ns": p.stamp_ns, "detection": i,
                "score": float(p.detections.scores[i]), "x0": x0, "y0": y0, "x1": x1, "y1": y1,
                "layout_reused": p.layout_reused,
                "ref_unet_label": None if unet is None else LABEL_NAMES[unet],
                "ref_truth_label": None if gt is None else LABEL_NAMES[gt],
                "ref_truth_clutter": None if clutter is None else bool(clutter),
                **p_rows[i], **o_rows[i],
            })
    return rows


def cause(row: dict[str, object]) -> str:
    """A short name for why the pipe's verdict differs from the oracle's."""
    p, o = row["p_verdict"], row["o_verdict"]
    if p == "reflected" and row["p_on_wall_rule"]:
        return "no-depth-on-wall rule (U-Net wall, no depth return)"
    if p == "reflected":
        wall = row["p_plane_truth_wall"]
        if wall is not None and wall < 0.5:
            clutter = row["p_plane_truth_clutter"] or 0.0
            return f"deciding 'wall' plane is mostly not wall in truth ({'planar clutter' if clutter >= 0.5 else 'other'})"
        return "deciding plane is a true wall (geometry/extent/margin)"
    if o == "reflected" and p != "reflected":
        if p == "unknown":
            return "pipe unknown (no reference point / no wall planes)"
        if row["p_plane"] == -1:
            return "pipe: no wall plane crossed (wall missing or extent too small)"
        return "pipe: crossed a wall, not behind it (plane in front / margin)"
    return f"other ({p} vs {o})"


def rates(table: pl.DataFrame, prefix: str) -> pl.DataFrame:
    """Flag rates per truth category and mirror kind (score >= 0.5)."""
    return (table.group_by("truth", "mirror_kind")
            .agg(pl.len().alias("n"),
                 (pl.col(f"{prefix}verdict") == "reflected").mean().mul(100).round(1).alias("flagged_%"),
                 (pl.col(f"{prefix}verdict") == "unknown").mean().mul(100).round(1).alias("unknown_%"))
            .sort("truth", "mirror_kind"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("synth", type=Path, help="folder of `pipeline synth` households (--layout-every 1)")
    parser.add_argument("--out", type=Path, help="write the per-detection table here (Parquet)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="ClassifyConfig override, for both chains")
    parser.add_argument("--planes-set", action="append", default=[], metavar="FIELD=VALUE",
                        help="PlanesConfig override, for both chains")
    parser.add_argument("--min-score", type=float, default=0.5)
    parser.add_argument("--show", type=int, default=8, help="example rows per cause")
    args = parser.parse_args()
    cfg = with_overrides(ClassifyConfig(), args.set)
    planes_cfg = with_overrides(PlanesConfig(), args.planes_set)
    start = time.perf_counter()
    rows = []
    paths = sorted(args.synth.rglob("*.mcap"))
    for path in paths:
        rows += diagnose_recording(path, cfg, planes_cfg)  # type: ignore[arg-type]
    table = pl.DataFrame(rows, infer_schema_length=None)
    truth = pl.concat([pl.read_parquet(p) for p in sorted(args.synth.rglob("*.truth.parquet"))], how="diagonal")
    matched = match(table, truth, min_visible_fraction=0.1).detections
    kinds = truth.filter(pl.col("kind") == "reflected").select(
        "recording", "stamp_ns", pl.col("person_id").alias("reflection_person_id"),
        pl.col("mirror_id").alias("reflection_mirror_id"), "mirror_kind").unique()
    matched = matched.join(kinds, on=["recording", "stamp_ns", "reflection_person_id", "reflection_mirror_id"],
                           how="left")
    matched = matched.with_columns(pl.Series("cause", [cause(r) for r in matched.iter_rows(named=True)]))
    if args.out:
        matched.write_parquet(args.out)
    print(f"{len(paths)} recordings, {matched.height} detections, {time.perf_counter() - start:.0f} s")
    scored = matched.filter(pl.col("score") >= args.min_score)
    with pl.Config(tbl_rows=60, tbl_cols=20, tbl_width_chars=200, tbl_hide_column_data_types=True):
        for prefix, name in (("p_", "pipe (U-Net layout)"), ("o_", "oracle (truth layout)")):
            print(f"\n{name}, score >= {args.min_score}:")
            print(rates(scored, prefix))
        wrong = scored.filter(
            ((pl.col("truth") == "real") & (pl.col("p_verdict") == "reflected") & (pl.col("o_verdict") != "reflected"))
            | ((pl.col("truth") == "reflection") & (pl.col("p_verdict") != "reflected")
               & (pl.col("o_verdict") == "reflected")))
        print("\npipe worse than oracle, by cause:")
        print(wrong.group_by("truth", "cause").len().sort("truth", "len", descending=[False, True]))
        print("\nreal people the pipe flags, by U-Net label / truth label at the reference point:")
        print(scored.filter((pl.col("truth") == "real") & (pl.col("p_verdict") == "reflected"))
              .group_by("ref_unet_label", "ref_truth_label", "ref_truth_clutter").len().sort("len", descending=True))
        columns = ["recording", "frame", "detection", "truth", "mirror_kind", "p_verdict", "o_verdict", "p_margin_m",
                   "o_margin_m", "p_z_m", "p_plane", "p_plane_pixels", "p_plane_rms_m", "p_plane_truth_wall",
                   "p_plane_truth_clutter", "ref_unet_label", "ref_truth_label"]
        for (name,), group in wrong.group_by("cause"):
            print(f"\n{name}: {group.height}")
            print(group.select(columns).head(args.show))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
