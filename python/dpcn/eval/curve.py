"""Learning curves: evaluate every checkpoint of a stage-1 run on fixed instances and
plot SR (and the training reward from metrics.csv) against agent-steps.

The SR that `metrics.csv` logs during training comes from whoever drove the env (the
expert in imitation iterations), so the curve re-evaluates each checkpoint instead.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

from dpcn.eval.planner import RunOptions
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    found = []
    for p in run_dir.glob("ckpt_*.pt"):
        m = re.fullmatch(r"ckpt_(\d+)\.pt", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def evaluate(
    run_dir: Path, settings: list[str], instances: int, progress=None, every: int = 1, seed: int = 0
) -> list[dict]:
    """Every `every`-th checkpoint (and the last) on the first `instances` instances of the
    ablation settings of suite seed `seed` (pick checkpoints on another seed than the one
    you report on)."""
    suite = get_suite("ablation")
    chosen = select_settings(suite, settings, instances)
    rows = []
    found = checkpoints(run_dir)
    picked = [c for k, c in enumerate(found) if k % every == 0 or k == len(found) - 1]
    for step, path in picked:
        row = {"agent_steps": step, "checkpoint": str(path)}
        for s in chosen:
            opt = RunOptions(
                suite="ablation", policy=f"checkpoint:{path}", winner="max-id", seed=seed
            )
            rec = run_setting(s, opt)
            row[f"sr_{s.name}"] = rec["sr"]
            row[f"el_{s.name}"] = rec["el"]
        rows.append(row)
        if progress is not None:
            progress(row)
    return rows


def plot(run_dir: Path, rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    keys = [k for k in rows[0] if k.startswith("sr_")] if rows else []
    for k in keys:
        a1.plot([r["agent_steps"] for r in rows], [r[k] for r in rows], marker="o", label=k[3:])
    a1.set_xlabel("agent-steps")
    a1.set_ylabel("SR (test mode, max-id)")
    a1.set_ylim(0, 1.02)
    a1.legend()
    a1.set_title("success rate of the checkpoints")
    with open(run_dir / "metrics.csv") as f:
        log = list(csv.DictReader(f))
    for kind, style in (("imitation", "tab:blue"), ("ppo", "tab:orange")):
        pts = [(int(r["agent_steps"]), float(r["reward"])) for r in log if r["kind"] == kind]
        if pts:
            a2.plot(*zip(*pts, strict=True), ".", ms=3, color=style, label=f"{kind} iterations")
    a2.set_xlabel("agent-steps")
    a2.set_ylabel("mean reward per agent-step")
    a2.legend()
    a2.set_title("training reward (who drove: see legend)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main(
    run_dir: str,
    out: str,
    settings: list[str],
    instances: int,
    json_out: str | None,
    progress=None,
    every: int = 1,
    seed: int = 0,
) -> list[dict]:
    rows = evaluate(Path(run_dir), settings, instances, progress, every, seed)
    plot(Path(run_dir), rows, Path(out))
    if json_out:
        Path(json_out).write_text(json.dumps(rows, indent=2))
    return rows
