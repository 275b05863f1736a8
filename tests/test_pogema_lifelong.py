"""The POGEMA benchmark's lifelong MAPF instances (`-lmapf.yaml`): the loader against the
raw files, the goal sequences against the horizon, the suites, a run's records and the
published throughput beside them, thread independence, and clear errors."""

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from dpcn.eval import EvalError, pogema
from dpcn.eval.published import LIFELONG_METHODS, lifelong_markdown, lifelong_table
from dpcn.eval.results import load_schema, validate
from dpcn.eval.runner import RunOptions, run_setting
from dpcn.eval.suites import get_suite, select_settings

REPO = Path(__file__).resolve().parents[1]
POGEMA_PY = REPO / ".venv-pogema" / "bin" / "python"
DIGEST = REPO / "tests" / "data" / "pogema_lifelong_digest.json"
ROOT = pogema.default_dir()
HAVE_FILES = ROOT is not None and (ROOT / "03-warehouse" / "03-warehouse-lmapf.yaml").is_file()
needs_files = pytest.mark.skipif(
    not HAVE_FILES,
    reason="POGEMA benchmark files absent (../shared/pogema-benchmark, NN-*-lmapf.yaml)",
)


def test_lifelong_suites_and_settings():
    horizons = {"random": 256, "mazes": 128, "warehouse": 256, "movingai": 256}
    for family, f in pogema.LIFELONG_FAMILIES.items():
        s = get_suite(f"pogema-lifelong-{family}")
        assert [x.name for x in s.settings] == [f"{family}_{a}a" for a in f.agents]
        assert f.agents == pogema.FAMILIES[family].agents
        assert all(x.kind == "pogema-lifelong" and x.instances == 128 for x in s.settings)
        assert all(x.max_steps == horizons[family] for x in s.settings)
        assert f.spec_file == f"{f.folder}-lmapf.yaml"
    chosen = select_settings(get_suite("pogema-lifelong-mazes"), ["mazes_64a"], 1000)
    assert [(x.name, x.instances) for x in chosen] == [("mazes_64a", 128)]


def _raw_first_scenario(text: str) -> tuple[list[int], list[list[int]]]:
    """The first scenario's first start and first agent's goal sequence, read from the
    raw text with a regex (independent of the core's YAML reader; flow lists wrap
    anywhere, inside a pair too)."""
    flat = " ".join(text[text.index("\nscenarios:") :].split())
    pair = r"\[ ?(\d+), ?(\d+) ?\]"
    start = re.search(r"agents_xy: \[ ?" + pair, flat)
    seq = flat[flat.index("targets_xy: [") + len("targets_xy: [") :]
    seq = seq[: seq.index("]]") + 2]
    assert start
    return [int(start[1]), int(start[2])], [[int(a), int(b)] for a, b in re.findall(pair, seq)]


SCENARIO_FAMILIES = [f for f in pogema.LIFELONG_FAMILIES if f != "warehouse"]


@needs_files
@pytest.mark.parametrize("family", SCENARIO_FAMILIES)
def test_loader_reads_each_agents_start_and_whole_goal_sequence(family):
    loaded = pogema.load_family(family, ROOT, lifelong=True)
    f = loaded.family
    text = loaded.spec_path.read_text()
    start, seq = _raw_first_scenario(text)
    sc = loaded.spec["scenarios"][0]
    first = pogema.case(loaded, sc["map_name"], int(sc["seed"]), f.agents[0])
    assert first.starts[0].tolist() == start
    assert first.sequences[0].tolist() == seq
    _first_n_agents_are_a_prefix(loaded)


def _first_n_agents_are_a_prefix(loaded):
    f = loaded.family
    assert len(loaded.keys()) == 128
    for m, s in loaded.keys()[:4]:
        big = pogema.case(loaded, m, s, f.agents[-1])
        small = pogema.case(loaded, m, s, f.agents[0])
        # N agents are the first N (POGEMA slices agents_xy/targets_xy; on the warehouse
        # agent i's generator is the i-th of one seeded draw, whatever N)
        assert small.starts.tolist() == big.starts.tolist()[: f.agents[0]]
        assert [q.tolist() for q in small.sequences] == [
            q.tolist() for q in big.sequences[: f.agents[0]]
        ]
        assert [q[0].tolist() for q in big.sequences] == big.goals.tolist()


@needs_files
def test_warehouse_goals_are_drawn_as_pogema_draws_them_not_read_from_the_block():
    """The warehouse starts and first goals are the MAPF warehouse's (one seeded shuffle
    of the `@` and `$` cells); later goals are `$` cells drawn per agent, never the
    `scenarios:` block's, which disagrees with the published runs."""
    loaded = pogema.load_family("warehouse", ROOT, lifelong=True)
    mapf = pogema.load_family("warehouse", ROOT)
    goal_cells = {tuple(c) for c in loaded.maps["wfi_warehouse"][2].tolist()}
    block = {int(sc["seed"]): sc for sc in loaded.spec["scenarios"]}
    differ = 0
    for m, s in loaded.keys()[:8]:
        c = pogema.case(loaded, m, s, 64)
        one_shot = pogema.case(mapf, m, s, 64)
        assert c.starts.tolist() == one_shot.starts.tolist()
        assert c.goals.tolist() == one_shot.goals.tolist()
        for q in c.sequences:
            assert {tuple(x) for x in q.tolist()} <= goal_cells
            # a redraw rejects only the cell OBS_RADIUS down-right of the goal reached
            for a, b in zip(q[:-1].tolist(), q[1:].tolist(), strict=True):
                assert b != [a[0] + pogema.OBS_RADIUS, a[1] + pogema.OBS_RADIUS]
        if s in block:
            differ += [q.tolist() for q in c.sequences] != [
                q.tolist() for q in block[s]["sequences"][:64]
            ]
    assert differ > 0
    _first_n_agents_are_a_prefix(loaded)


@needs_files
@pytest.mark.parametrize("family", list(pogema.LIFELONG_FAMILIES))
def test_no_agent_can_exhaust_its_sequence_within_the_horizon(family):
    """POGEMA cycles a sequence past its end (with a warning), as dpcn does; its
    generator writes goals until their Manhattan distances from the start sum to at least
    the horizon, so an agent reaches its last goal at timestep T at the earliest and the
    cycling never counts. Every goal is a free cell of its map."""
    loaded = pogema.load_family(family, ROOT, lifelong=True)
    t = loaded.family.horizon
    for m, s in loaded.keys()[::8]:
        c = pogema.case(loaded, m, s, loaded.family.agents[-1])
        for start, q in zip(c.starts, c.sequences, strict=True):
            legs = np.abs(np.diff(np.vstack([start, q]), axis=0)).sum()
            assert legs >= t, (m, s, start.tolist())
            assert not c.blocked[q[:, 0], q[:, 1]].any(), (m, s)


@needs_files
@pytest.mark.parametrize("family", list(pogema.LIFELONG_FAMILIES))
def test_loader_matches_the_committed_digest_of_pogemas_lifelong_instances(family):
    """Starts, goals and every agent's goal sequence (to POGEMA's own cut), hashed as
    bench/pogema/instances.py --lifelong hashes what POGEMA 1.4.0 builds."""
    cells = json.loads(DIGEST.read_text())["cells"]
    got = pogema.family_digests(family, ROOT, lifelong=True)
    assert set(got) == {k for k in cells if k.startswith(family + "_")}
    for k, v in got.items():
        assert v == cells[k], f"lifelong {k}: the loader's instances differ from pogema's"


@needs_files
@pytest.mark.skipif(
    not POGEMA_PY.is_file(),
    reason="no .venv-pogema (bash bench/pogema/setup.sh installs pogema 1.4.0): the "
    "per-instance comparison with pogema itself is skipped; the digest test still runs",
)
def test_loader_matches_pogema_itself_on_every_lifelong_warehouse_instance(tmp_path):
    dump = tmp_path / "pogema.json"
    subprocess.run(
        [str(POGEMA_PY), str(REPO / "bench/pogema/instances.py"), str(ROOT), "--lifelong"]
        + ["--families", "warehouse", "--dump", str(dump)],
        check=True,
        capture_output=True,
    )
    ref = json.loads(dump.read_text())
    loaded = pogema.load_family("warehouse", ROOT, lifelong=True)
    t = loaded.family.horizon
    for a in loaded.family.agents:
        for (m, s), r in zip(loaded.keys(), ref[f"warehouse_{a}a"], strict=True):
            c = pogema.case(loaded, m, s, a)
            where = f"warehouse {a} agents, seed {s}"
            assert (c.starts.tolist(), c.goals.tolist()) == (r["starts"], r["goals"]), where
            for i, (st, q) in enumerate(zip(c.starts, c.sequences, strict=True)):
                assert pogema.pogema_cut(st, q, t).tolist() == r["sequences"][i], (where, i)


def _distance_fields(blocked: np.ndarray, cells) -> dict:
    """BFS distance from each of `cells` over the free cells (4-connected)."""
    h, w = blocked.shape
    out = {}
    for c in cells:
        d = np.full((h, w), -1, np.int64)
        d[c] = 0
        frontier = [c]
        while frontier:
            nxt = []
            for r, k in frontier:
                for rr, kk in ((r + 1, k), (r - 1, k), (r, k + 1), (r, k - 1)):
                    if 0 <= rr < h and 0 <= kk < w and not blocked[rr, kk] and d[rr, kk] < 0:
                        d[rr, kk] = d[r, k] + 1
                        nxt.append((rr, kk))
            frontier = nxt
        out[c] = d
    return out


@needs_files
@pytest.mark.parametrize("family", list(pogema.LIFELONG_FAMILIES))
def test_published_throughput_never_beats_shortest_paths_on_the_loaders_sequences(family):
    """An agent reaches goal k no earlier than the sum of shortest-path distances along
    its sequence (at least one timestep per goal), so goals reached within T / T bounds
    any planner's throughput. RHCR's published records (all methods' on the warehouse)
    at the smallest team respect the bound on the loader's instances; the warehouse's
    `scenarios:` block breaks it. (On the mazes, Follower and MATS-LP beat it by a goal or
    two on some instances: they were not run on exactly these files.)"""
    loaded = pogema.load_family(family, ROOT, lifelong=True)
    f = loaded.family
    n, t = f.agents[0], f.horizon
    keys = loaded.keys()[:: 4 if family == "warehouse" else 16]
    cases = [pogema.case(loaded, m, s, n) for m, s in keys]
    bound = {}
    for c in cases:
        cells = {tuple(x) for q in c.sequences for x in q.tolist()}
        dist = _distance_fields(c.blocked, cells)
        reached = 0
        for start, q in zip(c.starts.tolist(), c.sequences, strict=True):
            pos, clock = tuple(start), 0
            for g in map(tuple, q.tolist()):
                clock += max(1, int(dist[g][pos]))
                if clock > t:
                    break
                reached, pos = reached + 1, g
        bound[(c.map_name, c.seed)] = reached / t
    checked = 0
    paths = sorted((ROOT / "published-lifelong" / f.folder).glob("*.json"))
    for path in paths if family == "warehouse" else [p for p in paths if p.stem == "RHCR"]:
        for r in json.loads(path.read_text()):
            g = r["env_grid_search"]
            key = (g.get("map_name", "wfi_warehouse"), g.get("seed", 0))
            if g["num_agents"] == n and key in bound:
                assert r["metrics"]["avg_throughput"] <= bound[key] + 1e-9, (path.name, key)
                checked += 1
    assert checked >= len(bound)


@needs_files
def test_eval_run_records_throughput_and_published_on_the_same_instances():
    setting = select_settings(get_suite("pogema-lifelong-warehouse"), ["warehouse_32a"], 3)[0]
    rec = run_setting(setting, RunOptions(suite="pogema-lifelong-warehouse", policy="expert"))
    per = rec["per_instance"]
    assert [(r["map_name"], r["seed"]) for r in per] == [("wfi_warehouse", s) for s in range(3)]
    for r in per:
        assert r["lifelong"] and r["steps"] == 256 and r["collisions"] == 0
        assert r["throughput"] == r["goals_reached"] / 256 > 0.5
    assert rec["throughput"] == pytest.approx(np.mean([r["throughput"] for r in per]))
    pub = rec["published"]
    assert set(pub) == set(LIFELONG_METHODS)
    path = ROOT / "published-lifelong" / "03-warehouse" / "Follower.json"
    theirs = {
        r["env_grid_search"]["seed"]: r["metrics"]["avg_throughput"]
        for r in json.loads(path.read_text())
        if r["env_grid_search"]["num_agents"] == 32
    }
    fol = pub["Follower"]
    assert fol["instances"] == 3 and fol["per_instance_match"]
    assert fol["throughput"] == pytest.approx(np.mean([theirs[s] for s in range(3)]))
    assert fol["dpcn_throughput"] == pytest.approx(rec["throughput"])
    assert validate(rec, load_schema()["properties"]["settings"]["items"]) == []
    result = {"settings": [rec]}
    console = Console(width=80, record=True)
    console.print(lifelong_table(result))
    lines = console.export_text().splitlines()
    assert max(len(x) for x in lines) <= 80
    assert any(x.startswith("warehouse_32a") and f"{fol['throughput']:.3f}" in x for x in lines)
    md = lifelong_markdown([{"config": {"policy": "expert", "shield": "none"}, **result}])
    row = f"| 32 | {rec['throughput']:.2f} | {fol['throughput']:.2f} |"
    assert "| agents | --policy expert | Follower |" in md and row in md, md


@needs_files
def test_guided_pibt_beats_follower_on_the_busiest_warehouse_cell():
    """PIBT in lifelong MAPF follows congestion-aware guide paths: at 192 agents it
    reaches more goals per timestep than Follower's published runs on the same instances
    (without the guides PIBT reaches about 2.9 there, Follower 3.9), with no collision."""
    setting = select_settings(get_suite("pogema-lifelong-warehouse"), ["warehouse_192a"], 4)[0]
    rec = run_setting(setting, RunOptions(suite="pogema-lifelong-warehouse", policy="expert"))
    assert all(r["collisions"] == 0 for r in rec["per_instance"])
    fol = rec["published"]["Follower"]
    assert fol["instances"] == 4 and fol["per_instance_match"]
    assert rec["throughput"] > 1.1 * fol["throughput"], (rec["throughput"], fol["throughput"])


@needs_files
@pytest.mark.parametrize(
    ("policy", "shield"), [("learned", "none"), ("learned", "pibt"), ("expert", "none")]
)
def test_lifelong_results_do_not_depend_on_threads(policy, shield):
    """Pure DPCN, the PIBT shield and guided PIBT on two warehouse instances: the same
    records at one and two threads (timings aside)."""
    setting = select_settings(get_suite("pogema-lifelong-warehouse"), ["warehouse_64a"], 2)[0]
    setting = type(setting)(**{**setting.__dict__, "max_steps": 48})

    def run(threads: int) -> list[dict]:
        opt = RunOptions(
            suite="pogema-lifelong-warehouse", policy=policy, shield=shield, threads=threads
        )
        rec = run_setting(setting, opt)
        return [
            {k: v for k, v in r.items() if k not in ("et", "wall_s")} for r in rec["per_instance"]
        ]

    one = run(1)
    assert all(r["goals_reached"] > 0 and r["collisions"] == 0 for r in one)
    assert one == run(2)


def test_a_mapf_file_under_a_lifelong_suite_is_a_clear_error(tmp_path):
    folder = tmp_path / "02-mazes"
    folder.mkdir()
    (folder / "maps.yaml").write_text('"m-0": |-\n  ..#\n  ...\n')
    spec = (
        "environment:\n  collision_system: soft\n  map_name:\n    grid_search: [m-0]\n"
        "  max_episode_steps: 128\n  num_agents:\n    grid_search: [8, 16, 24, 32, 48, 64]\n"
        "  on_target: nothing\n  seed: 0\n"
    )
    (folder / "02-mazes-lmapf.yaml").write_text(spec)
    with pytest.raises(
        EvalError, match=r"lmapf\.yaml: environment\.on_target 'nothing'.*'restart'"
    ):
        pogema.load_family("mazes", tmp_path, lifelong=True)
    (folder / "02-mazes-lmapf.yaml").write_text(
        spec.replace("nothing", "restart").replace("128", "256")
    )
    with pytest.raises(EvalError, match=r"max_episode_steps 256: the mazes suite expects .* / 128"):
        pogema.load_family("mazes", tmp_path, lifelong=True)
