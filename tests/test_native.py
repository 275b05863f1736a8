"""Native inference: weights export, parity of the Rust intention network and
PNSE with torch, and the whole planner in Rust giving the same episodes as the torch path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dpcn import _core
from dpcn.checkpoints import INTENTION, PNSE
from dpcn.eval.planner import RunOptions
from dpcn.eval.runner import run_setting
from dpcn.eval.suites import get_suite, select_settings
from dpcn.nets import pnse as pnse_mod
from dpcn.nets.export import export_weights
from dpcn.nets.intention import SIZES, AgentLayout, IntentionNet, load_checkpoint


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    d = tmp_path_factory.mktemp("weights")
    export_weights(INTENTION, d / "intention.safetensors")
    export_weights(PNSE, d / "pnse.safetensors")
    return d / "intention.safetensors", d / "pnse.safetensors"


def torch_forward(net, obs, vec, state):
    lay = AgentLayout.from_offsets([0, obs.shape[0]])
    with torch.no_grad():
        logits, _, ci, new = net(torch.from_numpy(obs), torch.from_numpy(vec), state, lay)
    return logits.numpy(), ci.numpy(), [s.numpy() for s in new]


@pytest.mark.parametrize("n", [1, 2, 17, 130])
def test_intention_logits_match_torch(weights, n):
    net, _ = load_checkpoint(INTENTION)
    native = _core.NativeIntention(str(weights[0]))
    rng = np.random.default_rng(n)
    obs = (rng.random((n, 8, 3, 3)) < 0.3).astype(np.float32)
    vec = rng.standard_normal((n, _core.VEC_LEN)).astype(np.float32)
    h = (rng.standard_normal((n, native.lstm)) * 0.5).astype(np.float32)
    c = (rng.standard_normal((n, native.lstm)) * 0.5).astype(np.float32)
    m = np.tanh(rng.standard_normal((n, native.msg_dim))).astype(np.float32)
    ref_logits, ref_ci, (rh, rc, rm) = torch_forward(
        net, obs, vec, tuple(torch.from_numpy(x.copy()) for x in (h, c, m))
    )
    logits = np.zeros((n, 5), np.float32)
    hidden = np.zeros((n, native.lstm), np.float32)
    # two steps: the recurrent state carries over exactly as torch's does
    native.forward(obs, vec, h, c, m, logits, hidden)
    for got, ref in ((logits, ref_logits), (hidden, ref_ci), (h, rh), (c, rc), (m, rm)):
        assert np.abs(got - ref).max() < 1e-4
    ref2, _, _ = torch_forward(net, obs, vec, tuple(torch.from_numpy(x) for x in (rh, rc, rm)))
    native.forward(obs, vec, h, c, m, logits, hidden)
    assert np.abs(logits - ref2).max() < 1e-4


def test_pnse_scores_match_torch(weights):
    net, _ = pnse_mod.load_checkpoint(PNSE)
    native = _core.NativePnse(str(weights[1]))
    rng = np.random.default_rng(3)
    s = 200
    size = rng.integers(2, 6, s).astype(np.int32)
    mask = np.arange(5)[None, :] < size[:, None]
    hidden = (rng.standard_normal((s, 5, net.cfg.hidden_dim)) * mask[..., None]).astype(np.float32)
    intention = (rng.integers(0, 5, (s, 5)) * mask).astype(np.int32)
    dist = (rng.random((s, 5)) * mask).astype(np.float32)
    kind = rng.integers(0, 2, s).astype(np.int32)
    act = torch.from_numpy(intention.astype(np.int64))
    feats = (
        torch.cat(
            [
                torch.nn.functional.one_hot(act, 5).float(),
                pnse_mod.ACTION_DELTA[act],
                torch.from_numpy(dist)[..., None],
                (act == 0).float()[..., None],
                torch.nn.functional.one_hot(torch.from_numpy(kind.astype(np.int64)), 2)
                .float()[:, None, :]
                .expand(-1, 5, -1),
            ],
            -1,
        )
        * torch.from_numpy(mask)[..., None]
    )
    with torch.no_grad():
        ref = net(torch.from_numpy(hidden), feats, torch.from_numpy(mask)).numpy()
    out = np.zeros((s, 5), np.float32)
    native.scores(hidden, intention, dist, size, kind, out)
    got = torch.from_numpy(out).log_softmax(-1).numpy()
    assert np.isneginf(out[~mask]).all()
    assert np.abs(got[mask] - ref[mask]).max() < 1e-4
    assert (got.argmax(1) == ref.argmax(1)).all()
    size[0] = 1
    with pytest.raises(_core.ConfigError, match="size"):
        native.scores(hidden, intention, dist, size, kind, out)


def per_instance(rec):
    return [(r["solved"], r["steps"], r["moves"], r["rounds"]) for r in rec["per_instance"]]


@pytest.mark.parametrize("sample", [False, True])
def test_native_planner_plays_the_same_episodes_as_torch(weights, sample):
    """Same instances, same seeds: the native planner reproduces the torch planner's
    episodes (PNSE winners, re-samples and all), argmax and sampled."""
    suite = get_suite("ablation")
    setting = select_settings(suite, ["32a_40x40_d30"], 12)[0]
    base = RunOptions(
        suite="ablation", policy="learned", winner="pnse", sample=sample, envs=6, threads=1
    )
    torch_rec = run_setting(setting, dataclasses.replace(base, engine="torch"))
    native_rec = run_setting(setting, dataclasses.replace(base, engine="native"))
    assert per_instance(native_rec) == per_instance(torch_rec)
    assert sum(r["solved"] for r in native_rec["per_instance"]) > 0


def test_native_planner_threads_do_not_change_results(weights):
    suite = get_suite("ablation")
    setting = select_settings(suite, ["64a_40x40_d30"], 6)[0]
    recs = [
        run_setting(
            setting,
            RunOptions(
                suite="ablation",
                policy="learned",
                winner="pnse",
                engine="native",
                envs=3,
                threads=t,
            ),
        )
        for t in (1, 2)
    ]
    assert per_instance(recs[0]) == per_instance(recs[1])


def test_shipped_weights_are_the_shipped_checkpoints(weights):
    """The .safetensors files in the package are exports of the .pt files beside them."""
    for pt, fresh in ((INTENTION, weights[0]), (PNSE, weights[1])):
        shipped = pt.with_suffix(".safetensors")
        assert shipped.read_bytes() == fresh.read_bytes(), f"re-export {pt} to {shipped}"


def test_bad_weight_files_are_clear_errors(weights, tmp_path):
    with pytest.raises(_core.ConfigError, match="holds a pnse network, expected intention"):
        _core.NativeIntention(str(weights[1]))
    with pytest.raises(_core.ConfigError, match="expected pnse"):
        _core.NativePnse(str(weights[0]))
    with pytest.raises(FileNotFoundError):
        _core.NativeIntention(str(tmp_path / "missing.safetensors"))
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00not json at all!")
    with pytest.raises(_core.ConfigError, match="not a safetensors file"):
        _core.NativeIntention(str(junk))
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(weights[0].read_bytes()[:5000])
    with pytest.raises(_core.ConfigError):
        _core.NativeIntention(str(truncated))
    # another size than the file's config says
    other = IntentionNet(dataclasses.replace(SIZES["small"], lstm=32))
    from dpcn.nets.intention import save_checkpoint

    save_checkpoint(tmp_path / "other.pt", other, args={}, step=0)
    export_weights(tmp_path / "other.pt", tmp_path / "other.safetensors")
    with pytest.raises(_core.ConfigError, match="PNSE reads hidden states of size 64"):
        _core.NativePlanner(
            _core.PlannerSpec(), str(tmp_path / "other.safetensors"), str(weights[1])
        )
    with pytest.raises(_core.ConfigError, match="needs PNSE weights"):
        _core.NativePlanner(_core.PlannerSpec(), str(weights[0]), None)
