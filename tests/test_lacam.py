"""The core's LaCAM teacher through the binding: one-hot p_i, executed through the same
negotiation with no conflict (its plans are collision-free), every episode solved."""

from __future__ import annotations

import numpy as np
import pytest

from dpcn import ConfigError, DPCNEnv, EnvConfig

DENSE = EnvConfig(map="random:16x16:0.2", agents=24, envs=3, episodes=6, seed=3)


def run_lacam(cfg: EnvConfig, **options: bool) -> tuple[list[dict], dict]:
    env = DPCNEnv(cfg)
    if options:
        # A node budget only, so refined plans are a function of the seed.
        env._world.set_teacher_budget(3000, 0.0)
        env._world.set_teacher_options(**options)
    env.reset()
    episodes: list[dict] = []
    while env.active.any():
        p = env.teacher_probs("lacam")
        live = np.repeat(env.active, cfg.agents)
        assert np.all(p[live].sum(axis=1) == 1.0) and np.all(p[live].max(axis=1) == 1.0)
        *_, info = env.step_fused(winner="max-id")
        episodes += info["episodes"]
    return episodes, env._world.take_teacher_log()


def test_lacam_solves_every_episode_without_a_conflict():
    episodes, log = run_lacam(DENSE)
    assert len(episodes) == DENSE.episodes
    for r in episodes:
        assert r["solved"], r
        assert r["conflict_sets"] == 0 and r["collisions"] == 0 and r["fallbacks"] == 0
    # The plan cache: followed to the end, one plan per episode.
    assert len(log["episode"]) == DENSE.episodes
    assert all(s == "solved" for s in log["status"])
    assert np.all(log["lb"] <= log["makespan"])
    by_episode = {int(e): int(m) for e, m in zip(log["episode"], log["makespan"], strict=True)}
    assert {r["episode"]: r["steps"] for r in episodes} == by_episode


def test_lacam_results_do_not_depend_on_threads():
    one, _ = run_lacam(EnvConfig(**{**DENSE.__dict__, "threads": 1}))
    two, _ = run_lacam(EnvConfig(**{**DENSE.__dict__, "threads": 2}))
    key = lambda r: r["episode"]  # noqa: E731
    assert sorted(one, key=key) == sorted(two, key=key)


def test_refinement_never_worsens_the_sum_of_costs_and_the_classic_generator_still_solves():
    cfg = EnvConfig(map="random:10x10:0.2", agents=22, envs=2, episodes=6, seed=5)
    first, log_first = run_lacam(cfg, swap=True, refine=False)
    refined, log_refined = run_lacam(cfg, swap=True, refine=True)
    classic, _ = run_lacam(cfg, swap=False, refine=False)
    for runs in (first, refined, classic):
        assert len(runs) == cfg.episodes and all(r["solved"] for r in runs)
    assert len(log_first["episode"]) == len(log_refined["episode"]) == cfg.episodes
    # Without refinement the first solution is the plan; with it the plan kept is
    # never costlier than its first solution, found no earlier, within the search.
    assert np.array_equal(log_first["first_solution_soc"], log_first["final_solution_soc"])
    a, b = log_refined["first_solution_soc"], log_refined["final_solution_soc"]
    assert np.all(b <= a) and b.sum() < a.sum(), (a, b)
    assert np.all(log_refined["first_solution_s"] <= log_refined["final_solution_s"])
    assert np.all(log_refined["final_solution_s"] <= log_refined["seconds"])
    # Refinement ran (its whole node budget) and lowered the sum of costs overall.
    assert np.all(log_refined["nodes"] > log_first["nodes"])
    assert b.sum() < log_first["final_solution_soc"].sum()
    assert np.all(log_refined["lb"] <= log_refined["makespan"])


def test_refined_plans_under_a_node_budget_depend_on_the_seed_only():
    cfg = EnvConfig(map="random:10x10:0.2", agents=22, envs=2, episodes=4, seed=7)
    untimed = ("episode", "t", "nodes", "makespan", "first_solution_soc", "final_solution_soc")
    one = run_lacam(EnvConfig(**{**cfg.__dict__, "threads": 1}), refine=True)
    two = run_lacam(EnvConfig(**{**cfg.__dict__, "threads": 2}), refine=True)
    key = lambda r: r["episode"]  # noqa: E731
    assert sorted(one[0], key=key) == sorted(two[0], key=key)
    order = [np.argsort(run[1]["episode"], kind="stable") for run in (one, two)]
    for k in untimed:
        assert np.array_equal(one[1][k][order[0]], two[1][k][order[1]]), k


def test_unknown_teacher_and_bad_budget_are_config_errors():
    env = DPCNEnv(DENSE)
    env.reset()
    with pytest.raises(ConfigError, match="cbs"):
        env.teacher_probs("cbs")
    with pytest.raises(ConfigError, match="lacam-seconds"):
        env._world.set_teacher_budget(10, float("nan"))
    assert env.teacher_probs("pibt").sum() == DENSE.agents * DENSE.envs


def test_pibt_shield_turns_any_policy_into_conflict_free_moves():
    cfg = EnvConfig(map="random:12x12:0.2", agents=20, envs=2, episodes=4, seed=4, max_steps=40)
    env = DPCNEnv(cfg)
    env.reset()
    rng = np.random.default_rng(0)
    episodes: list[dict] = []
    while env.active.any():
        env.probs[:] = rng.random(env.probs.shape, dtype=np.float32)
        env.shield_probs("pibt-sample", env.probs)
        live = np.repeat(env.active, cfg.agents)
        assert np.all(env.probs[live].sum(axis=1) == 1.0)
        *_, info = env.step_fused(winner="max-id")
        episodes += info["episodes"]
    assert len(episodes) == cfg.episodes
    assert all(r["conflict_sets"] == 0 and r["collisions"] == 0 for r in episodes)
    with pytest.raises(ConfigError, match="shield"):
        env.shield_probs("lacam", env.probs)


def test_ctrl_c_stops_a_refining_lacam_search_at_once():
    """Ctrl-C reaches LaCAM inside the core (GIL released) through the CLI's wakeup pipe:
    a refining search with a minute of budget ends within a fraction of a second, and
    the call raises KeyboardInterrupt instead of returning a cut-short plan."""
    import os
    import signal
    import threading
    import time

    from dpcn import _core
    from dpcn.cli import signals_as_interrupts
    from dpcn.solve import solve

    inst = _core.Instance.random(48, 48, 0.1, 300, seed=1, index=0)
    pressed = []

    def press():
        time.sleep(1.0)
        pressed.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    with signals_as_interrupts("solve"):
        threading.Thread(target=press, daemon=True).start()
        with pytest.raises(KeyboardInterrupt):
            solve(inst, "lacam", lacam_refine=True, lacam_seconds=60.0)
        late = time.perf_counter() - pressed[0]
    assert late < 3.0, f"stopped {late:.1f} s after Ctrl-C"
    # The next search is not stopped by the old request.
    small = _core.Instance.random(8, 8, 0.0, 4, seed=1, index=0)
    assert solve(small, "lacam").solved
