"""POGEMA MAPF cells of `dpcn eval` result files, each with a published method's records
on the same instances (matched by map, seed and agents): what the per-instance
comparisons (`time_ratios`, `soc_floor`) read."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from dpcn.eval.pogema import FAMILIES
from dpcn.eval.published import load_method, matched_records, planner_name


def matched_cells(
    results: list[dict[str, Any]], root: Path, method: str
) -> Iterator[tuple[str, dict[str, Any], list[tuple[dict[str, Any], dict[str, Any]]]]]:
    """(planner name, setting, [(dpcn record, method's record)]) for every POGEMA MAPF
    cell of `results` whose family has a published file of `method` under `root`."""
    by_name = {f.name: f for f in FAMILIES.values()}
    for res in results:
        name = planner_name(res["config"])
        for s in res["settings"]:
            fam = by_name.get(s.get("map")) if s.get("kind") == "pogema" else None
            if fam is None or not s["per_instance"]:
                continue
            first = s["per_instance"][0]
            got = load_method(str(root), fam.folder, method, first["map_name"], int(first["seed"]))
            if got is None:
                continue
            pairs, _ = matched_records(got, s["per_instance"], s["agents"])
            yield name, s, pairs
