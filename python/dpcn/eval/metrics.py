"""Metrics of a setting from its per-instance records (docs/design.md, metrics; appendix
D.2): the one Python `summarize`. Its keys are the core's summary keys
(`_core.SUMMARY_FIELDS`, which `dpcn-rollout --json` and `dpcn rollout --json` report too)
plus `et`.

A per-instance record is a dict with at least `solved` (bool), `steps` (EL when solved,
T otherwise), `moves` (executed non-stay actions: TM), `collisions`, `conflict_sets`,
`rounds`, `fallbacks`, `agents` and `et` (seconds). Optional: `decisions`, `resamples`.

- SR: solved / instances.
- ET: mean of the per-instance `et` over all instances (the paper averages SR and ET over
  all instances). How `et` is measured is the runner's business (see `runner.py`).
- EL, TM: mean over solved instances, with the population standard deviation (ddof=0);
  None when nothing was solved (the paper's "-").
- collisions: executed collisions summed over instances (must be 0).
- *_per_step: totals over all instances divided by the total number of timesteps.
- el_lb, soc_lb: means over all instances of the per-instance lower bounds (max and sum
  of the BFS distances start -> goal), when the records carry them.
- soc: mean sum of costs over solved instances; el_over_lb: mean of EL / el_lb over the
  solved instances (instances with el_lb = 0 left out); None when nothing qualifies.
- off_goal_unsolved: mean number of agents off their goals at the end of the unsolved
  instances (`agents - on_goal`; records without `on_goal`, written before it existed,
  are left out); None when every instance was solved. A few agents short is a livelock
  around the goals, many short a jam.
- throughput, goals_per_agent (lifelong MAPF, records with `lifelong` true): means over
  those instances of `goals_reached / steps` (POGEMA's `avg_throughput`: goals reached per
  timestep) and of `goals_reached / agents`; None when no instance ran lifelong.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from dpcn._core import EPISODE_FIELDS, SUMMARY_FIELDS

Record = dict[str, Any]

# Negotiation counters reported per timestep, in the core's order.
PER_STEP = tuple(k.removesuffix("_per_step") for k in SUMMARY_FIELDS if k.endswith("_per_step"))
# Fields of a per-instance record taken from the core's episode record: all but the env
# slot and global episode index (bookkeeping) and the reward (not a paper metric).
RECORD_FIELDS = tuple(f for f in EPISODE_FIELDS if f not in ("env", "episode", "reward"))
# Keys `summarize` adds to the core's: the execution time that only `dpcn eval` measures,
# and the lower bounds and sum of costs (`bounds`), computed from the per-instance records.
EVAL_ONLY_KEYS = ("et", "el_lb", "soc_lb", "soc", "el_over_lb")
SUMMARY_KEYS = (*SUMMARY_FIELDS, *EVAL_ONLY_KEYS)
# Keys added after results were first written: a result file may lack them (the schema
# does not require them), so reports and --resume read older files as they are.
LATER_KEYS = (
    "on_goal",
    "off_goal_unsolved",
    "lifelong",
    "goals_reached",
    "throughput",
    "goals_per_agent",
)


def mean_std(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Mean and population std; (None, None) for an empty list."""
    n = len(values)
    if n == 0:
        return None, None
    m = math.fsum(values) / n
    var = math.fsum((v - m) ** 2 for v in values) / n
    return m, math.sqrt(var)


def success_rate(records: Sequence[Record]) -> float:
    if not records:
        return 0.0
    return sum(1 for r in records if r["solved"]) / len(records)


def episode_length(records: Sequence[Record]) -> tuple[float | None, float | None]:
    """EL: timesteps of the solved instances (mean, std)."""
    return mean_std([float(r["steps"]) for r in records if r["solved"]])


def total_moves(records: Sequence[Record]) -> tuple[float | None, float | None]:
    """TM: executed non-stay actions of the solved instances (mean, std)."""
    return mean_std([float(r["moves"]) for r in records if r["solved"]])


def execution_time(records: Sequence[Record]) -> float | None:
    """ET: mean seconds per instance over all instances."""
    m, _ = mean_std([float(r["et"]) for r in records if r.get("et") is not None])
    return m


def per_step(records: Sequence[Record], field: str) -> float:
    steps = sum(int(r["steps"]) for r in records)
    return sum(int(r.get(field, 0)) for r in records) / steps if steps else 0.0


def off_goal_unsolved(records: Sequence[Record]) -> float | None:
    """Mean agents off their goals at the end of the unsolved one-shot instances (None:
    none)."""
    off = [
        float(int(r["agents"]) - int(r["on_goal"]))
        for r in records
        # a lifelong episode has no end state to be short of (the core's rule too)
        if not r["solved"] and not r.get("lifelong") and r.get("on_goal") is not None
    ]
    return mean_std(off)[0]


def lifelong_means(records: Sequence[Record]) -> tuple[float | None, float | None]:
    """Throughput and goals per agent of the lifelong instances (None, None: none)."""
    life = [r for r in records if r.get("lifelong")]
    tp = mean_std([int(r["goals_reached"]) / max(int(r["steps"]), 1) for r in life])[0]
    ga = mean_std([int(r["goals_reached"]) / max(int(r["agents"]), 1) for r in life])[0]
    return tp, ga


def summarize(records: Sequence[Record]) -> dict[str, Any]:
    """All metrics of one setting, under the names the JSON result uses."""
    el, el_std = episode_length(records)
    tm, tm_std = total_moves(records)
    out: dict[str, Any] = {
        "instances": len(records),
        "solved": sum(1 for r in records if r["solved"]),
        "sr": success_rate(records),
        "et": execution_time(records),
        "el": el,
        "el_std": el_std,
        "tm": tm,
        "tm_std": tm_std,
        "collisions": sum(int(r["collisions"]) for r in records),
        "steps": sum(int(r["steps"]) for r in records),
        "agent_steps": sum(int(r["steps"]) * int(r["agents"]) for r in records),
        "off_goal_unsolved": off_goal_unsolved(records),
    }
    out["throughput"], out["goals_per_agent"] = lifelong_means(records)
    for f in PER_STEP:
        out[f"{f}_per_step"] = per_step(records, f)
    out.update(bounds(records))
    return out


def bounds(records: Sequence[Record]) -> dict[str, float | None]:
    """el_lb, soc_lb, soc and el_over_lb of a setting (see the module docstring)."""

    def mean(values: list[float]) -> float | None:
        return mean_std(values)[0]

    solved = [r for r in records if r["solved"]]
    return {
        "el_lb": mean([float(r["el_lb"]) for r in records if r.get("el_lb") is not None]),
        "soc_lb": mean([float(r["soc_lb"]) for r in records if r.get("soc_lb") is not None]),
        "soc": mean([float(r["soc"]) for r in solved if r.get("soc") is not None]),
        "el_over_lb": mean([float(r["steps"]) / r["el_lb"] for r in solved if r.get("el_lb")]),
    }
