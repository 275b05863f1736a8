"""`dpcn bench env`: dpcn env throughput beside POGEMA's on the same configs, in one run.

Both sides run uniformly random actions on the same map configuration with a 3x3 view.
dpcn: uniform probabilities handed to `DPCNEnv.step_fused` (intentions sampled from
them, test-mode negotiation with max-id, execution, auto-reset, next observation), timed
per step; like POGEMA's, the number leaves resets out (the timesteps in which an env
finished and auto-reset are dropped; `dpcn_with_resets_agent_steps_per_s` keeps them).
It is measured twice: one env (the same single
instance per process as POGEMA) and E envs in one batched world (`--envs`, how dpcn is
meant to be driven). POGEMA: `bench/pogema/pogema_bench.py` in its own virtualenv
(`bench/pogema/setup.sh` makes `.venv-pogema`), env.step time only (resets excluded),
run as a subprocess. `ratio` is batched dpcn / POGEMA; `ratio_1env` single env / POGEMA.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[3]
POGEMA_PYTHON = REPO / ".venv-pogema" / "bin" / "python"
POGEMA_SCRIPT = REPO / "bench" / "pogema" / "pogema_bench.py"
POGEMA_SETUP = "bash bench/pogema/setup.sh"


@dataclass(frozen=True)
class BenchConfig:
    name: str
    agents: int
    height: int
    width: int
    density: float

    @property
    def max_steps(self) -> int:
        return 512 if max(self.height, self.width) >= 100 else 256

    def pogema_spec(self) -> str:
        return f"{self.name}:{self.agents}:{self.height}x{self.width}:{self.density}"


CONFIGS = (
    BenchConfig("8a_40x40_d30", 8, 40, 40, 0.30),
    BenchConfig("256a_100x100_d15", 256, 100, 100, 0.15),
)


def dpcn_throughput(
    cfg: BenchConfig, envs: int, threads: int, seed: int, agent_steps: int, repeats: int
) -> dict[str, Any]:
    """Median agent-steps/s of `repeats` runs of about `agent_steps` agent-steps each."""
    from dpcn import _core
    from dpcn.env import DPCNEnv, EnvConfig

    ec = EnvConfig(
        agents=cfg.agents, envs=envs, max_steps=cfg.max_steps, fov=3, mode="test", threads=threads
    )
    source = _core.Source.random(cfg.height, cfg.width, cfg.density, cfg.agents)
    env = DPCNEnv(ec, sources=[source] * envs)
    env.reset(seed)
    probs = np.full((envs * cfg.agents, 5), 0.2, dtype=np.float32)
    steps = max(50, agent_steps // (envs * cfg.agents))
    for _ in range(min(steps, 20)):  # warm-up
        env.step_fused(probs, "max-id", True)
    reps, reps_all = [], []
    a = envs * cfg.agents
    clock, dones = time.perf_counter, env.dones
    times = np.empty(steps)
    reset = np.zeros(steps, bool)
    for _ in range(repeats):
        for k in range(steps):
            t0 = clock()
            env.step_fused(probs, "max-id", True)
            times[k] = clock() - t0
            reset[k] = dones.any()
        # As POGEMA's number: step time only; a timestep in which an env finished also
        # ran that env's reset (auto-reset inside step_fused), so it is left out here
        # and counted in `agent_steps_per_s_with_resets`.
        clean = times[~reset]
        reps.append(a * len(clean) / clean.sum())
        reps_all.append(a * steps / times.sum())
    return {
        "agent_steps_per_s": statistics.median(reps),
        "agent_steps_per_s_with_resets": statistics.median(reps_all),
        "repeats": reps,
        "steps": steps,
        "envs": envs,
    }


def pogema_available(python: Path = POGEMA_PYTHON) -> bool:
    return python.is_file() and POGEMA_SCRIPT.is_file()


def pogema_throughput(
    configs: list[BenchConfig],
    repeats: int,
    seed: int,
    python: Path = POGEMA_PYTHON,
    timeout: float = 900.0,
) -> dict[str, Any]:
    """Runs the POGEMA script; returns {name: result} and the POGEMA version."""
    cmd = [
        str(python),
        str(POGEMA_SCRIPT),
        "--json",
        "--repeats",
        str(repeats),
        "--seed",
        str(seed),
    ]
    for c in configs:
        cmd += ["--config", c.pogema_spec()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"POGEMA benchmark failed ({proc.returncode}): {proc.stderr[-2000:]}")
    last = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1]
    data = json.loads(last)
    return {
        "version": data.get("pogema_version"),
        "configs": {c["name"]: c for c in data["configs"]},
    }


def run_bench(
    configs: tuple[BenchConfig, ...] = CONFIGS,
    *,
    envs: int = 16,
    threads: int = 0,
    seed: int = 42,
    agent_steps: int = 2_000_000,
    repeats: int = 3,
    pogema: bool = True,
    pogema_python: Path = POGEMA_PYTHON,
    log: Any = print,
) -> dict[str, Any]:
    out: dict[str, Any] = {
        "configs": [],
        "pogema_version": None,
        "pogema_note": None,
        "dpcn_envs": envs,
        "threads": threads,
    }
    pg: dict[str, Any] = {}
    if pogema and pogema_available(pogema_python):
        log(f"POGEMA: {pogema_python} {POGEMA_SCRIPT.relative_to(REPO)} ...")
        res = pogema_throughput(list(configs), repeats, seed, pogema_python)
        pg, out["pogema_version"] = res["configs"], res["version"]
    elif pogema:
        out["pogema_note"] = (
            f"POGEMA not run: {pogema_python} not found; create it with `{POGEMA_SETUP}` "
            "(a separate virtualenv with pogema==1.4.0); reporting dpcn alone"
        )
        log(out["pogema_note"])
    for c in configs:
        log(f"dpcn {c.name}: 1 env and {envs} envs ...")
        one = dpcn_throughput(c, 1, threads, seed, agent_steps // 4, repeats)
        batched = dpcn_throughput(c, envs, threads, seed, agent_steps, repeats)
        p = pg.get(c.name, {}).get("pogema_agent_steps_per_s")
        d = batched["agent_steps_per_s"]
        out["configs"].append(
            {
                "name": c.name,
                "agents": c.agents,
                "size": f"{c.height}x{c.width}",
                "density": c.density,
                "dpcn_agent_steps_per_s": d,
                "dpcn_with_resets_agent_steps_per_s": batched["agent_steps_per_s_with_resets"],
                "dpcn_1env_agent_steps_per_s": one["agent_steps_per_s"],
                "pogema_agent_steps_per_s": p,
                "ratio": d / p if p else None,
                "ratio_1env": one["agent_steps_per_s"] / p if p else None,
            }
        )
    return out
