"""``dpcn rollout``: the headless benchmark of ``dpcn-rollout``, driven from Python.

Same flags and, for the same flags, the same metrics as the Rust binary, through
:class:`dpcn.DPCNEnv`. By default the core plays ``--steps-per-call`` whole timesteps per
call (``DPCNEnv.step_builtin``: each env goes on by itself, so neither the pool dispatch
nor Python is paid per timestep). ``--rounds`` (and any ``--shield``, which orders the
policy's p_i from Python) goes through Python every timestep instead: greedy
probabilities from the core, the negotiation in one core call (``DPCNEnv.negotiate``),
step with autoreset.

Timing: ``reset()`` is timed apart; ``step_seconds`` is the step loop's wall time less
the time the core spent in the autoresets inside ``step`` (as the Rust binary times its
steps apart from its resets). The core reports reset time summed over envs; with several
threads it is divided by the thread count before it is subtracted, so the Python figure
is, if anything, understated. ``reset_ms_mean`` is the wall time of the initial
``reset()`` per env it started.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from typing import Any

from dpcn import argtypes
from dpcn._core import (
    FIXED_WINNER_RULES,
    SHIELDS,
    SUMMARY_FIELDS,
    WINNER_HELP,
)
from dpcn.commands.flags import (
    DefaultsFormatter,
    add_lacam_arguments,
    add_mode_argument,
    add_threads_argument,
)
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.eval.metrics import summarize


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "rollout",
        help="run the engine with the greedy policy and a fixed winner rule",
        description="Run E envs with the built-in greedy policy and a fixed winner rule "
        "through the Python env API; print a table of metrics (and --json one JSON line "
        "with the keys of the Rust binary dpcn-rollout). Example: "
        "dpcn rollout --map random:40x40:0.3 --agents 32 --envs 16 --episodes 64",
        formatter_class=DefaultsFormatter,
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
    p.add_argument("--agents", type=argtypes.positive, default=8, help="agents per env")
    p.add_argument("--envs", type=argtypes.positive, default=16, help="envs in the batch")
    p.add_argument(
        "--episodes",
        type=argtypes.int_in(1, argtypes.SEED_MAX),
        default=None,
        help="episodes over all envs [default: 2 x envs]",
    )
    p.add_argument(
        "--max-steps",
        type=argtypes.positive,
        default=None,
        help="step limit [default: 256, 512 from 100x100, 1024 above 150 cells a side]",
    )
    p.add_argument(
        "--fov", type=argtypes.int_in(1, argtypes.SEED_MAX), default=3, help="field of view, odd"
    )
    add_threads_argument(p)
    p.add_argument(
        "--policy",
        default="greedy",
        choices=["greedy", "lacam"],
        help="intention policy: greedy, or lacam (the core's complete planner as teacher)",
    )
    p.add_argument(
        "--shield",
        default="none",
        choices=SHIELDS,
        help="none: the policy's p_i go to the negotiation; pibt / pibt-sample: PIBT whose "
        "candidate moves are ordered by those p_i, sorted or sampled (collision-free); lacam "
        "needs the intention network: `dpcn eval`/`dpcn solve --shield lacam`",
    )
    add_lacam_arguments(p)
    p.add_argument(
        "--eps",
        type=argtypes.finite_float(0.0),
        default=0.05,
        help="greedy's share of random actions",
    )
    p.add_argument(
        "--winner",
        default="max-id",
        choices=FIXED_WINNER_RULES,
        help="winner rule: " + "; ".join(f"{k}: {WINNER_HELP[k]}" for k in FIXED_WINNER_RULES),
    )
    add_mode_argument(p)
    p.add_argument(
        "--max-rounds",
        type=argtypes.positive,
        default=16,
        help="negotiation rounds per timestep before fallback",
    )
    p.add_argument("--seed", type=argtypes.seed, default=0, help="seed")
    p.add_argument("--no-observe", action="store_true", help="skip building observations")
    p.add_argument(
        "--lifelong",
        action="store_true",
        help="lifelong MAPF: an agent on its goal takes a new one (drawn from the seed), every "
        "episode runs --max-steps timesteps, and the throughput (goals per timestep) is "
        "reported; not with LaCAM (it plans one-shot)",
    )
    p.add_argument(
        "--argmax", action="store_true", help="take argmax intentions instead of sampling"
    )
    p.add_argument(
        "--rounds",
        action="store_true",
        help="one Python call per stage and timestep (policy, negotiation, step) instead of "
        "the core playing --steps-per-call timesteps per call (DPCNEnv.step_builtin, the "
        "default and the engine's speed); a --shield always runs this way",
    )
    # The fast path used to be opt-in; the flag stays accepted.
    p.add_argument("--fused", action="store_true", help=argparse.SUPPRESS)
    p.add_argument(
        "--steps-per-call",
        type=argtypes.positive,
        default=1024,
        metavar="K",
        help="timesteps per env per core call (not with --rounds) (each call ends when every env "
        "has played them, so fewer calls leave the threads fewer waits) [default: 1024]",
    )
    p.add_argument("--json", action="store_true", help="print one final line of JSON")
    p.set_defaults(func=run)


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from dpcn import _core

    try:
        spec = _core.PlannerSpec(
            policy=args.policy,
            winner=args.winner,
            shield=args.shield,
            lacam_seconds=args.lacam_seconds,
            lacam_nodes=args.lacam_nodes,
            lacam_refine=args.lacam_refine,
            lacam_scatter=args.lacam_scatter,
            lacam_pibt_runs=args.lacam_pibt_runs,
            sample=not args.argmax,
        )
    except _core.DpcnError as e:
        print(f"dpcn rollout: error: {e}", file=sys.stderr)
        return 2
    if args.shield != "none" and args.fused:
        print(
            "dpcn rollout: error: --fused runs the core's built-in policies without a "
            "shield; drop --fused to put the PIBT shield between the policy and the "
            "negotiation",
            file=sys.stderr,
        )
        return 2
    # The core's own loop has no shield: a shield orders p_i from Python every timestep.
    args.fused = not args.rounds and args.shield == "none"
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
        lifelong=args.lifelong,
    )
    env = DPCNEnv(cfg)
    env.set_lacam(spec)
    sample, observe = not args.argmax, not args.no_observe

    t0 = time.perf_counter()
    env.reset()
    reset_seconds = time.perf_counter() - t0
    started = int(env.active.sum())
    loads_before = env.reset_seconds()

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
            if args.fused:
                _, _, _, info = env.step_builtin(
                    args.policy, args.winner, sample, args.steps_per_call, observe
                )
            else:
                probs = env.lacam_probs() if args.policy == "lacam" else env.greedy_probs()
                if args.shield != "none":
                    env.shield_probs(args.shield, probs)
                env.intend(sample=sample)
                env.negotiate(args.winner)
                _, _, _, _, info = env.step(observe=observe)
            step_seconds += time.perf_counter() - t1
            if info["episodes"]:
                records.extend(info["episodes"])
                progress.update(task, completed=len(records))

    autoreset = (env.reset_seconds() - loads_before) / max(env.threads, 1)
    step_seconds = max(step_seconds - autoreset, 0.0)
    records.sort(key=lambda r: r["episode"])
    s = summarize(records)
    secs = max(step_seconds, 1e-12)
    # The summary under the core's keys (the eval names; `et` is dpcn eval's alone), in
    # the order of dpcn-rollout --json.
    out: dict[str, Any] = {
        "agent_steps_per_s": s["agent_steps"] / secs,
        "env_steps_per_s": s["steps"] / secs,
        **{k: s[k] for k in SUMMARY_FIELDS},
        "threads": env.threads,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "reset_ms_mean": reset_seconds / max(started, 1) * 1e3,
        "step_seconds": step_seconds,
        "agents": args.agents,
        "envs": args.envs,
        "map": args.map,
        "mode": args.mode,
        "winner": args.winner,
        "policy": args.policy,
        "shield": args.shield,
        # dpcn-rollout's key; built-in policies have no hidden states for PNSE ties
        "shield_ties": "distance",
        "max_steps": env.max_steps,
        "fov": args.fov,
        "seed": args.seed,
        "observe": observe,
        "lifelong": args.lifelong,
        "planner": {**spec.to_dict(), "name": spec.name},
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
        "sr": "{:.3f}",
        "el": "{:.2f}",
        "el_std": "{:.2f}",
        "tm": "{:.1f}",
        "tm_std": "{:.1f}",
        "rounds_per_step": "{:.4f}",
        "decisions_per_step": "{:.4f}",
        "resamples_per_step": "{:.4f}",
        "conflict_sets_per_step": "{:.4f}",
        "fallbacks_per_step": "{:.5f}",
        "peak_rss_mb": "{:.1f}",
        "reset_ms_mean": "{:.3f}",
        "step_seconds": "{:.3f}",
    }
    for key in [k for k in out if k not in ("map", "agents", "envs")]:
        v = out[key]
        table.add_row(key, fmt.get(key, "{}").format(v) if v is not None else "-")
    Console().print(table)
    if args.json:
        clean = {k: _num(v) if isinstance(v, float) else v for k, v in out.items()}
        sys.stdout.write(json.dumps(clean) + "\n")
    return 0
