"""The README's POGEMA paragraph, recomputed from the committed result files: each
success rate it quotes for the densest cells (dpcn's planners and the published ones)
and each per-instance time ratio against MAPF-GPT-DDG-2M. A rerun that moves a number
fails here until the README says the new one."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "pogema"
DENSEST = (("random", "random_64a"), ("mazes", "mazes_64a"), ("warehouse", "warehouse_192a"),
           ("movingai", "movingai_256a"))  # fmt: skip


def pogema_paragraph() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## The POGEMA benchmark")
    return " ".join(text[start : text.index("\n## ", start + 1)].split())


def quoted(after: str) -> list[float]:
    """The four 'a / b / c / d' numbers the paragraph gives right after `after`."""
    m = re.search(re.escape(after) + r"\s*([0-9.]+) / ([0-9.]+) / ([0-9.]+) / ([0-9.]+)",
                  pogema_paragraph())  # fmt: skip
    assert m, f"README no longer quotes {after!r}"
    return [float(x) for x in m.groups()]


def cells(planner: str, key=lambda s: s["sr"]) -> list[float]:
    out = []
    for fam, cell in DENSEST:
        res = json.loads((RESULTS / f"{fam}_{planner}.json").read_text())
        out.append(next(key(s) for s in res["settings"] if s["setting"] == cell))
    return out


def same(quoted_values: list[float], measured: list[float]) -> None:
    assert [round(v, 3) for v in measured] == quoted_values, (measured, quoted_values)


def test_the_densest_cells_success_rates_are_the_committed_files():
    for planner in ("shield-lacam", "policy-lacam"):
        same(quoted("`--policy lacam` solve"), cells(planner))
    same(quoted("`--shield pibt` solves"), cells("shield-pibt"))
    same(quoted("and pure DPCN"), cells("pure"))
    for method, label in (("LaCAM", "(lacam3:"), ("MAPF-GPT-DDG-2M", "MAPF-GPT-DDG-2M:")):
        same(quoted(label), cells("pure", lambda s, m=method: s["published"][m]["sr"]))


def test_the_per_instance_time_ratios_are_the_committed_files():
    from dpcn.eval.pogema import default_dir
    from dpcn.eval.time_ratios import time_ratios

    root = default_dir()
    if root is None:
        pytest.skip("the POGEMA benchmark's published files are not here (dpcn maps get pogema)")
    files = sorted(RESULTS.glob("*_*.json"))
    rows = {r["planner"]: r for r in time_ratios([json.loads(f.read_text()) for f in files], root)}
    text = pogema_paragraph()
    for planner, label in (("pure DPCN", "pure DPCN takes a median"),
                           ("--shield pibt", "`--shield pibt`"),
                           ("--shield lacam", "`--shield lacam`"),
                           ("--policy lacam", "`--policy lacam`")):  # fmt: skip
        m = re.search(re.escape(label) + r" ([0-9.]+)x \((?:at most )?([0-9.]+)x\)", text)
        assert m, f"README no longer quotes the time ratio of {planner}"
        r = rows[planner]
        digits = len(m.group(1).split(".")[1])
        assert round(r["median"], digits) == float(m.group(1)), (planner, r)
        assert round(r["max"], 2) == float(m.group(2)), (planner, r)
    refine = rows["--policy lacam --lacam-refine"]
    m = re.search(r"the 1 s refinement ([0-9.]+)x \(up to ([0-9]+)x", text)
    assert m and round(refine["median"], 2) == float(m.group(1)), refine
    assert round(refine["max"]) == int(m.group(2)), refine
