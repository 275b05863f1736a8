"""``dpcn rollout``: the headless benchmark of ``dpcn-rollout``, driven from Python.

Same flags and, for the same flags, the same metrics as the Rust binary, but every
timestep goes through :class:`dpcn.DPCNEnv`: observations into the NumPy buffers, greedy
probabilities from the core, negotiation round by round from Python (conflict_sets ->
built-in winners -> resolve), step with autoreset. ``--fused`` does a timestep in one
core call instead (``step_fused``).

Timing: ``reset()`` is timed apart; ``step_seconds`` covers everything else, including
the autoresets that happen inside ``step`` (the Rust binary resets between waves, outside
its step time, so its agent_steps_per_s excludes them; resets are a small share).
``reset_ms_mean`` is the wall time of the initial ``reset()`` per env it started.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from typing import Any

from dpcn.env import DPCNEnv, EnvConfig
from dpcn.metrics import summarize

WINNERS = ["max-id", "hr", "random"]


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "rollout",
        help="run the engine with the greedy policy and a fixed winner rule",
        description="Run E envs with the built-in greedy policy and a fixed winner rule "
        "through the Python env API; print a table of metrics (and --json one JSON line "
        "with the keys of the Rust binary dpcn-rollout). Example: "
        "dpcn rollout --map random:40x40:0.3 --agents 32 --envs 16 --episodes 64",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--map",
        default="random:40x40:0.3",
        help="random:HxW:DENSITY (exact obstacle count, then connected), "
        "random-independent:HxW:DENSITY, training, or FILE.map",
    )
    p.add_argument(
        "--scen", default=None, help="FILE.scen with starts and goals (needs --map FILE.map)"
    )
    p.add_argument("--agents", type=int, default=8, help="agents per env")
    p.add_argument("--envs", type=int, default=16, help="envs in the batch")
    p.add_argument(
        "--episodes", type=int, default=None, help="episodes over all envs [default: 2 x envs]"
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="step limit [default: 256, 512 from 100x100, 1024 above 150 cells a side]",
    )
    p.add_argument("--fov", type=int, default=3, help="field of view, odd")
    p.add_argument("--threads", type=int, default=0, help="worker threads, 0 = one per core")
    p.add_argument(
        "--policy",
        default="greedy",
        choices=["greedy", "lacam"],
        help="intention policy: greedy, or lacam (the core's complete planner as teacher)",
    )
    p.add_argument("--eps", type=float, default=0.05, help="greedy's share of random actions")
    p.add_argument("--winner", default="max-id", choices=WINNERS, help="winner rule")
    p.add_argument(
        "--mode",
        default="test",
        choices=["train", "test"],
        help="train: losers stay; test: losers re-sample",
    )
    p.add_argument(
        "--max-rounds", type=int, default=16, help="negotiation rounds per timestep before fallback"
    )
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--no-observe", action="store_true", help="skip building observations")
    p.add_argument(
        "--argmax", action="store_true", help="take argmax intentions instead of sampling"
    )
    p.add_argument(
        "--fused",
        action="store_true",
        help="one core call per timestep (step_fused) instead of round-by-round negotiation "
        "from Python; always observes",
    )
    p.add_argument("--json", action="store_true", help="print one final line of JSON")
    p.set_defaults(func=run)


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    episodes = args.episodes if args.episodes is not None else 2 * args.envs
    cfg = EnvConfig(
        map=args.map,
        scen=args.scen,
        agents=args.agents,
        envs=args.envs,
        max_steps=args.max_steps,
        fov=args.fov,
        mode=args.mode,
        max_rounds=args.max_rounds,
        greedy_eps=args.eps,
        threads=args.threads,
        seed=args.seed,
        episodes=episodes,
    )
    env = DPCNEnv(cfg)
    sample, observe = not args.argmax, not args.no_observe

    t0 = time.perf_counter()
    env.reset()
    reset_seconds = time.perf_counter() - t0
    started = int(env.active.sum())

    records: list[dict[str, Any]] = []
    step_seconds = 0.0
    progress = Progress(
        TextColumn("rollout"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("episodes"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    with progress:
        task = progress.add_task("episodes", total=episodes)
        while env.active.any():
            t1 = time.perf_counter()
            if args.policy == "lacam":
                env.teacher_probs("lacam")
            else:
                env.greedy_probs()
            if args.fused:
                _, _, _, _, info = env.step_fused(rule=args.winner, sample=sample)
            else:
                env.intend(sample=sample)
                env.negotiate(args.winner)
                _, _, _, _, info = env.step(observe=observe)
            step_seconds += time.perf_counter() - t1
            if info["episodes"]:
                records.extend(info["episodes"])
                progress.update(task, completed=len(records))

    records.sort(key=lambda r: r["episode"])
    s = summarize(records)
    secs = max(step_seconds, 1e-12)
    out = {
        "agent_steps_per_s": s["agent_steps"] / secs,
        "env_steps_per_s": s["env_steps"] / secs,
        "success_rate": s["success_rate"],
        "mean_el": s["mean_el"],
        "mean_tm": s["mean_tm"],
        "collisions": s["collisions"],
        "mean_rounds": s["mean_rounds"],
        "conflict_sets_per_step": s["conflict_sets_per_step"],
        "fallbacks_per_step": s["fallbacks_per_step"],
        "threads": env.threads,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "reset_ms_mean": reset_seconds / max(started, 1) * 1e3,
        "step_seconds": step_seconds,
        "episodes": s["episodes"],
        "agent_steps": s["agent_steps"],
        "env_steps": s["env_steps"],
        "agents": args.agents,
        "envs": args.envs,
        "map": args.map,
        "mode": args.mode,
        "winner": args.winner,
        "policy": args.policy,
        "max_steps": env.max_steps,
        "fov": args.fov,
        "seed": args.seed,
        "observe": observe or args.fused,
    }

    table = Table(
        title=f"dpcn rollout  {args.map}  {args.agents} agents x {args.envs} envs  "
        f"{'fused' if args.fused else 'round-by-round'}"
    )
    table.add_column("metric")
    table.add_column("value", justify="right")
    fmt = {
        "agent_steps_per_s": "{:,.0f}",
        "env_steps_per_s": "{:,.0f}",
        "success_rate": "{:.3f}",
        "mean_el": "{:.2f}",
        "mean_tm": "{:.1f}",
        "mean_rounds": "{:.4f}",
        "conflict_sets_per_step": "{:.4f}",
        "fallbacks_per_step": "{:.5f}",
        "peak_rss_mb": "{:.1f}",
        "reset_ms_mean": "{:.3f}",
        "step_seconds": "{:.3f}",
    }
    for key in list(out)[:16] + ["mode", "winner", "max_steps", "fov", "seed"]:
        v = out[key]
        table.add_row(key, fmt.get(key, "{}").format(v) if v is not None else "-")
    Console().print(table)
    if args.json:
        clean = {k: _num(v) if isinstance(v, float) else v for k, v in out.items()}
        sys.stdout.write(json.dumps(clean) + "\n")
    return 0
