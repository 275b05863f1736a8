"""dpcn's planners inside pogema-toolbox (`dpcn.pogema_toolbox`, run in the POGEMA
virtualenv): the toolbox's own evaluation on the first 8 instances of a one-shot and a
lifelong cell gives, per instance, the CSR, ISR, SoC, makespan and throughput that `dpcn
eval --suite pogema-...` records (and `--toolbox-json` writes); episodes built from the
env alone get POGEMA's own goal sequences."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dpcn.eval import pogema

REPO = Path(__file__).resolve().parents[1]
POGEMA_PY = REPO / ".venv-pogema" / "bin" / "python"
ROOT = pogema.default_dir()
HAVE_FILES = ROOT is not None and (ROOT / "02-mazes" / "02-mazes-mapf.yaml").is_file()


def _have_toolbox() -> bool:
    if not POGEMA_PY.is_file():
        return False
    probe = [str(POGEMA_PY), "-c", "import pogema_toolbox.evaluator, rich"]
    return subprocess.run(probe, capture_output=True).returncode == 0


pytestmark = [
    pytest.mark.skipif(
        not HAVE_FILES, reason="POGEMA benchmark files absent (../shared/pogema-benchmark)"
    ),
    pytest.mark.skipif(
        not _have_toolbox(),
        reason="no pogema-toolbox in .venv-pogema (bash bench/pogema/setup.sh installs it)",
    ),
]


def _in_pogema_venv(args: list[str], **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO / "python"), "DPCN_POGEMA": str(ROOT)}
    return subprocess.run(
        [str(POGEMA_PY), *args], env=env, capture_output=True, text=True, cwd=REPO, **kw
    )


def _toolbox_eval(tmp_path: Path, spec: str, agents: int, algorithm: str) -> list[dict]:
    out = tmp_path / "toolbox"
    res = _in_pogema_venv(
        [str(REPO / "bench/pogema/toolbox_eval.py"), str(ROOT / spec), "--agents", str(agents)]
        + ["--instances", "8", "--algorithm", algorithm, "--out", str(out)]
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads((out / f"{algorithm}.json").read_text())


def _dpcn_eval(tmp_path: Path, suite: str, setting: str, planner: list[str]) -> list[dict]:
    out = tmp_path / "dpcn.json"
    cmd = [sys.executable, "-m", "dpcn.cli", "eval", "--suite", suite, "--settings", setting]
    cmd += ["--instances", "8", *planner, "--threads", "1", "--quiet", "--toolbox-json", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(out.read_text())


def _by_instance(records: list[dict]) -> dict:
    out = {}
    for r in records:
        g = r["env_grid_search"]
        key = (g.get("map_name"), g.get("seed", 0), g["num_agents"])
        out[key] = {k: v for k, v in r["metrics"].items() if k != "runtime"}
    return out


def test_one_shot_cell_in_the_toolbox_equals_dpcn_eval(tmp_path):
    got = _toolbox_eval(tmp_path, "02-mazes/02-mazes-mapf.yaml", 16, "dpcn-shield-pibt")
    want = _dpcn_eval(tmp_path, "pogema-mazes", "mazes_16a", ["--shield", "pibt"])
    assert len(got) == len(want) == 8
    assert {r["algorithm"] for r in want} == {"dpcn learned+pnse+shield-pibt"}
    toolbox, ours = _by_instance(got), _by_instance(want)
    # the toolbox's grid has a seed key; the published files (and ours) only map_name
    toolbox = {(m, 0, a): v for (m, _, a), v in toolbox.items()}
    assert toolbox.keys() == ours.keys()
    for key in ours:
        assert toolbox[key] == ours[key], key
    assert set(next(iter(ours.values()))) == {"ISR", "CSR", "ep_length", "SoC", "makespan"}


def test_lifelong_cell_in_the_toolbox_equals_dpcn_eval(tmp_path):
    spec = "03-warehouse/03-warehouse-lmapf.yaml"
    got = _toolbox_eval(tmp_path, spec, 32, "dpcn-expert")
    suite, setting = "pogema-lifelong-warehouse", "warehouse_32a"
    want = _dpcn_eval(tmp_path, suite, setting, ["--policy", "expert"])
    toolbox = {(None, s, a): v for (_, s, a), v in _by_instance(got).items()}
    ours = _by_instance(want)
    assert len(ours) == 8 and toolbox.keys() == ours.keys()
    for key in ours:
        assert toolbox[key] == ours[key], key
    assert all(v["avg_throughput"] > 0.5 for v in ours.values())


SEQUENCES = r"""
import json, sys, yaml
import numpy as np
from pogema import pogema_v0, GridConfig
from dpcn.pogema_toolbox import goal_sequences
root, folder, name, seed, agents, horizon = sys.argv[1:7]
maps = yaml.safe_load(open(f"{root}/{folder}/maps.yaml"))
gc = GridConfig(map=maps[name], map_name=name, seed=int(seed), num_agents=int(agents),
                max_episode_steps=int(horizon), on_target="restart", observation_type="MAPF")
env = pogema_v0(grid_config=gc)
env.reset(seed=int(seed))
p = env.unwrapped
s = np.asarray(p.grid.get_agents_xy(ignore_borders=True))
g = np.asarray(p.grid.get_targets_xy(ignore_borders=True))
seqs = goal_sequences(p, s, g)
print(json.dumps({"starts": s.tolist(), "sequences": [q.tolist() for q in seqs]}))
"""


@pytest.mark.parametrize(
    ("family", "name", "seed", "agents"),
    [("warehouse", "wfi_warehouse", 5, 64), ("random", "validation-random-seed-003", 0, 24)],
)
def test_goal_sequences_from_the_env_are_the_benchmarks(family, name, seed, agents):
    # An episode the toolbox builds from its env alone (no benchmark match) must follow
    # the goals POGEMA hands out: here they are compared with the benchmark's own.
    loaded = pogema.load_family(family, ROOT, lifelong=True)
    horizon = loaded.family.horizon
    res = _in_pogema_venv(
        ["-c", SEQUENCES, str(ROOT), loaded.family.folder, name, str(seed), str(agents)]
        + [str(horizon)]
    )
    assert res.returncode == 0, res.stderr[-3000:]
    got = json.loads(res.stdout)
    c = pogema.case(loaded, name, seed, agents)
    assert got["starts"] == c.starts.tolist()
    for i, (st, q) in enumerate(zip(c.starts, c.sequences, strict=True)):
        want = pogema.pogema_cut(st, q, horizon).tolist()
        assert got["sequences"][i][: len(want)] == want, (name, i)
        assert len(got["sequences"][i]) >= len(want)
