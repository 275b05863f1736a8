"""dpcn's planners as pogema-toolbox algorithms (pogema-toolbox 0.1.1, beside pogema 1.4).

    from pogema_toolbox.registry import ToolboxRegistry
    from dpcn.pogema_toolbox import register

    register()        # dpcn, dpcn-shield-pibt, dpcn-shield-lacam, dpcn-lacam, dpcn-expert
    # then, in the benchmark's YAML: algorithms: {DPCN-shield: {name: dpcn-shield-pibt}}

Each algorithm plans a whole episode in dpcn's engine when the toolbox's episode starts
(`run_episode`, registered as the run function `dpcn`, which every dpcn config names)
and then plays that plan move by move in the toolbox's own POGEMA env, so CSR, ISR, SoC,
makespan and throughput are the ones POGEMA's own metrics count, written in the
toolbox's per-instance JSON. The plan is checked against POGEMA at every step: an agent
POGEMA puts elsewhere than the plan says stops the episode with an error naming it.

Where the episode is one of the POGEMA benchmark's instances (its map name, seed and team
size are in the benchmark folder: `benchmark`, else where `dpcn eval` looks), dpcn plays
it exactly as `dpcn eval --suite pogema-...` plays that index (the same seeds, the same
record); other configs are built from the env itself (map, starts, goals; in lifelong
MAPF every agent's goal sequence, drawn as POGEMA draws it on arrival).
"""

from __future__ import annotations

import time
from typing import Any, Optional

import numpy as np
from pogema_toolbox.algorithm_config import AlgoBase
from pogema_toolbox.registry import ToolboxRegistry
from pogema_toolbox.results_holder import ResultsHolder

#: The registered algorithms: the dpcn planner each one runs (`dpcn solve`'s options).
ALGORITHMS: dict[str, dict[str, str]] = {
    "dpcn": {"policy": "learned", "winner": "pnse"},
    "dpcn-shield-pibt": {"policy": "learned", "winner": "pnse", "shield": "pibt"},
    "dpcn-shield-lacam": {"policy": "learned", "winner": "pnse", "shield": "lacam"},
    "dpcn-lacam": {"policy": "lacam"},
    "dpcn-expert": {"policy": "expert"},
}

#: The toolbox's run function for dpcn's algorithms (their configs' `run_episode_func`).
RUN_FUNC = "dpcn"


class DPCNConfig(AlgoBase):
    """A dpcn planner's toolbox config: the planner (`policy`, `winner`, `shield`),
    any other `dpcn solve` option by its Python name in `options` (e.g. `lacam_refine:
    true`, `lacam_seconds: 1.0`; checked by dpcn), the seed of a non-benchmark episode,
    and the benchmark folder used to recognise benchmark instances (`benchmark`; None:
    where `dpcn eval` looks; `match_benchmark: false` builds every episode from the
    env)."""

    name: str = "dpcn"
    policy: str = "learned"
    winner: Optional[str] = None  # noqa: UP045 (None: the policy's default winner)
    shield: str = "none"
    options: dict = {}
    threads: int = 1
    benchmark: Optional[str] = None  # noqa: UP045 (pydantic 1 evaluates annotations)
    match_benchmark: bool = True  # False: build every episode from the env
    device: str = "cpu"
    num_process: int = 1
    parallel_backend: str = "sequential"
    run_episode_func: str = RUN_FUNC


class DPCNInference:
    """A toolbox algorithm: `plan(env)` at the start of an episode, then `act` returns
    the plan's joint move of each timestep (POGEMA's action numbers: 0 wait, 1 up,
    2 down, 3 left, 4 right, as dpcn's)."""

    def __init__(self, cfg: DPCNConfig) -> None:
        self.cfg = cfg
        self.reset_states()

    def reset_states(self) -> None:
        self.actions: np.ndarray | None = None
        self.paths: np.ndarray | None = None
        self.t = 0
        self.runtime = 0.0
        self.planner = ""

    def plan(self, env: Any) -> None:
        """Solve the episode `env` was just reset to, in dpcn's engine."""
        t0 = time.perf_counter()
        result = solve_episode(env.unwrapped, self.cfg)
        self.runtime = time.perf_counter() - t0
        self.paths = result.paths.astype(np.int64)
        self.actions = path_actions(self.paths)
        self.planner = result.planner
        self.t = 0

    def act(self, observations: Any) -> list[int]:
        if self.actions is None:
            raise RuntimeError(
                "dpcn plans whole episodes: run its algorithms with run_episode_func "
                f"{RUN_FUNC!r} (their configs' default), which calls plan(env) after reset"
            )
        n = self.actions.shape[1]
        a = self.actions[self.t] if self.t < len(self.actions) else np.zeros(n, np.int64)
        self.t += 1
        return [int(x) for x in a]


def register() -> None:
    """Register dpcn's algorithms and its run function with the toolbox's registry."""
    for name, planner in ALGORITHMS.items():

        def config(_planner: dict[str, str] = planner, _name: str = name, **kwargs: Any):
            return DPCNConfig(**{"name": _name, **_planner, **kwargs})

        ToolboxRegistry.register_algorithm(name, DPCNInference, config_make_func=config)
    ToolboxRegistry.register_run_func(RUN_FUNC, run_episode)


def run_episode(env: Any, algo: DPCNInference) -> dict[str, Any]:
    """The toolbox's episode with a dpcn algorithm: reset, plan, play the plan in POGEMA
    (checked step by step), POGEMA's metrics and the planning time as `runtime`."""
    algo.reset_states()
    obs, _ = env.reset(seed=env.grid_config.seed)
    algo.plan(env)
    ToolboxRegistry.debug(f"dpcn planner: {algo.planner}")
    assert algo.paths is not None
    results = ResultsHolder()
    while True:
        obs, _, terminated, truncated, infos = env.step(algo.act(obs))
        results.after_step(infos)
        check_positions(env.unwrapped, algo.paths, algo.t)
        if all(terminated) or all(truncated):
            break
    out = dict(results.get_final())
    out["runtime"] = algo.runtime
    return out


def path_actions(paths: np.ndarray) -> np.ndarray:
    """int64 [T, N] action numbers of a plan's moves (paths: [T+1, N, 2] (row, col))."""
    d = paths[1:] - paths[:-1]
    dr, dc = d[..., 0], d[..., 1]
    out = np.zeros(dr.shape, np.int64)
    out[dr == -1], out[dr == 1], out[dc == -1], out[dc == 1] = 1, 2, 3, 4
    return out


def check_positions(penv: Any, paths: np.ndarray, t: int) -> None:
    """After timestep t, POGEMA's positions are the plan's (where the plan goes on)."""
    if t >= len(paths):
        return
    have = np.asarray(penv.grid.get_agents_xy(ignore_borders=True), np.int64)
    want = paths[t]
    off = np.nonzero(np.any(have != want, axis=1))[0]
    if off.size:
        i = int(off[0])
        raise RuntimeError(
            f"POGEMA moved agent {i} to {tuple(have[i])} at timestep {t}, dpcn's plan has "
            f"{tuple(want[i])}: the two models disagree on this episode"
        )


def solve_episode(penv: Any, cfg: DPCNConfig) -> Any:
    """dpcn's plan of the POGEMA episode `penv` is at (after reset): the benchmark's
    record of it where it is a benchmark instance, else built from the env."""
    from dpcn import _core
    from dpcn.eval.pogema import find_instance
    from dpcn.solve import solve, suite_case

    gc = penv.grid_config
    lifelong = gc.on_target == "restart"
    planner = {"shield": cfg.shield, **dict(cfg.options)}
    blocked = np.asarray(penv.grid.get_obstacles(ignore_borders=True), bool)
    starts = np.asarray(penv.grid.get_agents_xy(ignore_borders=True), np.int64)
    goals = np.asarray(penv.grid.get_targets_xy(ignore_borders=True), np.int64)
    found = None
    if gc.map_name and cfg.match_benchmark:
        agents = int(gc.num_agents)
        found = find_instance(gc.map_name, int(gc.seed), agents, lifelong, cfg.benchmark)
    if found is not None:
        suite, setting, index = found
        case = suite_case(suite, setting, index, 0, cfg.benchmark)
        if case.max_steps == gc.max_episode_steps:
            inst = case.instance
            same = (
                np.array_equal(inst.blocked, blocked)
                and np.array_equal(np.asarray(inst.starts), starts)
                and np.array_equal(np.asarray(inst.goals), goals)
            )
            if not same:
                raise RuntimeError(
                    f"{suite} {setting} instance {index} ({gc.map_name}, seed {gc.seed}) "
                    "differs from the toolbox env's map, starts or goals"
                )
            return solve(
                inst,
                cfg.policy,
                cfg.winner,
                max_steps=case.max_steps,
                lifelong=case.lifelong,
                threads=cfg.threads,
                **case.kwargs,
                **planner,
            )
    inst = _core.Instance.from_arrays(blocked, starts, goals)
    source = None
    if lifelong:
        seqs = goal_sequences(penv, starts, goals)
        source = _core.Source.sequenced([inst], [[tuple(map(int, c)) for c in q] for q in seqs])
    return solve(
        inst,
        cfg.policy,
        cfg.winner,
        max_steps=int(gc.max_episode_steps),
        lifelong=lifelong,
        source=source,
        seed=int(cfg.seed or 0),
        threads=cfg.threads,
        **planner,
    )


def goal_sequences(penv: Any, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray]:
    """Each agent's goals in lifelong MAPF, as POGEMA hands them out on arrival: the
    config's own sequences (cycled, as POGEMA cycles them), else drawn from fresh copies
    of POGEMA's per-agent generators with POGEMA's own functions, until no agent could
    reach the end within the horizon (each goal costs at least one timestep)."""
    from pogema.generator import generate_from_possible_targets, generate_new_target

    gc = penv.grid_config
    n, horizon, r = len(starts), int(gc.max_episode_steps), int(gc.obs_radius)

    def long_enough(seq: list[tuple[int, int]], i: int) -> bool:
        pts = [tuple(starts[i])] + seq
        legs = zip(pts[:-1], pts[1:], strict=True)
        steps = sum(max(1, abs(a[0] - b[0]) + abs(a[1] - b[1])) for a, b in legs)
        return steps > horizon

    out = []
    if penv.has_custom_sequences:
        for i in range(n):
            given = [(int(c[0]), int(c[1])) for c in gc.targets_xy[i]]
            seq = list(given)
            while not long_enough(seq, i):
                seq += given
            out.append(np.asarray(seq, np.int64))
        return out
    seeds = np.random.default_rng(gc.seed).integers(np.iinfo(np.int32).max, size=n)
    for i in range(n):
        rng = np.random.default_rng(seeds[i])
        seq = [(int(goals[i][0]), int(goals[i][1]))]
        while not long_enough(seq, i):
            # POGEMA passes the agent's padded position (it stands on the goal reached)
            here = (seq[-1][0] + r, seq[-1][1] + r)
            if gc.possible_targets_xy is not None:
                g = generate_from_possible_targets(rng, gc.possible_targets_xy, here)
                seq.append((int(g[0]), int(g[1])))
            else:
                g = generate_new_target(
                    rng, penv.grid.point_to_component, penv.grid.component_to_points, here
                )
                seq.append((int(g[0]) - r, int(g[1]) - r))
        out.append(np.asarray(seq, np.int64))
    return out
