"""eval.metrics: edge cases of the numeric core and the household bootstrap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval.metrics import (
    Scored,
    at_threshold,
    average_precision,
    best_f1,
    bootstrap,
    curve,
    relative_change,
    summarize,
)


def scored(score, tp, fp=None, unit=None, persons=(4,)):
    tp = np.asarray(tp, bool)
    fp = ~tp if fp is None else np.asarray(fp, bool)
    unit = np.zeros(len(tp), int) if unit is None else unit
    return Scored.build(score, tp, fp, unit, np.asarray(persons, float))


def test_ap_of_perfect_and_useless_detectors():
    assert summarize(scored([0.9, 0.8], [True, True], persons=(2,)))["ap"] == 1.0
    # Half the persons found, all ranked first: AP = 0.5 (the rest of recall at precision 0).
    assert summarize(scored([0.9, 0.8, 0.7], [True, False, False], persons=(2,)))["ap"] == 0.5
    assert summarize(scored([0.9], [False], persons=(2,)))["ap"] == 0.0
    assert math.isnan(summarize(scored([0.9], [False], persons=(0,)))["ap"])


def test_ap_uses_the_precision_envelope():
    # TP F T: precision 1, 1/2, 2/3 at recall .5 .5 1 -> AP = .5*1 + .5*(2/3)
    s = scored([0.9, 0.8, 0.7], [True, False, True], persons=(2,))
    c = curve(s)
    assert average_precision(c.precision, c.recall) == pytest.approx(0.5 + 1 / 3)
    # F T: precision 0 then 1/2 at recall 0, .5 -> AP = .5 * 1/2 (envelope lifts nothing before)
    s = scored([0.9, 0.8], [False, True], persons=(2,))
    assert summarize(s)["ap"] == pytest.approx(0.25)


def test_thresholds_include_equal_scores_and_best_f1_cuts_between_distinct_scores():
    s = scored([0.5, 0.5, 0.4], [True, False, True], persons=(2,))
    c = curve(s)
    p = at_threshold(c, 0.5)
    assert (p.precision, p.recall, p.detections) == (0.5, 0.5, 2)
    nothing = at_threshold(c, 0.9)
    assert math.isnan(nothing.precision) and nothing.recall == 0.0
    best = best_f1(c)  # cut after both 0.5s: P .5 R .5 F1 .5; after 0.4: P 2/3 R 1 F1 .8
    assert (best.threshold, best.f1) == (pytest.approx(0.4), pytest.approx(0.8))


def test_ignored_detections_and_contradictions():
    s = Scored.build([0.9, 0.8], [False, True], [False, False], [0, 0], [1.0])  # first is ignored
    assert s.score.tolist() == [0.8]
    with pytest.raises(ValueError, match="both TP and FP"):
        Scored.build([0.9], [True], [True], [0], [1.0])


def test_relative_change():
    assert relative_change(0.5, 0.75) == 0.5
    assert math.isnan(relative_change(0.0, 0.5))
    assert math.isnan(relative_change(float("nan"), 0.5))


def _households(copies: int, rng_seed: int = 0, vary: bool = False):
    """Detections of `copies` households; identical households unless vary."""
    rng = np.random.default_rng(rng_seed)
    score, tp, unit = [], [], []
    for h in range(copies):
        r = np.random.default_rng(rng_seed + (h if vary else 0))
        sc = r.uniform(0, 1, 40)
        t = r.random(40) < sc  # higher score, more often right
        score += list(sc)
        tp += list(t)
        unit += [h] * 40
    del rng
    tp = np.array(tp)
    persons = np.array([tp[np.array(unit) == h].sum() + 5 for h in range(copies)], float)
    return np.array(score), tp, np.array(unit), persons


def test_bootstrap_of_identical_households_has_zero_width():
    score, tp, unit, persons = _households(4)
    before = Scored.build(score, tp, ~tp, unit, persons)
    after = Scored.build(score, tp, ~tp & (score > 0.3), unit, persons)
    ci = bootstrap({"detector": before, "filter": after}, "detector", replicates=200)
    point = summarize(before)
    for metric in ("precision@0.5", "recall@0.5", "ap", "best_f1"):
        lo, hi = ci["detector"][metric]
        assert lo == pytest.approx(point[metric]) and hi == pytest.approx(point[metric])


def test_bootstrap_intervals_cover_the_estimate_and_are_paired():
    score, tp, unit, persons = _households(6, vary=True)
    before = Scored.build(score, tp, ~tp, unit, persons)
    dropped = ~tp & (score > 0.3)
    after = Scored.build(score, tp, ~tp & ~dropped, unit, persons)
    ci = bootstrap({"detector": before, "filter": after}, "detector", replicates=300, seed=1)
    pb, pa = summarize(before), summarize(after)
    for metric in ("precision@0.5", "ap"):
        lo, hi = ci["detector"][metric]
        assert lo < pb[metric] < hi and hi - lo > 0.01
    # Dropping only FPs leaves recall alone in every resample: its change interval is exactly 0.
    assert ci["filter/change"]["recall@0.5"] == (0.0, 0.0)
    assert ci["filter/change"]["precision@0.5"][0] > 0
    assert pa["precision@0.5"] > pb["precision@0.5"]
    again = bootstrap({"detector": before, "filter": after}, "detector", replicates=300, seed=1)
    assert again == ci


def test_no_bootstrap_with_one_household():
    s = scored([0.9, 0.8], [True, False])
    assert bootstrap({"detector": s}, "detector", replicates=100) == {}


def test_fast_replicate_path_equals_summarize():
    from eval.metrics import METRIC_NAMES, replicate_metrics

    rng = np.random.default_rng(5)
    n = 500
    score = np.round(rng.uniform(0, 1, n), 2)  # rounded: many ties, to exercise the cuts
    kind = rng.choice(3, n, p=[0.5, 0.4, 0.1])  # TP, FP, ignored
    unit = rng.integers(0, 5, n)
    persons = np.bincount(unit[kind == 0], minlength=5) + rng.integers(0, 4, 5)
    s = Scored.build(score, kind == 0, kind == 1, unit, persons.astype(float))
    weights = np.vstack([np.ones(5), [0, 0, 5, 0, 0], [2, 1, 0, 1, 1], [0, 0, 0, 0, 0], rng.multinomial(5, [0.2] * 5, 20)])
    fast = replicate_metrics(s, weights.astype(float))
    for row, w in zip(fast, weights):
        slow = summarize(s, w.astype(float))
        for j, name in enumerate(METRIC_NAMES):
            if math.isnan(slow[name]):
                assert math.isnan(row[j]), (name, w)
            else:
                assert row[j] == pytest.approx(slow[name], abs=1e-12), (name, w)


def test_headline_counts_verdicts_carried_along_tracks_when_the_results_mark_them() -> None:
    import polars as pl

    from eval.report import _confusion, _confusion_line

    d = pl.DataFrame({
        "score": [0.9, 0.9, 0.9, 0.3],
        "truth": ["reflection", "reflection", "real", "real"],
        "verdict": ["reflected", "reflected", "real", "unknown"],
        "pair": [-1, -1, -1, -1],
        "verdict_from_track": [False, True, False, True],
    })
    conf = _confusion(d, "verdict", 0.5)
    assert conf["headline"]["from_track_share"] == pytest.approx(1 / 3)  # of the 3 at score >= 0.5
    assert "33.3 % carried along tracks" in _confusion_line(conf)
    older = _confusion(d.drop("verdict_from_track"), "verdict", 0.5)  # results written before the column
    assert math.isnan(older["headline"]["from_track_share"])
    assert "carried" not in _confusion_line(older)
    smoothed = d.with_columns(pl.Series("verdict_smoothed", [True, False, False, False]),
                              pl.col("verdict").alias("verdict_infinite"))
    assert "33.3 % smoothed along tracks" in _confusion_line(_confusion(smoothed, "verdict", 0.5))
    assert "smoothed" not in _confusion_line(_confusion(smoothed, "verdict_infinite", 0.5))  # per frame
    assert "smoothed" not in _confusion_line(conf)  # results written before the column


def test_headline_counts_flagged_real_people_whose_box_is_a_reflections() -> None:
    import polars as pl

    from eval.report import _confusion, _confusion_line

    # a real person close in front of a mirror: the higher-scoring box is the reflection's (IoU 0.85
    # with it, 0.65 with the person), and the matching gave it the person; the person's own box
    # (IoU 0.9 with them, 0.6 with the reflection) was left to the reflection, and kept
    d = pl.DataFrame({
        "score": [0.9, 0.8, 0.9, 0.7, 0.8],
        "truth": ["real", "real", "real", "reflection", "reflection"],
        "verdict": ["reflected", "reflected", "real", "real", "real"],
        "pair": [-1, -1, -1, -1, -1],
        "best_real_iou": [0.65, 0.9, 0.95, 0.9, 0.3],
        "best_reflection_iou": [0.85, 0.2, 0.0, 0.6, 0.9],
    })
    conf = _confusion(d, "verdict", 0.5)
    assert conf["headline"]["real_flagged"] == pytest.approx(2 / 3)
    assert conf["headline"]["real_flagged_reflection_boxes"] == 1
    assert conf["headline"]["reflections_flagged"] == 0.0
    assert conf["headline"]["reflections_kept_person_boxes"] == 1  # not the last: a real kept reflection
    line = _confusion_line(conf)
    assert "(1 of them overlap a reflection's box more than the person's" in line
    assert "(1 of the reflections kept overlap a real person's box more than the reflection's" in line
    plain = _confusion(d.drop("best_reflection_iou"), "verdict", 0.5)  # a table without the IoUs
    assert plain["headline"]["real_flagged_reflection_boxes"] == 0
    assert plain["headline"]["reflections_kept_person_boxes"] == 0
    assert "overlap" not in _confusion_line(plain)
