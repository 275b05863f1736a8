"""Shields of the native planner: the intention network's p_i inside PIBT
(`pibt`, `pibt-sample`) and inside LaCAM (`lacam`, complete), run by
`_core.NativePlanner` and through `dpcn eval` / `dpcn solve`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dpcn import _core
from dpcn._core import SHIELDS
from dpcn.eval import EvalError
from dpcn.eval.planner import RunOptions
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings
from dpcn.solve import solve

CORRIDOR = ["##.##", "....."]  # a corridor with one side pocket above its middle


def corridor(starts):
    blocked = np.array([[c == "#" for c in row] for row in CORRIDOR], bool)
    return _core.Instance.from_arrays(blocked, starts, starts[::-1])


def test_the_shield_list_is_the_cores():
    assert tuple(SHIELDS) == ("none", "pibt", "pibt-sample", "lacam")
    assert set(_core.SHIELD_HELP) == set(SHIELDS)
    from dpcn.checkpoints import INTENTION

    weights = str(Path(INTENTION).with_suffix(".safetensors"))
    with pytest.raises(_core.ConfigError, match="shield"):
        _core.PlannerSpec(shield="cbs")
    with pytest.raises(_core.ConfigError, match="lacam-seconds"):
        _core.PlannerSpec(shield="lacam", lacam_seconds=-1.0)
    spec = _core.PlannerSpec(winner="max-id", shield="lacam")
    assert _core.NativePlanner(spec, weights).spec.to_dict()["shield"] == "lacam"


ADJACENT, ENDS = [[1, 1], [1, 2]], [[1, 0], [1, 4]]


@pytest.mark.parametrize(
    "shield, starts",
    [
        ("pibt", ADJACENT),
        ("pibt", ENDS),
        ("pibt-sample", ADJACENT),
        ("pibt-sample", ENDS),
        ("lacam", ADJACENT),
        ("lacam", ENDS),
    ],
)
def test_shields_swap_two_agents_through_the_side_pocket(shield, starts):
    """Two agents on each other's goals (adjacent, then at both ends of the corridor):
    one must wait in the pocket. At the ends the sorted `pibt` order alone livelocks with
    the shipped network (run 5), as PIBT's own order can; its stall rule (an agent without
    progress for `STALL_STEPS` samples its order) breaks the cycle (docs/results.md)."""
    inst = corridor(starts)
    res = solve(inst, "learned", "max-id", max_steps=64, seed=1, shield=shield)
    assert res.solved, (shield, res.el)
    inst.validate_solution(res.paths)  # the core's checker: no collision, goals reached


@pytest.mark.parametrize("shield", ["pibt", "pibt-sample", "lacam"])
def test_shields_never_collide_and_do_not_depend_on_threads(shield):
    """Seeded random ablation instances (40x40, 30% obstacles): no executed collision, no
    conflict set, and the same episodes at 1 and 2 threads."""
    setting = select_settings(get_suite("ablation"), ["32a_40x40_d30"], 4)[0]
    recs = []
    for threads in (1, 2):
        opt = RunOptions(
            suite="ablation",
            policy="learned",
            winner="max-id",
            shield=shield,
            envs=2,
            threads=threads,
            lacam_seconds=0,  # no time budget (none at all, as --policy lacam): same by threads
        )
        rec = run_setting(setting, opt)
        assert rec["collisions"] == 0
        assert all(r["conflict_sets"] == 0 for r in rec["per_instance"])
        recs.append([(r["solved"], r["steps"], r["moves"]) for r in rec["per_instance"]])
    assert recs[0] == recs[1]
    if shield == "lacam":
        assert all(s for s, _, _ in recs[0])


def test_lacam_shield_is_never_worse_than_lacam_alone():
    """Per instance, the LaCAM shield solves what `--policy lacam` solves, in no more
    timesteps (EL), moves (TM) and sum of costs (SOC): its reference is that policy's
    episode."""
    setting = select_settings(get_suite("ablation"), ["64a_40x40_d30"], 4)[0]
    out = {}
    for name, policy, shield in (("lacam", "lacam", "none"), ("shield", "learned", "lacam")):
        opt = RunOptions(
            suite="ablation", policy=policy, winner="max-id", shield=shield, lacam_seconds=0
        )
        out[name] = run_setting(setting, opt)["per_instance"]
    for lac, sh in zip(out["lacam"], out["shield"], strict=True):
        assert sh["solved"] or not lac["solved"], (sh, lac)
        if lac["solved"]:
            assert sh["steps"] <= lac["steps"] and sh["moves"] <= lac["moves"], (sh, lac)
            assert sh["soc"] <= lac["soc"], (sh, lac)
        assert sh["reference_solved"] == lac["solved"]
        assert (sh["reference_steps"], sh["reference_moves"]) == (lac["steps"], lac["moves"])


def test_native_and_torch_pibt_shields_play_the_same_episodes():
    setting = select_settings(get_suite("ablation"), ["32a_40x40_d30"], 3)[0]
    out = {}
    for engine in ("native", "torch"):
        opt = RunOptions(
            suite="ablation", policy="learned", winner="max-id", shield="pibt", engine=engine
        )
        rec = run_setting(setting, opt)
        out[engine] = [(r["solved"], r["steps"], r["moves"]) for r in rec["per_instance"]]
    assert out["native"] == out["torch"]


def test_lacam_shield_needs_the_native_engine_and_the_network():
    setting = select_settings(get_suite("ablation"), ["32a_40x40_d30"], 1)[0]
    with pytest.raises(EvalError, match="native engine"):
        run_setting(
            setting, RunOptions(suite="ablation", policy="learned", shield="lacam", engine="torch")
        )
    with pytest.raises(EvalError, match="--policy learned"):
        run_setting(setting, RunOptions(suite="ablation", policy="greedy", shield="lacam"))


def test_shield_ties_are_the_cores_and_bad_combinations_are_refused():
    """--shield-ties pnse (PNSE breaks the PIBT shields' priority ties) needs PNSE weights
    and a PIBT shield; each wrong combination is a ConfigError naming what to change."""
    from dpcn._core import SHIELD_TIES
    from dpcn.checkpoints import INTENTION, PNSE

    assert tuple(SHIELD_TIES) == ("distance", "pnse")
    assert set(_core.SHIELD_TIES_HELP) == set(SHIELD_TIES)
    weights = str(Path(INTENTION).with_suffix(".safetensors"))
    pnse = str(Path(PNSE).with_suffix(".safetensors"))
    ties = _core.PlannerSpec(winner="max-id", shield="pibt", shield_ties="pnse")
    with pytest.raises(_core.ConfigError, match="needs PNSE weights"):
        _core.NativePlanner(ties, weights, None)
    for shield in ("none", "lacam"):
        with pytest.raises(_core.ConfigError, match="pibt or pibt-sample"):
            _core.PlannerSpec(winner="max-id", shield=shield, shield_ties="pnse")
    with pytest.raises(_core.ConfigError, match="distance or pnse"):
        _core.PlannerSpec(winner="max-id", shield="pibt", shield_ties="random")
    spec = _core.PlannerSpec(winner="max-id", shield="pibt-sample", shield_ties="pnse")
    p = _core.NativePlanner(spec, weights, pnse)
    d = p.spec.to_dict()
    assert (d["shield"], d["shield_ties"]) == ("pibt-sample", "pnse")
    setting = select_settings(get_suite("ablation"), ["32a_40x40_d30"], 1)[0]
    for opt, needle in [
        (RunOptions(suite="ablation", policy="learned", shield_ties="pnse"), "--shield pibt"),
        (
            RunOptions(suite="ablation", policy="learned", shield="lacam", shield_ties="pnse"),
            "--shield pibt",
        ),
        (
            RunOptions(
                suite="ablation",
                policy="learned",
                shield="pibt",
                shield_ties="pnse",
                engine="torch",
            ),
            "native",
        ),
        (
            RunOptions(suite="ablation", policy="greedy", shield="pibt", shield_ties="pnse"),
            "--policy learned",
        ),
        (
            RunOptions(
                suite="ablation",
                policy="learned",
                shield="pibt",
                shield_ties="pnse",
                pnse="/nonexistent/pnse.pt",
            ),
            "--shield-ties pnse: no PNSE checkpoint",
        ),
    ]:
        with pytest.raises(EvalError, match=needle):
            run_setting(setting, opt)


@pytest.mark.parametrize("shield", ["pibt", "pibt-sample"])
def test_pnse_ties_never_collide_and_do_not_depend_on_threads(shield):
    """The PIBT shields with PNSE's tie-break (the shipped PNSE): no executed collision, no
    conflict set, the same episodes at 1 and 2 threads."""
    setting = select_settings(get_suite("ablation"), ["32a_40x40_d30"], 4)[0]
    recs = []
    for threads in (1, 2):
        opt = RunOptions(
            suite="ablation",
            policy="learned",
            winner="max-id",
            shield=shield,
            shield_ties="pnse",
            envs=2,
            threads=threads,
        )
        rec = run_setting(setting, opt)
        assert rec["collisions"] == 0
        assert all(r["conflict_sets"] == 0 for r in rec["per_instance"])
        recs.append([(r["solved"], r["steps"], r["moves"]) for r in rec["per_instance"]])
    assert recs[0] == recs[1]


def test_shield_ties_flag_at_the_clis():
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    for cmd in ("eval", "solve"):
        r = subprocess.run(
            [sys.executable, "-m", "dpcn.cli", cmd, "--help"], capture_output=True, text=True
        )
        assert r.returncode == 0 and "--shield-ties" in r.stdout, r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "eval", "--suite", "quick", "--quiet"]
        + ["--shield-ties", "pnse"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "--shield pibt or pibt-sample" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    exe = root / "target" / "release" / "dpcn-rollout"
    if not exe.is_file():
        pytest.skip("dpcn-rollout not built (cargo build --release -p dpcn-core)")
    from dpcn.checkpoints import INTENTION

    weights = str(Path(INTENTION).with_suffix(".safetensors"))
    base = [str(exe), "--policy", f"checkpoint:{weights}", "--shield-ties", "pnse"]
    r = subprocess.run([*base, "--shield", "pibt"], capture_output=True, text=True)
    assert r.returncode == 2 and "needs PNSE weights" in r.stderr, r.stderr
    r = subprocess.run([str(exe), "--shield-ties", "pnse"], capture_output=True, text=True)
    assert r.returncode == 2 and "--shield pibt or pibt-sample" in r.stderr, r.stderr
    r = subprocess.run(
        [str(exe), "--shield", "pibt", "--shield-ties", "pnse"], capture_output=True, text=True
    )
    assert r.returncode == 2 and "hidden states" in r.stderr, r.stderr
