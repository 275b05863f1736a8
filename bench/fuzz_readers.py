"""Fuzz the readers of files users hand dpcn: solution files (`dpcn.solution.read_solution`,
what `dpcn validate` reads), eval result files (`dpcn.eval.results.load_json`, what
`dpcn eval --resume` and `dpcn plot` read) and `.safetensors` weights: `safetensors`, the
Rust reader behind `--engine native` (`_core.NativePnse`), and `safetensors_header`, the
Python header reader behind the weights' hash check; and the POGEMA YAML reader of the
core (`_core.read_pogema_maps`, `_core.read_pogema_spec`, what `dpcn eval --suite
pogema-*` reads). Each reader gets `--cases` mutations of a valid file (bytes replaced,
inserted, deleted, numbers swapped for huge or odd ones, brackets piled up, the file cut
short), seeded, so a run repeats exactly.

Every outcome is counted: `ok` (read), `clear` (the reader's own error naming the file:
SolutionFormatError, EvalError, DpcnError, CheckpointError) and `uncaught` (anything
else, which would be a traceback at the CLI: must be 0). The YAML readers are also
compared with PyYAML's safe loader (what POGEMA's toolbox reads these files with), where
PyYAML is installed: every file the core accepts must be one PyYAML reads, to the same
maps or the same evaluation grid (`differs`: must be 0); files the core refuses and
PyYAML reads are counted (`refused_valid`: the core reads a subset of YAML). A crash of
the process (the reader used to overflow its stack on deep nesting) ends the run.
Prints a table and, with --json, one JSON object.

    python bench/fuzz_readers.py                 # 100,000 cases per reader
    python bench/fuzz_readers.py --cases 2000 --json out.json
    python bench/fuzz_readers.py --readers pogema_maps,pogema_spec
"""

from __future__ import annotations

import argparse
import json
import random
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from dpcn import DpcnError, _core
from dpcn.checkpoints import PNSE
from dpcn.eval import EvalError
from dpcn.eval.results import load_json
from dpcn.nets import CheckpointError
from dpcn.nets.export import safetensors_data_sha256, safetensors_metadata
from dpcn.solution import SolutionFormatError, make_header, read_solution, write_solution

PIECES = [
    b"(",
    b")",
    b",",
    b":",
    b"=",
    b"\n",
    b" ",
    b"-",
    b"[",
    b"{",
    b'"',
    b"[" * 5000,
    b"4294967296",
    b"9223372036854775808",
    b"9" * 40,
    b"-1",
    b"NaN",
    b"1e999",
    b"null",
    b"\xff",
    b"\xc3",
    "\u00b3".encode(),
    "\u0663".encode(),
    b"\x00",
]


# YAML's own syntax, for the POGEMA readers: indicators, other scalar types, indentation.
YAML_PIECES = [
    b"- ",
    b": ",
    b"|-",
    b"|+",
    b">",
    b"&a ",
    b"*a",
    b"!!str ",
    b"'",
    b"\t",
    b"# ",
    b"? ",
    b"---\n",
    b"yes",
    b"null",
    b"~",
    b"0x1F",
    b"012",
    b"1e3",
    b"2024-01-01",
    b"{a: 1}",
    b"\\n",
    b"\r",
    b"  ",
    b"\n  ",
    b"\xc2\x85",
]


def mutate(rng: random.Random, seed: bytes, focus: int, pieces: list[bytes] = PIECES) -> bytes:
    """1-6 edits of `seed`, half of them within its first `focus` bytes, inserting
    `pieces`."""
    data = bytearray(seed)
    for _ in range(rng.randint(1, 6)):
        span = focus if rng.random() < 0.5 else len(data)
        i = rng.randint(0, max(min(span, len(data)), 0))
        op = rng.randrange(6)
        if op == 0 and i < len(data):
            data[i] = rng.randrange(256)
        elif op == 1:
            data[i:i] = rng.choice(pieces)
        elif op == 2:
            del data[i : i + rng.randint(1, 16)]
        elif op == 3:  # swap a run of digits for an odd number
            j = next((k for k in range(i, min(len(data), i + 200)) if chr(data[k]).isdigit()), None)
            if j is not None:
                end = j
                while end < len(data) and chr(data[end]).isdigit():
                    end += 1
                data[j:end] = rng.choice(PIECES[12:18])
        elif op == 4:
            del data[rng.randint(0, len(data)) :]
        elif len(data) >= 8:  # a safetensors header length, or 8 odd bytes elsewhere
            data[:8] = rng.randrange(2**64).to_bytes(8, "little")
    return bytes(data)


def solution_seed(tmp: Path) -> bytes:
    import numpy as np

    inst = _core.Instance.random(12, 12, 0.2, 6, seed=1, index=0)
    plan = np.stack([np.asarray(inst.starts)] * 3)  # a short plan: the grammar is the point
    header = make_header(
        inst, plan, map_file="m.map", solver="fuzz", solved=False, comp_time_ms=1, seed=0
    )
    p = tmp / "seed.txt"
    write_solution(p, plan, header, inst)
    return p.read_bytes()


def result_seed(tmp: Path) -> bytes:
    from dpcn.cli import main

    p = tmp / "seed.json"
    rc = main(
        ["eval", "--suite", "quick", "--settings", "16a_20x20_d00", "--instances", "2"]
        + ["--envs", "1", "--policy", "greedy", "--winner", "max-id", "--quiet"]
        + ["--json", str(p)]
    )
    assert rc == 0
    # Wall times, the clock and the versions differ per run: fixed values, so the same
    # seed mutates the same bytes.
    result = json.loads(p.read_text())
    result["config"].update(
        started="2026-01-01T00:00:00+00:00", command="dpcn eval", total_wall_s=1.0
    )
    versions = result["config"]["versions"]
    versions.update({k: "x" for k, v in versions.items() if isinstance(v, str)})
    versions.update(git_commit=None, git_dirty=None)
    for s in result["settings"]:
        for rec in [s, *s["per_instance"]]:
            for key in ("et", "wall_s", "agent_steps_per_s"):
                if key in rec:
                    rec[key] = 0.25
    return (json.dumps(result, indent=1) + "\n").encode()


# --- the POGEMA YAML reader beside PyYAML ---------------------------------------------

POGEMA_DIR = Path(__file__).resolve().parents[2] / "shared" / "pogema-benchmark"
SMALL_SPEC = """algorithms:
  LaCAM:
    name: LaCAM
  #DCC: # off
environment:
  collision_system: soft
  map_name:
    grid_search: [m-000, m-001,
      m-002]
  max_episode_steps: 128
  num_agents:
    grid_search: [2, 3]
  on_target: nothing
  seed: 0
results_views:
  v:
    name: Mazes $20\\times20$
    ticks: [8, 16]
scenarios:
  Scenario-1:
    agents_xy: [[0, 1], [
        2, 0], [1, 1]]
    map_name: m-001
    seed: 0
    targets_xy: [[2, 2], [0, 0], [1, 2]]
"""
SMALL_MAPS = '"m-000": |-\n  .#..\n  ..#.\n  ....\nm-001: |-\n  !@$.\n  #..#\nm-002: |-\n  ....\n'


def pogema_spec_seed(tmp: Path) -> bytes:
    """A small spec in the files' own shapes (the real ones are 100 KB of numbers: most
    mutations would land there)."""
    return SMALL_SPEC.encode()


def pogema_maps_seed(tmp: Path) -> bytes:
    return SMALL_MAPS.encode()


class Differs(Exception):
    """The core read a file that PyYAML reads otherwise, or does not read at all."""


def _int(v: Any, where: str) -> int:
    if type(v) is not int or not 0 <= v < 2**63:
        raise ValueError(f"{where}: not an integer in 0..2^63-1: {v!r}")
    return v


def _str(v: Any, where: str) -> str:
    if type(v) is not str:
        raise ValueError(f"{where}: not a string: {v!r}")
    return v


def _pairs(v: Any, where: str) -> list[tuple[int, int]]:
    if not isinstance(v, list):
        raise ValueError(f"{where}: not a list")
    out = []
    for k, p in enumerate(v):
        if not isinstance(p, list) or len(p) != 2:
            raise ValueError(f"{where}[{k}]: not a pair")
        out.append((_int(p[0], where), _int(p[1], where)))
    return out


def _one_or_grid(v: Any, where: str, each: Callable[[Any, str], Any]) -> list:
    if isinstance(v, dict):
        g = v.get("grid_search")
        if not isinstance(g, list) or not g:
            raise ValueError(f"{where}.grid_search: not a non-empty list")
        return [each(x, where) for x in g]
    return [each(v, where)]


def spec_as_pyyaml_reads_it(doc: Any) -> dict:
    """What the core's reader gives, made from PyYAML's reading of the file by the same
    rules (`pogema.rs`, `parse_spec`); ValueError where those rules refuse it."""
    if not isinstance(doc, dict) or not isinstance(doc.get("environment"), dict):
        raise ValueError("no environment mapping")
    env = doc["environment"]
    agents = _one_or_grid(env.get("num_agents"), "num_agents", _int)
    if 0 in agents:
        raise ValueError("0 agents")
    horizon = _int(env.get("max_episode_steps"), "max_episode_steps")
    if horizon == 0:
        raise ValueError("horizon 0")
    on_target = _str(env.get("on_target"), "on_target")
    if on_target not in ("nothing", "restart"):
        raise ValueError("on_target")
    out = {
        "map_names": _one_or_grid(env.get("map_name"), "map_name", _str),
        "agents": agents,
        "horizon": horizon,
        "seeds": _one_or_grid(env.get("seed"), "seed", _int),
        "on_target": on_target,
        "collision_system": _str(env.get("collision_system"), "collision_system"),
        "scenarios": [],
    }
    if "scenarios" in doc:
        block = doc["scenarios"]
        if not isinstance(block, dict):
            raise ValueError("scenarios: not a mapping")
        for name, sc in block.items():
            if not isinstance(sc, dict):
                raise ValueError(f"scenario {name}: not a mapping")
            starts = _pairs(sc.get("agents_xy"), "agents_xy")
            targets = sc.get("targets_xy")
            if on_target == "restart":
                if not isinstance(targets, list):
                    raise ValueError("targets_xy")
                seqs = [_pairs(t, "targets_xy") for t in targets]
                if any(not q for q in seqs):
                    raise ValueError("an empty goal sequence")
                goals = [q[0] for q in seqs]
            else:
                goals, seqs = _pairs(targets, "targets_xy"), []
            if len(starts) != len(goals):
                raise ValueError("agents_xy and targets_xy differ in length")
            out["scenarios"].append(
                {
                    "name": _str(name, "scenario name"),
                    "map_name": _str(sc.get("map_name"), "map_name"),
                    "seed": _int(sc.get("seed"), "seed"),
                    "starts": starts,
                    "goals": goals,
                    "sequences": seqs,
                }
            )
    return out


def maps_as_pyyaml_reads_them(doc: Any) -> list:
    """(name, rows, has_markers) per map from PyYAML's reading, by the rules of
    `parse_maps`; ValueError where they refuse it."""
    if not isinstance(doc, dict):
        raise ValueError("not a mapping")
    out = []
    for name, text in doc.items():
        if type(name) is not str or type(text) is not str or not text:
            raise ValueError(f"{name!r}: not a named map")
        rows = text.split()
        if not rows or any(len(r) != len(rows[0]) for r in rows):
            raise ValueError(f"{name}: rows")
        if any(ch not in ".#@$!" for r in rows for ch in r):
            raise ValueError(f"{name}: a character")
        out.append((name, rows, any(ch in "@$!" for r in rows for ch in r)))
    return out


def core_spec(path: Path) -> dict:
    d = _core.read_pogema_spec(str(path))
    d["scenarios"] = [
        {
            "name": s["name"],
            "map_name": s["map_name"],
            "seed": s["seed"],
            "starts": [tuple(p) for p in s["starts"].tolist()],
            "goals": [tuple(p) for p in s["goals"].tolist()],
            "sequences": [[tuple(p) for p in q.tolist()] for q in s["sequences"]],
        }
        for s in d["scenarios"]
    ]
    return d


def core_maps(path: Path) -> list:
    out = []
    for name, blocked, starts, goals, markers in _core.read_pogema_maps(str(path)):
        rows = [
            "".join("#" if b else "?" for b in row) for row in blocked.tolist()
        ]  # obstacles only; the markers are compared through the start and goal cells
        out.append((name, rows, markers, starts.tolist(), goals.tolist()))
    return out


def maps_equal(core: list, mine: list) -> bool:
    if [c[0] for c in core] != [m[0] for m in mine]:
        return False
    for (_, rows, markers, starts, goals), (_, text_rows, my_markers) in zip(
        core, mine, strict=True
    ):
        if markers != my_markers or [len(r) for r in rows] != [len(t) for t in text_rows]:
            return False
        obstacles = ["".join("#" if ch == "#" else "?" for ch in t) for t in text_rows]
        if rows != obstacles:
            return False
        want_s = [[r, c] for r, t in enumerate(text_rows) for c, ch in enumerate(t) if ch in ".@"]
        want_g = [[r, c] for r, t in enumerate(text_rows) for c, ch in enumerate(t) if ch in ".$"]
        if starts != want_s or goals != want_g:
            return False
    return True


def against_pyyaml(kind: str) -> Callable[[Path], object]:
    """The core's reader of `kind`, then PyYAML's reading of the same file compared
    with it (raising Differs). Without PyYAML: the core's reader alone."""
    read = core_maps if kind == "maps" else core_spec
    try:
        import yaml
    except ModuleNotFoundError:
        return read
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    def check(path: Path) -> object:
        got = read(path)  # its own errors are `clear`
        try:
            doc = yaml.load(path.read_bytes().decode("utf-8"), Loader=loader)
        except yaml.YAMLError as e:
            raise Differs(f"PyYAML refuses what the core read: {str(e).splitlines()[0]}") from None
        except RecursionError:
            raise Differs("PyYAML cannot follow the nesting the core read") from None
        try:
            mine = (maps_as_pyyaml_reads_them if kind == "maps" else spec_as_pyyaml_reads_it)(doc)
        except ValueError as e:
            raise Differs(f"PyYAML reads other types: {e}") from None
        same = maps_equal(got, mine) if kind == "maps" else got == mine
        if not same:
            raise Differs("PyYAML reads other values")
        return got

    return check


def refused_but_valid(kind: str, path: Path) -> bool:
    """PyYAML reads the file to something the core's rules take (the core refused it)."""
    try:
        import yaml
    except ModuleNotFoundError:
        return False
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        doc = yaml.load(path.read_bytes().decode("utf-8"), Loader=loader)
        (maps_as_pyyaml_reads_them if kind == "maps" else spec_as_pyyaml_reads_it)(doc)
    except Exception:
        return False
    return True


def real_files_as_pyyaml_reads_them() -> list[str]:
    """The benchmark's own files: each read by the core as PyYAML reads it (the names of
    those that are not; [] when all are, or when the files or PyYAML are missing)."""
    bad = []
    for path in sorted(POGEMA_DIR.glob("*/*.yaml")):
        kind = "maps" if path.name == "maps.yaml" else "spec"
        try:
            against_pyyaml(kind)(path)
        except (Differs, DpcnError, OSError) as e:
            bad.append(f"{path.name}: {e}")
    return bad


def read_header(path: Path) -> None:
    safetensors_metadata(path)
    safetensors_data_sha256(path)


READERS: dict[str, tuple[Callable[[Path], bytes], Callable[[Path], object], tuple, int]] = {
    # name: (seed file, reader, its own errors, bytes where most decisions are)
    "solution": (
        solution_seed,
        lambda p: read_solution(p, map_shape=(12, 12)),
        (SolutionFormatError,),
        400,
    ),
    "result": (result_seed, load_json, (EvalError,), 2000),
    "safetensors": (
        lambda tmp: PNSE.with_suffix(".safetensors").read_bytes(),
        lambda p: _core.NativePnse(str(p)),
        (DpcnError,),
        1200,
    ),
    "safetensors_header": (
        lambda tmp: PNSE.with_suffix(".safetensors").read_bytes(),
        read_header,
        (CheckpointError,),
        1200,
    ),
    "pogema_maps": (pogema_maps_seed, against_pyyaml("maps"), (DpcnError, OSError), 120),
    "pogema_spec": (pogema_spec_seed, against_pyyaml("spec"), (DpcnError, OSError), 700),
}


def fuzz(name: str, cases: int, seed: int, tmp: Path) -> dict:
    make_seed, read, clear, focus = READERS[name]
    base = make_seed(tmp)
    rng = random.Random(f"{seed}:{name}")
    path = tmp / f"fuzz-{name}"
    counts: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    first_uncaught: list[str] = []
    first_differs: list[str] = []
    t0 = time.perf_counter()
    pieces = PIECES + YAML_PIECES * 2 if name.startswith("pogema") else PIECES
    for _ in range(cases):
        path.write_bytes(mutate(rng, base, focus, pieces))
        try:
            read(path)
            counts["ok"] += 1
        except Differs as e:
            counts["differs"] += 1
            kinds["Differs"] += 1
            if len(first_differs) < 5:
                first_differs.append(f"{e}: {path.read_bytes()[:300]!r}")
        except clear as e:
            counts["clear"] += 1
            kinds[type(e).__name__] += 1
            if str(path) not in str(e):
                counts["clear_without_file"] += 1
            if name.startswith("pogema") and refused_but_valid(name.split("_")[1], path):
                counts["refused_valid"] += 1
        except Exception as e:  # what the CLI would report as an internal error
            counts["uncaught"] += 1
            kinds[type(e).__name__] += 1
            if len(first_uncaught) < 3:
                first_uncaught.append("".join(traceback.format_exception_only(e)).strip())
    seconds = time.perf_counter() - t0
    return {
        "reader": name,
        "cases": cases,
        "ok": counts["ok"],
        "clear": counts["clear"],
        "clear_without_file": counts["clear_without_file"],
        "uncaught": counts["uncaught"],
        "differs": counts["differs"],
        "refused_valid": counts["refused_valid"],
        "errors": dict(kinds.most_common()),
        "first_uncaught": first_uncaught,
        "first_differs": first_differs,
        "seconds": round(seconds, 2),
        "cases_per_s": round(cases / seconds),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", type=int, default=100_000, help="mutations per reader")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--readers", default=",".join(READERS), help="comma list")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args()
    shm = Path("/dev/shm")
    with tempfile.TemporaryDirectory(dir=shm if shm.is_dir() else None) as d:
        rows = [fuzz(r, args.cases, args.seed, Path(d)) for r in args.readers.split(",")]
    table = Table(title=f"fuzzed readers ({args.cases:,} cases each, seed {args.seed})")
    cols = ("reader", "cases", "ok", "clear error", "no file named", "uncaught", "differs")
    for col in (*cols, "refused, PyYAML reads", "cases/s"):
        table.add_column(col, justify="left" if col == "reader" else "right")
    for r in rows:
        table.add_row(
            r["reader"],
            f"{r['cases']:,}",
            f"{r['ok']:,}",
            f"{r['clear']:,}",
            str(r["clear_without_file"]),
            str(r["uncaught"]),
            str(r["differs"]),
            str(r["refused_valid"]),
            f"{r['cases_per_s']:,}",
        )
    console = Console()
    console.print(table)
    for r in rows:
        console.print(f"{r['reader']}: {r['errors']}", highlight=False)
        for u in r["first_uncaught"]:
            console.print(f"  uncaught: {u}", highlight=False)
        for u in r["first_differs"]:
            console.print(f"  differs: {u}", highlight=False)
    out: dict[str, Any] = {"cases": args.cases, "seed": args.seed, "readers": rows}
    if any(r.startswith("pogema") for r in args.readers.split(",")):
        out["real_files_differ"] = real_files_as_pyyaml_reads_them()
        console.print(f"benchmark files read otherwise than PyYAML: {out['real_files_differ']}")
    print(json.dumps(out))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
