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
    p.add_argument("--map", metavar="FILE.map", help="MovingAI .map file")
    p.add_argument("--scen", metavar="FILE.scen", help="MovingAI .scen file")
    p.add_argument(
        "--lorr",
        metavar="PROBLEM.json",
        help="instead of --map/--scen: the League of Robot Runners problem the plan solves",
    )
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
    p.add_argument(
        "--lifelong",
        action="store_true",
        help="a lifelong plan (`dpcn solve --lifelong --out`): no agent need end on a goal; "
        "the goals each agent reaches are replayed as the run handed them out (drawn from "
        "the header's seed, or a --lorr problem's tasks) and must add up to the header's "
        "goals_reached",
    )
    p.add_argument(
        "--seed",
        type=argtypes.seed,
        default=None,
        help="with --lifelong: the run's seed (default: the plan's seed= header)",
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
    if args.lorr:
        if args.map or args.scen:
            raise EvalError("--lorr names its own map and agents: drop --map and --scen")
        from dpcn.commands.solve import lorr_map_file

        args.map = lorr_map_file(args.lorr)
    elif not (args.map and args.scen):
        raise EvalError("give --map and --scen (or --lorr PROBLEM.json)")
    height, width, _ = _core.read_map(args.map) if not args.lorr else _lorr_shape(args.lorr)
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
    if args.lorr:
        inst = _core.Instance.from_lorr(args.lorr, n)
    else:
        inst = _core.Instance.from_files(args.map, args.scen, n)
    if inst.agents != n:
        raise EvalError(f"{args.scen or args.lorr} has only {inst.agents} agents, need {n}")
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
        inst.validate_solution(sol.paths, check_goals=not (args.no_goals or args.lifelong))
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
    reached = None
    if args.lifelong:
        seed = args.seed if args.seed is not None else sol.header.get("seed", 0)
        source = _core.Source.lorr(args.lorr, n) if args.lorr else _core.Source.instances([inst])
        reached = sum(len(g) for g in source.lifelong_goals(sol.paths, int(seed)))
        claimed = sol.header.get("goals_reached")
        if claimed is not None and claimed != reached:
            problems.append(
                f"header goals_reached={claimed} but the plan reaches {reached} goals "
                f"(goals replayed from seed {seed})"
            )
    if problems:
        console.print(
            f"[red]invalid:[/red] {escape(str(args.solution))}: " + escape("; ".join(problems))
        )
        return 1
    if reached is not None:
        t = max(makespan, 1)
        console.print(
            f"[green]valid[/green]: {args.solution}: {n} agents, lifelong, {makespan} "
            f"timesteps, {reached} goals reached ({reached / t:.3f} per timestep), solver "
            f"{sol.header.get('solver', '?')}"
        )
        return 0
    el_lb, soc_lb = lower_bounds(inst)
    console.print(
        f"[green]valid[/green]: {args.solution}: {n} agents, makespan {makespan} (LB {el_lb}), "
        f"soc {soc} (LB {soc_lb}), solver {sol.header.get('solver', '?')}"
    )
    return 0


def _lorr_shape(problem: str) -> tuple[int, int, Any]:
    """(height, width, None) of a LoRR problem's map (LoRR's characters)."""
    from dpcn import _core

    inst = _core.Instance.from_lorr(problem)
    return inst.height, inst.width, None
