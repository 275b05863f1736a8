"""The sum-of-costs floor against published lacam3 (`dpcn.eval.soc_floor`) on the
committed refined-LaCAM result files: no plan goes below its instance's lower bound, so
in every cell the floor is at most dpcn's ratio and lacam3's own (1); and the cells
docs/results.md names as out of reach of a 0.97x ratio are the ones whose floor is
above it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "results" / "pogema").glob("*_policy-lacam-refine1s.json"))


def rows():
    from dpcn.eval.pogema import default_dir
    from dpcn.eval.soc_floor import soc_floor

    root = default_dir()
    if root is None:
        pytest.skip("the POGEMA benchmark's published files are not here (dpcn maps get pogema)")
    return soc_floor([json.loads(f.read_text()) for f in FILES], root, 0.97)


def test_the_floor_is_below_every_plan():
    got = rows()
    assert len(got) == 22, [r["setting"] for r in got]
    for r in got:
        assert 0.5 < r["floor"] <= min(r["soc_ratio"], 1.0), r
        assert r["both_solved"] >= 100, r


def test_results_md_names_the_cells_out_of_reach():
    out_of_reach = sorted(r["setting"] for r in rows() if not r["target_reachable"])
    text = " ".join((ROOT / "docs" / "results.md").read_text(encoding="utf-8").split())
    m = re.search(
        r"0\.97x lacam3's SoC lies below the sum-of-costs lower bound in ([0-9]+) cells "
        r"\(([^)]*)\)",
        text,
    )
    assert m, "docs/results.md no longer names the cells where 0.97x is below the lower bound"
    named = sorted(c.strip() for c in m.group(2).split(","))
    assert int(m.group(1)) == len(named) == len(out_of_reach)
    assert named == out_of_reach
