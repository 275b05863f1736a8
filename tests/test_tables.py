"""Every table fits a terminal: rendered at 80 and 120 columns, no value column is cut
(no `…`) and every setting's values are there, for the paper's suites and POGEMA's."""

import json
from pathlib import Path

import pytest
from rich.console import Console

from dpcn.eval.published import planner_name, pogema_table
from dpcn.eval.report import results_table

ROOT = Path(__file__).resolve().parents[1]
RESULTS = [
    "results/paper-random_shipped_run8c_pnse-warm.json",
    "results/pogema/mazes_shield-lacam.json",
    "results/pogema/movingai_policy-lacam.json",
]


def render(table, width: int) -> str:
    console = Console(record=True, width=width, color_system=None)
    console.print(table)
    return console.export_text()


@pytest.mark.parametrize("width", [80, 120])
@pytest.mark.parametrize("name", RESULTS)
def test_the_default_tables_fit(name, width):
    result = json.loads((ROOT / name).read_text())
    tables = [results_table(result)]
    if any(s.get("published") for s in result["settings"]):
        tables.append(pogema_table(result))
    for table in tables:
        text = render(table, width)
        assert "…" not in text, text
        assert max(len(line) for line in text.splitlines()) <= width
        for s in result["settings"]:
            assert s["setting"] in text
        # The planner is named with its shield.
    assert result["config"]["policy"] in render(tables[0], width)


def test_the_wide_table_has_every_column_and_says_so():
    result = json.loads((ROOT / RESULTS[0]).read_text())
    text = render(results_table(result, wide=True), 400)
    for col in ("SOC LB", "rounds/st", "fallb/st", "paper EL", "EL diff"):
        assert col in text
    narrow = render(results_table(result), 80)
    assert "--wide" in narrow and "rounds/st" not in narrow


def test_a_cut_value_would_be_caught():
    result = json.loads((ROOT / RESULTS[0]).read_text())
    assert "…" in render(results_table(result, wide=True), 80)


def test_published_tables_tell_argmax_intentions_from_sampled_ones():
    learned = {"policy": "learned", "shield": "none"}
    assert planner_name(learned) == "pure DPCN"
    assert planner_name({**learned, "sample": True}) == "pure DPCN"
    assert planner_name({**learned, "sample": False}) == "pure DPCN --argmax"
    assert planner_name({**learned, "sample": False, "shield": "pibt"}) == "--shield pibt"
