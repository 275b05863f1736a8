"""Result files of `dpcn eval`: one run per file (a lock with the owner's pid, stale
locks taken over), `--resume` refusing partial files that were edited (schema
version, a setting twice, per_instance rows short of `instances`, other weights), and
JSON nesting bounded before parsing. A property test mutates a real result: the reader
returns it or raises EvalError, nothing else."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dpcn.atomic import FileLockedError, file_lock
from dpcn.cli import main
from dpcn.eval import EvalError
from dpcn.eval.results import MAX_JSON_DEPTH, json_depth, load_json, parse_json_bounded

ARGS = ["eval", "--suite", "quick", "--instances", "2", "--envs", "1", "--quiet"]
ARGS += ["--policy", "greedy", "--winner", "max-id"]


def run(capsys, *extra):
    rc = main([*ARGS, *extra])
    out = capsys.readouterr()
    return rc, " ".join((out.out + out.err).split())


@pytest.fixture(scope="module")
def partial(tmp_path_factory):
    """A real result of two settings, marked partial: what an interrupted run leaves."""
    p = tmp_path_factory.mktemp("res") / "r.json"
    assert main([*ARGS, "--settings", "16a_20x20_d00,16a_20x20_d15", "--json", str(p)]) == 0
    result = json.loads(p.read_text())
    result["complete"] = False
    result["config"]["settings"] = None  # resumed by a run of the whole suite
    return result


def write(tmp_path, result, name="part.json"):
    p = tmp_path / name
    p.write_text(json.dumps(result))
    return p


def test_a_clean_partial_file_resumes(tmp_path, capsys, partial):
    p = write(tmp_path, partial)
    rc, out = run(capsys, "--json", str(p), "--resume")
    assert rc == 0, out
    assert "resuming" in out and "2 settings done, 1 to run" in out
    assert len(json.loads(p.read_text())["settings"]) == 3
    assert not (tmp_path / "part.json.lock").exists()


def edited(partial, how):
    r = json.loads(json.dumps(partial))
    how(r)
    return r


@pytest.mark.parametrize(
    "how,pattern",
    [
        (lambda r: r.update(schema_version=99), "schema_version 99, but this dpcn reads version 1"),
        (
            lambda r: r["settings"].append(r["settings"][0]),
            "holds setting '16a_20x20_d00' twice",
        ),
        (
            lambda r: r["settings"][1].update(per_instance=r["settings"][1]["per_instance"][:1]),
            "setting '16a_20x20_d15' has 1 per_instance records but says instances=2",
        ),
        (
            lambda r: r["config"].update(
                weights={"intention": {"file": "x.pt", "sha256": "ab" * 32}}
            ),
            "was made with other network weights",
        ),
        (lambda r: r["config"].update(seed=5), "was made with seed=5"),
        # summaries that their per-instance rows contradict, a repeated instance
        (
            lambda r: r["settings"][0].update(sr=0.123),
            "setting '16a_20x20_d00' says sr=0.123, but its per_instance rows give sr=",
        ),
        (
            lambda r: r["settings"][1].update(solved=r["settings"][1]["solved"] + 1),
            "setting '16a_20x20_d15' says solved=",
        ),
        (
            lambda r: r["settings"][0]["per_instance"][1].update(index=0),
            "setting '16a_20x20_d00' holds instance index 0 twice",
        ),
        # a nested key missing: the message names that key and where it is
        (
            lambda r: r["settings"][1]["per_instance"][0].pop("solved"),
            "$.settings[1].per_instance[0]: missing required key 'solved'",
        ),
    ],
)
def test_resume_refuses_edited_partial_files(tmp_path, capsys, partial, how, pattern):
    p = write(tmp_path, edited(partial, how))
    before = p.read_text()
    rc, out = run(capsys, "--json", str(p), "--resume")
    assert rc == 2 and "dpcn eval: error: --resume" in out and pattern in out, out
    assert p.read_text() == before  # refused before anything was written


@pytest.mark.parametrize(
    "text,pattern",
    [
        ("[" * 100_000 + "]" * 100_000, "nested 100000 deep, more than the 64 allowed"),
        ('{"a": ' * 5000 + "1" + "}" * 5000, "nested 5000 deep"),
        ('{"schema_version": NaN}', "holds NaN"),
        ("\xff\xfe{}", "not UTF-8"),
        ("", "not JSON"),
    ],
)
def test_unreadable_partial_files_are_clear_errors(tmp_path, capsys, text, pattern):
    p = tmp_path / "bad.json"
    p.write_bytes(text.encode("latin-1") if text.startswith("\xff") else text.encode())
    with pytest.raises(EvalError, match=pattern):
        load_json(p)
    rc, out = run(capsys, "--json", str(p), "--resume")
    assert rc == 2 and pattern in out and "Traceback" not in out, out


def test_a_result_file_past_the_size_limit_is_refused_unread(tmp_path, capsys, monkeypatch):
    from dpcn.eval import results

    p = tmp_path / "big.json"
    p.write_text(json.dumps({"pad": "x" * 5000}))
    monkeypatch.setattr(results, "MAX_RESULT_BYTES", 4096)
    with pytest.raises(EvalError, match="big.json: more than 4,096 bytes"):
        load_json(p)
    rc, out = run(capsys, "--json", str(p), "--resume")
    assert rc == 2 and "more than 4,096 bytes" in out, out


def test_resume_of_a_network_run_refuses_a_file_without_its_weights(tmp_path, capsys):
    p = tmp_path / "learned.json"
    flags = ["eval", "--suite", "quick", "--settings", "16a_20x20_d00", "--instances", "1"]
    flags += ["--envs", "1", "--quiet", "--policy", "learned", "--json", str(p)]
    assert main(flags) in (0, 1)
    result = json.loads(p.read_text())
    assert result["config"]["weights"] is not None
    result["complete"] = False
    for weights in (None, "missing"):
        if weights is None:
            result["config"]["weights"] = None
        else:
            del result["config"]["weights"]
        p.write_text(json.dumps(result))
        rc = main([*flags, "--resume"])
        o = capsys.readouterr()
        out = " ".join((o.out + o.err).split())
        assert rc == 2, out
        shown = "null" if weights is None else "missing"
        assert f"learned.json: config.weights is {shown}, but this run uses networks" in out


def test_depth_ignores_brackets_inside_strings():
    text = json.dumps({"a": ["[" * 500, {"b": "{{{{"}]})
    assert json_depth(text) == 3
    assert parse_json_bounded(text)["a"][0] == "[" * 500
    assert json_depth("[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH) == MAX_JSON_DEPTH


def test_a_second_run_on_the_same_file_is_refused(tmp_path, capsys):
    p = tmp_path / "r.json"
    with file_lock(p) as lock:
        owner = json.loads(lock.read_text())
        assert owner["pid"] == os.getpid()
        rc, out = run(capsys, "--settings", "16a_20x20_d00", "--json", str(p))
        assert rc == 2 and f"being written by another dpcn run (pid {os.getpid()})" in out, out
        assert not p.exists()
        with pytest.raises(FileLockedError):
            with file_lock(p):
                pass
    assert not lock.exists()
    # The --csv file is locked too.
    csv = tmp_path / "r.csv"
    with file_lock(csv):
        rc, out = run(capsys, "--settings", "16a_20x20_d00", "--json", str(p), "--csv", str(csv))
        assert rc == 2 and "r.csv is being written" in out, out


def test_a_stale_lock_is_taken_over(tmp_path, capsys):
    p = tmp_path / "r.json"
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    lock = tmp_path / "r.json.lock"
    lock.write_text(json.dumps({"pid": gone.pid, "host": os.uname().nodename, "started": 0}))
    rc, out = run(capsys, "--settings", "16a_20x20_d00", "--json", str(p))
    assert rc == 0, out
    assert json.loads(p.read_text())["complete"] is True
    assert not lock.exists()
    # An unreadable lock (its writer killed before it wrote) is stale too, once it is
    # older than a writer needs; a fresh one is left to its writer.
    lock.write_text("")
    rc, out = run(capsys, "--settings", "16a_20x20_d00", "--json", str(p))
    assert rc == 2 and "created moments ago and holds no owner yet" in out, out
    assert f"pid {os.getpid()}" not in out  # not this run's own pid as the owner's
    os.utime(lock, (0, 0))
    assert run(capsys, "--settings", "16a_20x20_d00", "--json", str(p))[0] == 0


def test_a_lock_that_cannot_be_written_is_named_and_removed(tmp_path):
    import resource

    csv = tmp_path / "r.csv"
    r = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", *ARGS, "--settings", "16a_20x20_d00"]
        + ["--csv", str(csv)],
        capture_output=True,
        text=True,
        timeout=120,
        # A file-size limit of 0: no byte can be written (as on a full disk).
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0)),
    )
    assert r.returncode == 2, r.stderr
    assert f"{csv}.lock: cannot write the lock (file too large)" in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_two_processes_on_one_file(tmp_path):
    """Two evals on one --json: the second is refused while the first
    runs; the first's result is the file's."""
    p = tmp_path / "r.json"
    hold = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom dpcn.atomic import file_lock\n"
            "with file_lock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(60)\n",
            str(p),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert hold.stdout.readline().strip() == "held"
        second = subprocess.run(
            [sys.executable, "-m", "dpcn.cli", *ARGS, "--json", str(p)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert second.returncode == 2, second.stderr
        assert f"pid {hold.pid}" in second.stderr and "Traceback" not in second.stderr
    finally:
        hold.kill()
        hold.wait()


# --- property test: mutated result files ----------------------------------------------


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_mutated_results_load_or_raise_eval_error(tmp_path, partial, data):
    text = bytearray(json.dumps(partial, indent=1).encode())
    for _ in range(data.draw(st.integers(1, 5))):
        i = data.draw(st.integers(0, len(text)))
        op = data.draw(st.integers(0, 2))
        if op == 0 and i < len(text):
            text[i] = data.draw(st.sampled_from(b'{}[]",:0-9en \xff'))
        elif op == 1:
            piece = data.draw(
                st.sampled_from([b"[" * 3000, b"NaN", b"1e999", b"-1", b'"x"', b"null", b"\xc3"])
            )
            text[i:i] = piece
        else:
            del text[i : i + data.draw(st.integers(1, 30))]
    p = tmp_path / "fuzz.json"
    p.write_bytes(bytes(text))
    try:
        result = load_json(p)
    except EvalError as e:
        assert str(p) in str(e)
        return
    assert isinstance(result, dict) and result["schema_version"] == 1
