"""A `dpcn eval` result of POGEMA suites in pogema-toolbox's per-instance JSON: the format
of the benchmark's published files (`published/<family>/<method>.json`), so the
toolbox's own tables and plots draw dpcn beside the published methods.

    dpcn eval --suite pogema-mazes --shield pibt --toolbox-json mazes_dpcn.json
    python -m dpcn.eval.toolbox_json results/pogema/mazes_pure.json mazes_dpcn.json

One record per instance: `metrics` (MAPF: ISR, CSR, ep_length, SoC, makespan, runtime;
lifelong MAPF: avg_throughput, runtime) as POGEMA counts them (dpcn's per-instance
`isr`, `solved`, `steps`, `soc`, `makespan`, `throughput`; runtime is dpcn's ET),
`env_grid_search` (num_agents and the key the family's grid varies: map_name, or seed on
the warehouse) and `algorithm`, the exact dpcn planner. POGEMA 1.4.0's makespan equals
ep_length for a solved instance, as here; some published files (LaCAM's, MAPF-GPT-2M's
and -85M's) count one more (docs/pogema.md).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from dpcn.eval import EvalError
from dpcn.eval.pogema import LIFELONG_KIND, setting_family


def algorithm_name(config: dict[str, Any]) -> str:
    """`dpcn <planner>`, the planner's exact name (`learned+pnse+shield-pibt`, ...; a
    result written before runs recorded it: `dpcn pure DPCN`, `dpcn --shield pibt`)."""
    from dpcn.eval.published import planner_name

    name = (config.get("planner") or {}).get("name")
    return f"dpcn {name or planner_name(config)}"


def records(result: dict[str, Any], maps: str | None = None) -> list[dict[str, Any]]:
    """The toolbox's per-instance records of every POGEMA setting of `result` (a `dpcn
    eval` JSON result); EvalError when it has none."""
    from dpcn.eval.suites import get_suite

    config = result["config"]
    name = algorithm_name(config)
    out: list[dict[str, Any]] = []
    for s in result["settings"]:
        if s.get("kind") not in ("pogema", LIFELONG_KIND):
            continue
        setting = get_suite(config["suite"]).setting(s["setting"])
        spec = setting_family(setting, maps or config.get("maps")).spec
        for r in s["per_instance"]:
            grid: dict[str, Any] = {"num_agents": int(r["agents"])}
            if len(spec["map_names"]) > 1:
                grid["map_name"] = r["map_name"]
            if len(spec["seeds"]) > 1:
                grid["seed"] = int(r["seed"])
            if s["kind"] == LIFELONG_KIND:
                metrics = {"avg_throughput": float(r["throughput"]), "runtime": float(r["et"])}
            else:
                metrics = {
                    "ISR": float(r["isr"]),
                    "CSR": float(bool(r["solved"])),
                    "ep_length": int(r["steps"]),
                    "SoC": int(r["soc"]),
                    "makespan": int(r["makespan"]),
                    "runtime": float(r["et"]),
                }
            out.append({"metrics": metrics, "env_grid_search": grid, "algorithm": name})
    if not out:
        raise EvalError(
            f"suite {config.get('suite')!r}: no POGEMA settings to write in the toolbox's "
            "format (it holds POGEMA suites: --suite pogema-...)"
        )
    return out


def write(path: str, result: dict[str, Any]) -> None:
    """The toolbox's per-instance JSON of `result`, written atomically."""
    from dpcn.atomic import write_text

    write_text(path, json.dumps(records(result)) + "\n")


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m dpcn.eval.toolbox_json RESULT.json OUT.json", file=sys.stderr)
        return 2
    try:
        with open(args[0], encoding="utf-8") as fh:
            result = json.load(fh)
        write(args[1], result)
    except (OSError, ValueError, KeyError, EvalError) as e:
        print(f"error: {args[0]}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
