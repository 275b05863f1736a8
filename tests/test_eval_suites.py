"""Suites as data; instances are a pure function of (suite, setting, index, seed)."""

import os

import numpy as np
import pytest

from dpcn.eval import EvalError
from dpcn.eval.paper import reference
from dpcn.eval.suites import (
    SUITES,
    benchmark_files,
    build_instances,
    core_seed,
    get_suite,
    resolve_maps_dir,
    select_settings,
)


def test_paper_random_matches_appendix_d():
    s = get_suite("paper-random")
    assert len(s.settings) == 12
    by = {(x.agents, x.height, round(x.density * 100)): x for x in s.settings}
    for a, size in ((32, 30), (64, 40), (128, 40), (256, 100)):
        for d in (0, 15, 30):
            x = by[(a, size, d)]
            assert x.instances == 200
            assert x.max_steps == (512 if size == 100 else 256)
            assert reference(x.name) is not None
    assert reference("32a_30x30_d30") == {"el": 58.98, "tm": 941.55}


def test_benchmark_and_ablation_ladders():
    b = get_suite("benchmark")
    maps = {x.map for x in b.settings}
    assert maps == {"room-32-32-4", "ht_chantry", "warehouse-10-20-10-2-2"}
    top = {m: max(x.agents for x in b.settings if x.map == m) for m in maps}
    assert top["room-32-32-4"] > 200 and top["ht_chantry"] > 600
    assert top["warehouse-10-20-10-2-2"] > 850
    assert all(x.instances == 25 for x in b.settings)
    assert {x.max_steps for x in b.settings if x.map == "room-32-32-4"} == {256}
    a = get_suite("ablation")
    assert [x.agents for x in a.settings] == [8, 16, 32, 64, 128]
    assert all(x.density == 0.30 and x.height == 40 for x in a.settings)


def test_filters():
    q = get_suite("quick")
    chosen = select_settings(q, ["16a_20x20_d30"], 3)
    assert [(c.name, c.instances) for c in chosen] == [("16a_20x20_d30", 3)]
    with pytest.raises(EvalError, match="no setting"):
        select_settings(q, ["nope"])
    b = select_settings(get_suite("benchmark"), None, 100)
    assert all(x.instances == 25 for x in b)
    long = select_settings(q, ["16a_20x20_d30"], 3, max_steps=1024)
    assert [(c.name, c.instances, c.max_steps) for c in long] == [("16a_20x20_d30", 3, 1024)]
    with pytest.raises(EvalError, match="--max-steps must be at least 1, got 0"):
        select_settings(q, None, None, max_steps=0)
    with pytest.raises(EvalError, match="unknown suite"):
        get_suite("paper")
    assert set(SUITES) == {
        "paper-random",
        "benchmark",
        "ablation",
        "quick",
        "pogema-random",
        "pogema-mazes",
        "pogema-warehouse",
        "pogema-movingai",
        "pogema-lifelong-random",
        "pogema-lifelong-mazes",
        "pogema-lifelong-warehouse",
        "pogema-lifelong-movingai",
    }


def test_core_seed_is_stable():
    assert core_seed("quick", "16a_20x20_d00", 0) == core_seed("quick", "16a_20x20_d00", 0)
    assert core_seed("quick", "16a_20x20_d00", 0) != core_seed("quick", "16a_20x20_d00", 1)
    assert core_seed("quick", "16a_20x20_d00", 0) != core_seed("ablation", "16a_20x20_d00", 0)
    # pinned: a change here changes every published instance
    assert core_seed("quick", "16a_20x20_d00", 0) == int.from_bytes(
        __import__("hashlib").sha256(b"quick/16a_20x20_d00/0").digest()[:8], "little"
    )


def test_instances_are_pure():
    s = select_settings(get_suite("quick"), ["16a_20x20_d15"], 3)[0]
    a = build_instances("quick", s, 7)
    b = build_instances("quick", s, 7)
    c = build_instances("quick", s, 8)
    assert len(a) == 3
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.blocked, y.blocked)
        assert np.array_equal(x.starts, y.starts) and np.array_equal(x.goals, y.goals)
    assert not all(np.array_equal(x.starts, z.starts) for x, z in zip(a, c, strict=True))
    assert not np.array_equal(a[0].starts, a[1].starts)
    assert all(x.agents == 16 and x.height == 20 for x in a)


def test_missing_maps_are_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv("DPCN_MAPS", raising=False)
    with pytest.raises(EvalError, match="movingai.com"):
        resolve_maps_dir(tmp_path / "absent")
    s = get_suite("benchmark").settings[0]
    with pytest.raises(EvalError, match=r"missing benchmark file .*room-32-32-4\.map"):
        benchmark_files(s, tmp_path, 0)
    monkeypatch.setenv("DPCN_MAPS", str(tmp_path))
    assert resolve_maps_dir(None) == tmp_path


MAPS = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "mapf-benchmark")


@pytest.mark.skipif(not os.path.isdir(MAPS), reason="no ../shared/mapf-benchmark")
def test_benchmark_instances_read_scen_files():
    s = select_settings(get_suite("benchmark"), ["room-32-32-4_50a"], 2)[0]
    insts = build_instances("benchmark", s, 0, MAPS)
    assert [i.agents for i in insts] == [50, 50]
    assert (insts[0].height, insts[0].width) == (32, 32)
    assert not np.array_equal(insts[0].starts, insts[1].starts)
