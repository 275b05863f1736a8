"""The Python step loop against the Rust-only `dpcn-rollout` on the same configs, in one run.

Python path (what a trainer or `dpcn eval` does each timestep, no Python loop over agents):
  greedy  `env.greedy_probs()` then `env.step_fused(probs, "max-id")` (intentions sampled from
          the probability array, test-mode negotiation with max-id, execution, auto-reset,
          next observations into the NumPy buffers, `info` with the finished episodes);
  random  a fixed uniform probability array handed to `env.step_fused` the same way;
  rounds  (information) `greedy_probs`, `intend`, `negotiate("max-id")` round by round from
          Python (conflict_sets / builtin_winners / resolve), `step`, `observe`;
  cli     `dpcn rollout` (its default, fused path) as a subprocess on the greedy run's
          `dpcn-rollout` flags (1024 timesteps per core call through
          `DPCNEnv.step_builtin`), against that run.
Rust path: `dpcn-rollout --json` as a subprocess, greedy policy (`--eps 1` for random:
uniform p_i), test mode, max-id, observations built, same map, agents, envs, threads.

Both sides count agent-steps over step time only: `dpcn-rollout` times resets apart, and
the Python path leaves out the timesteps in which an env finished (and so reset inside
`step_fused`); `--with-resets` reports the Python numbers over every timestep as well.
Repeats alternate Rust and Python and the medians are reported; `--json` prints one object.

    python bench/python_vs_rust.py                  # both configs, threads 2 and 1
    python bench/python_vs_rust.py --threads 2 --repeats 7 --json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ROLLOUT = REPO / "target" / "release" / "dpcn-rollout"
# Target: the Python path keeps at least this share of the Rust-only agent-steps/s.
# Target: `dpcn rollout` with default flags (the CLI) keeps at least half of `dpcn-rollout`'s on the
# 16x8 flags.
TARGETS = {"16x8": 0.5, "2x256": 0.8, "cli": 0.5}


@dataclass(frozen=True)
class Config:
    name: str
    envs: int
    agents: int
    map: str
    # agent-steps per repeat per side (about 0.3-1 s of stepping at 1e7 agent-steps/s)
    agent_steps: int


CONFIGS = (
    Config("16x8", 16, 8, "random:40x40:0.3", 4_000_000),
    Config("2x256", 2, 256, "random:100x100:0.15", 4_000_000),
)


def rust_run(
    cfg: Config, threads: int, policy: str, seed: int, rollout: Path, agent_steps: int
) -> dict[str, Any]:
    """One `dpcn-rollout` run of about `agent_steps` agent-steps."""
    # episode length: ~64 steps for greedy on 40x40 (most solve), the limit otherwise
    ep_len = 64 if (cfg.name == "16x8" and policy == "greedy") else 256 if cfg.agents < 100 else 512
    episodes = max(cfg.envs, round(agent_steps / (cfg.agents * ep_len) / cfg.envs) * cfg.envs)
    cmd = [
        str(rollout),
        "--envs", str(cfg.envs),
        "--agents", str(cfg.agents),
        "--map", cfg.map,
        "--threads", str(threads),
        "--episodes", str(episodes),
        "--winner", "max-id",
        "--mode", "test",
        "--seed", str(seed),
        "--json",
    ]  # fmt: skip
    if policy == "random":
        cmd += ["--eps", "1"]
    return run_json(cmd)


def run_json(cmd: list[str]) -> dict[str, Any]:
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    res = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
    res["cmd"] = " ".join(cmd[1:])
    return res


def cli_run(rust_cmd: str) -> dict[str, Any]:
    """`dpcn rollout` with default flags (the CLI, `DPCNEnv.step_builtin` underneath) on the flags
    of a `dpcn-rollout` run."""
    return run_json([sys.executable, "-m", "dpcn.cli", "rollout", *rust_cmd.split()])


def make_env(cfg: Config, threads: int, seed: int) -> Any:
    from dpcn.env import DPCNEnv, EnvConfig

    env = DPCNEnv(
        EnvConfig(
            map=cfg.map, agents=cfg.agents, envs=cfg.envs, mode="test", threads=threads, seed=seed
        )
    )
    env.reset()
    return env


def python_run(env: Any, policy: str, agent_steps: int) -> dict[str, float]:
    """About `agent_steps` agent-steps of the Python loop; returns agent-steps/s over the
    timesteps without a reset (as `dpcn-rollout` counts) and over all of them."""
    a = env.num_agents
    steps = max(64, agent_steps // a)
    uniform = np.full((a, 5), 0.2, np.float32)
    dones = env.dones
    clock = time.perf_counter
    times = np.empty(steps)
    reset = np.zeros(steps, bool)
    if policy == "rounds":
        for k in range(steps):
            t0 = clock()
            env.greedy_probs()
            env.intend()
            env.negotiate("max-id")
            env.step()
            times[k] = clock() - t0
            reset[k] = dones.any()
    elif policy == "greedy":
        for k in range(steps):
            t0 = clock()
            env.step_fused(env.greedy_probs(), "max-id")
            times[k] = clock() - t0
            reset[k] = dones.any()
    else:
        for k in range(steps):
            t0 = clock()
            env.step_fused(uniform, "max-id")
            times[k] = clock() - t0
            reset[k] = dones.any()
    clean = times[~reset]
    return {
        "agent_steps_per_s": a * len(clean) / clean.sum(),
        "agent_steps_per_s_with_resets": a * steps / times.sum(),
        "us_per_step": float(np.median(clean)) * 1e6,
        "reset_share": float(reset.mean()),
    }


def bench(
    configs: tuple[Config, ...],
    threads_list: list[int],
    repeats: int,
    seed: int,
    rollout: Path,
    scale: float,
    rounds: bool,
    log: Any,
) -> dict[str, Any]:
    results = []
    for cfg in configs:
        n = int(cfg.agent_steps * scale)
        for threads in threads_list:
            env = make_env(cfg, threads, seed)
            python_run(env, "greedy", n // 8)  # warm-up
            policies = ["greedy", "random"] + (["rounds"] if rounds else [])
            reps: dict[str, list[Any]] = {f"rust_{p}": [] for p in ("greedy", "random")}
            reps.update({f"py_{p}": [] for p in policies})
            cmds = {}
            for r in range(repeats):
                for p in ("greedy", "random"):
                    res = rust_run(cfg, threads, p, seed + r, rollout, n)
                    reps[f"rust_{p}"].append(res["agent_steps_per_s"])
                    cmds[p] = res["cmd"]
                for p in policies:
                    reps[f"py_{p}"].append(python_run(env, p, n if p != "rounds" else n // 4))
                reps.setdefault("cli", []).append(cli_run(cmds["greedy"])["agent_steps_per_s"])
                log(
                    f"  {cfg.name} threads {threads} repeat {r + 1}/{repeats}: rust greedy "
                    f"{reps['rust_greedy'][-1]:.3g}, python greedy "
                    f"{reps['py_greedy'][-1]['agent_steps_per_s']:.3g}"
                )

            def med(key: str, field: str = "agent_steps_per_s", reps: dict = reps) -> float:
                vals = reps[key]
                return statistics.median(v if isinstance(v, float) else v[field] for v in vals)

            row: dict[str, Any] = {
                "config": cfg.name,
                "envs": cfg.envs,
                "agents": cfg.agents,
                "map": cfg.map,
                "threads": threads,
                "repeats": repeats,
                "rust_cmd": cmds,
                "target_ratio": TARGETS.get(cfg.name),
            }
            for p in ("greedy", "random"):
                rust = med(f"rust_{p}")
                py = med(f"py_{p}")
                row[p] = {
                    "rust_agent_steps_per_s": rust,
                    "python_agent_steps_per_s": py,
                    "ratio": py / rust,
                    "python_with_resets": med(f"py_{p}", "agent_steps_per_s_with_resets"),
                    "python_us_per_step": med(f"py_{p}", "us_per_step"),
                    "rust_repeats": reps[f"rust_{p}"],
                    "python_repeats": [v["agent_steps_per_s"] for v in reps[f"py_{p}"]],
                }
            rust = row["greedy"]["rust_agent_steps_per_s"]
            row["cli"] = {
                "python_agent_steps_per_s": med("cli"),
                "ratio_to_rust_greedy": med("cli") / rust,
                "repeats": reps["cli"],
            }
            if rounds:
                py = med("py_rounds")
                row["rounds"] = {
                    "python_agent_steps_per_s": py,
                    "ratio_to_rust_greedy": py / row["greedy"]["rust_agent_steps_per_s"],
                    "python_us_per_step": med("py_rounds", "us_per_step"),
                }
            results.append(row)
    return {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "loadavg_at_end": os.getloadavg(),
        },
        "results": results,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", nargs="+", choices=[c.name for c in CONFIGS], default=None)
    ap.add_argument("--threads", type=int, nargs="+", default=[2, 1])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the agent-step budgets")
    ap.add_argument("--no-rounds", action="store_true", help="skip the round-by-round path")
    ap.add_argument("--rollout", type=Path, default=ROLLOUT, help="the dpcn-rollout binary")
    ap.add_argument("--json", action="store_true", help="print one JSON object at the end")
    args = ap.parse_args(argv)
    if not args.rollout.is_file():
        print(
            f"{args.rollout} not found: build it with `cargo build --release -p dpcn-core`",
            file=sys.stderr,
        )
        return 2
    configs = tuple(c for c in CONFIGS if args.configs is None or c.name in args.configs)
    log = (lambda m: print(m, file=sys.stderr)) if args.json else print
    res = bench(
        configs,
        args.threads,
        args.repeats,
        args.seed,
        args.rollout,
        args.scale,
        not args.no_rounds,
        log,
    )
    if args.json:
        print(json.dumps(res))
        return 0
    print()
    hdr = f"{'config':8} {'thr':>3} {'policy':7} {'rust':>10} {'python':>10} {'ratio':>6}"
    print(hdr + f" {'target':>6}   (agent-steps/s, medians)")
    for row in res["results"]:
        for p in ("greedy", "random", "cli", "rounds"):
            if p not in row:
                continue
            d = row[p]
            rust = d.get("rust_agent_steps_per_s", row["greedy"]["rust_agent_steps_per_s"])
            ratio = d.get("ratio", d.get("ratio_to_rust_greedy"))
            tgt = row["target_ratio"] if p in ("greedy", "random") else None
            tgt = TARGETS["cli"] if p == "cli" and row["config"] == "16x8" else tgt
            ok = "" if tgt is None else (" ok" if ratio >= tgt else " MISS")
            tgt_s = "-" if tgt is None else f"{tgt:.0%}"
            print(
                f"{row['config']:8} {row['threads']:>3} {p:7} {rust:>10.3g} "
                f"{d['python_agent_steps_per_s']:>10.3g} {ratio:>6.0%} {tgt_s:>6}{ok}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
