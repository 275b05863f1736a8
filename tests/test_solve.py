"""`dpcn solve` / `dpcn validate`: plans, LaCAM3 result files, the bound checker, animation,
and `dpcn eval --map/--scen/--agents`."""

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from dpcn import _core
from dpcn.cli import main
from dpcn.eval.suites import default_maps_dir
from dpcn.solution import (
    SolutionFormatError,
    costs,
    make_header,
    read_solution,
    write_solution,
)

MAPS = default_maps_dir()
ROOM = MAPS / "room-32-32-4.map" if MAPS else None
ROOM_SCEN = MAPS / "room-32-32-4-random-1.scen" if MAPS else None
needs_room = pytest.mark.skipif(
    ROOM is None or not ROOM.is_file() or not ROOM_SCEN.is_file(),
    reason="MovingAI room-32-32-4 (.map + -random-1.scen) not found: set DPCN_MAPS or "
    "put the benchmark in ../shared/mapf-benchmark",
)


def write_instance(tmp_path, inst, name="inst"):
    m, s = tmp_path / f"{name}.map", tmp_path / f"{name}-random-1.scen"
    inst.write(str(m), str(s))
    return m, s


def solve_cli(tmp_path, m, s, agents, *extra):
    out, js = tmp_path / "sol.txt", tmp_path / "sol.json"
    rc = main(
        ["solve", "--map", str(m), "--scen", str(s), "--agents", str(agents)]
        + ["--out", str(out), "--json", str(js), *extra]
    )
    return rc, out, json.loads(js.read_text())


def validate_cli(m, s, agents, sol):
    return main(["validate", "--map", str(m), "--scen", str(s), "--agents", str(agents), str(sol)])


@pytest.mark.parametrize(
    "planner,size,density,agents",
    [("greedy", 12, 0.0, 6), ("expert", 16, 0.2, 12), ("dpcn", 10, 0.15, 5)],
)
def test_solve_then_validate_round_trip(tmp_path, planner, size, density, agents):
    inst = _core.Instance.random(size, size, density, agents, seed=5, index=1)
    m, s = write_instance(tmp_path, inst)
    rc, out, js = solve_cli(tmp_path, m, s, agents, "--planner", planner)
    assert rc == (0 if js["solved"] else 1)
    assert set(js) >= {
        "solved", "el", "tm", "soc", "el_lb", "soc_lb", "el_over_lb", "wall_s",
        "planner", "map", "scen", "agents",
    }  # fmt: skip
    sol = read_solution(out)
    assert sol.makespan == js["el"] == sol.header["makespan"]
    assert sol.header["soc"] == js["soc"] and sol.header["agents"] == agents
    assert js["el_lb"] <= js["el"] and js["soc_lb"] <= js["soc"]
    if js["solved"]:
        assert validate_cli(m, s, agents, out) == 0
    # The plan's first line is the scen's starts, as (x, y) = (col, row).
    first = read_solution(out).paths[0]
    np.testing.assert_array_equal(first, inst.starts)


def test_policy_is_an_alias_of_planner(tmp_path):
    inst = _core.Instance.random(10, 10, 0.1, 4, seed=1, index=0)
    m, s = write_instance(tmp_path, inst)
    _, _, a = solve_cli(tmp_path, m, s, 4, "--policy", "greedy")
    _, _, b = solve_cli(tmp_path, m, s, 4, "--planner", "greedy")
    assert a["planner"]["name"] == b["planner"]["name"] == "greedy+max-id" and a["el"] == b["el"]


def test_unsolved_run_says_how_many_agents_are_off_and_points_at_the_shields(tmp_path, capsys):
    inst = _core.Instance.random(16, 16, 0.2, 12, seed=3, index=0)
    m, s = write_instance(tmp_path, inst)
    rc, out, js = solve_cli(tmp_path, m, s, 12, "--planner", "dpcn", "--max-steps", "2")
    assert rc == 1 and not js["solved"]
    last = read_solution(out).paths[-1]
    assert js["on_goal"] == int(np.all(last == inst.goals, axis=1).sum())
    off = js["agents"] - js["on_goal"]
    assert off >= 1
    out = capsys.readouterr().out
    assert f"{off} agent(s) off their goals" in out and "--shield lacam" in out
    # no network to keep (greedy): no hint; solved: all on goal, no hint
    solve_cli(tmp_path, m, s, 12, "--planner", "greedy", "--max-steps", "2")
    assert "off their goals" not in capsys.readouterr().out
    rc, _, js = solve_cli(tmp_path, m, s, 12, "--planner", "expert")
    assert js["solved"] and js["on_goal"] == 12
    assert "off their goals" not in capsys.readouterr().out


def unsolvable(case: str) -> tuple[_core.Instance, int]:
    """Two agents swapping the ends of a corridor, or three on a 2x2 block where two must
    trade places: no plan exists."""
    if case == "corridor":
        blocked, starts, goals = np.zeros((1, 300), bool), [[0, 0], [0, 299]], [[0, 299], [0, 0]]
    else:
        blocked = np.zeros((2, 2), bool)
        starts, goals = [[0, 0], [0, 1], [1, 1]], [[0, 1], [0, 0], [1, 1]]
    return _core.Instance.from_arrays(blocked, starts, goals), len(starts)


@pytest.mark.parametrize("case", ["corridor", "block"])
@pytest.mark.parametrize("shield", [None, "lacam"])
def test_lacam_without_a_plan_ends_on_its_budget_not_at_a_step_limit(
    tmp_path, capsys, case, shield
):
    if shield and not (Path(__file__).parents[1] / "python/dpcn/checkpoints").is_dir():
        pytest.skip("the LaCAM shield needs the shipped intention network")
    inst, n = unsolvable(case)
    m, s = write_instance(tmp_path, inst)
    planner = ["--planner", "lacam"] if shield is None else ["--shield", "lacam"]
    rc, _, js = solve_cli(tmp_path, m, s, n, *planner, "--lacam-seconds", "0.3")
    assert rc == 1 and not js["solved"]
    # One budget for the whole solve: it ends after the first timestep (everybody
    # stayed), where a step limit of its own would have let it run on.
    assert js["el"] == 1 and js["tm"] == 0
    assert "no solution within the budget" in capsys.readouterr().out


def test_lacam_has_no_step_limit_of_its_own_and_says_when_one_cut_it():
    from dpcn.solve import NO_STEP_LIMIT, solve

    inst = _core.Instance.random(12, 12, 0.2, 10, seed=2, index=0)
    res = solve(inst, "lacam")
    assert res.solved and res.max_steps == NO_STEP_LIMIT and res.lacam_end == "solved"
    assert solve(inst, "expert").max_steps == 256 and solve(inst, "expert").lacam_end is None
    cut = solve(inst, "lacam", max_steps=2)
    assert not cut.solved and cut.el == 2 and cut.lacam_end == "step-limit"


def test_refined_solve_records_its_first_and_final_solution(tmp_path):
    from dpcn.solve import solve

    inst = _core.Instance.random(10, 10, 0.2, 24, seed=3, index=0)
    budget = {"lacam_seconds": 0.0, "lacam_nodes": 4000}
    plain = solve(inst, "lacam", **budget)
    res = solve(inst, "lacam", lacam_refine=True, **budget)
    for r in (plain, res):
        assert r.solved
        inst.validate_solution(r.paths)
        # The plan followed is the plan returned: its sum of costs is the episode's.
        assert r.lacam_solution["final_solution_soc"] == r.soc
    first = plain.lacam_solution
    assert first["first_solution_soc"] == first["final_solution_soc"]
    sol = res.lacam_solution
    assert sol["final_solution_soc"] < sol["first_solution_soc"], sol
    assert 0 <= sol["first_solution_s"] <= sol["final_solution_s"]
    assert solve(inst, "expert").lacam_solution is None
    # The JSON carries them; a node budget makes the refined plan a function of the seed.
    m, s = write_instance(tmp_path, inst)
    flags = ("--planner", "lacam", "--lacam-refine", "--lacam-seconds", "0", "--lacam-nodes")
    rc, _, js = solve_cli(tmp_path, m, s, 24, *flags, "4000")
    assert rc == 0 and js["soc"] == res.soc == js["final_solution_soc"]
    assert js["first_solution_soc"] == sol["first_solution_soc"]
    # The nodes of that search: what the node budget counts, within it.
    assert 0 < js["lacam_nodes_searched"] <= 4000, js["lacam_nodes_searched"]
    assert res.lacam_nodes_searched and plain.lacam_nodes_searched
    assert solve(inst, "expert").lacam_nodes_searched is None


def test_refiners_under_a_node_budget_are_reproducible_at_one_and_two_threads(tmp_path):
    from dpcn.solution import read_solution

    inst = _core.Instance.random(12, 12, 0.2, 32, seed=4, index=0)
    m, s = write_instance(tmp_path, inst)
    flags = ("--planner", "lacam", "--lacam-refine", "--lacam-seconds", "0")
    flags += ("--lacam-nodes", "3000", "--quiet")

    def run(*extra):
        rc, out, js = solve_cli(tmp_path, m, s, 32, *flags, *extra)
        assert rc == 0 and js["solved"]
        return js, read_solution(out).paths

    got = {}
    for threads in (1, 2):
        for refiners in ("0", "2"):
            js, paths = run("--threads", str(threads), "--lacam-refiners", refiners)
            again, paths_again = run("--threads", str(threads), "--lacam-refiners", refiners)
            assert js["threads"] == threads
            assert again["soc"] == js["soc"]
            np.testing.assert_array_equal(paths, paths_again)
            got[threads, refiners] = js, paths
    # Under a node budget alone the default runs one refiner at any thread count, and
    # a pinned count gives the same plan at any thread count: the plan never depends
    # on the threads.
    for refiners in ("0", "2"):
        assert got[1, refiners][0]["soc"] == got[2, refiners][0]["soc"]
        np.testing.assert_array_equal(got[1, refiners][1], got[2, refiners][1])
    # Refiner 0 of two is the one refiner: two never do worse.
    assert got[1, "2"][0]["soc"] <= got[1, "0"][0]["soc"]


def test_native_planner_plans_the_same_at_one_and_two_threads():
    # More agents than one block of the network's rows (ROW_BLOCK = 256): at two
    # threads the blocks go across the pool, and the plan must not change.
    from dpcn.solve import solve

    inst = _core.Instance.random(30, 30, 0.1, 300, seed=2, index=0)
    one = solve(inst, None, max_steps=6, threads=1)
    two = solve(inst, None, max_steps=6, threads=2)
    assert one.engine_used == "native" and (one.threads, two.threads) == (1, 2)
    np.testing.assert_array_equal(one.paths, two.paths)


def test_unknown_planner_fails_clearly(tmp_path, capsys):
    inst = _core.Instance.random(10, 10, 0.1, 4, seed=1, index=0)
    m, s = write_instance(tmp_path, inst)
    rc = main(["solve", "--map", str(m), "--scen", str(s), "--agents", "4", "--planner", "x"])
    assert rc == 2 and "dpcn solve: error: unknown --policy 'x'" in capsys.readouterr().err


def test_play_soc_matches_the_recorded_plan():
    from dpcn.eval.planner import RunOptions, make_policy
    from dpcn.eval.runner import make_env, play

    inst = _core.Instance.random(16, 16, 0.2, 10, seed=9, index=0)
    opt = RunOptions(suite="t", policy="greedy", winner="max-id")
    env = make_env([inst], 10, 256, opt, 1)
    played = play(env, 1, make_policy(opt, env), "max-id", opt, 0, 256, record=True)
    assert played.rows[0]["solved"]
    assert played.paths.shape == (played.rows[0]["steps"] + 1, 10, 2)
    assert played.soc[0] == costs(played.paths, inst.goals).sum()
    inst.validate_solution(played.paths)


def test_recorded_frames_and_goal_changes_stack_to_every_timestep():
    from dpcn.eval.runner import Frames, goal_timesteps

    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 50, (7, 2), dtype=np.int32) for _ in range(9)]
    want = np.stack(frames)
    # blocks of 1, 2 and 4 frames (the last one partly used), and one block for all
    for block_bytes in (frames[0].nbytes, 2 * frames[0].nbytes, 4 * frames[0].nbytes, 1 << 20):
        rec = Frames(frames[0], block_bytes)
        for f in frames[1:]:
            rec.append(f)
        got = rec.stack()
        assert got.dtype == np.int32 and np.array_equal(got, want), block_bytes
    # goals that change at timesteps 3 and 7 of 9
    goals = [rng.integers(0, 50, (7, 2), dtype=np.int32) for _ in range(3)]
    full = np.stack([goals[0]] * 3 + [goals[1]] * 4 + [goals[2]] * 2)
    stacked = goal_timesteps([(0, goals[0]), (3, goals[1]), (7, goals[2])], 9)
    assert np.array_equal(stacked, full)
    # goals that never change: one frame seen at every timestep
    one = goal_timesteps([(0, goals[0])], 9)
    assert one.shape == (9, 7, 2) and np.array_equal(one, np.stack([goals[0]] * 9))


def test_lower_bounds_are_read_from_the_fields_dense_or_lazy_one_shot_or_lifelong():
    """The lower bounds come from the env's own fields at the episode's start (no second
    search per agent); they must equal the instance's BFS distances in every mode."""
    from dpcn.solve import solve

    inst = _core.Instance.random(32, 32, 0.25, 60, seed=4, index=0)
    d = np.asarray(inst.distances())
    want = (int(d.max()), int(d.sum()))
    assert want[1] > 60  # the agents start away from their goals
    for kw in ({}, {"dist_memory": 150_000}, {"lifelong": True, "max_steps": 20}):
        r = solve(inst, "expert", **kw)
        if "dist_memory" in kw:
            assert r.dist_fields["lazy"] is True
        assert (r.el_lb, r.soc_lb) == want, kw


def test_costs_follow_lacam3():
    goals = np.array([[0, 2], [1, 1]])
    paths = np.array(
        [
            [[0, 0], [1, 1]],
            [[0, 1], [1, 0]],  # agent 1 leaves its goal at t=1 ...
            [[0, 2], [1, 1]],  # ... and is back at t=2
            [[0, 2], [1, 1]],
        ]
    )
    np.testing.assert_array_equal(costs(paths, goals), [2, 2])


# --- corrupted solutions ------------------------------------------------------------------


def hand_instance(tmp_path, blocked, starts, goals):
    inst = _core.Instance.from_arrays(np.array(blocked, bool), starts, goals)
    return inst, *write_instance(tmp_path, inst, "hand")


def write_plan(tmp_path, inst, plan, name="bad.txt"):
    plan = np.array(plan, np.int32)
    path = tmp_path / name
    hdr = make_header(
        inst, plan, map_file="hand.map", solver="test", solved=True, comp_time_ms=0, seed=0
    )
    write_solution(path, plan, hdr, inst)
    return path


def check_rejected(capsys, tmp_path, inst, m, s, plan, pattern):
    sol = write_plan(tmp_path, inst, plan)
    assert validate_cli(m, s, inst.agents, sol) == 1
    out = " ".join(capsys.readouterr().out.split())
    assert re.search(pattern, out), out


def test_valid_detour_accepted_and_swap_rejected(tmp_path, capsys):
    free = [[0, 0], [0, 0]]
    inst, m, s = hand_instance(tmp_path, free, [[1, 0], [1, 1]], [[1, 1], [1, 0]])
    ok = [
        [[1, 0], [1, 1]],
        [[0, 0], [1, 1]],
        [[0, 0], [1, 0]],
        [[0, 1], [1, 0]],
        [[1, 1], [1, 0]],
    ]
    assert validate_cli(m, s, 2, write_plan(tmp_path, inst, ok, "ok.txt")) == 0
    capsys.readouterr()
    swap = [[[1, 0], [1, 1]], [[1, 1], [1, 0]]]
    check_rejected(
        capsys, tmp_path, inst, m, s, swap, r"swap collision of agents 0 and 1 at timestep 1"
    )


def test_jump_obstacle_vertex_goal_start_rejected(tmp_path, capsys):
    blocked = [[0, 0, 0], [0, 1, 0], [0, 0, 0]]
    inst, m, s = hand_instance(tmp_path, blocked, [[0, 0], [2, 0]], [[0, 2], [2, 2]])
    good = [[[0, 0], [2, 0]], [[0, 1], [2, 1]], [[0, 2], [2, 2]]]
    assert validate_cli(m, s, 2, write_plan(tmp_path, inst, good, "good.txt")) == 0
    capsys.readouterr()
    jump = [[[0, 0], [2, 0]], [[0, 2], [2, 1]], [[0, 2], [2, 2]]]
    check_rejected(capsys, tmp_path, inst, m, s, jump, r"agent 0 jumps .* at timestep 1")
    obstacle = [[[0, 0], [2, 0]], [[0, 1], [2, 1]], [[0, 2], [1, 1]]]
    check_rejected(
        capsys, tmp_path, inst, m, s, obstacle, r"agent 1 is on an obstacle .* at timestep 2"
    )
    vertex = [[[0, 0], [2, 0]], [[1, 0], [1, 0]]]
    check_rejected(
        capsys, tmp_path, inst, m, s, vertex, r"vertex collision of agents 0 and 1 at timestep 1"
    )
    wrong_goal = [[[0, 0], [2, 0]], [[0, 1], [2, 1]], [[0, 2], [2, 1]]]
    check_rejected(
        capsys,
        tmp_path,
        inst,
        m,
        s,
        wrong_goal,
        r"agent 1 is not at its goal at the last timestep 2",
    )
    wrong_start = [[[0, 0], [2, 1]], [[0, 1], [2, 2]]]
    check_rejected(
        capsys, tmp_path, inst, m, s, wrong_start, r"agent 1 is not at its start at timestep 0"
    )
    off_map = [[[0, 0], [2, 0]], [[-1, 0], [2, 1]]]
    check_rejected(
        capsys,
        tmp_path,
        inst,
        m,
        s,
        off_map,
        r"bad\.txt:17: agent 0 is off the map at timestep 1: \(x,y\) = \(0,-1\)",
    )


def test_header_that_lies_is_rejected(tmp_path, capsys):
    inst, m, s = hand_instance(tmp_path, [[0, 0, 0]], [[0, 0]], [[0, 2]])
    sol = write_plan(tmp_path, inst, [[[0, 0]], [[0, 1]], [[0, 2]]])
    text = sol.read_text().replace("makespan=2\n", "makespan=1\n")
    sol.write_text(text)
    assert validate_cli(m, s, 1, sol) == 1
    assert "header makespan=1 but the plan has 2" in capsys.readouterr().out


def test_reader_takes_lacam3_files_and_names_bad_lines(tmp_path):
    # As LaCAM3 writes it: its planner's message line, x = column, y = row.
    text = (
        "agents=2\nmap_file=x.map\nsolver=planner\nsolved=1\nsoc=3\nsoc_lb=3\nmakespan=2\n"
        "makespan_lb=2\nsum_of_loss=3\nsum_of_loss_lb=3\ncomp_time=1\nseed=0\n"
        "checkpoints=-1\nlacam3 planner message\nstarts=(0,0),(3,1),\ngoals=(2,0),(3,0),\n"
        "solution=\n0:(0,0),(3,1),\n1:(1,0),(3,0),\n2:(2,0),(3,0),\n"
    )
    p = tmp_path / "result.txt"
    p.write_text(text)
    sol = read_solution(p)
    assert sol.header["solver"] == "planner" and sol.header["checkpoints"] == -1
    np.testing.assert_array_equal(sol.paths[1], [[0, 1], [0, 3]])  # (row, col)
    # A written copy reads back the same.
    write_solution(tmp_path / "copy.txt", sol.paths, sol.header)
    again = read_solution(tmp_path / "copy.txt")
    np.testing.assert_array_equal(again.paths, sol.paths)
    assert again.header == sol.header
    p.write_text(text.replace("1:(1,0),(3,0),", "5:(1,0),(3,0),"))
    with pytest.raises(SolutionFormatError, match=r"result\.txt:19: timestep 5, expected 1"):
        read_solution(p)
    p.write_text("agents=2\n")
    with pytest.raises(SolutionFormatError, match="no 'solution=' line"):
        read_solution(p)


# --- animation ------------------------------------------------------------------------------


def test_animation_gif_and_svg_cover_the_episode(tmp_path):
    from PIL import Image

    inst = _core.Instance.random(12, 12, 0.2, 6, seed=2, index=0)
    m, s = write_instance(tmp_path, inst)
    gif = tmp_path / "ep.gif"
    rc, out, js = solve_cli(tmp_path, m, s, 6, "--planner", "greedy", "--animate", str(gif))
    with Image.open(gif) as im:
        assert im.n_frames == js["el"] + 1
    svg = tmp_path / "ep.svg"
    _, out, js = solve_cli(
        tmp_path, m, s, 6, "--planner", "greedy", "--animate", str(svg), "--trails"
    )
    paths = read_solution(out).paths
    steps = len(paths)
    root = ET.parse(svg).getroot()
    ns = "{http://www.w3.org/2000/svg}"
    circles = root.findall(f"{ns}circle")
    assert len(circles) == 6
    assert len(root.findall(f"{ns}polyline")) == 6
    assert len(root.findall(f"{ns}text")) == steps  # one counter per timestep
    # Play the SMIL keyframes back: at t / steps of the loop, agent i is on paths[t, i].
    for i, c in enumerate(circles):
        x0, y0 = float(c.get("cx")), float(c.get("cy"))
        a = c.find(f"{ns}animateTransform")
        if a is None:
            assert (paths[:, i] == paths[0, i]).all()
            continue
        keys = [float(k) for k in a.get("keyTimes").split(";")]
        vals = np.array([[float(v) for v in p.split()] for p in a.get("values").split(";")])
        assert keys[0] == 0 and keys[-1] == 1 and len(keys) == len(vals)
        f = np.arange(steps) / steps
        x = x0 + np.interp(f, keys, vals[:, 0]) - 0.5
        y = y0 + np.interp(f, keys, vals[:, 1]) - 0.5
        np.testing.assert_allclose(np.stack([y, x], 1), paths[:, i], atol=1e-3)


def test_animate_rejects_other_suffixes(tmp_path, capsys):
    inst = _core.Instance.random(8, 8, 0.0, 2, seed=0, index=0)
    m, s = write_instance(tmp_path, inst)
    rc = main(["solve", "--map", str(m), "--scen", str(s), "--agents", "2", "--animate", "x.mp4"])
    err = capsys.readouterr().err
    assert rc == 2 and "dpcn solve: error: --animate x.mp4: expected .svg or .gif" in err


# --- the end-to-end check on room-32-32-4 -------------------------------------------------


@needs_room
def test_room_30_agents_full_planner(tmp_path):
    from PIL import Image

    gif = tmp_path / "room.gif"
    rc, out, js = solve_cli(tmp_path, ROOM, ROOM_SCEN, 30, "--animate", str(gif))
    assert js["planner"]["name"] == "learned+pnse"
    assert rc == 0 and js["solved"]
    assert read_solution(out).makespan == js["el"]
    assert validate_cli(ROOM, ROOM_SCEN, 30, out) == 0
    with Image.open(gif) as im:
        assert im.n_frames == js["el"] + 1


# --- dpcn eval on any map -------------------------------------------------------------------


def scen_files(tmp_path, numbers, kind="even", agents=12):
    inst = _core.Instance.random(16, 16, 0.2, 1, seed=4, index=0)
    m = tmp_path / "mymap.map"
    m.write_text(inst.to_map())
    src = _core.Source.from_map(str(m), agents, max(numbers), 1)
    for k in numbers:
        (tmp_path / f"mymap-{kind}-{k}.scen").write_text(
            src.instance(1, k - 1).to_scen("mymap.map")
        )
    return m


def test_eval_on_own_map_with_a_scen_glob(tmp_path):
    from dpcn.eval.results import validate

    m = scen_files(tmp_path, [1, 2, 10])
    js = tmp_path / "r.json"
    rc = main(
        ["eval", "--map", str(m), "--scen", str(tmp_path / "mymap-even-*.scen")]
        + ["--agents", "4,8", "--policy", "greedy", "--quiet", "--json", str(js)]
    )
    assert rc == 0
    result = json.loads(js.read_text())
    assert validate(result) == []
    assert [s["setting"] for s in result["settings"]] == ["mymap_4a", "mymap_8a"]
    for s in result["settings"]:
        assert s["kind"] == "files" and s["instances"] == 3
        scens = [r["scen"] for r in s["per_instance"]]
        assert scens == ["mymap-even-1.scen", "mymap-even-2.scen", "mymap-even-10.scen"]
        assert all(
            r["map"] == "mymap.map" and r["scen_rows"] == s["agents"] for r in s["per_instance"]
        )
        assert all(r["el_lb"] <= r["steps"] for r in s["per_instance"])
        assert s["el_over_lb"] is not None and s["el_over_lb"] >= 1
        assert s["soc_lb"] is not None and s["soc"] >= s["soc_lb"]


def test_eval_own_map_options_go_together(tmp_path, capsys):
    m = scen_files(tmp_path, [1])
    rc = main(["eval", "--map", str(m), "--agents", "4", "--quiet"])
    assert rc == 2 and "go together" in capsys.readouterr().err
    rc = main(["eval", "--map", str(m), "--scen", str(tmp_path / "nope-*.scen"), "--agents", "4"])
    assert rc == 2 and "matches no file" in capsys.readouterr().err


def test_benchmark_loader_takes_even_scens_and_any_map(tmp_path):
    from dpcn.eval.suites import benchmark_setting, instance_files

    scen_files(tmp_path, [1, 2])
    s = benchmark_setting("mymap", 16, 16, 256, 5)
    s = type(s)(**{**s.__dict__, "instances": 2})
    files = instance_files(s, tmp_path)
    assert [Path(f).name for _, f in files] == ["mymap-even-1.scen", "mymap-even-2.scen"]


def test_native_solve_and_eval_do_not_import_torch(tmp_path):
    """The native planner runs without torch (the native engine's memory target: torch's import
    alone is about 0.5 GB resident), so `dpcn solve` and `dpcn eval --json` with
    `--engine native` must not load it; the results still record torch's version."""
    import subprocess
    import sys

    inst = _core.Instance.random(12, 12, 0.1, 6, seed=2, index=1)
    m, s = write_instance(tmp_path, inst)
    js = tmp_path / "r.json"
    common = f"'--map', {str(m)!r}, '--scen', {str(s)!r}, '--agents', '6', '--engine', 'native'"
    code = (
        "import sys; from dpcn.cli import main; "
        f"rc = main(['solve', {common}, '--quiet']); "
        f"rc2 = main(['eval', {common}, '--quiet', '--json', {str(js)!r}]); "
        "print('torch' in sys.modules, rc, rc2)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    torch_loaded, rc, rc2 = out.stdout.split()[-3:]
    assert rc in ("0", "1") and rc2 == "0" and torch_loaded == "False", out.stdout
    assert json.loads(js.read_text())["config"]["versions"]["torch"]


def test_a_gif_without_matplotlib_is_refused_before_the_solve(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "matplotlib" else real(name, *a),
    )
    inst = _core.Instance.random(8, 8, 0.0, 3, seed=1, index=0)
    m, s = write_instance(tmp_path, inst)
    js = tmp_path / "out.json"
    rc = main(
        ["solve", "--map", str(m), "--scen", str(s), "--agents", "3", "--planner", "greedy"]
        + ["--json", str(js), "--animate", str(tmp_path / "a.gif"), "--quiet"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'dpcn[plot]'" in err, err
    assert not js.exists()  # refused before the solve, not after it


def test_validate_warns_when_the_plan_was_made_on_another_map(tmp_path, capsys):
    inst = _core.Instance.random(8, 8, 0.0, 3, seed=2, index=0)
    m, s = write_instance(tmp_path, inst)
    rc, out, _ = solve_cli(tmp_path, m, s, 3, "--planner", "lacam")
    assert rc == 0
    capsys.readouterr()
    assert validate_cli(m, s, 3, out) == 0
    assert "warning" not in capsys.readouterr().err
    other = tmp_path / "renamed.map"
    other.write_text(m.read_text())
    assert validate_cli(other, s, 3, out) == 0  # still valid: the map is the same
    err = capsys.readouterr().err
    assert "map_file=inst.map" in err and "--map is renamed.map" in err, err


def _fsize_limit(limit: int):
    import resource

    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


def _solve_proc(tmp_path, limit: int, *flags: str):
    import subprocess
    import sys

    inst = _core.Instance.random(12, 12, 0.1, 6, seed=5, index=1)
    m, s = write_instance(tmp_path, inst)
    argv = ["solve", "--map", str(m), "--scen", str(s), "--agents", "6", "--planner", "expert"]
    return subprocess.run(
        [sys.executable, "-m", "dpcn.cli", *argv, *flags],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_fsize_limit(limit),
    )


@pytest.mark.parametrize("flag,name", [("--out", "sol.txt"), ("--animate", "a.svg")])
def test_outputs_past_the_file_size_limit_keep_the_old_file_and_name_it(tmp_path, flag, name):
    # Room for the lock (a hundred bytes), not for the plan or the picture.
    target = tmp_path / name
    target.write_text("old\n")
    r = _solve_proc(tmp_path, 600, flag, str(target))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert f"dpcn solve: error: {target}: file too large" in r.stderr, r.stderr
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert not (tmp_path / (name + ".lock")).exists()


def test_a_lock_that_cannot_be_written_is_named_and_not_left_behind(tmp_path):
    js = tmp_path / "r.json"
    r = _solve_proc(tmp_path, 0, "--json", str(js))
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"{js}.lock: cannot write the lock (file too large)" in r.stderr, r.stderr
    assert not js.exists() and not (tmp_path / "r.json.lock").exists()


def test_a_second_solve_on_the_same_output_is_refused(tmp_path, capsys):
    from dpcn.atomic import file_lock

    inst = _core.Instance.random(12, 12, 0.1, 6, seed=5, index=1)
    m, s = write_instance(tmp_path, inst)
    js = tmp_path / "r.json"
    js.write_text("first\n")
    with file_lock(js):  # the first run, still writing
        rc = main(["solve", "--map", str(m), "--scen", str(s), "--agents", "6", "--json", str(js)])
    err = capsys.readouterr().err
    assert rc == 2 and "is being written by another dpcn run" in err, err
    assert js.read_text() == "first\n"
    assert not (tmp_path / "r.json.lock").exists()
    rc = main(["solve", "--map", str(m), "--scen", str(s), "--agents", "6", "--json", str(js)])
    assert rc in (0, 1) and json.loads(js.read_text())["agents"] == 6
    assert not (tmp_path / "r.json.lock").exists()
