"""Run one setting of a suite through the batched env and collect its records.

The instances of a setting go into one world as `Source.instances(list)` with an
episode budget of len(list), so instance g is episode g (env e plays e, e+E, ...), and
the world is reset with the setting's core seed: results depend on (suite, setting,
index, seed) only, never on the number of envs or threads.

ET (DESIGN §6: planning + negotiation wall time per instance, no set-up). The core does
not time single instances, and the envs run in lockstep, so each lockstep timestep's
wall time (policy + intentions + negotiation + execution + next observation, one
`greedy_probs` and one `step_fused` call) is split equally among the envs that were
playing an instance during it, and an instance's ET is the sum of its shares. The mean
ET of a setting is then exactly (wall time of its step loop) / (instances). It is an
amortized figure: with E envs on `threads` threads it is lower than the latency of one
instance alone (run with `--envs 1 --threads 1` for that). Loading the next instance
happens inside the step that finished the previous one (auto-reset) and is counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dpcn.eval import EvalError
from dpcn.eval.metrics import summarize
from dpcn.eval.paper import reference
from dpcn.eval.suites import Setting, build_instances, core_seed

POLICIES_HELP = "greedy | lacam | learned | checkpoint:PATH"
BUILTIN = ("greedy", "lacam")  # policies that run inside the core, no checkpoint
WINNERS = ("pnse", "max-id", "hr", "random")
DEFAULT_WINNER = "max-id"
MODES = ("test", "train")
RECORD_FIELDS = (
    "solved",
    "steps",
    "moves",
    "collisions",
    "conflict_sets",
    "decisions",
    "rounds",
    "resamples",
    "fallbacks",
    "agents",
)


@dataclass(frozen=True)
class RunOptions:
    suite: str
    seed: int = 0
    policy: str = "greedy"
    winner: str = DEFAULT_WINNER
    mode: str = "test"
    threads: int = 0  # 0: one per core
    envs: int = 16  # lockstep envs per setting (capped at the instance count)
    sample: bool = True  # sample intentions from p_i (False: argmax)
    fov: int = 3
    maps: str | None = None
    pnse: str | None = None  # PNSE checkpoint for --winner pnse (None: the shipped one)
    lacam_seconds: float = 10.0  # LaCAM's time budget per plan (--policy lacam)


def check_options(opt: RunOptions) -> None:
    """Fail before any work for choices that are not (yet) available."""
    p = opt.policy
    if p not in (*BUILTIN, "learned") and not p.startswith("checkpoint:"):
        raise EvalError(f"unknown --policy {p!r}; expected {POLICIES_HELP}")
    if p not in BUILTIN:
        checkpoint_path(p)  # fails early when the file is missing
    if opt.winner == "pnse":
        if p in BUILTIN:
            raise EvalError(
                "--winner pnse reads the intention network's hidden states: "
                "use --policy learned or checkpoint:PATH"
            )
        pnse_path(opt)
    if opt.winner not in WINNERS:
        raise EvalError(f"unknown --winner {opt.winner!r}; expected {' | '.join(WINNERS)}")
    if opt.mode not in MODES:
        raise EvalError(f"unknown --mode {opt.mode!r}; expected test | train")
    if opt.envs < 1:
        raise EvalError(f"--envs must be at least 1, got {opt.envs}")
    if opt.threads < 0:
        raise EvalError(f"--threads must be >= 0, got {opt.threads}")


def checkpoint_path(policy: str) -> str:
    """The intention checkpoint a --policy names: the shipped one for `learned`."""
    from pathlib import Path

    from dpcn.checkpoints import INTENTION

    path = Path(INTENTION) if policy == "learned" else Path(policy.split(":", 1)[1])
    if not path.is_file():
        raise EvalError(f"--policy {policy}: no checkpoint at {path}")
    return str(path)


def pnse_path(opt: RunOptions) -> str:
    from pathlib import Path

    from dpcn.checkpoints import PNSE

    path = Path(opt.pnse) if opt.pnse else Path(PNSE)
    if not path.is_file():
        raise EvalError(f"--winner pnse: no PNSE checkpoint at {path}")
    return str(path)


def make_winner(opt: RunOptions, env: Any, policy: Any) -> Any:
    """The winner rule for negotiate(): a fixed rule's name, or PNSE (argmax)."""
    if opt.winner != "pnse":
        return opt.winner
    from dpcn.nets.pnse import PNSEWinner, load_checkpoint

    try:
        net, _ = load_checkpoint(pnse_path(opt), hidden_dim=policy.net.cfg.lstm)
    except ValueError as e:
        raise EvalError(str(e)) from e
    return PNSEWinner(net, env, policy)


def make_policy(opt: RunOptions, env: Any) -> Any:
    """None for greedy, else an IntentionPolicy over all agents of `env`."""
    if opt.policy in BUILTIN:
        return None
    from dpcn._core import VEC_LEN
    from dpcn.nets.intention import IntentionPolicy, load_checkpoint

    try:
        net, _ = load_checkpoint(checkpoint_path(opt.policy), fov=opt.fov, vec_len=VEC_LEN)
    except ValueError as e:
        raise EvalError(str(e)) from e
    return IntentionPolicy(net, env)


def episode_rows(episodes: Any) -> list[dict[str, Any]]:
    """Episode records as a list of dicts, from columns (dict of arrays) or rows."""
    if episodes is None:
        return []
    if isinstance(episodes, dict):
        cols = {k: np.asarray(v) for k, v in episodes.items()}
        n = len(cols["episode"]) if cols else 0
        return [{k: v[i].item() for k, v in cols.items()} for i in range(n)]
    return [dict(r) for r in episodes]


def make_env(setting: Setting, instances: list[Any], opt: RunOptions, envs: int) -> Any:
    from dpcn import _core
    from dpcn.env import DPCNEnv, EnvConfig

    cfg = EnvConfig(
        agents=setting.agents,
        envs=envs,
        max_steps=setting.max_steps,
        fov=opt.fov,
        mode=opt.mode,
        threads=opt.threads,
        episodes=len(instances),
    )
    source = _core.Source.instances(instances)
    return DPCNEnv(cfg, sources=[source] * envs)


def run_setting(setting: Setting, opt: RunOptions, progress: Any = None) -> dict[str, Any]:
    """Run every instance of `setting`; returns the setting's record with `per_instance`."""
    check_options(opt)
    seed = core_seed(opt.suite, setting.name, opt.seed)
    instances = build_instances(opt.suite, setting, opt.seed, opt.maps)
    n = len(instances)
    envs = min(n, opt.envs)
    env = make_env(setting, instances, opt, envs)
    policy = make_policy(opt, env)
    winner = make_winner(opt, env, policy)
    task = None
    if progress is not None:
        task = progress.add_task(setting.name, total=n)

    et = np.zeros(n)
    acc = np.zeros(envs)
    current = np.arange(envs)  # episode each env plays (>= n: idle)
    rows: dict[int, dict[str, Any]] = {}
    env.reset(seed)
    if opt.policy == "lacam":
        env._world.set_teacher_budget(0, opt.lacam_seconds)
    wall = 0.0
    max_calls = (setting.max_steps + 1) * (-(-n // envs)) + 8  # guard against a stuck loop
    calls = 0
    while len(rows) < n:
        active = current < n
        t0 = time.perf_counter()
        if opt.policy == "lacam":
            probs = env.teacher_probs("lacam")
        elif policy is None:
            probs = env.greedy_probs()
        else:
            probs, _ = policy.act(env)
        if isinstance(winner, str):
            out = env.step_fused(probs, winner, opt.sample, compute_rewards=False)
        else:  # PNSE: one Python round trip per negotiation round
            env.intend(probs, opt.sample)
            env.negotiate(winner)
            out = env.step(compute_rewards=False)
        if policy is not None:
            policy.reset_done(env.dones)
        dt = time.perf_counter() - t0
        wall += dt
        acc[active] += dt / max(int(active.sum()), 1)
        info = out[4] if isinstance(out, tuple) else {}
        for r in episode_rows(info.get("episodes")):
            g, e = int(r["episode"]), int(r["env"])
            if g >= n or g in rows:
                raise EvalError(f"unexpected episode record {r} for {n} instances")
            rows[g] = r
            et[g] = acc[e]
            acc[e] = 0.0
            current[e] = g + envs
        if task is not None:
            progress.update(task, completed=len(rows))
        calls += 1
        if calls > max_calls:
            raise EvalError(
                f"setting {setting.name}: {len(rows)}/{n} episodes finished after {calls} steps"
            )

    per_instance = []
    for g in range(n):
        r = rows[g]
        rec: dict[str, Any] = {"index": g}
        for f in RECORD_FIELDS:
            v = r.get(f, 0)
            rec[f] = bool(v) if f == "solved" else int(v)
        rec["et"] = float(et[g])
        rec["density"] = float(instances[g].density)
        if setting.kind == "benchmark":
            rec["scen"] = f"{setting.map}-random-{g + 1}.scen"
        per_instance.append(rec)
    if opt.policy == "lacam":
        add_lacam_fields(env, per_instance)
    rec = setting_record(setting, per_instance, wall, envs, seed)
    if opt.policy == "lacam":
        rec.update(lacam_summary(per_instance))
    rec["threads_used"] = int(env.threads)
    return rec


def add_lacam_fields(env: Any, per_instance: list[dict[str, Any]]) -> None:
    """Per instance: makespan lower bound `lb` (max BFS distance start -> goal), the
    time of LaCAM's first plan (from the starts) `first_solution_s`, and `plans`."""
    log = env._world.take_teacher_log()
    for r in per_instance:
        r["plans"] = 0
    for k in range(len(log["episode"])):
        g = int(log["episode"][k])
        if g >= len(per_instance):
            continue
        r = per_instance[g]
        r["plans"] += 1
        if int(log["t"][k]) == 0:
            r["lb"] = int(log["lb"][k])
            r["first_solution_s"] = float(log["seconds"][k])
            r["first_solved"] = bool(log["solved"][k])


def lacam_summary(per_instance: list[dict[str, Any]]) -> dict[str, Any]:
    """EL / LB over solved instances and first-solution times of a setting."""
    ratios = [r["steps"] / max(r["lb"], 1) for r in per_instance if r["solved"] and "lb" in r]
    times = [r["first_solution_s"] for r in per_instance if "first_solution_s" in r]
    return {
        "el_over_lb": float(np.mean(ratios)) if ratios else None,
        "first_solution_s_mean": float(np.mean(times)) if times else None,
        "first_solution_s_median": float(np.median(times)) if times else None,
        "first_solution_s_max": float(np.max(times)) if times else None,
        "replans_mean": float(np.mean([r["plans"] for r in per_instance])) - 1.0,
    }


def setting_record(
    setting: Setting,
    per_instance: list[dict[str, Any]],
    wall: float,
    envs: int,
    seed: int,
) -> dict[str, Any]:
    summary = summarize(per_instance)
    dens = [r["density"] for r in per_instance if r.get("density") is not None]
    ref = reference(setting.name) or {}
    rec: dict[str, Any] = setting.describe()
    rec.update(summary)
    rec.update(
        {
            "density": float(np.mean(dens)) if dens else setting.density,
            "density_requested": setting.density,
            "wall_s": wall,
            "agent_steps_per_s": summary["agent_steps"] / wall if wall > 0 else None,
            "envs": envs,
            "core_seed": seed,
            "paper_el": ref.get("el"),
            "paper_tm": ref.get("tm"),
            "per_instance": per_instance,
        }
    )
    return rec
