"""tools/pool_eval.py: pooled figures over sets are the counts summed, not the rates averaged."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("pool_eval", ROOT / "tools" / "pool_eval.py")
assert spec is not None and spec.loader is not None
pool_eval = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pool_eval)


def metrics(persons: int, detections: int, true_positives: int, reflections: int, flagged: int,
            real: int, real_flagged: int) -> dict[str, Any]:
    """A metrics.json as `pipeline eval` writes it, reduced to the fields pooled."""
    evaluation = {"detections@0.5": float(detections), "precision@0.5": true_positives / detections}
    duplicates = real // 10  # a detector's second box of a real person counts as one of the real people
    counts = {"reflection": {"real": reflections - flagged, "reflected": flagged, "unknown": 0},
              "real": {"real": real - duplicates - real_flagged, "reflected": real_flagged, "unknown": 0},
              "duplicate": {"real": duplicates, "reflected": 0, "unknown": 0},
              "ignored": {"real": 0, "reflected": 0, "unknown": 0},
              "background": {"real": 0, "reflected": 0, "unknown": 0}}
    return {"inputs": {"persons_counted": persons},
            "overall": {name: dict(evaluation) for name in pool_eval.EVALUATIONS},
            "confusion": {column: {"counts": counts} for column in pool_eval.VERDICT_COLUMNS}}


def test_pooled_rates_come_from_summed_counts():
    small = metrics(persons=10, detections=10, true_positives=9, reflections=4, flagged=3, real=10, real_flagged=1)
    large = metrics(persons=30, detections=20, true_positives=20, reflections=96, flagged=96, real=90, real_flagged=0)
    pooled = pool_eval.pool([small, large])
    assert pooled["filter"]["precision@0.5"] == pytest.approx(29 / 30)  # the mean of the rates: 0.95
    assert pooled["filter"]["recall@0.5"] == pytest.approx(29 / 40)
    assert pooled["verdict"]["reflections_flagged"] == pytest.approx(99 / 100)  # mean of rates: 0.875
    assert pooled["verdict"]["real_flagged"] == pytest.approx(1 / 100)
    assert pooled["verdict"]["reflections"] == 100


def test_one_set_pools_to_its_own_figures(tmp_path, capsys, monkeypatch):
    one = metrics(persons=40, detections=37, true_positives=33, reflections=12, flagged=11, real=30, real_flagged=1)
    pooled = pool_eval.pool([one])
    assert pooled["oracle"]["precision@0.5"] == pytest.approx(one["overall"]["oracle"]["precision@0.5"])
    assert pooled["verdict_infinite"]["reflections_flagged"] == pytest.approx(11 / 12)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text(json.dumps(one))
    monkeypatch.setattr("sys.argv", ["pool_eval.py", str(tmp_path / "a"), str(tmp_path / "missing")])
    assert pool_eval.main() == 2  # a folder without metrics.json is named, nothing pooled
    assert "missing" in capsys.readouterr().out
    monkeypatch.setattr("sys.argv", ["pool_eval.py", str(tmp_path / "a")])
    assert pool_eval.main() == 0
    assert "flags 91.67 % of 12 detections of reflections" in capsys.readouterr().out
