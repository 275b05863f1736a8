"""`dpcn bench env` runs and gives the documented JSON keys (tiny, without POGEMA)."""

import json
from pathlib import Path

from dpcn.eval.bench import CONFIGS, run_bench


def test_bench_json_keys_without_pogema(tmp_path):
    res = run_bench(
        CONFIGS[:1],
        envs=2,
        agent_steps=4000,
        repeats=1,
        pogema_python=Path(tmp_path / "absent" / "python"),
        log=lambda m: None,
    )
    assert "bench/pogema/setup.sh" in res["pogema_note"]
    (c,) = res["configs"]
    assert c["name"] == "8a_40x40_d30"
    assert c["dpcn_agent_steps_per_s"] > 0 and c["dpcn_1env_agent_steps_per_s"] > 0
    assert c["pogema_agent_steps_per_s"] is None and c["ratio"] is None
    json.dumps(res)
