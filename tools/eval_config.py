"""Try a verdict setting end to end: the pipe (Rerun off) over a synthetic set with ClassifyConfig
fields overridden, then `pipeline eval` (Table I and the flag rates).

    python tools/eval_config.py SYNTH OUT [FIELD=VALUE ...]     # e.g. mode_fraction=0.6
    python tools/eval_config.py SYNTH OUT layout.reuse=False     # a LayoutConfig field
    python tools/eval_config.py SYNTH OUT planes.clutter_grow_m=0  # a PlanesConfig field

Tune on seeds 101 / 202 / 505 (`python -m pipeline synth --households 6 --seconds 20 --fps 5 --seed 101
--layout-every 1 --out SYNTH`) and 606 (`--households 10`); run the held-out seed 9001 once, with the
chosen values.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.cli import build_parser  # noqa: E402
from pipeline.cli_args import with_overrides  # noqa: E402
from pipeline.commands.run import build_config  # noqa: E402
from pipeline.run import expand_inputs, plan_units, run_local  # noqa: E402


def main() -> int:
    if len(sys.argv) < 3 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return 2
    synth, out = Path(sys.argv[1]), Path(sys.argv[2])
    args = build_parser().parse_args(["run", str(synth), "--out", str(out), "--rerun", "off", "--no-progress"])
    cfg = build_config(args)
    assert cfg.classify is not None
    pairs = sys.argv[3:]
    stages = ("layout", "planes")  # FIELD=VALUE without a prefix: a ClassifyConfig field
    classify_pairs = [p for p in pairs if not p.startswith(tuple(f"{stage}." for stage in stages))]
    cfg = dataclasses.replace(cfg, classify=with_overrides(cfg.classify, classify_pairs))
    for stage in stages:
        stage_pairs = [p.removeprefix(f"{stage}.") for p in pairs if p.startswith(f"{stage}.")]
        if stage_pairs:
            assert getattr(cfg, stage) is not None
            cfg = dataclasses.replace(cfg, **{stage: with_overrides(getattr(cfg, stage), stage_pairs)})
    out.mkdir(parents=True, exist_ok=True)
    summary = run_local(plan_units(expand_inputs([synth]), args.window_s, cfg.decode), out, cfg, progress=False)
    print(summary.text())
    return subprocess.run([sys.executable, "-m", "pipeline", "eval", str(out), "--gt", str(synth), "--bootstrap", "0"],
                          check=False, cwd=ROOT).returncode


if __name__ == "__main__":
    raise SystemExit(main())
