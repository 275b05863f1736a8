"""Lifelong MAPF from Python: `EnvConfig(lifelong=True)`, the goals reached per step,
the episode records and their throughput, explicit goal sequences, and the errors."""

from __future__ import annotations

import numpy as np
import pytest

from dpcn import _core
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.eval.metrics import summarize


def _run(cfg: EnvConfig, policy: str = "expert") -> tuple[list[dict], np.ndarray]:
    env = DPCNEnv(cfg)
    env.reset()
    assert env.lifelong == cfg.lifelong
    episodes, per_step = [], []
    while env.active.any():
        if policy == "expert":
            probs = env.expert_probs()
        else:
            probs = env.greedy_probs()
        _, _, _, _, info = env.step_fused(probs, "max-id", True, False)
        per_step.append(info["goals_reached"].copy())
        episodes += info["episodes"]
    return episodes, np.asarray(per_step)


def test_lifelong_episodes_report_goals_per_step_and_throughput():
    cfg = EnvConfig(map="random:16x16:0.2", agents=12, envs=2, episodes=2, max_steps=40)
    one_shot, _ = _run(cfg)
    life, per_step = _run(EnvConfig(**{**cfg.__dict__, "lifelong": True}))
    assert all(not r["lifelong"] and r["goals_reached"] == 0 for r in one_shot)
    assert len(life) == 2
    for r in life:
        assert r["lifelong"] and not r["solved"] and r["steps"] == 40
        assert r["collisions"] == 0
    # the per-step counts add up to each episode's total (env e ran episode e)
    assert per_step.shape == (40, 2)
    for r in life:
        assert per_step[:, r["env"]].sum() == r["goals_reached"] > 12
    s = summarize(life)
    assert s["sr"] == 0.0 and s["el"] is None
    want = np.mean([r["goals_reached"] / 40 for r in life])
    assert s["throughput"] == pytest.approx(want)
    assert s["goals_per_agent"] == pytest.approx(np.mean([r["goals_reached"] / 12 for r in life]))
    assert summarize(one_shot)["throughput"] is None


def test_lifelong_results_are_the_same_at_one_and_two_threads():
    base = dict(map="random:16x16:0.2", agents=24, envs=3, episodes=3, max_steps=30)
    runs = [_run(EnvConfig(**base, lifelong=True, threads=t), "greedy") for t in (1, 2)]
    assert runs[0][0] == runs[1][0]
    assert np.array_equal(runs[0][1], runs[1][1])


def _corridor() -> _core.Instance:
    blocked = np.zeros((1, 4), bool)
    return _core.Instance.from_arrays(blocked, [[0, 0]], [[0, 2]])


def test_explicit_sequences_are_followed_in_order():
    src = _core.Source.sequenced([_corridor()], [[[(0, 2), (0, 0), (0, 3)]]])
    env = DPCNEnv(EnvConfig(envs=1, agents=1, max_steps=12, lifelong=True), sources=[src])
    env.reset()
    seen = [tuple(env.goals()[0])]
    for _ in range(11):
        env.step_fused(env.expert_probs(), "max-id", True, False)
        g = tuple(env.goals()[0])
        if g != seen[-1]:
            seen.append(g)
    # 2 steps to (0,2), 2 back to (0,0), 3 to (0,3), 1 to (0,2) again: cycled
    assert seen[:5] == [(0, 2), (0, 0), (0, 3), (0, 2), (0, 0)]


def test_bad_sequences_and_lacam_with_lifelong_give_clear_errors():
    with pytest.raises(_core.ConfigError, match=r"\[0\]\[0\]\[1\].*outside the 1x4 map"):
        _core.Source.sequenced([_corridor()], [[[(0, 2), (3, 3)]]])
    with pytest.raises(_core.ConfigError, match="start with its goal"):
        _core.Source.sequenced([_corridor()], [[[(0, 1)]]])
    with pytest.raises(_core.ConfigError, match="1 sequence sets for 2 instances|sequence"):
        _core.Source.sequenced([_corridor(), _corridor()], [[[(0, 2)]]])
    env = DPCNEnv(EnvConfig(map="random:12x12:0.1", agents=4, envs=1, lifelong=True))
    env.reset()
    with pytest.raises(_core.ConfigError, match="--policy lacam.*--lifelong"):
        env.step_builtin("lacam", steps=1)


def test_solve_lifelong_writes_paths_and_every_reached_goal(tmp_path):
    import json

    from dpcn.cli import main
    from dpcn.solution import read_solution

    inst = _core.Instance.random(20, 20, 0.15, 16, seed=3, index=0, placement="exact")
    m, s = tmp_path / "i.map", tmp_path / "i-random-1.scen"
    inst.write(str(m), str(s))
    out, js = tmp_path / "plan.txt", tmp_path / "plan.json"
    args = ["solve", "--map", str(m), "--scen", str(s), "--agents", "16", "--quiet"]
    rc = main(
        [*args, "--lifelong", "--horizon", "60", "--shield", "pibt", "--threads", "1"]
        + ["--out", str(out), "--json", str(js)]
    )
    assert rc == 0
    res = json.loads(js.read_text())
    paths = read_solution(out).paths
    assert paths.shape == (61, 16, 2)
    seqs = res["goal_sequences"]
    assert res["lifelong"] and res["horizon"] == 60 and res["collisions"] == 0
    assert sum(len(q) for q in seqs) == res["goals_reached"] > 16
    assert res["throughput"] == pytest.approx(res["goals_reached"] / 60)
    goals = np.asarray(inst.goals)
    for i, q in enumerate(seqs):
        assert q, f"agent {i} reached no goal"
        assert q[0][1:] == goals[i].tolist()  # the scen goal comes first
        ts = [t for t, _, _ in q]
        assert ts == sorted(set(ts))
        for t, r, c in q:
            assert paths[t, i].tolist() == [r, c]
    # the same run from the API gives the same goals
    from dpcn.solve import solve

    api = solve(inst, shield="pibt", max_steps=60, threads=2, lifelong=True)
    assert [q.tolist() for q in api.goal_sequences] == seqs


def test_solve_lifelong_animation_moves_each_goal_ring_when_its_goal_is_reached(tmp_path):
    """The SVG of a lifelong run: each agent's ring jumps at the timesteps its goal is
    handed out (the reached goals of --json), and the counter totals the goals reached."""
    import json
    import re

    from dpcn.cli import main

    inst = _core.Instance.random(12, 12, 0.1, 6, seed=5, index=0, placement="exact")
    m, s = tmp_path / "i.map", tmp_path / "i-random-1.scen"
    inst.write(str(m), str(s))
    svg, js = tmp_path / "run.svg", tmp_path / "run.json"
    rc = main(
        ["solve", "--map", str(m), "--scen", str(s), "--agents", "6", "--quiet", "--lifelong"]
        + ["--horizon", "40", "--shield", "pibt", "--animate", str(svg), "--json", str(js)]
    )
    assert rc == 0
    res = json.loads(js.read_text())
    text = svg.read_text()
    rings = re.findall(r"<rect x=[^>]*fill=\"none\"[^>]*?(/>|>(.*?)</rect>)", text)
    assert len(rings) == 6
    for (_, inner), q in zip(rings, res["goal_sequences"], strict=True):
        # a ring moves at each reached goal whose next goal is another cell (keyTimes are
        # t / 41 over the 41 timesteps shown)
        times = re.search(r'keyTimes="([^"]*)"', inner) if inner else None
        jumps = [] if times is None else [float(x) for x in times[1].split(";")[1:]]
        reached = [t for t, _, _ in q]
        assert len(reached) - 1 <= len(jumps) <= len(reached)
        assert all(min(abs(j - t / 41) for t in reached) < 1e-5 for j in jumps)
    assert f"goals {res['goals_reached']}<" in text
    assert "goals 0<" in text and "lifelong T=40" in text


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--lifelong"], "--lifelong needs --horizon T"),
        (["--horizon", "9"], "--horizon is the length of a --lifelong run"),
        (["--lifelong", "--horizon", "9", "--max-steps", "9"], "drop --max-steps"),
        (["--lifelong", "--horizon", "9", "--planner", "lacam"], "--lifelong"),
    ],
)
def test_solve_lifelong_flags_give_clear_errors(tmp_path, capsys, extra, message):
    from dpcn.cli import main

    m, s = tmp_path / "c.map", tmp_path / "c-random-1.scen"
    _corridor().write(str(m), str(s))
    rc = main(["solve", "--map", str(m), "--scen", str(s), "--agents", "1", "--quiet", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err, err
