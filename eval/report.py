"""Evaluate a `pipeline run` output against ground truth and write the report.

    python -m pipeline eval DIR [--gt GT]

writes DIR/report.md, DIR/report.html (self-contained), DIR/metrics.json, DIR/plots/pr_*.png and
the failure index DIR/failures/failures.parquet. From Python (the demo does this):

    from eval.report import evaluate
    summary = evaluate(Path("out"), None)
    print(summary.table_markdown())
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import polars as pl

from eval import cocoscore, io
from eval.document import Document
from eval.matching import IOU_THRESHOLD, TRUTH_CATEGORIES, Matching, match, outcome
from eval.metrics import METRIC_NAMES, Scored, bootstrap, curve, relative_change, summarize
from eval.plots import plot_pr

EVALUATIONS: dict[str, str] = {
    "detector": "detector alone",
    "filter": "+ filter (verdict ≠ reflected)",
    "paper": "+ paper's rule (verdict_infinite ≠ reflected)",
    "oracle": "oracle (drops exactly the detections of reflections)",
}
"""The four evaluations of every table: which detections each keeps is in `_kept`."""

TABLE_LABELS: dict[str, str] = {"detector": "detector alone", "filter": "+ filter", "paper": "+ paper's rule",
                                "oracle": "oracle"}
TABLE_LEGEND = ("filter: verdict ≠ reflected; paper's rule: verdict_infinite ≠ reflected (every wall plane "
                "infinite); oracle: drops exactly the detections of reflections; change: relative to the detector alone.")

FAILURE_KINDS = ("real_flagged", "reflection_kept", "unknown")
"""real_flagged: a detection of a real person (truth real or duplicate) with verdict reflected;
reflection_kept: a detection of a reflection with verdict real; unknown: any detection with
verdict unknown (a reflection with verdict unknown is listed here, with truth = reflection)."""

CONVENTIONS = [
    f"Matching: per frame (recording, stamp_ns), detections in descending score order each take the "
    f"not-yet-matched real person of highest IoU >= {IOU_THRESHOLD} (TP); real persons below the visibility "
    "threshold are ignored (a detection matched to one is neither TP nor FP; each absorbs at most one detection, "
    "as with COCO's ignore flag) and are not counted in recall; every other detection is a FP. A FP with IoU >= "
    "0.5 with a reflected image is a detection of a reflection.",
    "Each evaluation is matched afresh on the detections it keeps (removing a detection frees its person).",
    "Precision@t, recall@t: over detections with score >= t. F1@t = 2PR/(P+R). Best F1: the maximum over all "
    "score thresholds (the threshold is given).",
    "AP: all-point interpolated (PASCAL VOC 2010+), IoU 0.5: the area under the precision envelope "
    "max_{r' >= r} p(r'), one point per detection in descending score order; recall never reached counts as "
    "precision 0. Checked against pycocotools (COCOeval with iouThrs=[0.5] and a 100001-point recall grid).",
    "Relative change = (after - before) / before, against the detector alone.",
    "CIs: 95 % percentile bootstrap over whole units (households by default), paired across evaluations. "
    "Frames of one household share room, mirrors and people, so they are strongly correlated; resampling "
    "frames would give intervals far too narrow. With few units the intervals are coarse.",
    "Oracle: drops exactly the detections whose truth is `reflection` (from matching the detector alone); it is "
    "the best any reflection filter can do with these detections.",
    "Frames with detections but no truth rows count as frames without people (truth has one row per person "
    "image, so an empty frame has none); recordings without any truth file are left out and listed.",
]


@dataclass(frozen=True, slots=True)
class EvalConfig:
    """How `evaluate` scores and reports."""

    min_visible_fraction: float = 0.2
    """Real persons less visible than this are ignored (neither help nor hurt)."""
    bootstrap_replicates: int = 1000
    """Bootstrap resamples for the CIs (0: no CIs)."""
    bootstrap_unit: Literal["household", "recording"] = "household"
    """What the bootstrap resamples: whole households (default) or whole recordings."""
    seed: int = 0
    """Seed of the bootstrap's random draws."""
    confusion_min_score: float = 0.5
    """The filter's confusion counts detections with at least this score (the paper's operating point)."""
    failures_min_score: float = 0.0
    """Failure index: detections with at least this score (0: every detection)."""
    worst_households: int = 3
    """How many households the report lists with their failures."""
    failures_listed: int = 10
    """Failures listed per worst household in the report (the index holds all)."""
    rerun_timeline: str = "frame"
    """Timeline of the .rrd files on which a failure's `frame` is selected."""
    plot_households: bool = True
    """Write one PR-curve PNG per household besides the overall one."""
    crosscheck: bool = True
    """Recompute each evaluation's AP with pycocotools (if installed) and report the difference."""


@dataclass(frozen=True)
class Summary:
    """What evaluate wrote and the numbers, for printing."""

    results_dir: Path
    report_md: Path
    report_html: Path
    metrics_json: Path
    failures_path: Path
    plots: tuple[Path, ...]
    metrics: dict = field(repr=False)

    def table_markdown(self) -> str:
        """Table I (overall), the filter's confusion in one line, and where the report is."""
        lines = [
            f"Overall, {self.metrics['inputs']['households']} households, {self.metrics['inputs']['frames']} frames, "
            f"{self.metrics['inputs']['persons_counted']} real persons counted:",
            "",
            *_table_one_markdown(self.metrics["overall"], self.metrics["overall_change"]),
            "",
            TABLE_LEGEND,
            _confusion_line(self.metrics["confusion"]["verdict"]),
            f"Report: {self.report_md} (and {self.report_html.name}); failures: {self.failures_path}",
        ]
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------- formatting


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}f}"


def _pct(x: float | None, signed: bool = True) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x * 100:+.1f} %" if signed else f"{x * 100:.1f} %"


TABLE_COLUMNS = [
    ("P@0.5", "precision@0.5"),
    ("R@0.5", "recall@0.5"),
    ("F1@0.5", "f1@0.5"),
    ("P@0.7", "precision@0.7"),
    ("R@0.7", "recall@0.7"),
    ("F1@0.7", "f1@0.7"),
    ("best F1", "best_f1"),
    ("at score", "best_f1_threshold"),
    ("AP", "ap"),
]


def _table_one_rows(metrics: dict, change: dict, ci: dict | None = None) -> tuple[list[str], list[list[str]]]:
    headers = ["", *[h for h, _ in TABLE_COLUMNS]]
    rows = []
    for name, label in TABLE_LABELS.items():
        m = metrics[name]
        ci_m = (ci or {}).get(name, {})

        def cell(key: str) -> str:
            value = _fmt(m[key], 2 if key == "best_f1_threshold" else 3)
            lo_hi = ci_m.get(key)
            if lo_hi and key != "best_f1_threshold" and all(v is not None and math.isfinite(v) for v in lo_hi):
                value += f" [{lo_hi[0]:.3f}, {lo_hi[1]:.3f}]"
            return value

        rows.append([label, *[cell(k) for _, k in TABLE_COLUMNS]])
        if name != "detector":
            ch = change[name]
            ci_c = (ci or {}).get(f"{name}/change", {})

            def cell_change(key: str) -> str:
                if key == "best_f1_threshold":
                    return ""
                value = _pct(ch[key])
                lo_hi = ci_c.get(key)
                if lo_hi and all(v is not None and math.isfinite(v) for v in lo_hi):
                    value += f" [{lo_hi[0] * 100:+.1f}, {lo_hi[1] * 100:+.1f}]"
                return value

            rows.append(["  change", *[cell_change(k) for _, k in TABLE_COLUMNS]])
    return headers, rows


def _table_one_markdown(metrics: dict, change: dict) -> list[str]:
    doc = Document("", Path("."))
    headers, rows = _table_one_rows(metrics, change)
    doc.table(headers, rows)
    return [line for line in doc.markdown().splitlines()[2:] if line]


def _confusion_line(conf: dict) -> str:
    h = conf["headline"]
    return (
        f"Filter at score >= {conf['min_score']}: flags {_pct(h['reflections_flagged'], False)} of "
        f"{h['reflections']} detections of reflections{_person_boxes_part(h)}, "
        f"wrongly flags {_pct(h['real_flagged'], False)} of {h['real']} detections of real people"
        f"{_reflection_boxes_part(h)}; {_pct(h['unknown_share'], False)} of {h['detections']} "
        f"detections unknown{_from_track_part(h)}{_smoothed_part(h)}; {_pct(h['pairing_rate'], False)} of "
        "reflections paired."
    )


def _reflection_boxes_part(headline: dict) -> str:
    """' (K of them overlap a reflection's box ...)' when some flagged real people's boxes overlap a
    reflection's box more than the person's."""
    count = headline.get("real_flagged_reflection_boxes", 0)
    return "" if not count else (f" ({count} of them overlap a reflection's box more than the person's: "
                                 "the detector's box of the reflection, which the matching gave the real person)")


def _person_boxes_part(headline: dict) -> str:
    """' (K of them ...)' when some reflections kept are boxes that overlap a real person's more."""
    count = headline.get("reflections_kept_person_boxes", 0)
    return "" if not count else (f" ({count} of the reflections kept overlap a real person's box more than the "
                                 "reflection's: the person's own box, left to the reflection by the matching)")


def _from_track_part(headline: dict) -> str:
    """', X % carried along tracks' when the results say which verdicts were (verdict_from_track)."""
    share = headline.get("from_track_share", float("nan"))
    return "" if share is None or not math.isfinite(share) else f", {_pct(share, False)} carried along tracks"


def _smoothed_part(headline: dict) -> str:
    """', X % smoothed along tracks' when the results say which verdicts were (verdict_smoothed)."""
    share = headline.get("smoothed_share", float("nan"))
    return "" if share is None or not math.isfinite(share) else f", {_pct(share, False)} smoothed along tracks"


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return _json_safe(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


# --------------------------------------------------------------------------------------------- the steps


def _scope(
    dets: pl.DataFrame, frames: pl.DataFrame | None, truth: pl.DataFrame
) -> tuple[pl.DataFrame, pl.DataFrame, list[str], dict]:
    """Restrict detections and truth to the recordings both know, and truth to processed frames."""
    notes: list[str] = []
    processed = frames.select("recording", "stamp_ns").unique() if frames is not None else None
    result_recs = set(dets["recording"].unique().to_list())
    if processed is not None:
        result_recs |= set(processed["recording"].unique().to_list())
    truth_recs = set(truth["recording"].unique().to_list())
    no_truth = sorted(result_recs - truth_recs)
    no_result = sorted(truth_recs - result_recs)
    if no_truth:
        notes.append(f"{len(no_truth)} recording(s) with results but no truth were left out: {', '.join(no_truth[:10])}")
    if no_result:
        notes.append(f"{len(no_result)} recording(s) with truth but no results were left out: {', '.join(no_result[:10])}")
    recs = sorted(result_recs & truth_recs)
    if not recs:
        raise io.EvalInputError(
            f"no recording is in both the results ({sorted(result_recs)[:5]}) and the truth ({sorted(truth_recs)[:5]})"
        )
    dets = dets.filter(pl.col("recording").is_in(recs))
    truth = truth.filter(pl.col("recording").is_in(recs))
    if processed is not None:
        processed = processed.filter(pl.col("recording").is_in(recs))
        truth_frames = truth.select("recording", "stamp_ns").unique()
        unprocessed = truth_frames.join(processed, on=["recording", "stamp_ns"], how="anti")
        if unprocessed.height:
            notes.append(
                f"{unprocessed.height} annotated frame(s) are not in DIR/frames (not processed: unpaired or failed); "
                "their persons are left out of recall"
            )
            truth = truth.join(processed, on=["recording", "stamp_ns"], how="semi")
        n_frames = processed.height
    else:
        n_frames = pl.concat([dets.select("recording", "stamp_ns"), truth.select("recording", "stamp_ns")]).unique().height
    empty = dets.select("recording", "stamp_ns").unique().join(
        truth.select("recording", "stamp_ns").unique(), on=["recording", "stamp_ns"], how="anti"
    )
    if empty.height:
        notes.append(f"{empty.height} frame(s) with detections have no truth rows: scored as frames without people")
    return dets, truth, notes, {"frames": n_frames, "recordings": len(recs)}


def _kept(matching: Matching) -> dict[str, np.ndarray]:
    d = matching.detections
    return {
        "detector": np.ones(d.height, np.bool_),
        "filter": (d["verdict"] != "reflected").to_numpy(),
        "paper": (d["verdict_infinite"] != "reflected").to_numpy(),
        "oracle": (d["truth"] != "reflection").to_numpy(),
    }


def _confusion(d: pl.DataFrame, column: str, min_score: float) -> dict:
    """Truth category x verdict counts over detections with score >= min_score, and the headline shares."""
    d = d.filter(pl.col("score") >= min_score)
    table = {t: {v: 0 for v in io.VERDICTS} for t in TRUTH_CATEGORIES}
    for t, v, n in d.group_by("truth", column).len().iter_rows():
        table[t][v] = int(n)

    def share(num: int, den: int) -> float:
        return num / den if den else float("nan")

    refl = sum(table["reflection"].values())
    real = sum(table["real"].values()) + sum(table["duplicate"].values())
    real_flagged = table["real"]["reflected"] + table["duplicate"]["reflected"]
    unknown = sum(row["unknown"] for row in table.values())
    paired = d.filter((pl.col("truth") == "reflection") & (pl.col("pair") >= 0)).height
    # a real person close in front of a mirror, their reflection's box overlapping theirs: the
    # higher-scoring box takes the person (reflections are no truth objects). A flagged "real person"
    # whose box overlaps the reflection's more is the reflection's box; a kept "reflection" whose box
    # overlaps the person's more is the person's own, left to the reflection's truth.
    swapped_real, swapped_reflection = 0, 0
    if {"best_reflection_iou", "best_real_iou"} <= set(d.columns):
        more_reflection = pl.col("best_reflection_iou") > pl.col("best_real_iou")
        swapped_real = d.filter(pl.col("truth").is_in(["real", "duplicate"]) & (pl.col(column) == "reflected")
                                & more_reflection).height
        swapped_reflection = d.filter((pl.col("truth") == "reflection") & (pl.col(column) == "real")
                                      & (pl.col("best_real_iou") >= IOU_THRESHOLD) & ~more_reflection).height
    flagged = d.filter(pl.col(column) == "reflected")
    return {
        "column": column,
        "min_score": min_score,
        "counts": table,
        "headline": {
            "detections": d.height,
            "reflections": refl,
            "reflections_flagged": share(table["reflection"]["reflected"], refl),
            "real": real,
            "real_flagged": share(real_flagged, real),
            "real_flagged_reflection_boxes": swapped_real,
            "reflections_kept_person_boxes": swapped_reflection,
            "unknown_share": share(unknown, d.height),
            "pairing_rate": share(paired, refl),
            "flagged_paired": share(flagged.filter(pl.col("pair") >= 0).height, flagged.height),
            "from_track_share": (share(int(d["verdict_from_track"].sum()), d.height)
                                 if "verdict_from_track" in d.columns else float("nan")),
            # the track's majority overrode this frame's: `verdict` only (verdict_infinite is per frame)
            "smoothed_share": (share(int(d["verdict_smoothed"].sum()), d.height)
                               if column == "verdict" and "verdict_smoothed" in d.columns else float("nan")),
        },
    }


def _failures(d: pl.DataFrame, persons: pl.DataFrame, results_dir: Path, cfg: EvalConfig) -> pl.DataFrame:
    """One row per failing detection (FAILURE_KINDS), with what opens it in Rerun."""
    person_info = persons.select(
        pl.col("person").alias("_person"),
        pl.col("person_id").alias("_person_id"),
        pl.col("visible_fraction").alias("_visible_fraction"),
        pl.col("behind_door").alias("_behind_door"),
        pl.col("pose").alias("_pose"),
    )
    f = (
        d.filter(pl.col("score") >= cfg.failures_min_score)
        .with_columns(
            pl.when(pl.col("truth").is_in(["real", "duplicate"]) & (pl.col("verdict") == "reflected"))
            .then(pl.lit("real_flagged"))
            .when((pl.col("truth") == "reflection") & (pl.col("verdict") == "real"))
            .then(pl.lit("reflection_kept"))
            .when(pl.col("verdict") == "unknown")
            .then(pl.lit("unknown"))
            .otherwise(pl.lit(None, pl.String))
            .alias("failure")
        )
        .filter(pl.col("failure").is_not_null())
        # The person a real/duplicate/ignored detection is of: its match, else its best-IoU counted person.
        .with_columns(
            pl.when(pl.col("matched_person") >= 0).then(pl.col("matched_person"))
            .otherwise(pl.col("best_real_person")).alias("_person")
        )
        .join(person_info, on="_person", how="left")
    )
    rrd = pl.lit(str(results_dir) + "/") + pl.col("recording") + pl.lit(".rrd")
    existing = {p.stem for p in results_dir.glob("*.rrd")}
    f = f.with_columns(
        pl.when(pl.col("truth") == "reflection")
        .then(pl.col("reflection_person_id"))
        .otherwise(pl.col("_person_id"))
        .alias("person_id"),
        pl.when(pl.col("truth") == "reflection").then(pl.lit(None, pl.Float32))
        .otherwise(pl.col("_visible_fraction")).alias("visible_fraction"),
        pl.when(pl.col("truth") == "reflection").then(pl.lit(None, pl.Boolean))
        .otherwise(pl.col("_behind_door")).alias("behind_door"),
        pl.when(pl.col("truth") == "reflection").then(pl.lit(None, pl.String))
        .otherwise(pl.col("_pose")).alias("pose"),
        pl.when(pl.col("truth") == "reflection").then(pl.col("reflection_mirror_kind"))
        .otherwise(pl.lit(None, pl.String)).alias("mirror_kind"),
        pl.when(pl.col("truth") == "reflection")
        .then(pl.col("reflection_mirror_id"))
        .otherwise(pl.lit(-1, pl.Int32))
        .alias("mirror_id"),
        pl.when(pl.col("truth") == "reflection")
        .then(pl.col("best_reflection_iou"))
        .otherwise(pl.col("best_real_iou"))
        .alias("iou"),
        pl.col("best_reflection_iou").cast(pl.Float32).alias("reflection_iou"),
        rrd.alias("rrd"),
        pl.col("recording").is_in(sorted(existing)).alias("rrd_exists"),
        (pl.lit("rerun ") + rrd).alias("open_command"),
        pl.lit(cfg.rerun_timeline).alias("timeline"),
        pl.col("frame").alias("time"),
    )
    columns = [
        "failure", "household", "recording", "frame", "stamp_ns", "detection", "score", "truth", "verdict",
        "verdict_infinite", "margin_m", "plane", "pair", "track", "x0", "y0", "x1", "y1", "person_id",
        "visible_fraction", "behind_door", "pose", "mirror_id", "mirror_kind", "iou", "reflection_iou", "rrd",
        "rrd_exists", "open_command", "timeline", "time",
    ]
    return f.select(columns).with_columns(pl.col("iou").cast(pl.Float32)).sort(
        ["household", "recording", "frame", "detection"]
    )


# --------------------------------------------------------------------------------------------- evaluate


def evaluate(results_dir: Path, gt_dir: Path | None, cfg: EvalConfig = EvalConfig()) -> Summary:
    """Score DIR against the truth, write report.md/.html, metrics.json, plots/ and failures/; return the Summary."""
    t_start = time.perf_counter()
    results_dir = Path(results_dir)
    gt_dir = Path(gt_dir) if gt_dir is not None else None
    truth_files = io.find_truth_files(results_dir, gt_dir)
    dets_all = io.load_detections(results_dir)
    frames = io.load_frames(results_dir)
    truth_all = io.load_truth(truth_files)
    dets, truth, notes, scope_counts = _scope(dets_all, frames, truth_all)

    m = match(dets, truth, cfg.min_visible_fraction)
    d = m.detections
    # Household of each recording: the results' word, else the truth's.
    rec_household = dict(
        pl.concat([d.select("recording", "household"), truth.select("recording", "household")])
        .unique(subset="recording", keep="first")
        .iter_rows()
    )
    households = sorted(set(rec_household.values()))
    recordings = sorted(rec_household)
    units = households if cfg.bootstrap_unit == "household" else recordings
    unit_index = {u: i for i, u in enumerate(units)}
    unit_household = np.array(
        [households.index(u if cfg.bootstrap_unit == "household" else rec_household[u]) for u in units]
    )
    key = "household" if cfg.bootstrap_unit == "household" else "recording"
    det_unit = np.array([unit_index[u] for u in d[key].to_list()], np.int64)
    counted = m.persons.filter(pl.col("counted"))
    if cfg.bootstrap_unit == "household":
        counted = counted.with_columns(
            pl.col("recording").replace_strict(rec_household, return_dtype=pl.String).alias("household")
        )
    persons_per_unit = np.zeros(len(units))
    for u, n in counted.group_by(key).len().iter_rows():
        persons_per_unit[unit_index[u]] = n

    kept = _kept(m)
    score = d["score"].to_numpy().astype(np.float64)
    scored: dict[str, Scored] = {}
    for name in EVALUATIONS:
        tp, fp = outcome(m, kept[name])
        scored[name] = Scored.build(score, tp, fp, det_unit, persons_per_unit)

    overall = {name: summarize(s) for name, s in scored.items()}
    overall_change = {
        name: {k: relative_change(overall["detector"][k], overall[name][k]) for k in METRIC_NAMES}
        for name in EVALUATIONS
        if name != "detector"
    }
    ci = bootstrap(scored, "detector", cfg.bootstrap_replicates, cfg.seed)

    per_household: dict[str, dict] = {}
    for hi, h in enumerate(households):
        sub = {name: s.subset(np.flatnonzero(unit_household == hi)) for name, s in scored.items()}
        hm = {name: summarize(s) for name, s in sub.items()}
        dh = d.filter(pl.col("household") == h)
        hh_recs = sorted(r for r, hh in rec_household.items() if hh == h)
        per_household[h] = {
            "recordings": hh_recs,
            "frames": (
                frames.filter(pl.col("recording").is_in(hh_recs)).select("recording", "stamp_ns").unique().height
                if frames is not None
                else dh.select("recording", "stamp_ns").unique().height
            ),
            "metrics": hm,
            "change": {
                name: {k: relative_change(hm["detector"][k], hm[name][k]) for k in METRIC_NAMES}
                for name in EVALUATIONS
                if name != "detector"
            },
            "confusion": _confusion(dh, "verdict", cfg.confusion_min_score),
            "_curves": {name: curve(s) for name, s in sub.items()},
        }

    confusion = {
        "verdict": _confusion(d, "verdict", cfg.confusion_min_score),
        "verdict_infinite": _confusion(d, "verdict_infinite", cfg.confusion_min_score),
    }
    failures = _failures(d, m.persons, results_dir, cfg)
    failures_dir = results_dir / "failures"
    failures_dir.mkdir(exist_ok=True)
    failures_path = failures_dir / "failures.parquet"
    tmp = failures_dir / "failures.parquet.tmp"
    failures.write_parquet(tmp)
    tmp.replace(failures_path)

    plots_dir = results_dir / "plots"
    curves = {name: curve(s) for name, s in scored.items()}
    aps = {name: overall[name]["ap"] for name in EVALUATIONS}
    plots = [plot_pr(curves, EVALUATIONS, aps, "All households", plots_dir / "pr_overall.png")]
    household_plots: dict[str, Path] = {}
    if cfg.plot_households:
        for h in households:
            hc = per_household[h]["_curves"]
            hap = {name: per_household[h]["metrics"][name]["ap"] for name in EVALUATIONS}
            household_plots[h] = plot_pr(hc, EVALUATIONS, hap, f"household {h}", plots_dir / f"pr_{_slug(h)}.png")
            plots.append(household_plots[h])

    timings = {}
    if frames is not None:
        for col in [c for c in frames.columns if c.endswith("_ms")]:
            s = frames[col].cast(pl.Float64).drop_nulls()
            if s.len():
                timings[col[:-3]] = {"mean_ms": s.mean(), "median_ms": s.median(), "p95_ms": s.quantile(0.95)}

    crosscheck: dict = {}
    if cfg.crosscheck and cocoscore.available():
        for name in EVALUATIONS:
            ap_coco, _ = cocoscore.coco_ap(d.filter(pl.Series(kept[name])), truth, cfg.min_visible_fraction)
            crosscheck[name] = {"ap": overall[name]["ap"], "coco_ap": ap_coco,
                                "abs_diff": abs(overall[name]["ap"] - ap_coco)}
    elif cfg.crosscheck:
        crosscheck["skipped"] = "pycocotools is not installed (pip install pycocotools)"

    failure_counts = {k: int(failures.filter(pl.col("failure") == k).height) for k in FAILURE_KINDS}
    metrics = {
        "results_dir": str(results_dir),
        "truth_files": [str(p) for p in truth_files],
        "config": asdict(cfg),
        "conventions": CONVENTIONS,
        "notes": notes,
        "inputs": {
            "households": len(households),
            "recordings": scope_counts["recordings"],
            "frames": scope_counts["frames"],
            "detections": d.height,
            "persons_counted": int(persons_per_unit.sum()),
            "persons_ignored": int(m.persons.filter(~pl.col("counted")).height),
            "reflected_images": int(truth.filter(pl.col("kind") == "reflected").height),
            "detections_by_truth": {t: int(d.filter(pl.col("truth") == t).height) for t in TRUTH_CATEGORIES},
        },
        "evaluations": EVALUATIONS,
        "overall": overall,
        "overall_change": overall_change,
        "ci": {name: {k: list(v) for k, v in ms.items()} for name, ms in ci.items()},
        "ci_unit": cfg.bootstrap_unit,
        "households": {h: {k: v for k, v in per_household[h].items() if not k.startswith("_")} for h in households},
        "confusion": confusion,
        "timings_ms": timings,
        "crosscheck": crosscheck,
        "failures": {"path": str(failures_path), "counts": failure_counts},
    }

    report_md = results_dir / "report.md"
    report_html = results_dir / "report.html"
    metrics_json = results_dir / "metrics.json"
    doc = _document(results_dir, metrics, failures, plots[0], household_plots, cfg)
    metrics["eval_seconds"] = time.perf_counter() - t_start
    _write_text(metrics_json, json.dumps(_json_safe(metrics), indent=1, allow_nan=False))
    _write_text(report_md, doc.markdown())
    _write_text(report_html, doc.html())
    return Summary(results_dir, report_md, report_html, metrics_json, failures_path, tuple(plots), _json_safe(metrics))


# --------------------------------------------------------------------------------------------- the report


def _worst_households(metrics: dict, failures: pl.DataFrame, cfg: EvalConfig) -> list[str]:
    """Households by failures (all kinds) at the confusion score, most first, then by the filter's F1@0.5."""
    op = failures.filter(pl.col("score") >= cfg.confusion_min_score)
    counts = dict(op.group_by("household").len().iter_rows())

    def key(h: str):
        f1 = metrics["households"][h]["metrics"]["filter"]["f1@0.5"]
        return (-counts.get(h, 0), f1 if f1 is not None and math.isfinite(f1) else 1.0, h)

    ranked = sorted(metrics["households"], key=key)
    return [h for h in ranked if counts.get(h, 0) > 0][: cfg.worst_households]


def _failure_rows(f: pl.DataFrame) -> list[list[str]]:
    return [
        [
            r["failure"], r["recording"], str(r["frame"]), str(r["stamp_ns"]), _fmt(r["score"], 2), r["truth"],
            r["verdict"], r["verdict_infinite"], _fmt(r["margin_m"], 2), str(r["pair"]),
            f"`{r['open_command']}` → {r['timeline']} {r['time']}",
        ]
        for r in f.iter_rows(named=True)
    ]


FAILURE_HEADERS = ["failure", "recording", "frame", "stamp_ns", "score", "truth", "verdict", "infinite",
                   "margin m", "pair", "open in Rerun"]


def _document(results_dir: Path, metrics: dict, failures: pl.DataFrame, overall_plot: Path,
              household_plots: dict[str, Path], cfg: EvalConfig) -> Document:
    doc = Document("Mirage evaluation", results_dir)
    inp = metrics["inputs"]
    doc.paragraph(
        f"Results `{results_dir}`, truth from {len(metrics['truth_files'])} file(s). "
        f"{inp['households']} households, {inp['recordings']} recordings, {inp['frames']} frames, "
        f"{inp['detections']} detections; {inp['persons_counted']} real persons counted, {inp['persons_ignored']} "
        f"ignored (visible fraction < {cfg.min_visible_fraction}), {inp['reflected_images']} reflected images."
    )
    by_truth = ", ".join(f"{k} {v}" for k, v in inp["detections_by_truth"].items())
    doc.paragraph(f"Detections by truth (matching the detector alone): {by_truth}.")
    if metrics["notes"]:
        doc.bullets(metrics["notes"])

    doc.heading(2, "Table I: all households")
    headers, rows = _table_one_rows(metrics["overall"], metrics["overall_change"], metrics["ci"])
    doc.table(headers, rows)
    doc.paragraph(TABLE_LEGEND)
    if metrics["ci"]:
        doc.paragraph(
            f"[lo, hi]: 95 % bootstrap interval over {metrics['ci_unit']}s ({cfg.bootstrap_replicates} resamples; "
            "for a change row, the interval of the relative change in percent)."
        )
    else:
        doc.paragraph(f"No confidence intervals: fewer than two {metrics['ci_unit']}s (or bootstrap off).")
    doc.images([overall_plot], ["PR curves, all households"])
    cc = metrics["crosscheck"]
    if "skipped" in cc:
        doc.paragraph(f"Independent AP check skipped: {cc['skipped']}.")
    elif cc:
        doc.paragraph(
            "Independent AP check (pycocotools COCOeval, IoU 0.5, ignored persons as COCO `ignore`, "
            f"{cocoscore.RECALL_POINTS}-point recall grid): "
            + "; ".join(f"{n} {_fmt(v['coco_ap'], 4)} vs ours {_fmt(v['ap'], 4)}" for n, v in cc.items())
            + f" (largest difference {max(v['abs_diff'] for v in cc.values()):.1e})."
        )

    doc.heading(2, "The filter's confusion")
    for conf in metrics["confusion"].values():
        doc.paragraph(f"**{conf['column']}**: " + _confusion_line(conf))
        doc.table(
            ["truth \\ verdict", *io.VERDICTS, "total"],
            [[t, *[str(conf["counts"][t][v]) for v in io.VERDICTS], str(sum(conf["counts"][t].values()))]
             for t in TRUTH_CATEGORIES],
        )

    doc.heading(2, "Per household")
    rows = []
    for h, hd in metrics["households"].items():
        m, ch, conf = hd["metrics"], hd["change"]["filter"], hd["confusion"]["headline"]
        rows.append([
            h, str(len(hd["recordings"])), str(hd["frames"]), str(int(m["detector"]["persons"])),
            str(conf["reflections"]),
            f"{_fmt(m['detector']['precision@0.5'])} → {_fmt(m['filter']['precision@0.5'])} ({_pct(ch['precision@0.5'])})",
            f"{_fmt(m['detector']['recall@0.5'])} → {_fmt(m['filter']['recall@0.5'])} ({_pct(ch['recall@0.5'])})",
            f"{_fmt(m['detector']['ap'])} → {_fmt(m['filter']['ap'])} ({_pct(ch['ap'])})",
            _pct(conf["reflections_flagged"], False), _pct(conf["real_flagged"], False),
            _pct(conf["unknown_share"], False),
        ])
    doc.table(
        ["household", "recs", "frames", "persons", "refl. dets", "P@0.5 det → filter", "R@0.5 det → filter",
         "AP det → filter", "refl. flagged", "real flagged", "unknown"],
        rows,
    )
    for h, hd in metrics["households"].items():
        doc.heading(3, f"Household {h}")
        headers, rows = _table_one_rows(hd["metrics"], hd["change"])
        doc.table(headers, rows)
        if h in household_plots:
            doc.images([household_plots[h]], [f"PR curves, household {h}"])

    doc.heading(2, "Worst households and their failures")
    worst = _worst_households(metrics, failures, cfg)
    if not worst:
        doc.paragraph(f"No failures (real flagged, reflection kept, unknown) at score >= {cfg.confusion_min_score}.")
    for h in worst:
        fh = failures.filter((pl.col("household") == h) & (pl.col("score") >= cfg.confusion_min_score))
        counts = ", ".join(f"{k} {fh.filter(pl.col('failure') == k).height}" for k in FAILURE_KINDS)
        doc.heading(3, f"{h}: {counts} (score >= {cfg.confusion_min_score})")
        top = fh.sort(["failure", "score"], descending=[False, True]).group_by("failure", maintain_order=True).head(
            cfg.failures_listed
        )
        doc.table(FAILURE_HEADERS, _failure_rows(top))

    op = failures.filter(pl.col("score") >= cfg.confusion_min_score)
    by_attribute = []
    for kind, column in (("real_flagged", "behind_door"), ("real_flagged", "pose"),
                         ("reflection_kept", "mirror_kind"), ("unknown", "truth")):
        part = op.filter(pl.col("failure") == kind)
        for value, n in part.group_by(column).len().sort("len", descending=True).iter_rows():
            by_attribute.append([kind, column, "–" if value is None else str(value), str(n)])
    if by_attribute:
        doc.heading(2, f"Failures by what the truth says (score >= {cfg.confusion_min_score})")
        doc.paragraph("behind_door: a real person seen through a doorway (behind the wall plane, yet real); "
                      "mirror_kind: the kind of mirror of a reflection kept.")
        doc.table(["failure", "truth attribute", "value", "detections"], by_attribute)

    doc.heading(2, "Failure index")
    fc = metrics["failures"]["counts"]
    doc.paragraph(
        f"`{metrics['failures']['path']}`: every detection with score >= {cfg.failures_min_score} that is a real person "
        f"wrongly flagged ({fc['real_flagged']}), a reflection kept with verdict real ({fc['reflection_kept']}), or "
        f"verdict unknown ({fc['unknown']}; truth says what it was). Columns: failure, household, recording, frame, "
        "stamp_ns, detection, score, truth, verdict, verdict_infinite, margin_m, plane, pair, track, box, person_id, "
        "visible_fraction, behind_door, pose, mirror_id, mirror_kind, iou, rrd, rrd_exists, open_command, timeline, time."
    )
    doc.paragraph(
        f"Opening a failure: run its `open_command` (`rerun DIR/<recording>.rrd`), then select `{cfg.rerun_timeline}` "
        "= the row's `time` in the timeline panel. Rerun 0.41's CLI has no option to open a local .rrd at a given "
        "time (its `#when=timeline@value` URL fragment is for recordings served by a catalog server), so the "
        "moment is given to select by hand."
    )
    doc.code(
        "import polars as pl\n"
        f"f = pl.read_parquet('{metrics['failures']['path']}')\n"
        "f.filter(pl.col('failure') == 'real_flagged').sort('score', descending=True).head(20)"
    )
    if metrics["timings_ms"]:
        doc.heading(2, "Stage timings (DIR/frames)")
        doc.table(
            ["stage", "mean ms", "median ms", "p95 ms"],
            [[k, _fmt(v["mean_ms"], 2), _fmt(v["median_ms"], 2), _fmt(v["p95_ms"], 2)] for k, v in metrics["timings_ms"].items()],
        )
    doc.heading(2, "Conventions")
    doc.bullets(CONVENTIONS)
    return doc
