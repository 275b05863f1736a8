"""Run one setting of a suite through the batched env and collect its records.

The instances of a setting go into one world as `Source.instances(list)` with an
episode budget of len(list), so instance g is episode g (env e plays e, e+E, ...), and
the world is reset with the setting's core seed: results depend on (suite, setting,
index, seed) only, never on the number of envs or threads.

ET (docs/design.md, metrics: planning + negotiation wall time per instance, no set-up). The
core does not time single instances, and the envs run in lockstep, so each lockstep timestep's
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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dpcn.eval import EvalError
from dpcn.eval.metrics import RECORD_FIELDS, summarize
from dpcn.eval.paper import reference
from dpcn.eval.planner import (
    CorePolicy,
    NativeRun,
    RunOptions,
    check_options,
    make_planner,
)
from dpcn.eval.suites import Setting, build_instances, core_seed, instance_files


def episode_rows(episodes: Any) -> list[dict[str, Any]]:
    """Episode records as a list of dicts, from columns (dict of arrays) or rows."""
    if episodes is None:
        return []
    if isinstance(episodes, dict):
        cols = {k: np.asarray(v) for k, v in episodes.items()}
        n = len(cols["episode"]) if cols else 0
        return [{k: v[i].item() for k, v in cols.items()} for i in range(n)]
    return [dict(r) for r in episodes]


def make_env(
    instances: list[Any],
    agents: int,
    max_steps: int,
    opt: RunOptions,
    envs: int,
    source: Any = None,
    lifelong: bool = False,
    dist_memory: int | None = None,
) -> Any:
    """The env batch of a run: `source` plays `instances` (default `Source.instances`;
    lifelong MAPF passes `Source.sequenced`), one episode each. `dist_memory`: bytes the
    dense distance fields of an instance may take (None: the core's default)."""
    from dpcn import _core
    from dpcn.env import DPCNEnv, EnvConfig
    from dpcn.eval.planner import run_guidance

    cfg = EnvConfig(
        agents=agents,
        envs=envs,
        max_steps=max_steps,
        fov=opt.fov,
        mode=opt.mode,
        threads=opt.threads,
        episodes=len(instances),
        lifelong=lifelong,
        guidance=run_guidance(opt),
        dist_memory=dist_memory,
    )
    if source is None:
        source = _core.Source.instances(instances)
    return DPCNEnv(cfg, sources=[source] * envs)


@dataclass
class Played:
    """What `play` observed of the instances 0..n-1 of one env batch."""

    rows: dict[int, dict[str, Any]]
    """the core's episode record of each instance"""
    et: np.ndarray
    """float [n]: amortized ET (the instance's share of each lockstep timestep)"""
    wall: np.ndarray
    """float [n]: wall time of the timesteps the instance was playing (its latency)"""
    soc: np.ndarray
    """int [n]: sum of costs of solved instances (-1 when not solved)"""
    step_s: list[float] = field(default_factory=list)
    """wall time of every lockstep timestep"""
    paths: np.ndarray | None = None
    """int32 [T+1, N, 2] (row, col) per timestep (record=True, one instance only)"""
    goal_paths: np.ndarray | None = None
    """int32 [T+1, N, 2]: every agent's goal at every timestep, as `paths` (lifelong MAPF
    hands out a new one on each arrival)"""
    total_wall: float = 0.0
    reset_s: float = 0.0
    """wall time of the first reset (its observations: with guided channels every guide
    is planned there, before the first timestep)"""
    costs: np.ndarray | None = None
    """int [n, 2]: POGEMA's sum of costs and makespan of every instance, solved or not
    (an agent's cost: its last arrival on its goal, at least 1, or T when off it at the
    end; see `dpcn.eval.pogema`)"""


def play(
    env: Any,
    n: int,
    policy: Any,
    winner: Any,
    opt: RunOptions,
    seed: int,
    max_steps: int,
    record: bool = False,
    on_finished: Callable[[int], None] | None = None,
    on_step: Callable[[int], None] | None = None,
    first: int = 0,
) -> Played:
    """Play instances first..first+n-1 (the env's episode budget ends at first + n) to
    their ends; the results are indexed 0..n-1.

    The one step loop of every planner run (`dpcn eval`, `dpcn solve`): policy ->
    intentions -> negotiation -> execution, timed per lockstep timestep. Sums of costs
    come from the env's positions buffer, vectorized over agents: an agent's cost is
    one past the last timestep it was off its goal. With `record` (one env, one
    instance) every timestep's positions are kept as the plan. `on_finished(done)` runs
    after each finished instance, `on_step(timesteps)` after each lockstep timestep.
    """
    envs = env.num_envs
    if record and (n != 1 or envs != 1):
        raise EvalError("recording paths needs one instance in one env")
    et = np.zeros(n)
    wall_inst = np.zeros(n)
    soc = np.full(n, -1, np.int64)
    costs = np.zeros((n, 2), np.int64)
    acc = np.zeros(envs)
    acc_wall = np.zeros(envs)
    current = np.arange(envs)  # episode each env plays, less `first` (>= n: idle)
    rows: dict[int, dict[str, Any]] = {}
    t_reset = time.perf_counter()
    env.reset(seed, first)
    reset_s = time.perf_counter() - t_reset
    of_agent = env.env_of_agent
    t_env = np.zeros(envs, np.int64)  # timestep of each env's episode
    last_off = np.full(env.num_agents, -1, np.int64)  # last timestep off the goal
    off = np.any(env.positions() != env.goals(), axis=1)
    last_off[off] = 0
    frames = Frames(env.positions()) if record else None
    # (timestep, goals) where they change: one-shot goals are one frame, not one a step
    goal_frames = [(0, env.goals().copy())] if record else []
    step_s: list[float] = []
    max_calls = (max_steps + 1) * (-(-n // envs)) + 8  # guard against a stuck loop
    while len(rows) < n:
        was_active = env.active.astype(bool)
        t0 = time.perf_counter()
        if isinstance(policy, NativeRun):  # the whole timestep in Rust, PNSE included
            out = env.step_native(policy.planner, observe=False)
        else:
            probs, _ = policy.act(env)
            if isinstance(winner, str):
                # The core's own policies read no observations (see step_fused_with).
                observe = not isinstance(policy, CorePolicy)
                out = env.step_fused(
                    probs, winner, opt.sample, compute_rewards=False, observe=observe
                )
            else:  # PNSE: one Python round trip per negotiation round
                env.intend(probs, opt.sample)
                env.negotiate(winner)
                out = env.step(compute_rewards=False)
        policy.reset_done(env.dones)
        dt = time.perf_counter() - t0
        step_s.append(dt)
        active = current < n
        acc[active] += dt / max(int(active.sum()), 1)
        acc_wall[active] += dt
        t_env[was_active] += 1
        done = env.dones.astype(bool)
        pos, goals = env.positions(), env.goals()
        if record:
            frames.append(pos)  # a finished env keeps its last positions
            if not np.array_equal(goals, goal_frames[-1][1]):
                goal_frames.append((frames.count - 1, goals.copy()))
        # Agents whose episode goes on: off their goal now -> cost at least t + 1.
        going = (was_active & ~done)[of_agent]
        off = going & np.any(pos != goals, axis=1)
        last_off[off] = t_env[of_agent[off]]
        if done.any():
            ends = np.bincount(of_agent, weights=last_off + 1, minlength=envs)
            # POGEMA's counts: a cost of at least 1 (its metric starts after the first
            # move), the makespan their maximum.
            cost = np.maximum(last_off + 1, 1)
            ends_all = np.bincount(of_agent, weights=cost, minlength=envs)
            spans = np.zeros(envs, np.int64)
            np.maximum.at(spans, of_agent, cost)
            finished = done[of_agent]
            last_off[finished] = -1
            t_env[done] = 0
            # Envs that loaded their next episode: its timestep 0.
            fresh = finished & env.active.astype(bool)[of_agent]
            last_off[fresh & np.any(pos != goals, axis=1)] = 0
        else:
            ends = None
        info = out[4] if isinstance(out, tuple) else {}
        for r in episode_rows(info.get("episodes")):
            g, e = int(r["episode"]) - first, int(r["env"])
            if not 0 <= g < n or g in rows:
                raise EvalError(f"unexpected episode record {r} for {n} instances")
            rows[g] = r
            et[g], wall_inst[g] = acc[e], acc_wall[e]
            acc[e] = acc_wall[e] = 0.0
            if r.get("solved") and ends is not None:
                soc[g] = int(ends[e])
            if ends is not None:
                costs[g] = int(ends_all[e]), int(spans[e])
            current[e] = g + envs
            if on_finished is not None:
                on_finished(len(rows))
        if on_step is not None:
            on_step(len(step_s))
        if len(step_s) > max_calls:
            raise EvalError(f"{len(rows)}/{n} episodes finished after {len(step_s)} steps")
    goal_paths = goal_timesteps(goal_frames, frames.count) if frames is not None else None
    paths = frames.stack() if frames is not None else None
    return Played(
        rows=rows,
        et=et,
        wall=wall_inst,
        soc=soc,
        step_s=step_s,
        paths=paths,
        goal_paths=goal_paths,
        total_wall=float(sum(step_s)),
        reset_s=reset_s,
        costs=costs,
    )


class Frames:
    """Every timestep's positions (int32 [A, 2]) of a recorded play, in blocks of
    `BLOCK_BYTES` of address space. A block is a mapping of its own (past the C
    allocator's mmap threshold, 32 MB at most), whose pages cost memory only once
    written and go back to the system when `stack` has copied it. Per-frame copies
    (80 KB at 10,000 agents) stayed in the allocator's heap after stacking, so a
    10,000-agent plan took twice its size there."""

    BLOCK_BYTES = 64 << 20

    def __init__(self, first: np.ndarray, block_bytes: int = BLOCK_BYTES):
        self.shape = first.shape
        self.per_block = max(block_bytes // max(first.nbytes, 1), 1)
        self.blocks: list[np.ndarray] = []
        self.count = 0
        self.append(first)

    def append(self, frame: np.ndarray) -> None:
        k, t = divmod(self.count, self.per_block)
        if k == len(self.blocks):
            self.blocks.append(np.empty((self.per_block, *self.shape), np.int32))
        self.blocks[k][t] = frame
        self.count += 1

    def stack(self) -> np.ndarray:
        """int32 [T, A, 2], emptying the blocks."""
        out = np.empty((self.count, *self.shape), np.int32)
        blocks, self.blocks = self.blocks[::-1], []
        t0 = 0
        while blocks:
            block = blocks.pop()  # its mapping goes once copied
            t1 = min(t0 + self.per_block, self.count)
            out[t0:t1] = block[: t1 - t0]
            t0 = t1
        return out


def goal_timesteps(changes: list[tuple[int, np.ndarray]], timesteps: int) -> np.ndarray:
    """int32 [T, A, 2] of every timestep's goals from the (timestep, goals) where they
    changed: a read-only view of one frame when they never did."""
    first = changes[0][1].astype(np.int32, copy=False)
    if len(changes) == 1:
        return np.broadcast_to(first, (timesteps, *first.shape))
    out = np.empty((timesteps, *first.shape), np.int32)
    ends = [t for t, _ in changes[1:]] + [timesteps]
    for (t0, goals), t1 in zip(changes, ends, strict=True):
        out[t0:t1] = goals
    return out


def run_setting(setting: Setting, opt: RunOptions, progress: Any = None) -> dict[str, Any]:
    """Run every instance of `setting`; returns the setting's record with `per_instance`."""
    check_options(opt)
    seed = core_seed(opt.suite, setting.name, opt.seed)
    lifelong = setting.kind == "pogema-lifelong"
    source = None
    if lifelong:
        from dpcn.eval import pogema

        instances, source = pogema.build_source(setting, opt.maps)
    else:
        instances = build_instances(opt.suite, setting, opt.seed, opt.maps)
    n = len(instances)
    envs = min(n, opt.envs)
    env = make_env(instances, setting.agents, setting.max_steps, opt, envs, source, lifelong)
    policy, winner = make_planner(opt, env)
    on_finished = None
    if progress is not None:
        task = progress.add_task(setting.name, total=n)

        def on_finished(done: int) -> None:
            progress.update(task, completed=done)

    try:
        played = play(env, n, policy, winner, opt, seed, setting.max_steps, False, on_finished)
    except EvalError as e:
        raise EvalError(f"setting {setting.name}: {e}") from e

    files = instance_files(setting, opt.maps)
    per_instance = []
    for g in range(n):
        rec = instance_record(played, g, instances[g])
        if files is not None:
            rec["map"], rec["scen"] = files[g][0].name, files[g][1].name
            rec["scen_rows"] = setting.agents
        per_instance.append(rec)
    pogema_kind = setting.kind in ("pogema", "pogema-lifelong")
    if pogema_kind:
        from dpcn.eval import pogema

        pogema.add_instance_fields(setting, per_instance, played.costs, opt.maps)
    rec = setting_record(setting, per_instance, played.total_wall, envs, seed)
    if pogema_kind:
        rec.update(pogema.setting_fields(setting, per_instance, opt.maps))
    log = lacam_log(env, policy, opt)
    if log is not None:
        shield = opt.policy != "lacam"
        add_lacam_fields(log, per_instance, setting.max_steps, shield=shield)
        rec.update(lacam_summary(per_instance))
        if shield:
            plans = sum(r["plans"] for r in per_instance)
            rec["net_plan_share"] = sum(r["net_plans"] for r in per_instance) / max(plans, 1)
    rec["threads_used"] = int(env.threads)
    return rec


def instance_record(played: Played, g: int, instance: Any) -> dict[str, Any]:
    """Per-instance record of instance g: the core's counters, ET, wall time, SOC and
    the lower bounds (BFS start -> goal: max for EL, sum for SOC)."""
    r = played.rows[g]
    rec: dict[str, Any] = {"index": g}
    for f in RECORD_FIELDS:
        v = r.get(f, 0)
        rec[f] = bool(v) if f in ("solved", "lifelong") else int(v)
    rec["et"] = float(played.et[g])
    rec["wall_s"] = float(played.wall[g])
    d = np.asarray(instance.distances())
    rec["el_lb"] = int(d.max(initial=0))
    rec["soc_lb"] = int(d.sum())
    rec["soc"] = int(played.soc[g]) if played.soc[g] >= 0 else None
    rec["density"] = float(instance.density)
    return rec


def lacam_end(solved: bool, steps: int, max_steps: int) -> str:
    """How a LaCAM run (`--policy lacam`, `--shield lacam`) ended: `solved`,
    `step-limit` (cut by the protocol's step limit, its plan unfinished) or
    `no-solution` (nothing found within its budget, or the instance is unsolvable)."""
    if solved:
        return "solved"
    return "step-limit" if steps >= max_steps else "no-solution"


#: The columns of a LaCAM log entry that describe its plan's first and final solution
#: (seconds from the search's start, sum of costs; the final one is the first unless
#: LaCAM* refinement improved it).
SOLUTION_FIELDS = (
    "first_solution_s",
    "first_solution_soc",
    "final_solution_s",
    "final_solution_soc",
)


def solution_fields(log: dict[str, Any], k: int) -> dict[str, Any]:
    """Entry `k` of a LaCAM log's `SOLUTION_FIELDS` (None where it found no plan)."""
    if not bool(log["solved"][k]):
        return dict.fromkeys(SOLUTION_FIELDS)
    return {f: float(log[f][k]) if f.endswith("_s") else int(log[f][k]) for f in SOLUTION_FIELDS}


def lacam_log(env: Any, policy: Any, opt: RunOptions) -> dict[str, Any] | None:
    """The LaCAM log of a run since the last call: the teacher's (`--policy lacam`), the
    LaCAM shield's (`--shield lacam`, native), None where LaCAM did not plan."""
    if opt.policy == "lacam":
        return env.lacam_log()
    if opt.shield == "lacam" and isinstance(policy, NativeRun):
        return policy.planner.take_shield_log()
    return None


def add_lacam_fields(
    log: dict[str, Any], per_instance: list[dict[str, Any]], max_steps: int, shield: bool
) -> None:
    """Per instance, from a LaCAM log (the teacher's or the LaCAM shield's): how the run
    ended (`lacam_end`, see `lacam_end`), LaCAM's plan from the starts (its first and
    final solution's time and sum of costs, `SOLUTION_FIELDS`), whether it solved the
    instance, `plans` (LaCAM calls) and, for the shield, `net_plans` (plans followed
    that came from the network-ranked search rather than the reference) and the
    reference's outcome from the starts (`reference_solved`, `_steps`, `_moves`: LaCAM
    alone's episode)."""
    for r in per_instance:
        r["lacam_end"] = lacam_end(bool(r["solved"]), int(r["steps"]), max_steps)
        r["plans"] = 0
        if shield:
            r["net_plans"] = 0
    for k in range(len(log["episode"])):
        g = int(log["episode"][k])
        if g >= len(per_instance):
            continue
        r = per_instance[g]
        r["plans"] += 1
        if shield:
            r["net_plans"] += int(log["net_chosen"][k])
        if int(log["t"][k]) == 0:
            r.update(solution_fields(log, k))
            r["first_solved"] = bool(log["solved"][k])
            if shield:
                # The shield's reference from the starts: LaCAM alone's episode.
                r["reference_solved"] = bool(log["reference_solved"][k])
                r["reference_steps"] = int(log["reference_steps"][k])
                r["reference_moves"] = int(log["reference_moves"][k])


def lacam_summary(per_instance: list[dict[str, Any]]) -> dict[str, Any]:
    """First-solution times and re-plans of a setting (EL/LB is every setting's
    `el_over_lb`)."""
    times = [r["first_solution_s"] for r in per_instance if r.get("first_solution_s") is not None]
    return {
        "first_solution_s_mean": float(np.mean(times)) if times else None,
        "first_solution_s_median": float(np.median(times)) if times else None,
        "first_solution_s_max": float(np.max(times)) if times else None,
        "replans_mean": float(np.mean([r["plans"] for r in per_instance])) - 1.0,
        "lacam_step_limit_cuts": sum(r.get("lacam_end") == "step-limit" for r in per_instance),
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
