"""`dpcn validate`: check a solution file (ours or LaCAM3's) against its instance."""

from __future__ import annotations

import argparse
from typing import Any

from dpcn import argtypes


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "validate",
        help="check a solution file (LaCAM3 result format) against a .map + .scen",
        description=(
            "Read SOLUTION (LaCAM3's result-file format: header lines, then 'solution=' "
            "and one 't:(x,y),...' line per timestep) and check it with the core's checker, "
            "independently of the planner that made it: agent i starts on scen row i's "
            "start, every move goes to a free 4-neighbour or stays, no two agents share a "
            "cell or swap, every agent ends on its goal; the header's makespan and soc must "
            "match the plan. Exit 0: valid; 1: invalid (the first violation names the agent "
            "and the timestep); 2: unreadable input."
        ),
    )
    p.add_argument("--map", required=True, metavar="FILE.map", help="MovingAI .map file")
    p.add_argument("--scen", required=True, metavar="FILE.scen", help="MovingAI .scen file")
    p.add_argument(
        "--agents",
        type=argtypes.positive,
        default=None,
        metavar="N",
        help="the first N scen rows (default: the file's agents= header)",
    )
    p.add_argument(
        "--no-goals", action="store_true", help="do not require every agent to end on its goal"
    )
    p.add_argument("solution", metavar="SOLUTION", help="the solution file to check")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from rich.console import Console
    from rich.markup import escape

    from dpcn import _core
    from dpcn.eval import EvalError
    from dpcn.solution import OffMapError, lower_bounds, read_solution, sum_of_costs

    console = Console()
    height, width, _ = _core.read_map(args.map)
    try:
        sol = read_solution(args.solution, map_shape=(height, width))
    except OffMapError as e:
        console.print(f"[red]invalid:[/red] {escape(str(e))}")
        return 1
    named = sol.header.get("map_file")
    if named and str(named) != Path(args.map).name:
        # A plan is often checked against another copy of its map; a different name is
        # worth a word, not a refusal (the checker decides validity on the map given).
        print(
            f"dpcn validate: warning: {args.solution} was made on map_file={named}, "
            f"--map is {Path(args.map).name}",
            file=sys.stderr,
        )
    n = args.agents if args.agents is not None else sol.header.get("agents")
    if not isinstance(n, int) or n < 1:
        got = "no agents= header" if n is None else f"agents={n!r} in its header"
        raise EvalError(f"give --agents N ({args.solution} has {got})")
    inst = _core.Instance.from_files(args.map, args.scen, n)
    if inst.agents != n:
        raise EvalError(f"{args.scen} has only {inst.agents} rows, need {n}")
    if sol.paths.shape[0] == 0:
        console.print(f"[red]invalid:[/red] {args.solution} holds no plan (solved=0?)")
        return 1
    if sol.agents != n:
        console.print(
            f"[red]invalid:[/red] {args.solution} has {sol.agents} agents per timestep, "
            f"the instance {n}"
        )
        return 1
    try:
        inst.validate_solution(sol.paths, check_goals=not args.no_goals)
    except _core.InfeasibleError as e:
        # Timestep t of the plan is line `t:` of the file.
        console.print(f"[red]invalid:[/red] {escape(str(args.solution))}: {escape(str(e))}")
        return 1
    makespan = sol.makespan
    soc = sum_of_costs(sol.paths, inst.goals)
    problems = []
    for key, value in (("makespan", makespan), ("soc", soc)):
        if key in sol.header and sol.header[key] != value:
            problems.append(f"header {key}={sol.header[key]} but the plan has {value}")
    if problems:
        console.print(
            f"[red]invalid:[/red] {escape(str(args.solution))}: " + escape("; ".join(problems))
        )
        return 1
    el_lb, soc_lb = lower_bounds(inst)
    console.print(
        f"[green]valid[/green]: {args.solution}: {n} agents, makespan {makespan} (LB {el_lb}), "
        f"soc {soc} (LB {soc_lb}), solver {sol.header.get('solver', '?')}"
    )
    return 0
