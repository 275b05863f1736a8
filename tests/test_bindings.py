"""dpcn._core: buffer checks, error mapping, panics, instances, stubs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dpcn import _core
from dpcn._core import (
    ConfigError,
    DpcnError,
    InfeasibleError,
    Instance,
    MapFormatError,
    ShapeError,
    Source,
    World,
)

ROOT = Path(__file__).resolve().parents[1]


def small_world(envs: int = 2, agents: int = 4, **kw) -> World:
    w = World([Source.random(8, 8, 0.2, agents)] * envs, **kw)
    w.reset(0)
    return w


def test_constants_and_version():
    assert (_core.OBS_CHANNELS, _core.NUM_ACTIONS, _core.MAX_SET) == (8, 5, 5)
    assert _core.VEC_LEN >= 6
    assert isinstance(_core.__version__, str)


def test_exception_hierarchy():
    for exc in (MapFormatError, ConfigError, ShapeError, InfeasibleError):
        assert issubclass(exc, DpcnError) and issubclass(exc, ValueError)
    assert issubclass(DpcnError, Exception) and not issubclass(DpcnError, ValueError)
    assert MapFormatError.__module__ == "dpcn._core"


def test_panic_becomes_dpcn_error_and_python_survives():
    for _ in range(3):
        with pytest.raises(DpcnError, match=r"internal error \(Rust panic\): _debug_panic"):
            _core._debug_panic()
    w = small_world()  # the interpreter and the engine keep working
    obs = np.zeros(w.obs_shape, np.float32)
    w.observe(obs, np.zeros((w.num_agents, _core.VEC_LEN), np.float32))
    assert obs.any()


# -- buffers -------------------------------------------------------------------------


def test_wrong_shape_names_argument():
    w = small_world()
    vec = np.zeros((w.num_agents, _core.VEC_LEN), np.float32)
    bad = np.zeros((w.num_agents + 1, 8, 3, 3), np.float32)
    msg = r"`obs` must have shape \(8, 8, 3, 3\), got \(9, 8, 3, 3\)"
    with pytest.raises(ShapeError, match=msg):
        w.observe(bad, vec)
    with pytest.raises(ValueError, match="`probs`"):
        w.greedy_probs(np.zeros((w.num_agents, 4), np.float32))


def test_wrong_dtype_names_argument():
    w = small_world()
    with pytest.raises(TypeError, match="`probs` must have dtype float32, got float64"):
        w.greedy_probs(np.zeros((w.num_agents, 5)))
    with pytest.raises(TypeError, match="`dones` must have dtype uint8, got bool"):
        w.step(None, np.zeros(w.num_envs, np.bool_))
    msg = "`probs` must be a numpy.ndarray of dtype float32, got list"
    with pytest.raises(TypeError, match=msg):
        w.greedy_probs([[0.2] * 5] * w.num_agents)


def test_non_contiguous_and_read_only_refused():
    w = small_world()
    a = w.num_agents
    strided = np.zeros((a, 10), np.float32)[:, ::2]
    with pytest.raises(ValueError, match="`probs` must be C-contiguous"):
        w.greedy_probs(strided)
    fortran = np.asfortranarray(np.zeros((a, 5), np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        w.greedy_probs(fortran)
    ro = np.zeros((a, 5), np.float32)
    ro.flags.writeable = False
    with pytest.raises(ValueError, match="`probs` is read-only"):
        w.greedy_probs(ro)
    # an input may be read-only
    ro_in = np.full((a, 5), 0.2, np.float32)
    ro_in.flags.writeable = False
    w.intend(ro_in, True)


def test_overlapping_outputs_refused():
    w = small_world()
    a = w.num_agents
    buf = np.zeros(a, np.int32)
    with pytest.raises(ValueError, match="`kind` and `env` share memory"):
        w.conflict_sets(buf, np.zeros((a, 5), np.int32), buf, np.zeros(a, np.int32))


# -- errors from the core --------------------------------------------------------------


MAP = "type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n....\n"


def test_broken_map_names_file_and_line(tmp_path):
    p = tmp_path / "bad.map"
    p.write_text("type octile\nheight three\nwidth 4\nmap\n....\n")
    with pytest.raises(MapFormatError, match=rf"{p}:2:") as e:
        _core.read_map(str(p))
    assert isinstance(e.value, ValueError)
    p.write_text("type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n...\n")
    with pytest.raises(MapFormatError, match=rf"{p}:7: row 3 has 3 characters"):
        Instance.from_files(str(p), str(tmp_path / "x.scen"))


def test_broken_scen_names_file_and_line(tmp_path):
    m = tmp_path / "ok.map"
    m.write_text(MAP)
    s = tmp_path / "bad.scen"
    s.write_text("version 1\n0\tok.map\t4\t3\t0\t0\t3\t2\t5\n0\tok.map\t4\t3\tx\t0\t3\t0\t3\n")
    with pytest.raises(MapFormatError, match=rf"{s}:3"):
        Instance.from_files(str(m), str(s))
    inst = Instance.from_files(str(m), str(s), 1)  # the first row alone is fine
    assert inst.starts.tolist() == [[0, 0]] and inst.goals.tolist() == [[2, 3]]


def test_missing_file_is_file_not_found(tmp_path):
    p = tmp_path / "nope.map"
    with pytest.raises(FileNotFoundError) as e:
        _core.read_map(str(p))
    assert e.value.filename == str(p) and str(p) in str(e.value)
    with pytest.raises(FileNotFoundError):
        Source.from_map(str(p), 4, 10, 0)


def test_config_errors():
    with pytest.raises(ConfigError, match="fov"):
        World([Source.random(8, 8, 0.2, 4)], fov=2)
    with pytest.raises(ConfigError, match="agents"):
        Source.random(4, 4, 0.5, 20)
    with pytest.raises(ConfigError, match="map"):
        Source.parse("random:40by40:0.3", 8)
    with pytest.raises(ConfigError, match="mode"):
        World([Source.training(4)], mode="eval")
    with pytest.raises(ConfigError, match="winner"):
        small_world().negotiate("best")


def test_nan_probs_name_the_agent():
    w = small_world(envs=2, agents=4)
    probs = np.full((8, 5), 0.2, np.float32)
    probs[6, 2] = np.nan
    with pytest.raises(ValueError, match=r"`probs`\[6\]: action 2 has probability NaN"):
        w.intend(probs, True)


# -- instances -------------------------------------------------------------------------


def corridor(starts, goals) -> Instance:
    blocked = np.zeros((3, 3), np.uint8)
    return Instance.from_arrays(blocked, np.array(starts), np.array(goals))


def test_from_arrays_validates():
    blocked = np.zeros((3, 3), bool)
    blocked[1, 1] = True
    with pytest.raises(ShapeError, match="obstacle"):
        Instance.from_arrays(blocked, [[1, 1]], [[0, 0]])
    with pytest.raises(ShapeError, match=r"`starts`\[0\]: \(row 3, col 0\) is outside"):
        Instance.from_arrays(blocked, [[3, 0]], [[0, 0]])
    with pytest.raises(ShapeError, match="also used by agent 0"):
        Instance.from_arrays(blocked, [[0, 0], [0, 0]], [[2, 2], [0, 2]])
    with pytest.raises(ConfigError, match="starts but"):
        Instance.from_arrays(blocked, [[0, 0]], [[2, 2], [0, 2]])
    with pytest.raises(ShapeError, match=r"shape \(N, 2\)"):
        Instance.from_arrays(blocked, [[0, 0, 0]], [[2, 2, 2]])


def test_instance_round_trip(tmp_path):
    inst = Instance.random(12, 10, 0.25, 6, seed=3, index=7)
    assert (inst.height, inst.width, inst.agents) == (12, 10, 6)
    assert inst.blocked.dtype == np.bool_ and inst.blocked.shape == (12, 10)
    assert inst.starts.dtype == np.int32 and inst.starts.shape == (6, 2)
    assert inst.density == pytest.approx(inst.blocked.mean())
    again = Instance.random(12, 10, 0.25, 6, seed=3, index=7)
    assert np.array_equal(again.starts, inst.starts)  # a pure function of its arguments
    m, s = tmp_path / "a.map", tmp_path / "a.scen"
    inst.write(str(m), str(s))
    assert m.read_text() == inst.to_map()
    assert s.read_text() == inst.to_scen("a.map")
    back = Instance.from_files(str(m), str(s))
    for attr in ("blocked", "starts", "goals"):
        assert np.array_equal(getattr(back, attr), getattr(inst, attr))
    h, w, blocked = _core.read_map(str(m))
    assert (h, w) == (12, 10) and np.array_equal(blocked, inst.blocked)


def test_sources():
    assert Source.training(8).agents == 8 and Source.training(8).map_shape is None
    src = Source.random(20, 30, 0.1, 5, placement="independent")
    assert src.map_shape == (20, 30)
    inst = src.instance(0, 4)
    assert inst.agents == 5 and (inst.height, inst.width) == (20, 30)
    lst = Source.instances([inst, src.instance(0, 5)])
    assert lst.agents == 5 and lst.map_shape == (20, 30)
    with pytest.raises(ConfigError, match="empty"):
        Source.instances([])
    with pytest.raises(ConfigError, match="agents"):
        Source.instances([inst, Instance.random(8, 8, 0.0, 2, 0, 0)])


# -- negotiation round trip --------------------------------------------------------------


def test_python_winners_are_applied():
    inst = corridor([[1, 0], [1, 2]], [[1, 2], [1, 0]])
    w = World([Source.instances([inst])], mode="train")
    a = w.num_agents
    env, members, kind, cell = (
        np.zeros(a, np.int32),
        np.zeros((a, 5), np.int32),
        np.zeros(a, np.int32),
        np.zeros(a, np.int32),
    )
    probs = np.zeros((a, 5), np.float32)
    probs[0, 4] = 1.0  # agent 0 right, into (1, 1)
    probs[1, 3] = 1.0  # agent 1 left, into (1, 1)
    pos, dones = np.zeros((a, 2), np.int32), np.zeros(1, np.uint8)
    for winner, expect in ((0, [[1, 1], [1, 2]]), (1, [[1, 0], [1, 1]])):
        w.reset(0)
        w.intend(probs, False)
        n = w.conflict_sets(env, members, kind, cell)
        assert n == 1
        assert members[0].tolist() == [0, 1, -1, -1, -1]
        assert (env[0], kind[0], cell[0]) == (0, 0, 1 * 3 + 1)
        w.resolve(np.array([winner], np.int32))
        assert w.conflict_sets(env, members, kind, cell) == 0
        w.step(None, dones)
        w.positions(pos)
        assert pos.tolist() == expect


def test_bad_winners_name_winners():
    inst = corridor([[1, 0], [1, 2]], [[1, 2], [1, 0]])
    w = World([Source.instances([inst])], mode="train")
    a = w.num_agents
    probs = np.zeros((a, 5), np.float32)
    probs[0, 4] = probs[1, 3] = 1.0
    w.reset(0)
    w.intend(probs, False)
    n = w.conflict_sets(
        np.zeros(a, np.int32),
        np.zeros((a, 5), np.int32),
        np.zeros(a, np.int32),
        np.zeros(a, np.int32),
    )
    assert n == 1
    msg = r"`winners`\[0\]: winner index 2 but conflict set 0 has 2"
    with pytest.raises(ShapeError, match=msg):
        w.resolve(np.array([2], np.int32))
    with pytest.raises(ValueError, match=r"`winners`\[0\]: winner index 7 is not a member index"):
        w.resolve(np.array([7], np.int32))
    with pytest.raises(ShapeError, match=r"`winners` must have shape \(1,\), got \(2,\)"):
        w.resolve(np.array([0, 1], np.int32))
    with pytest.raises(ShapeError, match="unfinished"):
        w.step(None, np.zeros(1, np.uint8))
    w.resolve(np.array([1], np.int32))  # the failed calls left the round pending, intact
    w.step(None, np.zeros(1, np.uint8))


def test_world_properties():
    w = World([Source.random(8, 8, 0.2, 3), Source.random(9, 9, 0.2, 5)], fov=5, max_steps=99)
    assert (w.num_envs, w.num_agents, w.fov, w.max_steps, w.mode) == (2, 8, 5, 99, "test")
    assert w.obs_shape == (8, 8, 5, 5)
    assert w.agent_offsets.dtype == np.int64 and w.agent_offsets.tolist() == [0, 3, 8]
    assert w.threads >= 1
    w.reset(1)
    act = np.zeros(2, np.uint8)
    w.active(act)
    assert act.tolist() == [1, 1]
    assert w.instance(1).agents == 5
    with pytest.raises(IndexError):
        w.instance(2)
    cols = w.take_episodes()
    assert (
        list(cols)
        == (
            "env episode agents solved on_goal steps moves collisions conflict_sets decisions "
            "rounds resamples fallbacks reward lifelong goals_reached"
        ).split()
    )


def test_stubtest_passes():
    r = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "dpcn._core"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stdout + r.stderr
