"""The solution reader and `dpcn validate` on files a solver did not write: coordinates
past int32 or the map, non-UTF-8 bytes, odd digits, junk between pairs, and plans
longer than 4096 timesteps (the core's checker once kept timesteps modulo 4096).
Property tests (hypothesis) mutate valid files: the reader returns a plan or raises
SolutionFormatError, nothing else."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dpcn import _core
from dpcn.cli import main
from dpcn.solution import (
    OffMapError,
    SolutionFormatError,
    make_header,
    read_solution,
    write_solution,
)


@pytest.fixture
def corridor(tmp_path):
    """A 2x5 open map, one agent from (0,0) to (0,4) as (row, col)."""
    inst = _core.Instance.from_arrays(np.zeros((2, 5), bool), [[0, 0]], [[0, 4]])
    m, s = tmp_path / "c.map", tmp_path / "c-random-1.scen"
    inst.write(str(m), str(s))
    return inst, m, s


def plan_file(tmp_path, inst, paths, name="sol.txt"):
    paths = np.asarray(paths, np.int32)
    header = make_header(
        inst, paths, map_file="c.map", solver="t", solved=True, comp_time_ms=0, seed=0
    )
    p = tmp_path / name
    write_solution(p, paths, header, inst)
    return p


def validate(m, s, sol, capsys, agents=1):
    rc = main(["validate", "--map", str(m), "--scen", str(s), "--agents", str(agents), str(sol)])
    out = capsys.readouterr()
    return rc, " ".join((out.out + out.err).split())


STRAIGHT = [[[0, c]] for c in range(5)]


def test_a_valid_plan_is_valid(tmp_path, corridor, capsys):
    inst, m, s = corridor
    rc, out = validate(m, s, plan_file(tmp_path, inst, STRAIGHT), capsys)
    assert rc == 0 and "valid" in out, out


def test_a_coordinate_past_int32_is_off_the_map_not_wrapped(tmp_path, corridor, capsys):
    # 4294967300 wrapped to 4 as int32: the plan read as valid.
    inst, m, s = corridor
    sol = plan_file(tmp_path, inst, STRAIGHT)
    text = sol.read_text().replace("4:(4,0),", "4:(4294967300,0),")
    sol.write_text(text)
    rc, out = validate(m, s, sol, capsys)
    line = text.splitlines().index("4:(4294967300,0),") + 1
    assert rc == 1, out
    assert f"sol.txt:{line}: agent 0 is off the map at timestep 4" in out, out
    with pytest.raises(OffMapError, match="timestep 4"):
        read_solution(sol, map_shape=(2, 5))
    # Without a map to bound them, coordinates must still fit int32.
    with pytest.raises(SolutionFormatError, match="agent 0 at timestep 4: .* out of range"):
        read_solution(sol)


@pytest.mark.parametrize(
    "label,rest,pattern",
    [
        ("4", "(9223372036854775808,0),", "agent 0 is off the map at timestep 4"),
        ("4", "(1" + "0" * 5000 + ",0),", "agent 0 is off the map at timestep 4"),
        ("4", "(-1,0),", r"agent 0 is off the map at timestep 4: \(x,y\) = \(-1,0\)"),
        ("4", "(4,2),", r"off the map .* 2 high \(y < 2\)"),
    ],
)
def test_out_of_range_coordinates_name_line_agent_timestep(
    tmp_path, corridor, capsys, label, rest, pattern
):
    inst, m, s = corridor
    sol = plan_file(tmp_path, inst, STRAIGHT)
    sol.write_text(sol.read_text().replace("4:(4,0),", f"{label}:{rest}"))
    rc, out = validate(m, s, sol, capsys)
    assert rc == 1 and "Traceback" not in out, out
    assert __import__("re").search(pattern, out), out


@pytest.mark.parametrize(
    "edit,pattern",
    [
        (("3:(3,0),", "\u00b3:(3,0),"), r"sol\.txt:\d+: expected 't:\(x,y\),\.\.\.'"),
        (("3:(3,0),", "\u0663:(3,0),"), r"expected 't:\(x,y\),\.\.\.'"),
        (
            ("3:(3,0),", "3:(3,0),junk"),
            r"timestep 3: expected '\(x,y\),\(x,y\),\.\.\.', got 'junk'",
        ),
        (("3:(3,0),", "3:(3,0)x(3,0),"), r"timestep 3: expected .* got 'x\(3,0\),'"),
        (("3:(3,0),", "3:(3,0)(3,0),"), r"timestep 3: expected .* got '\(3,0\),'"),
        (("3:(3,0),", "3:(3,\u0660),"), r"timestep 3: expected"),
        (("3:(3,0),", "3:(3,0),,"), r"timestep 3: expected"),
        (("3:(3,0),", "3:(3,0"), r"timestep 3: expected"),
        (("solution=", "solution=junk"), r"expected 'solution=' alone"),
        (("3:(3,0),", "99999999999999999999999:(3,0),"), r"expected 't:"),
    ],
)
def test_strict_grammar(tmp_path, corridor, capsys, edit, pattern):
    inst, m, s = corridor
    sol = plan_file(tmp_path, inst, STRAIGHT)
    sol.write_text(sol.read_text().replace(*edit))
    with pytest.raises(SolutionFormatError, match=pattern):
        read_solution(sol)
    rc, out = validate(m, s, sol, capsys)
    assert rc == 2 and out.startswith("dpcn validate: error:"), out


def test_spaces_and_a_missing_trailing_comma_are_fine(tmp_path, corridor, capsys):
    inst, m, s = corridor
    sol = plan_file(tmp_path, inst, STRAIGHT)
    sol.write_text(
        sol.read_text().replace("3:(3,0),", "3: ( 3 , 0 ) ").replace("4:(4,0),", "4:(4,0)")
    )
    assert validate(m, s, sol, capsys)[0] == 0


def test_non_utf8_is_a_clear_error(tmp_path, corridor, capsys):
    inst, m, s = corridor
    sol = plan_file(tmp_path, inst, STRAIGHT)
    data = sol.read_bytes().replace(b"solver=t", b"solver=\xe9t")
    sol.write_bytes(data)
    line = data.split(b"\n").index(b"solver=\xe9t") + 1
    with pytest.raises(SolutionFormatError, match=rf"sol\.txt:{line}: not UTF-8 text \(byte 0xe9"):
        read_solution(sol)
    rc, out = validate(m, s, sol, capsys)
    assert rc == 2 and "not UTF-8" in out and "Traceback" not in out, out


def test_validate_agents_must_be_positive(tmp_path, corridor, capsys):
    inst, m, s = corridor
    sol = plan_file(tmp_path, inst, STRAIGHT)
    with pytest.raises(SystemExit):
        validate(m, s, sol, capsys, agents=-1)
    err = capsys.readouterr().err
    assert "argument --agents: expected an integer in 1.." in err and "got -1" in err, err


@pytest.mark.parametrize("enter", [4095, 4096, 4097, 100_000])
def test_plans_longer_than_4096_steps_are_checked_exactly(tmp_path, capsys, enter):
    # Agent 0 leaves cell (0,1) at timestep 1; agent 1 enters it at `enter`, exactly
    # 4096 steps later for enter=4096: once a false vertex collision.
    inst = _core.Instance.from_arrays(np.zeros((1, 4), bool), [[0, 1], [0, 3]], [[0, 0], [0, 1]])
    m, s = tmp_path / "c.map", tmp_path / "c-random-1.scen"
    inst.write(str(m), str(s))
    b = np.full(enter + 1, 3)
    b[enter - 1], b[enter] = 2, 1
    a = np.zeros(enter + 1, int)
    a[0] = 1
    paths = np.stack([np.stack([np.zeros_like(a), a], 1), np.stack([np.zeros_like(b), b], 1)], 1)
    sol = plan_file(tmp_path, inst, paths)
    rc, out = validate(m, s, sol, capsys, agents=2)
    assert rc == 0, out
    inst.validate_solution(paths)
    # A real vertex collision right after is still found at its timestep.
    bad = np.concatenate([paths, [[[0, 0], [0, 0]]]])
    with pytest.raises(_core.InfeasibleError, match=f"vertex collision .* timestep {enter + 1}"):
        inst.validate_solution(bad, check_goals=False)


# --- property tests: mutated files -------------------------------------------------------

VALID = (
    "agents=2\nmap_file=c.map\nsolver=t\nsolved=1\nsoc=4\nmakespan=2\n"
    "starts=(0,0),(4,1),\ngoals=(2,0),(4,0),\nsolution=\n"
    "0:(0,0),(4,1),\n1:(1,0),(4,0),\n2:(2,0),(4,0),\n"
)
PIECES = st.sampled_from(
    [
        "(",
        ")",
        ",",
        ":",
        "=",
        "\n",
        " ",
        "-",
        "0",
        "9",
        "4294967296",
        "9" * 30,
        "\u00b3",
        "\u0663",
        "solution=",
        "\r",
        "\x00",
        "\ufeff",
        "(1,1),",
    ]
)


@st.composite
def mutated(draw):
    data = bytearray(VALID.encode())
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.integers(0, 3))
        i = draw(st.integers(0, len(data)))
        if op == 0 and data:
            data[min(i, len(data) - 1)] = draw(st.integers(0, 255))
        elif op == 1:
            data[i:i] = draw(PIECES).encode()
        elif op == 2:
            del data[i : i + draw(st.integers(1, 8))]
        else:
            data[i:i] = draw(st.binary(max_size=4))
    return bytes(data)


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=mutated(), bounded=st.booleans())
def test_mutated_files_read_or_raise_solution_format_error(tmp_path, data, bounded):
    p = tmp_path / "fuzz.txt"
    p.write_bytes(data)
    try:
        sol = read_solution(p, map_shape=(2, 5) if bounded else None)
    except SolutionFormatError as e:
        assert str(p) in str(e)
        return
    # What reads back is a plan of int32 coordinates within the bounds.
    assert sol.paths.dtype == np.int32 and sol.paths.ndim == 3
    if bounded and sol.paths.size:
        assert sol.paths.min() >= 0 and sol.paths[..., 0].max() < 2
        assert sol.paths[..., 1].max() < 5


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    plan=st.integers(1, 6).flatmap(
        lambda n: st.lists(
            st.lists(
                st.tuples(st.integers(0, 2**31 - 2), st.integers(0, 2**31 - 2)),
                min_size=n,
                max_size=n,
            ),
            min_size=1,
            max_size=5,
        )
    )
)
def test_written_plans_read_back_the_same(tmp_path, plan):
    paths = np.array(plan, np.int64)
    p = tmp_path / "rt.txt"
    write_solution(p, paths, {"agents": paths.shape[1], "solver": "t"})
    back = read_solution(p)
    np.testing.assert_array_equal(back.paths, paths)
