"""`dpcn solve`: run a planner on your own .map + .scen and write, check and show its plan."""

from __future__ import annotations

import argparse
import contextlib
import json
import textwrap
from pathlib import Path
from typing import Any

from dpcn import argtypes
from dpcn.eval import EvalError

# The core's default (8 GiB), for the help text without importing the extension.
DIST_MEMORY_DEFAULT_GB = 8 * 2**30 / 1e9

EXAMPLE = """\
example:
  dpcn solve --map room-32-32-4.map --scen room-32-32-4-random-1.scen --agents 30 \\
      --out room.txt --animate room.gif
  dpcn validate --map room-32-32-4.map --scen room-32-32-4-random-1.scen --agents 30 room.txt
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    from dpcn.commands.flags import add_mode_argument, add_planner_arguments, add_threads_argument
    from dpcn.solve import FULL_PLANNER

    p = subparsers.add_parser(
        "solve",
        help="solve one instance (.map + .scen) and write its plan, metrics and animation",
        description=textwrap.fill(
            "Run a planner on the first N agents of a MovingAI scenario and print SR, EL "
            "(makespan), TM, SOC, their lower bounds (BFS distances start -> goal: max for "
            "EL, sum for SOC), EL/LB, the wall time of this instance alone and the planning "
            "time per timestep. --out writes the plan in LaCAM3's result-file format, which "
            "`dpcn validate` checks independently of how it was made.",
            width=88,
        ),
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--map", metavar="FILE.map", help="MovingAI .map file")
    p.add_argument("--scen", metavar="FILE.scen", help="MovingAI .scen file")
    p.add_argument(
        "--lorr",
        metavar="PROBLEM.json",
        help="instead of --map/--scen: a League of Robot Runners problem (its JSON, map, "
        "agents and tasks files): starts from the agents file, goals the errands of each "
        "agent's tasks by round-robin assignment (agent i: tasks i, i+N, ...), in dpcn's "
        "four-move model (docs/solve.md)",
    )
    p.add_argument(
        "--suite",
        help="instead of --map/--scen: one instance of an eval suite, e.g. pogema-mazes "
        "(with --settings and --instance): the same instance, seed and draws as `dpcn eval "
        "--suite` plays for that index (a lifelong suite runs lifelong MAPF to its horizon)",
    )
    p.add_argument("--settings", metavar="NAME", help="with --suite: the setting, e.g. mazes_64a")
    p.add_argument(
        "--instance",
        type=argtypes.count,
        default=0,
        metavar="K",
        help="with --suite: the instance index (eval's per_instance index; default 0)",
    )
    p.add_argument(
        "--maps", metavar="DIR", help="with --suite: the benchmark files' folder (as dpcn eval)"
    )
    p.add_argument(
        "--agents",
        type=argtypes.positive,
        metavar="N",
        help="use the first N scen rows (required with --scen; with --lorr the first N "
        "agents, default its team size)",
    )
    add_planner_arguments(p, full_planner=FULL_PLANNER)
    p.add_argument(
        "--max-steps",
        type=argtypes.positive,
        default=None,
        metavar="T",
        help="step limit (default: none for --planner lacam and --shield lacam, which end on "
        "their budget; else 256 below 100 a side, 512 from 100, 1024 above 150)",
    )
    p.add_argument(
        "--lifelong",
        action="store_true",
        help="lifelong MAPF: each agent starts with its scen goal and gets a new goal on every "
        "arrival (drawn from --seed); the run lasts --horizon timesteps and reports "
        "throughput, goals reached per timestep (highest with --planner expert: PIBT along "
        "congestion-aware guide paths)",
    )
    p.add_argument(
        "--horizon",
        type=argtypes.horizon,
        default=None,
        metavar="T",
        help=f"with --lifelong (required there): the timesteps to run (at most "
        f"{argtypes.HORIZON_MAX:,})",
    )
    p.add_argument(
        "--dist-memory",
        type=argtypes.finite_float(0.0, strict=True),
        default=None,
        metavar="GB",
        help="memory the distance fields may take, in GB (default "
        f"{DIST_MEMORY_DEFAULT_GB:g}): full fields (agents x cells x 5 bytes) within it, "
        "else lazy ones that search each goal only as far as the planner asks (docs/solve.md)",
    )
    p.add_argument("--seed", type=argtypes.seed, default=0, help="seed of the sampling (default 0)")
    add_mode_argument(p)
    add_threads_argument(p)
    p.add_argument("--out", metavar="SOLUTION", help="write the plan (LaCAM3 result format)")
    p.add_argument("--json", metavar="FILE", help="write the metrics as one JSON object")
    p.add_argument(
        "--animate",
        metavar="FILE.svg|FILE.gif",
        help="write an animation: SVG (SMIL, any map size, opens in a browser) or GIF "
        "(one frame per timestep; best up to ~100x100)",
    )
    p.add_argument("--trails", action="store_true", help="draw the agents' routes in the animation")
    p.add_argument(
        "--step-s",
        type=argtypes.finite_float(0.0, strict=True),
        default=0.25,
        help="animation seconds per timestep (default 0.25)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def dist_memory_bytes(gb: float | None) -> int | None:
    """--dist-memory GB as the core's bytes (None: its default)."""
    return None if gb is None else int(gb * 1e9)


def dist_rows(res: Any) -> list[tuple[str, str]]:
    """A table row for lazy distance fields (the dense ones need none)."""
    d = res.dist_fields
    if not d or not d["lazy"]:
        return []
    per = d["expanded"] / max(res.paths.shape[1], 1)
    return [
        (
            "distance fields (lazy: past --dist-memory)",
            f"{d['fields']} searches, {per:,.0f} cells per agent, {d['bytes'] / 1e6:,.0f} MB",
        )
    ]


def metrics(res: Any, args: argparse.Namespace) -> dict[str, Any]:
    """The --json object (the headline metrics first, then details)."""
    from dpcn.eval.runner import SOLUTION_FIELDS

    st = res.step_s
    return {
        "solved": res.solved,
        "el": res.el,
        "tm": res.tm,
        "soc": res.soc,
        "el_lb": res.el_lb,
        "soc_lb": res.soc_lb,
        "pogema_soc": res.pogema_soc,
        "pogema_makespan": res.pogema_makespan,
        "el_over_lb": res.el_over_lb,
        "wall_s": res.wall_s,
        "planner": res.spec,
        "map": str(args.map),
        "scen": None if args.scen is None else str(args.scen),
        "lorr": getattr(args, "lorr", None),
        "agents": args.agents,
        "policy": res.policy,
        "winner": res.winner,
        "engine": args.engine,
        "engine_used": res.engine_used,
        "weights": res.weights,
        "seed": args.seed,
        "threads": res.threads,
        "max_steps": res.max_steps,
        "mode": args.mode,
        "setup_s": res.setup_s,
        "step_s_mean": float(st.mean()) if len(st) else 0.0,
        "step_s_max": float(st.max()) if len(st) else 0.0,
        "collisions": int(res.record.get("collisions", 0)),
        "conflict_sets": int(res.record.get("conflict_sets", 0)),
        "rounds": int(res.record.get("rounds", 0)),
        "fallbacks": int(res.record.get("fallbacks", 0)),
        "on_goal": int(res.record.get("on_goal", 0)),
        "lacam_end": res.lacam_end,
        **(res.lacam_solution or dict.fromkeys(SOLUTION_FIELDS)),
        "lacam_nodes_searched": res.lacam_nodes_searched,
        "dist_fields": res.dist_fields,
    }


def lifelong_fields(res: Any) -> dict[str, Any]:
    """The --json fields of a lifelong run: throughput and each agent's reached goals."""
    assert res.goal_sequences is not None
    return {
        "lifelong": True,
        "horizon": res.max_steps,
        "goals_reached": res.goals_reached,
        "throughput": res.throughput,
        "goals_per_agent": res.goals_reached / max(len(res.goal_sequences), 1),
        "goal_sequences": [q.tolist() for q in res.goal_sequences],
    }


def report_lifelong(
    console: Any, res: Any, m: dict[str, Any], args: argparse.Namespace, inst: Any
) -> int:
    """Print, write and check a lifelong run: the executed paths (--out, LaCAM3's format,
    not solved) and every agent's reached goals, (timestep, row, col) each (--json
    `goal_sequences`)."""
    import numpy as np
    from rich.table import Table

    m = {k: v for k, v in m.items() if k not in ("solved", "el", "soc", "el_over_lb")}
    m.update(lifelong_fields(res))
    counts = np.array([len(q) for q in res.goal_sequences])
    t = Table(title=f"dpcn solve --lifelong: {Path(args.map).name}, {args.agents} agents")
    t.add_column("metric")
    t.add_column("value", justify="right")
    for k, v in (
        ("planner", res.planner),
        ("horizon (timesteps)", str(res.max_steps)),
        ("goals reached", str(res.goals_reached)),
        ("throughput (goals per timestep)", f"{res.throughput:.3f}"),
        (
            "goals per agent (min / mean / max)",
            f"{counts.min()} / {counts.mean():.2f} / {counts.max()}",
        ),
        ("TM (moves)", str(res.tm)),
        ("wall time of this instance", f"{res.wall_s:.3f} s"),
        (
            "planning time per step (mean / max)",
            f"{m['step_s_mean'] * 1e3:.2f} / {m['step_s_max'] * 1e3:.2f} ms",
        ),
        ("collisions (must be 0)", str(m["collisions"])),
    ):
        t.add_row(k, v)
    console.print(t)
    write_outputs(console, args, res, m, inst, f"dpcn-{res.planner}-lifelong", res.goal_paths)
    return 0 if m["collisions"] == 0 else 1


def write_outputs(
    console: Any,
    args: argparse.Namespace,
    res: Any,
    m: dict[str, Any],
    inst: Any,
    solver: str,
    goals: Any,
) -> None:
    """--out (LaCAM3's format, `solver=` in its header), --json and --animate of a run
    (`goals` [N, 2], or [T+1, N, 2] in lifelong MAPF)."""
    from dpcn.atomic import write_text
    from dpcn.solution import make_header, write_solution

    if args.out:
        header = make_header(
            inst,
            res.paths,
            map_file=args.map,
            solver=solver,
            solved=bool(res.solved) and not res.lifelong,
            comp_time_ms=res.wall_s * 1e3,
            seed=args.seed,
        )
        if res.lifelong:  # what `dpcn validate --lifelong` checks the plan against
            header["goals_reached"] = res.goals_reached
        write_solution(args.out, res.paths, header, inst)
        console.print(
            f"wrote {args.out} ({res.paths.shape[0]} timesteps)", markup=False, soft_wrap=True
        )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        write_text(args.json, json.dumps(m, indent=1) + "\n")
        console.print(f"wrote {args.json}", markup=False, soft_wrap=True)
    if args.animate:
        write_animation(console, args, res, inst.blocked, goals)


def write_animation(
    console: Any, args: argparse.Namespace, res: Any, blocked: Any, goals: Any
) -> None:
    """--animate: the run as SVG or GIF (`goals` [N, 2], or [T+1, N, 2] in lifelong MAPF)."""
    from dpcn.viz import animate

    animate(
        args.animate,
        blocked,
        res.paths,
        goals,
        step_s=args.step_s,
        trails=args.trails,
        title=f"{Path(args.map).name} {args.agents} agents {res.planner}"
        + (f" lifelong T={res.max_steps}" if res.lifelong else ""),
    )
    console.print(
        f"wrote {args.animate} ({res.paths.shape[0]} frames)", markup=False, soft_wrap=True
    )


def read_instance(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """(instance, solve()'s keyword arguments for it) of --map/--scen/--agents, of --lorr
    or of --suite/--settings/--instance; `args.map`, `args.scen` and `args.agents` then
    name what was read (for titles and --out), and a lifelong suite sets --lifelong."""
    from dpcn import _core

    if args.suite:
        return suite_instance(args)
    if args.settings:
        raise EvalError("--settings and --instance pick an instance of --suite")
    if args.lorr:
        if args.map or args.scen:
            raise EvalError("--lorr reads its own map and agents: drop --map and --scen")
        inst = _core.Instance.from_lorr(args.lorr, args.agents)
        args.map, args.scen, args.agents = lorr_map_file(args.lorr), None, inst.agents
        # lifelong MAPF follows every agent's tasks, not goals drawn by dpcn's sampler
        source = _core.Source.lorr(args.lorr, args.agents) if args.lifelong else None
        return inst, {"source": source}
    if not (args.map and args.scen and args.agents):
        raise EvalError(
            "give --map, --scen and --agents (or --lorr PROBLEM.json, or --suite with "
            "--settings and --instance)"
        )
    inst = _core.Instance.from_files(args.map, args.scen, args.agents)
    if inst.agents < args.agents:
        raise EvalError(f"{args.scen} has only {inst.agents} rows, --agents {args.agents}")
    return inst, {}


def suite_instance(args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """Instance --instance of --suite's --settings, played as `dpcn eval` plays it
    (`dpcn.solve.suite_case`); a lifelong suite runs to its own horizon."""
    from dpcn.solve import suite_case

    if args.map or args.scen or args.lorr or args.agents:
        raise EvalError("--suite picks its own instance: drop --map, --scen, --lorr and --agents")
    if not args.settings:
        raise EvalError(f"--suite {args.suite} needs --settings NAME (one of the suite's)")
    try:
        case = suite_case(args.suite, args.settings, args.instance, args.seed, args.maps)
    except EvalError as e:
        msg = str(e)
        raise EvalError("--" + msg if msg.startswith("instance ") else msg) from None
    setting = case.setting
    if case.lifelong:
        given = args.horizon if args.lifelong else args.max_steps
        if given not in (None, setting.max_steps):
            raise EvalError(f"{args.settings} runs its own horizon ({setting.max_steps} timesteps)")
        args.lifelong = True
        args.horizon = args.max_steps = setting.max_steps
    else:
        if args.lifelong:
            raise EvalError(f"--suite {args.suite} is one-shot MAPF: drop --lifelong")
        if args.max_steps is None:
            args.max_steps = setting.max_steps
    args.map = f"{args.suite}/{setting.name}"
    args.scen, args.agents = f"instance {case.index}", setting.agents
    return case.instance, case.kwargs


def lorr_map_file(problem: str) -> str:
    """The map a LoRR problem JSON names (the core has read and checked it)."""
    with open(problem, encoding="utf-8") as fh:
        return str(Path(problem).parent / json.load(fh)["mapFile"])


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from dpcn.atomic import check_writable, file_lock

    console = Console()
    # Errors are raised: the CLI prints them as `dpcn solve: error: ...` (exit code 2).
    if args.lifelong:
        if args.horizon is None:
            raise EvalError("--lifelong needs --horizon T (lifelong runs have no end of their own)")
        if args.max_steps is not None:
            raise EvalError("--lifelong runs --horizon timesteps; drop --max-steps")
        args.max_steps = args.horizon
    elif args.horizon is not None:
        raise EvalError("--horizon is the length of a --lifelong run; for MAPF use --max-steps")
    if args.animate and Path(args.animate).suffix.lower() not in (".svg", ".gif"):
        raise EvalError(f"--animate {args.animate}: expected .svg or .gif")
    # Before the solve, which may take minutes: a directory or a read-only place fails now,
    # and so does a GIF without matplotlib (its frames are drawn with it; SVG needs nothing).
    # Each output is locked as eval's are: a second run aimed at the same file is refused
    # instead of both saying "wrote" and one result being lost.
    outputs = [p for p in (args.out, args.json, args.animate) if p]
    if len({Path(p).resolve() for p in outputs}) < len(outputs):
        raise EvalError("--out, --json and --animate must name different files")
    with contextlib.ExitStack() as locks:
        for path in outputs:
            check_writable(path)
            locks.enter_context(file_lock(path))
        return solve_and_write(args, console)


def solve_and_write(args: argparse.Namespace, console: Any) -> int:
    """`run` once the outputs are checked and locked."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
    from rich.table import Table

    from dpcn.commands.flags import planner_options
    from dpcn.env import default_max_steps
    from dpcn.eval.planner import policy_kind
    from dpcn.solve import NO_STEP_LIMIT, is_complete, planner_choice, solve

    if args.animate and Path(args.animate).suffix.lower() == ".gif":
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            raise EvalError(
                "--animate FILE.gif needs matplotlib: pip install 'dpcn[plot]' "
                "(or write FILE.svg, which needs nothing)"
            )
    inst, problem = read_instance(args)
    policy = planner_choice(args.policy, args.winner)[0]
    if args.max_steps:
        limit = args.max_steps
    elif is_complete(policy, args.shield):
        limit = NO_STEP_LIMIT
    else:
        limit = default_max_steps(inst.height, inst.width)
    progress = Progress(
        TextColumn("timestep"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("(step limit)" if limit < NO_STEP_LIMIT else "(no step limit)"),
        console=console,
        transient=True,
        disable=args.quiet,
    )
    task = progress.add_task("solve", total=limit if limit < NO_STEP_LIMIT else None)
    opts = planner_options(args)
    with progress:
        res = solve(
            inst,
            opts.pop("policy"),
            opts.pop("winner"),
            max_steps=args.max_steps,
            seed=problem.pop("seed", args.seed),
            mode=args.mode,
            threads=args.threads,
            on_step=lambda t: progress.update(task, completed=t),
            lifelong=args.lifelong,
            dist_memory=dist_memory_bytes(args.dist_memory),
            **problem,
            **opts,
        )
    m = metrics(res, args)
    if args.lifelong:
        return report_lifelong(console, res, m, args, inst)
    t = Table(
        title=f"dpcn solve: {Path(args.map).name}, "
        f"{Path(args.scen or args.lorr).name}, {args.agents} agents"
    )
    t.add_column("metric")
    t.add_column("value", justify="right")
    ratio = "-" if res.el_over_lb is None else f"{res.el_over_lb:.3f}"
    soc_ratio = f"{res.soc / res.soc_lb:.3f}" if res.soc_lb else "-"
    rows = [
        ("planner", res.planner),
        ("SR (all agents at goal)", "1 (solved)" if res.solved else "0 (not solved)"),
        ("agents on their goals at the end", f"{m['on_goal']} / {m['agents']}"),
        ("EL (makespan)", str(res.el)),
        ("makespan LB", str(res.el_lb)),
        ("EL / LB", ratio),
        ("TM (moves)", str(res.tm)),
        ("SOC", str(res.soc)),
        *(
            [("SOC, makespan as POGEMA counts them", f"{res.pogema_soc}, {res.pogema_makespan}")]
            if str(args.suite or "").startswith("pogema")
            else []
        ),
        ("SOC LB", str(res.soc_lb)),
        ("SOC / LB", soc_ratio),
        ("wall time of this instance", f"{res.wall_s:.3f} s"),
        (
            "planning time per step (mean / max)",
            f"{m['step_s_mean'] * 1e3:.2f} / {m['step_s_max'] * 1e3:.2f} ms",
        ),
        ("set-up (env, networks, reset; not in wall)", f"{res.setup_s:.3f} s"),
        *dist_rows(res),
        ("collisions (must be 0)", str(m["collisions"])),
    ]
    if m["first_solution_soc"] is not None:
        rows[10:10] = [
            (
                "LaCAM's first solution (SOC, at)",
                f"{m['first_solution_soc']}, {m['first_solution_s']:.3f} s",
            ),
            (
                "LaCAM's final solution (SOC, at)",
                f"{m['final_solution_soc']}, {m['final_solution_s']:.3f} s",
            ),
        ]
    if m["lacam_nodes_searched"] is not None:
        rows.insert(
            -1, ("LaCAM's search nodes (from the starts)", f"{m['lacam_nodes_searched']:,}")
        )
    for k, v in rows:
        t.add_row(k, v)
    console.print(t)
    if res.lacam_end == "no-solution":
        console.print(
            f"no solution within the budget (--lacam-seconds {args.lacam_seconds:g}, "
            f"--lacam-nodes {args.lacam_nodes}; or the instance is unsolvable)"
        )
    elif res.lacam_end == "step-limit":
        console.print(f"not solved within the step limit (--max-steps {limit})")
    elif not res.solved and args.shield == "none" and policy_kind(res.policy) == "learned":
        # The usual way pure DPCN fails is a few agents trading places near their goals
        # or a jam in a corridor; the shields keep the network and fix exactly that.
        console.print(
            f"not solved within {limit} timesteps: "
            f"{m['agents'] - m['on_goal']} agent(s) off their goals. `--shield pibt` or "
            "`--shield lacam` (complete) keep the network's preferences and make the joint "
            "move with PIBT or LaCAM (README, 'Solution quality')."
        )
    write_outputs(console, args, res, m, inst, f"dpcn-{res.planner}", inst.goals)
    return 0 if res.solved and m["collisions"] == 0 else 1
