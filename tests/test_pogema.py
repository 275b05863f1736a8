"""The POGEMA benchmark: the loader against POGEMA itself (its own generator, and a committed
digest of its instances), the published results against the loader's instances, POGEMA's
counts of SoC and makespan, the suites, and clear errors on bad files."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dpcn import _core
from dpcn.eval import EvalError, pogema
from dpcn.eval.published import METHODS, load_method, markdown_tables, pogema_table
from dpcn.eval.results import validate
from dpcn.eval.runner import RunOptions, make_env, make_planner, play, run_setting
from dpcn.eval.suites import get_suite, select_settings

REPO = Path(__file__).resolve().parents[1]
ROOT = pogema.default_dir()
HAVE_FILES = ROOT is not None and (ROOT / "01-random" / "maps.yaml").is_file()
POGEMA_PY = REPO / ".venv-pogema" / "bin" / "python"
DIGEST = REPO / "tests" / "data" / "pogema_digest.json"

needs_files = pytest.mark.skipif(
    not HAVE_FILES, reason="POGEMA benchmark files absent (../shared/pogema-benchmark)"
)


@needs_files
@pytest.mark.parametrize("family", list(pogema.FAMILIES))
def test_loader_matches_the_committed_digest_of_pogemas_instances(family):
    cells = json.loads(DIGEST.read_text())["cells"]
    got = pogema.family_digests(family, ROOT)
    assert set(got) == {k for k in cells if k.startswith(family + "_")}
    for k, v in got.items():
        assert v == cells[k], f"{k}: the loader's instances differ from pogema's"


@needs_files
@pytest.mark.skipif(
    not POGEMA_PY.is_file(),
    reason="no .venv-pogema (bash bench/pogema/setup.sh installs pogema 1.4.0): the "
    "per-instance comparison with pogema itself is skipped; the digest test still runs",
)
def test_loader_matches_pogema_itself_on_every_instance(tmp_path):
    dump = tmp_path / "pogema.json"
    subprocess.run(
        [str(POGEMA_PY), str(REPO / "bench/pogema/instances.py"), str(ROOT), "--dump", str(dump)],
        check=True,
        capture_output=True,
    )
    ref = json.loads(dump.read_text())
    checked = 0
    for family in pogema.FAMILIES:
        loaded = pogema.load_family(family, ROOT)
        for a in loaded.family.agents:
            theirs = ref[f"{family}_{a}a"]
            assert len(theirs) == pogema.INSTANCES
            for (m, s), r in zip(loaded.keys(), theirs, strict=True):
                c = pogema.case(loaded, m, s, a)
                where = f"{family} {a} agents, map {m} seed {s}"
                assert (m, s) == (r["map_name"], r["seed"]), where
                rows = ["".join("#" if b else "." for b in row) for row in c.blocked]
                assert rows == r["blocked"], where
                assert c.starts.tolist() == r["starts"], where
                assert c.goals.tolist() == r["goals"], where
                checked += 1
    assert checked == 22 * pogema.INSTANCES


@needs_files
def test_published_solutions_respect_the_loaders_lower_bounds():
    """Every solved published instance of every method has makespan >= the largest and
    SoC >= the sum of the start-goal distances of the instance as the loader reads it,
    and the bound is met exactly on some: a transposed or shifted reading breaks this."""
    root = str(ROOT.resolve())
    for family in pogema.FAMILIES:
        loaded = pogema.load_family(family, ROOT)
        bounds = {}
        for a in loaded.family.agents:
            for m, s in loaded.keys():
                c = pogema.case(loaded, m, s, a)
                d = np.asarray(_core.Instance.from_arrays(c.blocked, c.starts, c.goals).distances())
                bounds[(m, s, a)] = (int(d.max()), int(d.sum()))
        tight = 0
        for method in METHODS:
            got = load_method(
                root,
                loaded.family.folder,
                method,
                loaded.spec["map_names"][0],
                int(loaded.spec["seeds"][0]),
            )
            if got is None or not got[0]:
                continue  # EPH on the warehouse names no seed: nothing to match
            for key, m in got[0].items():
                if m["CSR"] < 1:
                    continue
                el, soc = bounds[key]
                assert m["makespan"] >= el, (family, method, key)
                assert m["SoC"] >= soc, (family, method, key)
                tight += m["makespan"] == el
        assert tight > 0, family


def pogema_metric(paths, goals):
    """POGEMA's SumOfCostsAndMakespanMetric, replayed on a plan (frames t = 0..T)."""
    n, steps = paths.shape[1], paths.shape[0] - 1
    solve = [None] * n
    for s in range(steps):
        finished = s == steps - 1
        on = np.all(paths[s + 1] == goals, axis=1)
        for i in range(n):
            if solve[i] is None and (on[i] or finished):
                solve[i] = s
            if not on[i] and not finished:
                solve[i] = None
    return sum(solve) + n, max(solve) + 1


@needs_files
@pytest.mark.parametrize("policy,t", [("greedy", 12), ("lacam", 128)])
def test_costs_are_counted_as_pogema_counts_them(policy, t):
    loaded = pogema.load_family("mazes", ROOT)
    c = pogema.case(loaded, *loaded.keys()[3], 24)
    inst = _core.Instance.from_arrays(c.blocked, c.starts, c.goals)
    opt = RunOptions(suite="pogema-mazes", policy=policy, threads=1, envs=1)
    env = make_env([inst], inst.agents, t, opt, 1)
    pol, win = make_planner(opt, env)
    played = play(env, 1, pol, win, opt, 0, t, record=True)
    assert played.rows[0]["solved"] == (policy == "lacam")
    soc, makespan = pogema_metric(played.paths, inst.goals)
    assert tuple(played.costs[0]) == (soc, makespan)
    if policy == "greedy":
        assert makespan == t  # unsolved: agents off their goals cost the horizon


@needs_files
@pytest.mark.skipif(
    not POGEMA_PY.is_file(),
    reason="no .venv-pogema (bash bench/pogema/setup.sh): plans are not replayed in pogema",
)
def test_pogema_replays_dpcn_plans_with_the_same_metrics(tmp_path):
    """dpcn's plans executed inside POGEMA itself: its CSR, ISR, SoC and makespan are the
    ones dpcn records (a solved LaCAM plan, an unsolved greedy one at the horizon)."""
    loaded = pogema.load_family("mazes", ROOT)
    plans, ours = [], []
    for policy, k in (("lacam", 5), ("greedy", 6), ("lacam", 7)):
        c = pogema.case(loaded, *loaded.keys()[k], 32)
        inst = _core.Instance.from_arrays(c.blocked, c.starts, c.goals)
        opt = RunOptions(suite="pogema-mazes", policy=policy, threads=1, envs=1)
        env = make_env([inst], inst.agents, 128, opt, 1)
        pol, win = make_planner(opt, env)
        played = play(env, 1, pol, win, opt, 0, 128, record=True)
        rows = ["".join("#" if b else "." for b in row) for row in c.blocked]
        plans.append(
            {
                "map": rows,
                "starts": c.starts.tolist(),
                "goals": c.goals.tolist(),
                "horizon": 128,
                "paths": played.paths.tolist(),
            }
        )
        r = played.rows[0]
        ours.append((float(r["solved"]), r["on_goal"] / 32, *map(int, played.costs[0])))
    (tmp_path / "plans.json").write_text(json.dumps(plans))
    out = subprocess.run(
        [str(POGEMA_PY), str(REPO / "bench/pogema/replay.py"), str(tmp_path / "plans.json")],
        check=True,
        capture_output=True,
        text=True,
    )
    theirs = [(m["CSR"], m["ISR"], m["SoC"], m["makespan"]) for m in json.loads(out.stdout)]
    assert {o[0] for o in ours} == {0.0, 1.0}  # both kinds of episode
    assert theirs == ours


def test_suites_and_settings():
    for family, f in pogema.FAMILIES.items():
        s = get_suite(f"pogema-{family}")
        assert [x.name for x in s.settings] == [f"{family}_{a}a" for a in f.agents]
        assert all(x.kind == "pogema" and x.instances == 128 for x in s.settings)
        assert all(x.max_steps == f.horizon for x in s.settings)
    assert get_suite("pogema-movingai").setting("movingai_256a").max_steps == 256
    chosen = select_settings(get_suite("pogema-mazes"), ["mazes_64a"], 1000)
    assert [(x.name, x.instances) for x in chosen] == [("mazes_64a", 128)]


def test_missing_directory_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("DPCN_POGEMA", str(tmp_path / "nope"))
    with pytest.raises(EvalError, match=r"POGEMA benchmark directory .*nope.* does not exist"):
        pogema.load_family("mazes")
    (tmp_path / "b" / "02-mazes").mkdir(parents=True)
    with pytest.raises(EvalError, match=r"missing POGEMA file .*maps\.yaml"):
        pogema.load_family("mazes", tmp_path / "b")


def write_family(root, spec, maps):
    folder = root / "02-mazes"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "maps.yaml").write_text(maps)
    (folder / "02-mazes-mapf.yaml").write_text(spec)


def test_bad_files_name_file_line_and_field(tmp_path):
    maps = '"m-0": |-\n  ..#\n  ...\n'
    spec = (
        "environment:\n  collision_system: soft\n  map_name:\n    grid_search: [m-0]\n"
        "  max_episode_steps: 128\n  num_agents:\n    grid_search: [8, 16, 24, 32, 48, 64]\n"
        "  on_target: nothing\n  seed: 0\n"
    )
    write_family(tmp_path / "a", spec.replace("seed: 0", "seed: zero"), maps)
    with pytest.raises(
        EvalError,
        match=r'mapf\.yaml:9: environment\.seed: expected a non-negative integer, got "zero"',
    ):
        pogema.load_family("mazes", tmp_path / "a")
    write_family(tmp_path / "b", spec, maps.replace("...", ".?."))
    with pytest.raises(EvalError, match=r"maps\.yaml:3: map \"m-0\": unsupported map character"):
        pogema.load_family("mazes", tmp_path / "b")
    write_family(tmp_path / "c", spec.replace("48, 64", "48"), maps)
    with pytest.raises(EvalError, match=r"num_agents .* the mazes suite expects"):
        pogema.load_family("mazes", tmp_path / "c")
    write_family(tmp_path / "d", spec.replace("[m-0]", "[m-1]"), maps)
    with pytest.raises(EvalError, match=r"map_name 'm-1' is not in"):
        pogema.load_family("mazes", tmp_path / "d")
    with pytest.raises(_core.MapFormatError, match=r"x\.yaml:1: .*block sequences"):
        p = tmp_path / "x.yaml"
        p.write_text("- a\n")
        _core.read_pogema_spec(p)


def test_deep_nesting_and_huge_integers_are_clear_errors(tmp_path):
    """A flow list 100,000 deep appended to maps.yaml used to overflow the reader's
    stack (SIGSEGV, through `dpcn eval` too); integers from 2^63 up came back negative."""
    maps = '"m-0": |-\n  ..#\n  ...\n'
    deep = tmp_path / "maps.yaml"
    deep.write_text(maps + "deep: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(_core.MapFormatError, match=r"maps\.yaml:4: deep: nested more than 64"):
        _core.read_pogema_maps(deep)
    spec = (
        "environment:\n  collision_system: soft\n  map_name: m-0\n  max_episode_steps: 8\n"
        "  num_agents: 1\n  on_target: nothing\n  seed: 0\nscenarios:\n  S:\n"
        "    agents_xy: [[9223372036854775808, 4]]\n    map_name: m-0\n    seed: 0\n"
        "    targets_xy: [[0, 0]]\n"
    )
    big = tmp_path / "x-mapf.yaml"
    big.write_text(spec)
    with pytest.raises(
        _core.MapFormatError,
        match=r"x-mapf\.yaml:10: scenarios\.S\.agents_xy\[0\]: out of range",
    ):
        _core.read_pogema_spec(big)
    big.write_text(spec.replace("9223372036854775808", "9223372036854775807"))
    assert _core.read_pogema_spec(big)["scenarios"][0]["starts"].tolist() == [
        [9223372036854775807, 4]
    ]


@needs_files
def test_an_edited_benchmark_file_is_refused_by_name(tmp_path, capsys):
    """`dpcn eval --suite pogema-*` checks the pinned SHA-256 of every file it reads:
    one cell changed is refused naming the file, and one `@` in a random map (which used
    to switch it to warehouse-style drawn instances) names the map."""
    import shutil

    from dpcn.cli import main

    folder = tmp_path / "01-random"
    folder.mkdir()
    for name in ("maps.yaml", "01-random-mapf.yaml"):
        shutil.copy(ROOT / "01-random" / name, folder / name)
    assert len(pogema.load_family("random", tmp_path).keys()) == pogema.INSTANCES  # pinned
    text = (folder / "maps.yaml").read_text()
    first_row = text.index("|-\n") + 3
    row_end = text.index("\n", first_row)
    cell = text.index(".", first_row, row_end)
    (folder / "maps.yaml").write_text(text[:cell] + "#" + text[cell + 1 :])
    pogema._load.cache_clear()
    with pytest.raises(EvalError, match=r"01-random/maps\.yaml: SHA-256 .* is not the pinned"):
        pogema.load_family("random", tmp_path)
    argv = ["eval", "--suite", "pogema-random", "--settings", "random_8a", "--instances", "1"]
    rc = main([*argv, "--maps", str(tmp_path), "--policy", "greedy", "--quiet"])
    err = " ".join(capsys.readouterr().err.split())
    assert rc == 2 and "maps.yaml: SHA-256" in err and "dpcn maps get pogema" in err, err
    (folder / "maps.yaml").write_text(text[:cell] + "@" + text[cell + 1 :])
    pogema._load.cache_clear()
    with pytest.raises(EvalError, match=r"has @, \$ or ! cells, which only the warehouse"):
        pogema.load_family("random", tmp_path)
    pogema._load.cache_clear()
    # a published result file too
    from dpcn.eval.published import load_method

    pub = tmp_path / "published" / "01-random"
    pub.mkdir(parents=True)
    (pub / "LaCAM.json").write_text((ROOT / "published/01-random/LaCAM.json").read_text() + " ")
    with pytest.raises(EvalError, match=r"LaCAM\.json: SHA-256 .* is not the pinned"):
        load_method(str(tmp_path), "01-random", "LaCAM", "m", 0)


def _fuzz_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("fuzz_readers", REPO / "bench/fuzz_readers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_yaml_reader_reads_what_it_accepts_as_pyyaml_does(tmp_path):
    """A short run of bench/fuzz_readers.py's YAML fuzzing (100,000 cases there): no
    escaping exception, and every file the core accepts PyYAML reads to the same maps and
    evaluation grid."""
    fuzz = _fuzz_module()
    for reader in ("pogema_maps", "pogema_spec"):
        r = fuzz.fuzz(reader, 1000, 7, tmp_path)
        assert r["uncaught"] == 0 and r["differs"] == 0, r
        assert r["ok"] > 30 and r["clear"] > 30, r  # both outcomes were exercised


@needs_files
@pytest.mark.slow  # PyYAML reads 12 files of up to a few MB: about 40 s
def test_the_benchmark_files_read_as_pyyaml_reads_them():
    assert _fuzz_module().real_files_as_pyyaml_reads_them() == []


def test_warehouse_draws_from_its_marked_cells(tmp_path):
    """A marked map: starts from `@`, goals from `$`, one seeded shuffle, prefix in N."""
    p = tmp_path / "maps.yaml"
    p.write_text('"w": |-\n  !@@!$$\n  !@@!$$\n  !!!!!!\n')
    ((_, blocked, starts, goals, marked),) = _core.read_pogema_maps(p)
    assert marked and not blocked.any()
    assert starts.tolist() == [[0, 1], [0, 2], [1, 1], [1, 2]]
    assert goals.tolist() == [[0, 4], [0, 5], [1, 4], [1, 5]]
    loaded = pogema.LoadedFamily(
        pogema.FAMILIES["warehouse"],
        {"w": (blocked, starts, goals, marked)},
        {"map_names": ["w"], "seeds": [3], "scenarios": []},
        Path("x"),
    )
    four = pogema.case(loaded, "w", 3, 4)
    two = pogema.case(loaded, "w", 3, 2)
    rng = np.random.default_rng(3)
    s, g = [tuple(c) for c in starts.tolist()], [tuple(c) for c in goals.tolist()]
    rng.shuffle(s)
    rng.shuffle(g)
    assert four.starts.tolist() == [list(c) for c in s]
    assert four.goals.tolist() == [list(c) for c in g]
    assert two.starts.tolist() == four.starts.tolist()[:2]
    with pytest.raises(EvalError, match="4 start and 4 goal cells for 5 agents"):
        pogema.case(loaded, "w", 3, 5)


@needs_files
@pytest.mark.parametrize("shield", ["none", "lacam"])
def test_a_lacam_plan_past_the_horizon_is_refined_until_it_fits(shield):
    """validation-mazes-seed-041 at 48 agents: LaCAM's first plan takes 149 timesteps,
    past the horizon of 128 (lacam3 published 83); refined with what is left of the
    budget, the plan fits and the instance is solved."""
    setting = select_settings(get_suite("pogema-mazes"), ["mazes_48a"], 42)[0]
    policy = "lacam" if shield == "none" else "learned"
    opt = RunOptions(suite="pogema-mazes", policy=policy, shield=shield, threads=1)
    r = run_setting(setting, opt)["per_instance"][41]
    assert r["map_name"] == "validation-mazes-seed-041"
    assert r["solved"] and r["lacam_end"] == "solved" and r["makespan"] <= 128, r


@needs_files
@pytest.mark.parametrize("policy, shield", [("lacam", "none"), ("learned", "lacam")])
def test_refining_lowers_the_pogema_sum_of_costs(policy, shield):
    """--lacam-refine on eight random_32a instances: each refined plan costs at most the
    plan followed without it (the same first plan, refined), and less in all."""
    setting = select_settings(get_suite("pogema-random"), ["random_32a"], 8)[0]
    base = dict(suite="pogema-random", policy=policy, shield=shield, threads=1)
    plain = run_setting(setting, RunOptions(**base))["per_instance"]
    refined = run_setting(setting, RunOptions(**base, lacam_refine=True, lacam_seconds=0.2))[
        "per_instance"
    ]
    assert [r["solved"] for r in refined] == [True] * 8
    for a, b in zip(plain, refined, strict=True):
        assert b["soc"] <= a["soc"], (a, b)
    assert sum(r["soc"] for r in refined) < sum(r["soc"] for r in plain)


@needs_files
def test_eval_run_records_pogema_fields_and_published(tmp_path):
    setting = select_settings(get_suite("pogema-mazes"), ["mazes_16a"], 3)[0]
    opt = RunOptions(suite="pogema-mazes", policy="lacam", threads=1)
    rec = run_setting(setting, opt)
    names = [r["map_name"] for r in rec["per_instance"]]
    assert names == [
        "validation-mazes-seed-000",
        "validation-mazes-seed-001",
        "validation-mazes-seed-002",
    ]
    for r in rec["per_instance"]:
        assert r["seed"] == 0 and 0 <= r["isr"] <= 1
        assert r["makespan"] == r["steps"] and r["soc"] >= r["soc_lb"]
    pub = rec["published"]
    assert set(pub) == set(METHODS)
    lacam = pub["LaCAM"]
    assert lacam["instances"] == 3 and lacam["per_instance_match"]
    ours = {r["map_name"]: r for r in rec["per_instance"]}
    got = load_method(str(ROOT.resolve()), "02-mazes", "LaCAM", names[0], 0)
    theirs = [got[0][(n, 0, 16)] for n in names]
    assert lacam["sr"] == pytest.approx(np.mean([m["CSR"] for m in theirs]))
    assert lacam["soc"] == pytest.approx(np.mean([m["SoC"] for m in theirs]))
    ratio = np.mean([ours[n]["soc"] / m["SoC"] for n, m in zip(names, theirs, strict=True)])
    assert lacam["soc_ratio"] == pytest.approx(ratio)
    assert rec["isr"] == pytest.approx(np.mean([r["isr"] for r in rec["per_instance"]]))
    result = {
        "schema_version": 1,
        "config": {
            "suite": "pogema-mazes",
            "seed": 0,
            "policy": "lacam",
            "winner": "max-id",
            "mode": "test",
            "threads": 1,
            "envs": 16,
            "sample": True,
            "fov": 3,
            "instances": 3,
            "settings": None,
            "command": "test",
            "versions": {"dpcn": None, "python": "3", "numpy": "1", "platform": "x"},
        },
        "settings": [rec],
    }
    assert validate(result) == []
    assert pogema_table(result) is not None
    md = markdown_tables([result])
    assert "**mazes**" in md and "| agents | --policy lacam | lacam3 | DDG-2M |" in md
    assert f"| 16 | {rec['sr']:.3f} | {lacam['sr']:.3f} |" in md
    from dpcn.eval.plot import plot_results

    path = tmp_path / "r.json"
    path.write_text(json.dumps(result))
    assert plot_results([path], tmp_path / "plots") == [tmp_path / "plots" / "pogema_sr.png"]
