"""`dpcn eval`: run an evaluation suite (appendix D) and report SR/ET/EL/TM."""

from __future__ import annotations

import argparse
import datetime
import time
from typing import Any

from dpcn import _core
from dpcn.eval import EvalError
from dpcn.eval.suites import SUITES

WINNER_HELP = (
    "winner rule of a conflict set: "
    + "; ".join(f"{k}: {v}" for k, v in _core.WINNER_HELP.items())
    + ". Default: pnse with the shipped checkpoints (the full DPCN), max-id if none ships"
)
MODE_HELP = "; ".join(f"{k}: {v}" for k, v in _core.MODE_HELP.items())


def default_planner(policy: str | None, winner: str | None) -> tuple[str, str]:
    """No planner flags: the full DPCN (shipped intention network + PNSE) when the
    package ships both checkpoints; otherwise the best that ships."""
    from dpcn.checkpoints import INTENTION, PNSE
    from dpcn.eval.runner import policy_kind

    if policy is None:
        policy = "learned" if INTENTION.is_file() else "greedy"
    if winner is None:
        # PNSE reads the intention network's hidden states: only learned policies have them.
        winner = "pnse" if policy_kind(policy) == "learned" and PNSE.is_file() else "max-id"
    return policy, winner


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    from dpcn.eval.runner import add_engine_arguments

    suites = "; ".join(f"{s.name}: {s.description}" for s in SUITES.values())
    p = subparsers.add_parser(
        "eval",
        help="run an evaluation suite (the paper's protocol) and report SR/ET/EL/TM",
        description=(
            "Run every instance of a suite's settings through the batched env and report "
            "SR, ET, EL, TM (DESIGN §6) beside the paper's DPCN figures. Instances are a "
            "pure function of (suite, setting, index, seed). Suites: " + suites
        ),
    )
    p.add_argument(
        "--suite", default="quick", choices=list(SUITES), help="suite to run (default: quick)"
    )
    p.add_argument(
        "--settings",
        metavar="A,B,...",
        help="comma list of setting names to run (default: all of the suite)",
    )
    p.add_argument(
        "--instances",
        type=int,
        metavar="N",
        help="run the first N instances of each setting (benchmark: at most 25)",
    )
    p.add_argument("--seed", type=int, default=0, help="suite seed (default: 0)")
    p.add_argument(
        "--policy",
        default=None,
        metavar="greedy|expert|lacam|learned|checkpoint:PATH",
        help="intention policy: greedy (built-in, on the heuristic channels), expert (the "
        "PIBT expert's joint move as intentions), lacam (the core's complete LaCAM planner, "
        "its plans executed through the same negotiation), learned (the intention network "
        "shipped with the package) or checkpoint:PATH (one you trained with `dpcn train "
        "intention`). Default: learned when the package ships it",
    )
    p.add_argument(
        "--lacam-seconds",
        type=float,
        default=10.0,
        metavar="S",
        help="--policy lacam and --shield lacam: time budget of one LaCAM search in seconds "
        "(default: 10)",
    )
    p.add_argument(
        "--lacam-refine",
        action="store_true",
        help="--policy lacam: LaCAM* refinement, keep searching after the first solution "
        "for the whole --lacam-seconds and follow the shortest plan found (off: the first "
        "solution; the refined plan depends on how far the search got in that time)",
    )
    p.add_argument("--winner", default=None, choices=_core.WINNER_RULES, help=WINNER_HELP)
    p.add_argument(
        "--pnse",
        default=None,
        metavar="PATH",
        help="PNSE checkpoint for --winner pnse (default: the one shipped with the package)",
    )
    add_engine_arguments(p)
    p.add_argument(
        "--mode",
        default="test",
        choices=_core.MODES,
        help="test: losers re-sample (the paper's evaluation); train: losers stay",
    )
    p.add_argument(
        "--argmax", action="store_true", help="take argmax intentions instead of sampling from p_i"
    )
    p.add_argument(
        "--threads",
        type=int,
        default=0,
        help="worker threads of the core (default 0: one per core)",
    )
    p.add_argument(
        "--envs",
        type=int,
        default=16,
        help="envs run in lockstep per setting (default 16, capped at the "
        "instance count); ET is amortized over them (see docs/eval.md)",
    )
    p.add_argument(
        "--maps",
        metavar="DIR",
        help="MovingAI MAPF benchmark directory (default: $DPCN_MAPS, else "
        "../shared/mapf-benchmark); for the pogema-* suites the POGEMA benchmark directory "
        "(default: $DPCN_POGEMA, else ../shared/pogema-benchmark)",
    )
    g = p.add_argument_group(
        "your own map (instead of --suite)",
        "dpcn eval --map FILE.map --scen 'DIR/name-*.scen' --agents 25,50,100: one setting "
        "per agent count, one instance per .scen file (its first N rows)",
    )
    g.add_argument("--map", metavar="FILE.map", help="a MovingAI .map file")
    g.add_argument(
        "--scen",
        metavar="FILE|GLOB",
        help="a .scen file or a quoted glob that dpcn expands itself, in natural order "
        "(-random- and -even- alike)",
    )
    g.add_argument("--agents", metavar="A,B,...", help="comma list of agent counts")
    g.add_argument(
        "--max-steps",
        type=int,
        metavar="T",
        help="step limit T. With --suite: every setting keeps its instances and takes this T "
        "instead of the paper's (256; 512 at 100x100; 1024 on ht_chantry and warehouse), to "
        "see how SR grows with time (the paper columns stay the paper's, at its T). Own map: "
        "default 256 below 100 a side, 512 from 100, 1024 above 150",
    )
    p.add_argument(
        "--json",
        metavar="FILE",
        help='write the JSON result here, rewritten after every finished setting with "complete": '
        "false until the suite ends (an interrupted run keeps its finished settings)",
    )
    p.add_argument(
        "--csv", metavar="FILE", help="write one CSV row per setting here (also after each setting)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the partial --json FILE of an interrupted run with the same options: "
        "finished settings are kept, the others run",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from dpcn.atomic import check_writable
    from dpcn.eval.report import benchmark_table, results_table
    from dpcn.eval.results import make_result, run_command, versions, write_csv, write_json
    from dpcn.eval.runner import RunOptions, check_options, run_setting
    from dpcn.eval.suites import (
        Suite,
        files_settings,
        get_suite,
        parse_agents,
        parse_settings,
        select_settings,
    )

    console = Console()
    if not console.is_terminal:
        console = Console(width=200)  # logs and pipes: keep the wide table on one line
    args.policy, args.winner = default_planner(args.policy, args.winner)
    try:
        if args.map or args.scen or args.agents:
            if not (args.map and args.scen and args.agents):
                raise EvalError("--map, --scen and --agents go together")
            custom = files_settings(args.map, args.scen, parse_agents(args.agents), args.max_steps)
            args.suite = "files"
        opt = RunOptions(
            suite=args.suite,
            seed=args.seed,
            policy=args.policy,
            winner=args.winner,
            mode=args.mode,
            threads=args.threads,
            envs=args.envs,
            sample=not args.argmax,
            maps=args.maps,
            pnse=args.pnse,
            engine=args.engine,
            shield=args.shield,
            shield_ties=args.shield_ties,
            lacam_seconds=args.lacam_seconds,
            lacam_refine=args.lacam_refine,
        )
        check_options(opt)
        if args.suite == "files":
            suite = Suite("files", f"{args.map} with {args.scen}", tuple(custom))
        else:
            suite = get_suite(args.suite)
        settings = select_settings(
            suite, parse_settings(args.settings), args.instances, args.max_steps
        )
        order = {s.name: k for k, s in enumerate(settings)}
        if args.resume and not args.json:
            raise EvalError("--resume needs --json FILE: the partial result to continue")
        config: dict[str, Any] = {
            "suite": suite.name,
            "seed": args.seed,
            "policy": args.policy,
            "winner": args.winner,
            "pnse": args.pnse,
            "engine": args.engine,
            "shield": args.shield,
            "shield_ties": args.shield_ties,
            "lacam_seconds": args.lacam_seconds,
            "lacam_refine": args.lacam_refine,
            "mode": args.mode,
            "threads": args.threads,
            "threads_used": None,
            "envs": args.envs,
            "sample": not args.argmax,
            "fov": opt.fov,
            "instances": args.instances,
            "settings": parse_settings(args.settings),
            "maps": args.maps,
            "map": args.map,
            "scen": args.scen,
            "command": run_command(),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "versions": versions(),
        }
        outputs = [p for p in (args.json, args.csv) if p]
        for path in outputs:
            check_writable(path)
        records, wall_before = [], 0.0
        if args.resume:
            records, wall_before = resume_records(args.json, config, settings)
        done = {r["setting"] for r in records}
        todo = [s for s in settings if s.name not in done]
        if args.resume:
            console.print(
                f"resuming {args.json}: {len(done)} settings done, {len(todo)} to run",
                highlight=False,
            )

        def save(complete: bool) -> dict[str, Any]:
            config["total_wall_s"] = wall_before + time.perf_counter() - t0
            result = make_result(config, records, complete=complete)
            if args.json:
                write_json(args.json, result)
            if args.csv:
                write_csv(args.csv, result)
            return result

        t0 = time.perf_counter()
        with Progress(
            TextColumn("{task.description:<28}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            disable=args.quiet,
        ) as progress:
            for s in todo:
                rec = run_setting(s, opt, progress)
                threads_used = rec.pop("threads_used", None)
                if threads_used is not None:
                    config["threads_used"] = threads_used
                records.append(rec)
                save(complete=False)
                if not console.is_terminal and not args.quiet:
                    # Logs and pipes get no live bar: one line per finished setting.
                    print(progress_line(len(records), len(settings), rec), flush=True)
        records.sort(key=lambda r: order.get(r["setting"], len(order)))
        result = save(complete=True)
    except KeyboardInterrupt:
        if args.json and records:
            console.print(
                f"interrupted: {len(records)} finished settings are in {args.json} "
                '("complete": false); rerun with --resume to finish'
            )
        else:
            console.print("interrupted")
        return 130
    console.print(results_table(result))
    from dpcn.eval.published import pogema_table

    pt = pogema_table(result)
    if pt is not None:
        console.print(pt)
    bt = benchmark_table(result)
    if bt is not None:
        console.print(bt)
    collisions = sum(r["collisions"] for r in records)
    if collisions:
        console.print(f"[red]executed collisions: {collisions} (must be 0)[/red]")
    console.print(f"total {config['total_wall_s']:.1f} s for {len(records)} settings")
    for path in (args.json, args.csv):
        if path:
            console.print(f"wrote {path}")
    return 1 if collisions else 0


#: Config keys that must match for --resume to continue a partial result: everything
#: that changes a setting's numbers (threads do not: results are thread-independent).
RESUME_KEYS = (
    "suite",
    "seed",
    "policy",
    "winner",
    "pnse",
    "shield",
    "shield_ties",
    "mode",
    "envs",
    "sample",
    "fov",
)
#: What a result written before a key existed was made with.
RESUME_DEFAULTS = {
    "shield": "none",
    "shield_ties": "distance",
    "lacam_seconds": 10.0,
    "lacam_refine": False,
}
#: Keys that change the numbers only where LaCAM runs (--policy lacam, --shield lacam):
#: elsewhere a partial result made with another value is the same result.
LACAM_RESUME_KEYS = ("lacam_seconds", "lacam_refine")


def resume_records(path, config: dict[str, Any], settings) -> tuple[list[dict[str, Any]], float]:
    """The finished setting records of the partial result at `path` and its wall time,
    after checking it was made with the same options."""
    from pathlib import Path

    from dpcn.eval.results import load_json

    if not Path(path).is_file():
        raise EvalError(f"--resume: {path} does not exist (run once without --resume)")
    try:
        old = load_json(path)
    except ValueError as e:  # also json.JSONDecodeError
        raise EvalError(f"--resume: {path} is not a readable eval result: {e}") from e
    uses_lacam = config.get("policy") == "lacam" or config.get("shield") == "lacam"
    for key in RESUME_KEYS + (LACAM_RESUME_KEYS if uses_lacam else ()):
        was = old["config"].get(key, RESUME_DEFAULTS.get(key))
        if was != config.get(key):
            raise EvalError(
                f"--resume: {path} was made with {key}={was!r}, "
                f"this run has {key}={config.get(key)!r}; use the same options"
            )
    names = {s.name: (s.instances, s.max_steps) for s in settings}
    kept = []
    for rec in old["settings"]:
        n = names.get(rec["setting"])
        if n is None or (rec.get("instances"), rec.get("max_steps")) != n:
            raise EvalError(
                f"--resume: {path} holds setting {rec['setting']!r} with "
                f"{rec.get('instances')} instances and T={rec.get('max_steps')}, which this "
                "run does not have"
            )
        kept.append(rec)
    return kept, float(old["config"].get("total_wall_s") or 0.0)


def progress_line(k: int, n: int, rec: dict[str, Any]) -> str:
    """`[k/n] setting: SR .. EL .. (wall s)` for logs."""

    def f(key: str, fmt: str) -> str:
        v = rec.get(key)
        return "-" if v is None else format(v, fmt)

    return (
        f"[{k}/{n}] {rec['setting']}: SR {f('sr', '.3f')}  EL {f('el', '.1f')}  "
        f"TM {f('tm', '.1f')}  ({f('wall_s', '.1f')} s)"
    )
