"""Stage-1 throughput with the student's forward in torch or in Rust (`--collect-engine`,
issue 14): `dpcn train intention` (behaviour cloning of PIBT) runs for a fixed wall time
per (configuration, engine, repeat), engines alternating, in one script; medians over
the iterations after the first of every repeat (agent-steps/s, collect_s, update_s from
metrics.csv).

    python bench/collect_engine.py --seconds 30 --repeats 2 --configs 0,1 --json
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

CONFIGS = {
    "defaults (16 envs x 8, 2 epochs)": [],
    "64 envs x 8, 1 epoch": ["--envs", "64", "--update-epochs", "1"],
    "16 envs x 32, 1 epoch": ["--agents", "32", "--update-epochs", "1"],
}
ENGINES = ("torch", "native")


def run(flags: list[str], engine: str, seconds: float, out: Path) -> list[dict]:
    cmd = [
        sys.executable,
        "-m",
        "dpcn.cli",
        "train",
        "intention",
        "--imitation-share",
        "1.0",
        "--time-limit-min",
        str(seconds / 60),
        "--total-agent-steps",
        "100000000",
        "--seed",
        "1",
        "--checkpoint-every",
        "100000",
        "--out",
        str(out),
        "--collect-engine",
        engine,
        *flags,
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    with open(out / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))[1:]  # the first iteration warms up


def summary(rows: list[dict]) -> dict:
    med = lambda k: statistics.median(float(r[k]) for r in rows)  # noqa: E731
    return {
        "iterations": len(rows),
        "agent_steps_per_s": med("agent_steps_per_s"),
        "collect_s": med("collect_s"),
        "update_s": med("update_s"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=45.0, help="wall time per run")
    ap.add_argument("--repeats", type=int, default=2, help="runs per engine, alternating")
    ap.add_argument("--configs", default=",".join(str(i) for i in range(len(CONFIGS))))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    names = [list(CONFIGS)[int(i)] for i in args.configs.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, name in enumerate(names):
            its: dict[str, list[dict]] = {e: [] for e in ENGINES}
            for rep in range(args.repeats):
                for e in ENGINES:
                    its[e] += run(CONFIGS[name], e, args.seconds, Path(tmp) / f"{i}-{e}-{rep}")
            rows.append({"configuration": name, **{e: summary(its[e]) for e in ENGINES}})
    table = Table(
        title=f"stage-1 imitation, {args.repeats} x {args.seconds:.0f} s per engine (medians)"
    )
    for col in ("configuration", "engine", "agent-steps/s", "collect s", "update s", "ratio"):
        table.add_column(col)
    for r in rows:
        for e in ENGINES:
            x = r[e]
            ratio = x["agent_steps_per_s"] / r["torch"]["agent_steps_per_s"]
            table.add_row(
                r["configuration"],
                e,
                f"{x['agent_steps_per_s']:.3g}",
                f"{x['collect_s']:.3f}",
                f"{x['update_s']:.3f}",
                f"{ratio:.2f}x",
            )
    Console().print(table)
    if args.json:
        print(json.dumps({"meta": vars(args), "rows": rows}))


if __name__ == "__main__":
    main()
