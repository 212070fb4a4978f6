"""Pool `pipeline eval` results over several sets: the headline figures over all their households.

    python tools/pool_eval.py OUT1 OUT2 ...      # each a results folder holding metrics.json

Per evaluation (detector alone, + filter, + paper's rule, oracle): precision and recall at score 0.5
from the summed true positives, detections and persons counted; per verdict column (`verdict`,
`verdict_infinite`): the share of detections of reflections flagged and of real people wrongly
flagged, from the summed truth x verdict counts. The same figures `pipeline eval` prints for one set, over the union
of the sets' households (each set's households are distinct recordings).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

EVALUATIONS = ("detector", "filter", "paper", "oracle")
VERDICT_COLUMNS = ("verdict", "verdict_infinite")


def pool(metrics: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Pooled figures from several metrics.json contents (score >= 0.5)."""
    if not metrics:
        raise ValueError("nothing to pool")
    persons = sum(m["inputs"]["persons_counted"] for m in metrics)
    out: dict[str, dict[str, float]] = {}
    for name in EVALUATIONS:
        detections = sum(m["overall"][name]["detections@0.5"] for m in metrics)
        true_positives = sum(round(m["overall"][name]["precision@0.5"] * m["overall"][name]["detections@0.5"])
                             for m in metrics)
        out[name] = {"precision@0.5": true_positives / detections if detections else float("nan"),
                     "recall@0.5": true_positives / persons if persons else float("nan"),
                     "detections@0.5": float(detections)}
    for column in VERDICT_COLUMNS:
        # the truth x verdict counts (eval.report._confusion); real people: truth real or duplicate
        tables = [m["confusion"][column]["counts"] for m in metrics]
        reflections = sum(sum(t["reflection"].values()) for t in tables)
        real = sum(sum(t["real"].values()) + sum(t["duplicate"].values()) for t in tables)
        flagged = sum(t["reflection"]["reflected"] for t in tables)
        real_flagged = sum(t["real"]["reflected"] + t["duplicate"]["reflected"] for t in tables)
        out[column] = {"reflections": float(reflections), "reflections_flagged": flagged / reflections,
                       "real": float(real), "real_flagged": real_flagged / real}
    return out


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return 2
    folders = [Path(a) for a in sys.argv[1:]]
    missing = [str(f) for f in folders if not (f / "metrics.json").is_file()]
    if missing:
        print(f"no metrics.json in: {', '.join(missing)} (run `python -m pipeline eval OUT --gt SYNTH` first)")
        return 2
    pooled = pool([json.loads((f / "metrics.json").read_text()) for f in folders])
    print(f"{len(folders)} sets pooled, score >= 0.5")
    for name in EVALUATIONS:
        e = pooled[name]
        print(f"{name:>9}: precision {e['precision@0.5']:.4f}  recall {e['recall@0.5']:.4f}")
    for column in VERDICT_COLUMNS:
        c = pooled[column]
        print(f"{column}: flags {100 * c['reflections_flagged']:.2f} % of {c['reflections']:.0f} detections of "
              f"reflections, wrongly flags {100 * c['real_flagged']:.2f} % of {c['real']:.0f} of real people")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
