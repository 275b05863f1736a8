"""Metrics on hand-built per-instance records with known SR/EL/TM (docs/design.md, metrics)."""

import math

import pytest

from dpcn.eval.metrics import mean_std, summarize


def rec(solved, steps, moves, et=0.5, **kw):
    base = {
        "solved": solved,
        "steps": steps,
        "moves": moves,
        "collisions": 0,
        "conflict_sets": 0,
        "decisions": 0,
        "rounds": 0,
        "resamples": 0,
        "fallbacks": 0,
        "agents": 4,
        "et": et,
    }
    base.update(kw)
    return base


def test_known_sr_el_tm():
    records = [
        rec(True, 10, 30, et=1.0, conflict_sets=4, rounds=12, fallbacks=1),
        rec(True, 20, 50, et=2.0, conflict_sets=6, rounds=8),
        rec(False, 256, 900, et=3.0, conflict_sets=10, rounds=20, fallbacks=2),
        rec(True, 30, 70, et=2.0),
    ]
    s = summarize(records)
    assert s["instances"] == 4 and s["solved"] == 3
    assert s["sr"] == 0.75
    assert s["el"] == 20.0  # (10 + 20 + 30) / 3: unsolved instances excluded
    assert s["el_std"] == pytest.approx(math.sqrt(200 / 3))  # population std
    assert s["tm"] == 50.0
    assert s["tm_std"] == pytest.approx(math.sqrt((400 + 0 + 400) / 3))
    assert s["et"] == 2.0  # over all instances
    assert s["collisions"] == 0
    assert s["steps"] == 316
    assert s["agent_steps"] == 316 * 4
    assert s["conflict_sets_per_step"] == pytest.approx(20 / 316)
    assert s["rounds_per_step"] == pytest.approx(40 / 316)
    assert s["fallbacks_per_step"] == pytest.approx(3 / 316)


def test_nothing_solved_gives_none():
    s = summarize([rec(False, 256, 100), rec(False, 256, 120, collisions=2)])
    assert s["sr"] == 0.0
    assert s["el"] is None and s["el_std"] is None
    assert s["tm"] is None and s["tm_std"] is None
    assert s["collisions"] == 2


def test_single_solved_has_zero_std():
    s = summarize([rec(True, 7, 9)])
    assert (s["sr"], s["el"], s["el_std"], s["tm"], s["tm_std"]) == (1.0, 7.0, 0.0, 9.0, 0.0)


def test_empty():
    s = summarize([])
    assert s["sr"] == 0.0 and s["et"] is None and s["rounds_per_step"] == 0.0
    assert mean_std([]) == (None, None)


def test_off_goal_unsolved_counts_agents_short_in_unsolved_instances():
    records = [
        rec(True, 10, 30, on_goal=4),
        rec(False, 256, 900, on_goal=3),  # 1 of 4 short
        rec(False, 256, 900, on_goal=0),  # 4 of 4 short
        rec(False, 256, 900),  # written before on_goal existed: left out
    ]
    assert summarize(records)["off_goal_unsolved"] == 2.5
    assert summarize(records[:1])["off_goal_unsolved"] is None
