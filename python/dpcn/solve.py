"""Solve one MAPF instance with a planner and get its plan back (`dpcn solve`).

    from dpcn import _core
    from dpcn.solve import solve

    inst = _core.Instance.from_files("room-32-32-4.map", "room-32-32-4-random-1.scen", 30)
    res = solve(inst)                  # the shipped DPCN: intention network + PNSE
    res.solved, res.el, res.soc, res.el_lb, res.paths.shape   # paths: [T+1, N, 2] (row, col)
    inst.validate_solution(res.paths)  # the core's checker: raises InfeasibleError

The step loop is the eval harness's (`dpcn.eval.runner.play`), run with one env on one
instance, so a plan here is exactly what `dpcn eval` measures.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dpcn.argtypes import THREADS_DEFAULT
from dpcn.eval import EvalError
from dpcn.eval.planner import (
    PLANNER_FIELDS,
    RunOptions,
    check_options,
    default_planner,
    engine_used,
    make_planner,
    policies_help,
)
from dpcn.eval.runner import lacam_end, lacam_log, make_env, play, solution_fields
from dpcn.solution import bounds_of, costs

#: `--planner dpcn`: the paper's full planner (shipped intention network + PNSE).
FULL_PLANNER = "dpcn"

#: The step limit of a complete planner (`--planner lacam`, `--shield lacam`) run without
#: `max_steps`: none of its own (the env's counter's largest value); its budget ends it.
NO_STEP_LIMIT = 2**32 - 1


def is_complete(policy: str, shield: str) -> bool:
    """LaCAM alone or the LaCAM shield: a planner that reaches the goals or says "no
    solution within the budget", so it needs no step limit."""
    return policy == "lacam" or shield == "lacam"


def planner_choice(planner: str | None, winner: str | None) -> tuple[str, str]:
    """(policy, winner) of a --planner/--winner pair; None and `dpcn` mean the shipped
    full DPCN, the default of `dpcn eval` too."""
    if planner == FULL_PLANNER:
        planner = None
    return default_planner(planner, winner)


def planners_help() -> str:
    return f"{FULL_PLANNER} | {policies_help()}"


@dataclass
class SolveResult:
    """One instance solved (or not) by one planner, with its plan and metrics."""

    paths: np.ndarray
    """int32 [T+1, N, 2]: (row, col) of every agent at every timestep, starts first"""
    solved: bool
    """every agent on its goal at the last timestep, within the step limit"""
    el: int
    """EL: makespan, the timesteps played (the step limit when not solved)"""
    tm: int
    """TM: executed non-stay moves"""
    soc: int
    """sum of costs (LaCAM3's: each agent's first timestep from which it stays at goal)"""
    el_lb: int
    """makespan lower bound: max over agents of the BFS distance start -> goal"""
    soc_lb: int
    """sum-of-costs lower bound: the sum of those distances"""
    wall_s: float
    """wall time of this instance's step loop alone (planning + negotiation + execution)"""
    setup_s: float
    """building the env, loading the networks and the first reset (its observations: with
    guided channels every guide is planned there), not part of wall_s"""
    step_s: np.ndarray
    """float [T]: wall time of every timestep"""
    policy: str
    winner: str
    record: dict[str, Any]
    """the core's episode record (collisions, conflict sets, rounds, fallbacks, ...)"""
    spec: dict[str, Any]
    """the planner that made the plan: every field of the core's PlannerSpec, and `name`"""
    max_steps: int = NO_STEP_LIMIT
    """the step limit the run had (`NO_STEP_LIMIT`: none)"""
    engine_used: str | None = None
    """native or torch (None: a built-in policy, no network)"""
    weights: dict[str, Any] | None = None
    """the SHA-256 of each network file behind the plan, by role (see `engine_used`)"""
    lacam_end: str | None = None
    """LaCAM runs only (`--planner lacam`, `--shield lacam`): solved, step-limit or
    no-solution (nothing within the budget, or unsolvable)"""
    lifelong: bool = False
    """lifelong MAPF: a new goal on every arrival, the run lasts `max_steps` (the horizon)"""
    goal_sequences: list[np.ndarray] | None = None
    """lifelong MAPF: per agent int64 [K, 3], (timestep, row, col) of each goal it
    reached, in order (its first goal is the instance's)"""
    goal_paths: np.ndarray | None = None
    """lifelong MAPF: every agent's goal at each timestep, int64 [T+1, N, 2]"""
    pogema_soc: int | None = None
    """POGEMA's sum of costs, solved or not (an agent's last arrival on its goal, at
    least 1, or T when off it at the end: `dpcn.eval.pogema`); `soc` counts T + 1 there"""
    pogema_makespan: int | None = None
    """POGEMA's makespan: the largest of those costs"""
    lacam_solution: dict[str, Any] | None = None
    """LaCAM runs only: its plan from the starts, first and final solution (seconds from
    the search's start and sum of costs: `SOLUTION_FIELDS`; with `lacam_refine` the
    final is the best LaCAM* refinement found; values None when it found no plan)"""
    lacam_nodes_searched: int | None = None
    """LaCAM runs only: the high-level nodes its search from the starts created (what
    `lacam_nodes` budgets), found plan or not"""
    threads: int = 1
    """worker threads of the core the run had (`threads` resolved: 0 is one per core);
    with `lacam_refine` under a time budget and `lacam_refiners` 0, also the number of
    LaCAM* refiners"""
    dist_fields: dict[str, Any] | None = None
    """the distance fields at the end (`World.dist_stats`): `lazy`, `fields`,
    `expanded` (cells the lazy searches closed), `bytes`"""

    @property
    def goals_reached(self) -> int:
        return int(self.record.get("goals_reached", 0))

    @property
    def throughput(self) -> float | None:
        """Lifelong MAPF: goals reached per timestep (POGEMA's avg_throughput)."""
        return self.goals_reached / max(self.el, 1) if self.lifelong else None

    @property
    def el_over_lb(self) -> float | None:
        return self.el / self.el_lb if self.el_lb else None

    @property
    def planner(self) -> str:
        """The planner's name, shield included (e.g. `learned+pnse+shield-lacam`)."""
        return str(self.spec["name"])


def solve(
    instance: Any,
    planner: str | None = None,
    winner: str | None = None,
    *,
    max_steps: int | None = None,
    seed: int = 0,
    mode: str = "test",
    threads: int = THREADS_DEFAULT,
    on_step: Callable[[int], None] | None = None,
    lifelong: bool = False,
    source: Any = None,
    suite_instances: list[Any] | None = None,
    first_episode: int = 0,
    dist_memory: int | None = None,
    **options: Any,
) -> SolveResult:
    """Run `planner` (a --policy name or `dpcn`; None: the shipped DPCN) on `instance`.

    `max_steps` None: no limit for a complete planner (`--planner lacam`, `--shield
    lacam`: its LaCAM budget, one for the whole run, ends it), else the paper's rule for
    the map size. `seed` fixes the intention
    sampling, re-sampling and random winners. `on_step(t)` runs after each timestep
    (progress display). `lifelong`: lifelong MAPF, the instance's goals first and then
    goals drawn from (seed, agent, k) on every arrival, for exactly `max_steps` timesteps
    (required); `source`: where the goals come from instead (a `_core.Source` holding
    `instance` with its goal sequences, e.g. `Source.lorr`). `suite_instances`,
    `first_episode`: a suite's instances up to `instance`, which is episode
    `first_episode` of them, played as `dpcn eval` plays that episode (with `seed` the
    setting's core seed). `dist_memory`: bytes the dense distance fields may take
    (None: the core's default, 8 GiB); past it they are lazy. `options`: the planner's
    other fields, as `dpcn eval` takes them (`shield`, `shield_ties`, `engine`, `pnse`,
    `lacam_seconds`, `lacam_nodes`, `lacam_refine`, `sample`, ...; `PLANNER_FIELDS`),
    with the core's defaults.

    Raises:
        EvalError: an unknown planner, winner or option, a missing checkpoint.
    """
    from dpcn.env import default_max_steps

    unknown = sorted(set(options) - set(PLANNER_FIELDS))
    if unknown:
        raise EvalError(
            f"unknown planner option {unknown[0]!r}; expected {', '.join(PLANNER_FIELDS)}"
        )
    policy, winner = planner_choice(planner, winner)
    opt = RunOptions(
        suite="solve",
        seed=seed,
        policy=policy,
        winner=winner,
        mode=mode,
        threads=threads,
        envs=1,
        lifelong=lifelong,
        **options,
    )
    check_options(opt)
    engine = engine_used(opt)
    if lifelong and max_steps is None:
        raise EvalError("lifelong MAPF needs a horizon (--horizon T, max_steps)")
    if max_steps is not None:
        t = max_steps
    elif is_complete(policy, opt.shield):
        t = NO_STEP_LIMIT
    else:
        t = default_max_steps(instance.height, instance.width)
    if t < 1:
        raise EvalError(f"max_steps must be at least 1, got {t}")
    t0 = time.perf_counter()
    listed = suite_instances or [instance]
    env = make_env(listed, instance.agents, t, opt, 1, source, lifelong, dist_memory)
    pol, win = make_planner(opt, env)
    setup = time.perf_counter() - t0
    played = play(env, 1, pol, win, opt, seed, t, record=True, on_step=on_step, first=first_episode)
    dist_fields = env._world.dist_stats(0)
    assert played.paths is not None
    rec = played.rows[0]
    paths = played.paths
    end = None
    if is_complete(policy, opt.shield):
        end = lacam_end(bool(rec["solved"]), int(rec["steps"]), t)
    log = lacam_log(env, pol, opt)
    first = [k for k in range(len(log["t"])) if int(log["t"][k]) == 0] if log else []
    solution = solution_fields(log, first[0]) if log and first else None
    nodes = int(log["nodes"][first[0]]) if log and first else None
    # The fields' own distances at the episode's start: on a large map with lazy fields
    # a second search per agent (instance.distances()) took as long as their set-up.
    el_lb, soc_lb = bounds_of(env._world.start_distances(0))
    seqs = None
    if lifelong:
        assert played.goal_paths is not None
        seqs = reached_goals(paths, played.goal_paths)
    return SolveResult(
        paths=paths,
        solved=bool(rec["solved"]),
        el=int(rec["steps"]),
        tm=int(rec["moves"]),
        soc=int(costs(paths, instance.goals).sum()),
        pogema_soc=int(played.costs[0][0]),
        pogema_makespan=int(played.costs[0][1]),
        el_lb=el_lb,
        soc_lb=soc_lb,
        wall_s=played.total_wall,
        setup_s=setup + played.reset_s,
        step_s=np.asarray(played.step_s),
        policy=policy,
        winner=winner,
        record=dict(rec),
        spec=opt.planner(),
        max_steps=t,
        lacam_end=end,
        lifelong=lifelong,
        goal_sequences=seqs,
        goal_paths=played.goal_paths if lifelong else None,
        lacam_solution=solution,
        lacam_nodes_searched=nodes,
        dist_fields=dist_fields,
        threads=int(env.threads),
        **engine,
    )


@dataclass(frozen=True)
class SuiteCase:
    """One instance of an eval suite and the `solve()` arguments that play it as `dpcn
    eval` plays that index (`dpcn solve --suite`, the pogema-toolbox algorithms)."""

    instance: Any
    setting: Any
    """the suite's setting (name, agents, step limit or horizon)"""
    index: int
    max_steps: int
    """the setting's step limit (lifelong MAPF: its horizon)"""
    lifelong: bool
    kwargs: dict[str, Any]
    """`suite_instances`, `first_episode`, `seed` (the setting's core seed) and, for
    lifelong MAPF, `source` (every agent's goal sequence)"""


def suite_case(
    suite: str, settings: str, index: int, seed: int = 0, maps: str | None = None
) -> SuiteCase:
    """Instance `index` of `suite`'s setting `settings`, played as `dpcn eval --suite`
    plays it: the setting's core seed, the episode of that index, a lifelong suite's
    goal sequences and horizon.

    Raises:
        EvalError: an unknown suite or setting, an index past the setting's instances,
            missing benchmark files.
    """
    from dpcn.eval.suites import build_instances, core_seed, get_suite

    setting = get_suite(suite).setting(settings)
    if not 0 <= index < setting.instances:
        raise EvalError(
            f"instance {index}: {settings} has {setting.instances} instances (0.."
            f"{setting.instances - 1})"
        )
    lifelong = setting.kind == "pogema-lifelong"
    extra: dict[str, Any] = {}
    if lifelong:
        from dpcn.eval import pogema

        instances, extra["source"] = pogema.build_source(setting, maps)
    else:
        instances = build_instances(suite, setting, seed, maps)
    return SuiteCase(
        instance=instances[index],
        setting=setting,
        index=index,
        max_steps=setting.max_steps,
        lifelong=lifelong,
        kwargs={
            "suite_instances": instances[: index + 1],
            "first_episode": index,
            "seed": core_seed(suite, setting.name, seed),
            **extra,
        },
    )


def reached_goals(paths: np.ndarray, goal_paths: np.ndarray) -> list[np.ndarray]:
    """Per agent int64 [K, 3]: (timestep, row, col) of each goal it reached. An agent
    reaches its goal at t when it stands on the goal it had at t - 1 (the core hands out
    the next one right then)."""
    hit = np.all(paths[1:] == goal_paths[:-1], axis=-1)  # [T, N]
    t, agent = np.nonzero(hit)
    order = np.lexsort((t, agent))
    t, agent = t[order], agent[order]
    rows = np.column_stack([t + 1, goal_paths[t, agent]]).astype(np.int64)
    return np.split(rows, np.searchsorted(agent, np.arange(1, paths.shape[1])))


__all__ = [
    "FULL_PLANNER",
    "NO_STEP_LIMIT",
    "SolveResult",
    "is_complete",
    "planner_choice",
    "planners_help",
    "reached_goals",
    "solve",
]
