"""`dpcn eval`: run an evaluation suite (appendix D) and report SR/ET/EL/TM."""

from __future__ import annotations

import argparse
import contextlib
import datetime
import time
from typing import Any

from dpcn import argtypes
from dpcn.eval import EvalError
from dpcn.eval.planner import PLANNER_DEFAULTS, PLANNER_FIELDS
from dpcn.eval.suites import SUITES


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    from dpcn.commands.flags import add_mode_argument, add_planner_arguments, add_threads_argument

    suites = "; ".join(f"{s.name}: {s.description}" for s in SUITES.values())
    p = subparsers.add_parser(
        "eval",
        help="run an evaluation suite (the paper's protocol) and report SR/ET/EL/TM",
        description=(
            "Run every instance of a suite's settings through the batched env and report "
            "SR, ET, EL, TM (docs/design.md, metrics) beside the paper's DPCN figures. "
            "Instances are a pure function of (suite, setting, index, seed). Suites: " + suites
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
        type=argtypes.positive,
        metavar="N",
        help="run the first N instances of each setting (benchmark: at most 25)",
    )
    p.add_argument("--seed", type=argtypes.seed, default=0, help="suite seed (default: 0)")
    add_planner_arguments(p)
    add_mode_argument(p)
    add_threads_argument(p)
    p.add_argument(
        "--envs",
        type=argtypes.positive,
        default=16,
        help="envs run in lockstep per setting (default 16, capped at the "
        "instance count); ET is amortized over them (see docs/eval.md)",
    )
    p.add_argument(
        "--maps",
        metavar="DIR",
        help="MovingAI MAPF benchmark directory (default: $DPCN_MAPS, else "
        "../shared/mapf-benchmark, else where `dpcn maps get movingai` writes); for the "
        "pogema-* suites the POGEMA benchmark directory (default: $DPCN_POGEMA, else "
        "../shared/pogema-benchmark, else where `dpcn maps get pogema` writes)",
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
        type=argtypes.positive,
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
        "--toolbox-json",
        metavar="FILE",
        help="POGEMA suites: also write pogema-toolbox's per-instance JSON here (the format "
        "of the benchmark's published results, for the toolbox's tables and plots)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the partial --json FILE of an interrupted run with the same options: "
        "finished settings are kept, the others run",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--wide",
        action="store_true",
        help="print every column of the table (conflict sets, rounds, fallbacks, lower "
        "bounds, SOC, std); the default fits 80 columns",
    )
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

    from dpcn.atomic import check_writable, file_lock
    from dpcn.commands.flags import planner_options
    from dpcn.eval import toolbox_json
    from dpcn.eval.planner import (
        RunOptions,
        check_options,
        default_planner,
        engine_used,
        run_guidance,
    )
    from dpcn.eval.report import benchmark_table, results_table
    from dpcn.eval.results import make_result, run_command, versions, write_csv, write_json
    from dpcn.eval.runner import run_setting
    from dpcn.eval.suites import (
        Suite,
        files_settings,
        get_suite,
        parse_agents,
        parse_settings,
        select_settings,
    )

    # Logs and pipes get the terminal's layout too (80 columns unless $COLUMNS says).
    console = Console()
    args.policy, args.winner = default_planner(args.policy, args.winner)
    locks = contextlib.ExitStack()
    try:
        if args.map or args.scen or args.agents:
            if not (args.map and args.scen and args.agents):
                raise EvalError("--map, --scen and --agents go together")
            custom = files_settings(args.map, args.scen, parse_agents(args.agents), args.max_steps)
            args.suite = "files"
        if args.suite == "files":
            suite = Suite("files", f"{args.map} with {args.scen}", tuple(custom))
        else:
            suite = get_suite(args.suite)
        opt = RunOptions(
            suite=args.suite,
            seed=args.seed,
            mode=args.mode,
            threads=args.threads,
            envs=args.envs,
            lifelong=suite.lifelong,
            maps=args.maps,
            **planner_options(args),
        )
        check_options(opt)
        used = engine_used(opt)
        settings = select_settings(
            suite, parse_settings(args.settings), args.instances, args.max_steps
        )
        order = {s.name: k for k, s in enumerate(settings)}
        if args.resume and not args.json:
            raise EvalError("--resume needs --json FILE: the partial result to continue")
        if args.toolbox_json and not any(s.kind.startswith("pogema") for s in settings):
            raise EvalError(
                f"--toolbox-json writes POGEMA instances; suite {suite.name!r} has none "
                "(--suite pogema-...)"
            )
        config: dict[str, Any] = {
            "suite": suite.name,
            **{k: v for k, v in opt.config().items() if k != "suite"},
            "planner": opt.planner(),
            "engine_used": used["engine_used"],
            "guidance": run_guidance(opt),
            "weights": used["weights"],
            "lacam": LACAM,
            "threads_used": None,
            "instances": args.instances,
            "settings": parse_settings(args.settings),
            "map": args.map,
            "scen": args.scen,
            "command": run_command(),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "versions": versions(),
        }
        outputs = [p for p in (args.json, args.csv, args.toolbox_json) if p]
        for path in outputs:
            check_writable(path)
            # One run per result file: a second one would overwrite this one's settings.
            locks.enter_context(file_lock(path))
        records, wall_before = [], 0.0
        if args.resume:
            records, wall_before = resume_records(args.json, config, settings)
        done = {r["setting"] for r in records}
        todo = [s for s in settings if s.name not in done]
        if args.resume:
            console.print(
                f"resuming {args.json}: {len(done)} settings done, {len(todo)} to run",
                highlight=False,
                markup=False,
                soft_wrap=True,
            )

        def save(complete: bool) -> dict[str, Any]:
            config["total_wall_s"] = wall_before + time.perf_counter() - t0
            result = make_result(config, records, complete=complete)
            if args.json:
                write_json(args.json, result)
            if args.csv:
                write_csv(args.csv, result)
            if args.toolbox_json and records:
                toolbox_json.write(args.toolbox_json, result)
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
                '("complete": false); rerun with --resume to finish',
                markup=False,
                soft_wrap=True,
            )
        else:
            console.print("interrupted")
        return 130
    finally:
        locks.close()
    console.print(results_table(result, wide=args.wide))
    from dpcn.eval.published import lifelong_table, pogema_table

    for pt in (pogema_table(result), lifelong_table(result)):
        if pt is not None:
            console.print(pt)
    bt = benchmark_table(result)
    if bt is not None:
        console.print(bt)
    collisions = sum(r["collisions"] for r in records)
    if collisions:
        console.print(f"[red]executed collisions: {collisions} (must be 0)[/red]")
    console.print(
        f"total {config['total_wall_s']:.1f} s for {len(records)} settings", soft_wrap=True
    )
    for path in (args.json, args.csv, args.toolbox_json):
        if path:
            console.print(f"wrote {path}", markup=False, soft_wrap=True)
    return 1 if collisions else 0


#: Config keys that must match for --resume to continue a partial result: everything
#: that changes a setting's numbers (threads do not: results are thread-independent;
#: the engine does not: native and torch give the same results).
RESUME_KEYS = ("suite", "seed", "mode", "envs", "fov") + tuple(
    k for k in PLANNER_FIELDS if k != "engine" and not k.startswith("lacam_")
)
#: What a result written before a key existed was made with: the core's defaults, and
#: for `lacam` the LaCAM before the scatter.
RESUME_DEFAULTS = {**PLANNER_DEFAULTS, "lacam": "swap, one PIBT run, a budget per search"}
#: The core's LaCAM as `--policy lacam` and `--shield lacam` run it (`lacam::Options`
#: and the budget's scope): a result made with another LaCAM is another result.
LACAM = "swap, scatter, 3 PIBT runs, one budget per instance, refined to fit the step limit"
#: Keys that change the numbers only where LaCAM runs (--policy lacam, --shield lacam):
#: elsewhere a partial result made with another value is the same result.
LACAM_RESUME_KEYS = tuple(k for k in PLANNER_FIELDS if k.startswith("lacam_")) + ("lacam",)


def resume_records(path, config: dict[str, Any], settings) -> tuple[list[dict[str, Any]], float]:
    """The finished setting records of the partial result at `path` and its wall time,
    after checking it was made with the same options."""
    from pathlib import Path

    from dpcn.eval.results import load_json

    if not Path(path).is_file():
        raise EvalError(f"--resume: {path} does not exist (run once without --resume)")
    try:
        old = load_json(path)
    except (ValueError, EvalError) as e:  # EvalError names the file and the problem
        raise EvalError(f"--resume: {e}") from e
    uses_lacam = config.get("policy") == "lacam" or config.get("shield") == "lacam"
    for key in RESUME_KEYS + (LACAM_RESUME_KEYS if uses_lacam else ()):
        was = old["config"].get(key, RESUME_DEFAULTS.get(key))
        if was != config.get(key):
            raise EvalError(
                f"--resume: {path} was made with {key}={was!r}, "
                f"this run has {key}={config.get(key)!r}; use the same options"
            )
    old_weights, weights = old["config"].get("weights"), config.get("weights")
    if old_weights is None and weights is not None:
        # A run of networks records their hashes: without them nothing says which
        # networks made the finished settings.
        raise EvalError(
            f"--resume: {path}: config.weights is "
            f"{'null' if 'weights' in old['config'] else 'missing'}, but this run uses "
            f"networks ({_hashes(weights)}); a partial file of such a run names its weights "
            "(was it edited?)"
        )
    if old_weights is not None and _sha256s(old_weights) != _sha256s(weights):
        raise EvalError(
            f"--resume: {path} was made with other network weights ({_hashes(old_weights)}), "
            f"this run has {_hashes(weights)}; use the same checkpoints"
        )
    names = {s.name: (s.instances, s.max_steps) for s in settings}
    kept, seen = [], set()
    for rec in old["settings"]:
        if rec["setting"] in seen:
            raise EvalError(
                f"--resume: {path} holds setting {rec['setting']!r} twice; a partial file "
                "holds each finished setting once (was it edited?)"
            )
        seen.add(rec["setting"])
        rows = len(rec.get("per_instance", []))
        if rows != rec.get("instances"):
            raise EvalError(
                f"--resume: {path}: setting {rec['setting']!r} has {rows} per_instance "
                f"records but says instances={rec.get('instances')}"
            )
        check_summary(path, rec)
        n = names.get(rec["setting"])
        if n is None or (rec.get("instances"), rec.get("max_steps")) != n:
            raise EvalError(
                f"--resume: {path} holds setting {rec['setting']!r} with "
                f"{rec.get('instances')} instances and T={rec.get('max_steps')}, which this "
                "run does not have"
            )
        kept.append(rec)
    return kept, float(old["config"].get("total_wall_s") or 0.0)


def check_summary(path, rec: dict[str, Any]) -> None:
    """Refuse a setting record of a partial file whose summary is not the one its
    per-instance rows give (`summarize`: solved, sr, el, ...; an edited or corrupted file)
    or whose rows repeat an instance index: the final file would keep a wrong number."""
    import math

    from dpcn.eval.metrics import summarize

    name, rows = rec["setting"], rec.get("per_instance", [])
    seen: set[int] = set()
    for r in rows:
        if r["index"] in seen:
            raise EvalError(
                f"--resume: {path}: setting {name!r} holds instance index {r['index']} twice "
                "(was it edited?)"
            )
        seen.add(r["index"])
    for key, want in summarize(rows).items():
        if key not in rec:
            continue  # a key written after this file was (metrics.LATER_KEYS)
        got = rec[key]
        same = (
            got is None and want is None
            if got is None or want is None
            else math.isclose(float(got), float(want), rel_tol=1e-9, abs_tol=1e-12)
        )
        if not same:
            raise EvalError(
                f"--resume: {path}: setting {name!r} says {key}={got!r}, but its "
                f"per_instance rows give {key}={want!r} (was it edited?)"
            )


def _sha256s(weights: Any) -> Any:
    """The weights' identity, by role: their SHA-256 (the file names may differ between
    checkouts and installs of the same networks)."""
    if not isinstance(weights, dict):
        return weights
    return {r: w.get("sha256") if isinstance(w, dict) else w for r, w in weights.items()}


def _hashes(weights: Any) -> str:
    if not isinstance(weights, dict):
        return "no networks"
    return ", ".join(
        f"{role} sha256 {str(w.get('sha256'))[:12]}..." if isinstance(w, dict) else role
        for role, w in weights.items()
    )


def progress_line(k: int, n: int, rec: dict[str, Any]) -> str:
    """`[k/n] setting: SR .. EL .. (wall s)` for logs."""

    def f(key: str, fmt: str) -> str:
        v = rec.get(key)
        return "-" if v is None else format(v, fmt)

    return (
        f"[{k}/{n}] {rec['setting']}: SR {f('sr', '.3f')}  EL {f('el', '.1f')}  "
        f"TM {f('tm', '.1f')}  ({f('wall_s', '.1f')} s)"
    )
