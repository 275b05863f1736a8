"""The JSON result follows the documented schema; the validator catches violations."""

import copy
import csv
import json

from dpcn.eval.results import (
    SCHEMA_PATH,
    derive_schema,
    load_schema,
    make_result,
    validate,
    write_csv,
    write_json,
)
from dpcn.eval.runner import setting_record
from dpcn.eval.suites import get_suite


def tiny_result():
    setting = get_suite("quick").settings[0]
    per = [
        {
            "index": 0,
            "solved": True,
            "on_goal": 16,
            "steps": 12,
            "moves": 80,
            "collisions": 0,
            "conflict_sets": 3,
            "decisions": 3,
            "rounds": 15,
            "resamples": 2,
            "fallbacks": 0,
            "agents": 16,
            "et": 0.01,
            "density": 0.0,
        },
        {
            "index": 1,
            "solved": False,
            "on_goal": 14,
            "steps": 256,
            "moves": 900,
            "collisions": 0,
            "conflict_sets": 30,
            "decisions": 29,
            "rounds": 290,
            "resamples": 40,
            "fallbacks": 1,
            "agents": 16,
            "et": 0.2,
            "density": 0.0,
        },
    ]
    rec = setting_record(setting, per, wall=0.21, envs=2, seed=123)
    config = {
        "suite": "quick",
        "seed": 0,
        "policy": "greedy",
        "winner": "max-id",
        "mode": "test",
        "threads": 0,
        "threads_used": 2,
        "envs": 16,
        "sample": True,
        "fov": 3,
        "instances": 2,
        "settings": None,
        "maps": None,
        "command": "dpcn eval",
        "versions": {
            "dpcn": "0.1.0",
            "python": "3.11",
            "numpy": "2",
            "torch": None,
            "platform": "linux",
            "git_commit": None,
            "git_dirty": None,
        },
    }
    return make_result(config, [rec])


def test_schema_is_valid_json_with_required_names():
    schema = load_schema()
    item = schema["properties"]["settings"]["items"]
    for key in (
        "setting",
        "map",
        "agents",
        "density",
        "instances",
        "sr",
        "et",
        "el",
        "el_std",
        "tm",
        "tm_std",
        "collisions",
        "rounds_per_step",
        "per_instance",
    ):
        assert key in item["required"]
    for key in ("suite", "seed", "policy", "winner", "mode", "versions"):
        assert key in schema["properties"]["config"]["required"]


def test_result_follows_schema(tmp_path):
    res = tiny_result()
    assert validate(res) == []
    path = tmp_path / "r.json"
    write_json(path, res)
    assert validate(json.loads(path.read_text())) == []
    s = res["settings"][0]
    assert s["sr"] == 0.5 and s["el"] == 12.0 and s["tm"] == 80.0
    assert s["off_goal_unsolved"] == 2.0  # the unsolved instance: 16 agents, 14 on goal


def test_results_written_before_on_goal_still_validate():
    """Result files from before `on_goal` / `off_goal_unsolved` (every committed one under
    results/) must stay readable by reports and --resume; a wrong type is still caught."""
    res = tiny_result()
    old = copy.deepcopy(res)
    del old["settings"][0]["off_goal_unsolved"]
    for r in old["settings"][0]["per_instance"]:
        del r["on_goal"]
    assert validate(old) == []
    bad = copy.deepcopy(res)
    bad["settings"][0]["per_instance"][0]["on_goal"] = -1
    assert any("on_goal" in e for e in validate(bad))


def test_validator_catches_errors():
    res = tiny_result()
    bad = copy.deepcopy(res)
    del bad["settings"][0]["sr"]
    assert any("'sr'" in e for e in validate(bad))
    bad = copy.deepcopy(res)
    bad["settings"][0]["sr"] = 1.5
    assert any("maximum" in e for e in validate(bad))
    bad = copy.deepcopy(res)
    bad["settings"][0]["per_instance"][1]["solved"] = 1
    assert any("per_instance[1].solved" in e for e in validate(bad))
    bad = copy.deepcopy(res)
    bad["config"]["winner"] = "oracle"
    assert any("not one of" in e for e in validate(bad))


def test_csv_has_numbers_and_config(tmp_path):
    res = tiny_result()
    path = tmp_path / "r.csv"
    write_csv(path, res)
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 1
    r = rows[0]
    assert float(r["sr"]) == 0.5 and r["setting"] == "16a_20x20_d00"
    assert r["config.suite"] == "quick" and r["config.versions.numpy"] == "2"
    assert "per_instance" not in r
    write_csv(path, res, per_instance=True)
    rows = list(csv.DictReader(path.open()))
    assert [r["instance.index"] for r in rows] == ["0", "1"]


def test_schema_file_agrees_with_the_core_names():
    """schema.json's metric names and types are derived from the core's definitions
    (summary keys, episode-record fields); the committed file must already say the same,
    since other tools read it directly."""
    with open(SCHEMA_PATH) as f:
        raw = json.load(f)

    def parts(schema):
        setting = schema["properties"]["settings"]["items"]
        return setting, setting["properties"]["per_instance"]["items"]

    derived = derive_schema(raw)
    for key in ("winner", "mode"):  # the core's lists
        a, b = (s["properties"]["config"]["properties"][key]["enum"] for s in (raw, derived))
        assert sorted(a) == sorted(b), f"schema.json: config.{key} enum"
    for a, b in zip(parts(raw), parts(derived), strict=True):
        missing = sorted(set(b["required"]) - set(a["required"]))
        assert not missing, f"schema.json: add {missing} to required"
        assert a["properties"] == b["properties"], "schema.json: metric types differ"


def test_python_and_core_summaries_carry_the_same_keys():
    from dpcn._core import EPISODE_FIELDS, SUMMARY_FIELDS
    from dpcn.eval.metrics import EVAL_ONLY_KEYS, RECORD_FIELDS, SUMMARY_KEYS, summarize

    rec = {f: 0 for f in RECORD_FIELDS} | {"solved": True, "steps": 3, "agents": 2, "et": 0.1}
    assert set(summarize([rec])) == set(SUMMARY_KEYS)
    assert set(SUMMARY_KEYS) == {*SUMMARY_FIELDS, *EVAL_ONLY_KEYS}
    assert set(RECORD_FIELDS) <= set(EPISODE_FIELDS)
