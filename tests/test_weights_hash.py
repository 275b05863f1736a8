"""Weights that match their checkpoint: `dpcn export-weights` records the SHA-256 of the
`.pt` and of the tensor data; `--engine auto` runs a `.safetensors` only while both
match (else torch, with a warning), `--engine native` refuses, and the result files
record the engine that ran and the checkpoints' hashes."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dpcn import _core
from dpcn.checkpoints import INTENTION, PNSE
from dpcn.cli import main
from dpcn.eval import EvalError
from dpcn.eval.planner import (
    RunOptions,
    WeightsWarning,
    check_options,
    engine_used,
    native_weights,
)
from dpcn.nets import CheckpointError
from dpcn.nets.export import (
    DATA_HASH,
    SOURCE_HASH,
    _header,
    file_sha256,
    safetensors_data_sha256,
    safetensors_metadata,
    weights_mismatch,
)


def test_shipped_weights_match_their_checkpoints():
    for pt in (INTENTION, PNSE):
        st = pt.with_suffix(".safetensors")
        meta = safetensors_metadata(st)
        assert meta[SOURCE_HASH] == file_sha256(pt)
        assert meta[DATA_HASH] == safetensors_data_sha256(st)
        assert weights_mismatch(pt, st) is None
    used = engine_used(RunOptions(suite="quick", policy="learned", winner="pnse"))
    assert used["engine_used"] == "native"
    assert used["weights"]["intention"]["sha256"] == file_sha256(INTENTION)
    assert used["weights"]["pnse"]["sha256"] == file_sha256(PNSE)


@pytest.fixture
def copied(tmp_path):
    """The shipped intention checkpoint and its weights, copied."""
    pt, st = tmp_path / "net.pt", tmp_path / "net.safetensors"
    shutil.copy(INTENTION, pt)
    shutil.copy(INTENTION.with_suffix(".safetensors"), st)
    return pt, st


def negate_tensors(st):
    """Rewrite the tensor data (weights negated), keeping the header and metadata: what
    an edit with another tool leaves."""
    data = bytearray(st.read_bytes())
    offset = _header(st)[1]
    body = np.frombuffer(bytes(data[offset:]), "<f4")
    data[offset:] = (-body).astype("<f4").tobytes()
    st.write_bytes(bytes(data))


def stale_checkpoint(pt):
    """The checkpoint changed after the export (retrained): other bytes."""
    import torch

    ck = torch.load(pt, map_location="cpu", weights_only=True)
    name = next(iter(ck["state_dict"]))
    ck["state_dict"][name] = ck["state_dict"][name] + 1.0
    torch.save(ck, pt)


def opts(pt, engine="auto"):
    return RunOptions(suite="quick", policy=f"checkpoint:{pt}", winner="max-id", engine=engine)


@pytest.mark.parametrize(
    "spoil,why",
    [
        (lambda pt, st: negate_tensors(st), "its tensors are not the ones it was exported with"),
        (lambda pt, st: stale_checkpoint(pt), "was exported from a checkpoint with sha256"),
    ],
)
def test_mismatched_weights_run_torch_with_a_warning_or_are_refused(copied, spoil, why):
    pt, st = copied
    assert native_weights(opts(pt)) is not None
    spoil(pt, st)
    assert why in weights_mismatch(pt, st)
    with pytest.warns(WeightsWarning, match="--engine auto runs torch: .*" + why):
        assert native_weights(opts(pt)) is None
    used = engine_used(opts(pt))
    assert used["engine_used"] == "torch"
    assert used["weights"]["intention"]["sha256"] == file_sha256(pt)
    with pytest.raises(EvalError, match="--engine native runs the native planner: .*re-export"):
        native_weights(opts(pt, "native"), required=True)
    # The LaCAM shield needs the native planner: it cannot fall back either.
    shielded = RunOptions(suite="quick", policy=f"checkpoint:{pt}", winner="max-id", shield="lacam")
    with pytest.raises(EvalError, match="--shield lacam runs the native planner: .*" + why):
        check_options(shielded)
    # Re-exporting makes them match again.
    assert main(["export-weights", str(pt), str(st)]) == 0
    assert weights_mismatch(pt, st) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native_weights(opts(pt)) is not None


def test_weights_without_hashes_are_not_trusted(copied):
    pt, st = copied
    from dpcn.nets.export import write_safetensors

    # An export from before the hashes: same tensors, no source hash.
    meta = {k: v for k, v in safetensors_metadata(st).items() if k not in (SOURCE_HASH, DATA_HASH)}
    import torch

    state = torch.load(pt, map_location="cpu", weights_only=True)["state_dict"]
    write_safetensors(st, state, meta)
    assert "records no source_sha256" in weights_mismatch(pt, st)
    with pytest.warns(WeightsWarning):
        assert engine_used(opts(pt))["engine_used"] == "torch"


def test_tampered_weights_give_the_torch_result_in_dpcn_solve(tmp_path, copied, capsys):
    """Policy weights negated in the .safetensors: auto once used them and
    failed where torch solved; now it runs torch, says so, and records it."""
    pt, st = copied
    negate_tensors(st)
    inst = _core.Instance.random(10, 10, 0.1, 4, seed=3, index=0)
    m, s = tmp_path / "i.map", tmp_path / "i-random-1.scen"
    inst.write(str(m), str(s))

    def solve(*extra):
        js = tmp_path / "out.json"
        rc = main(
            ["solve", "--map", str(m), "--scen", str(s), "--agents", "4", "--quiet"]
            + ["--planner", f"checkpoint:{pt}", "--winner", "max-id", "--max-steps", "64"]
            + ["--json", str(js), *extra]
        )
        return rc, json.loads(js.read_text()), capsys.readouterr()

    rc_auto, auto, out = solve()
    assert "dpcn solve: warning: --engine auto runs torch" in out.err, out.err
    assert auto["engine"] == "auto" and auto["engine_used"] == "torch"
    assert auto["weights"]["intention"]["sha256"] == file_sha256(pt)
    rc_torch, torch_run, _ = solve("--engine", "torch")
    assert (rc_auto, auto["solved"], auto["el"]) == (rc_torch, torch_run["solved"], torch_run["el"])
    rc = main(
        ["solve", "--map", str(m), "--scen", str(s), "--agents", "4", "--quiet"]
        + ["--planner", f"checkpoint:{pt}", "--winner", "max-id", "--engine", "native"]
    )
    err = capsys.readouterr()
    assert rc == 2 and "re-export" in err.out + err.err


def test_eval_json_records_the_engine_and_hashes(tmp_path):
    js = tmp_path / "r.json"
    rc = main(
        ["eval", "--suite", "quick", "--settings", "16a_20x20_d00", "--instances", "1"]
        + ["--envs", "1", "--quiet", "--json", str(js)]
    )
    assert rc == 0
    config = json.loads(js.read_text())["config"]
    assert config["engine"] == "auto" and config["engine_used"] == "native"
    assert config["weights"] == {
        "intention": {
            "file": "dpcn/checkpoints/intention_small.pt",
            "sha256": file_sha256(INTENTION),
        },
        "pnse": {"file": "dpcn/checkpoints/pnse.pt", "sha256": file_sha256(PNSE)},
    }


# --- property test: mutated weight files ------------------------------------------------


@st.composite
def mutated_weights(draw):
    """The shipped PNSE's weights with a few edits, most in the header (where the
    reader's decisions are), some in the data."""
    data = bytearray(PNSE.with_suffix(".safetensors").read_bytes())
    head = 8 + int.from_bytes(data[:8], "little")
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.integers(0, 4))
        i = draw(st.integers(0, head + 64))
        if op == 0 and i < len(data):
            data[i] = draw(st.integers(0, 255))
        elif op == 1:
            data[i:i] = draw(st.sampled_from([b"[", b"{", b'"', b"9" * 25, b"-1", b"\xff"]))
        elif op == 2:
            del data[i : i + draw(st.integers(1, 16))]
        elif op == 3 and len(data) >= 8:
            data[:8] = draw(st.integers(0, 2**64 - 1)).to_bytes(8, "little")
        else:
            del data[draw(st.integers(0, len(data))) :]
    return bytes(data)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=mutated_weights())
def test_mutated_weight_files_read_or_raise_named_errors(tmp_path, data):
    st_path = tmp_path / "pnse.safetensors"
    st_path.write_bytes(data)
    try:
        _core.NativePnse(str(st_path))  # the Rust reader
    except _core.DpcnError as e:
        assert str(st_path) in str(e)
    try:  # the Python header reader behind the hash check
        safetensors_metadata(st_path)
        safetensors_data_sha256(st_path)
    except CheckpointError as e:
        assert str(st_path) in str(e)


def test_nan_weights_are_refused_naming_the_file(tmp_path, copied):
    """NaN weights once surfaced as 'probability NaN' of some agent, far from the file."""
    import torch

    from dpcn.nets.export import write_safetensors
    from dpcn.nets.intention import load_checkpoint

    pt, st_path = copied
    ck = torch.load(pt, map_location="cpu", weights_only=True)
    name = next(iter(ck["state_dict"]))
    ck["state_dict"][name] = ck["state_dict"][name].clone()
    ck["state_dict"][name].view(-1)[0] = float("nan")
    torch.save(ck, pt)
    with pytest.raises(CheckpointError, match=rf"{pt}: state_dict\['{name}'\] holds NaN"):
        load_checkpoint(pt)
    meta = safetensors_metadata(st_path)
    write_safetensors(st_path, ck["state_dict"], meta)
    with pytest.raises(_core.DpcnError, match=rf"{st_path}.*tensor {name}: value NaN"):
        _core.NativeIntention(str(st_path))
