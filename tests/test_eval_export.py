"""Instance export round-trips through the MovingAI parsers."""

import json

import numpy as np

from dpcn import _core
from dpcn.eval.export import export_suite
from dpcn.eval.suites import build_instances, get_suite, select_settings


def test_export_round_trips(tmp_path):
    manifest = export_suite(
        "quick", tmp_path, settings=["16a_20x20_d00", "16a_20x20_d30"], instances=3, seed=5
    )
    root = tmp_path / "quick"
    assert json.loads((root / "manifest.json").read_text()) == manifest
    assert [s["setting"] for s in manifest["settings"]] == ["16a_20x20_d00", "16a_20x20_d30"]
    for entry in manifest["settings"]:
        setting = select_settings(get_suite("quick"), [entry["setting"]], 3)[0]
        originals = build_instances("quick", setting, 5)
        assert len(entry["files"]) == 3
        for f, orig in zip(entry["files"], originals, strict=True):
            back = _core.Instance.from_files(
                str(root / f["map"]), str(root / f["scen"]), setting.agents
            )
            assert np.array_equal(back.blocked, orig.blocked)
            assert np.array_equal(back.starts, orig.starts)
            assert np.array_equal(back.goals, orig.goals)


def test_cli_export_suite(tmp_path):
    from dpcn.cli import main

    rc = main(
        [
            "instances",
            "export",
            "--suite",
            "ablation",
            "--settings",
            "8a_40x40_d30",
            "--instances",
            "2",
            "--seed",
            "1",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    m = json.loads((tmp_path / "ablation" / "manifest.json").read_text())
    assert [len(s["files"]) for s in m["settings"]] == [2]
    assert (tmp_path / "ablation" / "8a_40x40_d30" / "8a_40x40_d30-1.scen").is_file()
