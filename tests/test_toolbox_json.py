"""`dpcn eval --toolbox-json` / `python -m dpcn.eval.toolbox_json`: a POGEMA result in
pogema-toolbox's per-instance format, keyed as the published files are."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dpcn.eval import EvalError, pogema
from dpcn.eval.toolbox_json import records

REPO = Path(__file__).resolve().parents[1]
ROOT = pogema.default_dir()
needs_files = pytest.mark.skipif(
    ROOT is None or not (ROOT / "published" / "02-mazes" / "LaCAM.json").is_file(),
    reason="POGEMA benchmark files absent (../shared/pogema-benchmark)",
)


@needs_files
@pytest.mark.parametrize(
    ("result", "family", "method"),
    [
        ("results/pogema/mazes_pure.json", "02-mazes", "published/02-mazes/LaCAM.json"),
        ("results/pogema/warehouse_pure.json", "03-warehouse", "published/03-warehouse/LaCAM.json"),
        (
            "results/pogema-lifelong/warehouse_shield-pibt.json",
            "03-warehouse",
            "published-lifelong/03-warehouse/Follower.json",
        ),
    ],
)
def test_records_match_the_published_files_keys(result, family, method):
    res = json.loads((REPO / result).read_text())
    got = records(res)
    published = json.loads((ROOT / method).read_text())
    assert len(got) == len(published) == sum(len(s["per_instance"]) for s in res["settings"])
    assert {json.dumps(r["env_grid_search"], sort_keys=True) for r in got} == {
        json.dumps(r["env_grid_search"], sort_keys=True) for r in published
    }
    mine, theirs = set(got[0]["metrics"]), set(published[0]["metrics"])
    assert mine <= theirs | {"runtime"} and "runtime" in mine
    names = {r["algorithm"] for r in got}
    assert len(names) == 1 and names.pop().startswith("dpcn ")
    if "planner" in res["config"]:
        assert got[0]["algorithm"] == f"dpcn {res['config']['planner']['name']}"
    # per instance the numbers are the result's own
    flat = [x for s in res["settings"] for x in s["per_instance"]]
    for r, x in zip(got, flat, strict=True):
        if "SoC" in r["metrics"]:
            assert (r["metrics"]["SoC"], r["metrics"]["CSR"]) == (x["soc"], float(x["solved"]))
        else:
            assert r["metrics"]["avg_throughput"] == x["throughput"]


def test_a_result_without_pogema_settings_is_refused(tmp_path):
    res = {"config": {"suite": "quick", "planner": {"name": "x"}}, "settings": [{"kind": "paper"}]}
    with pytest.raises(EvalError, match="no POGEMA settings"):
        records(res)
    src = tmp_path / "r.json"
    src.write_text(json.dumps(res))
    out = tmp_path / "o.json"
    cmd = [sys.executable, "-m", "dpcn.eval.toolbox_json", str(src), str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 2 and "no POGEMA settings" in r.stderr and str(src) in r.stderr
    assert not out.exists()


def test_eval_refuses_toolbox_json_for_a_suite_without_pogema(tmp_path):
    out = tmp_path / "t.json"
    cmd = [sys.executable, "-m", "dpcn.cli", "eval", "--suite", "quick"]
    cmd += ["--toolbox-json", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 2 and "--toolbox-json" in r.stderr and "'quick'" in r.stderr
    assert not out.exists()
