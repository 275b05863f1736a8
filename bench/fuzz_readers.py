"""Fuzz the readers of files users hand dpcn: solution files (`dpcn.solution.read_solution`,
what `dpcn validate` reads), eval result files (`dpcn.eval.results.load_json`, what
`dpcn eval --resume` and `dpcn plot` read) and `.safetensors` weights: `safetensors`, the
Rust reader behind `--engine native` (`_core.NativePnse`), and `safetensors_header`, the
Python header reader behind the weights' hash check. Each reader gets `--cases`
mutations of a valid file (bytes replaced, inserted, deleted, numbers swapped for huge or
odd ones, brackets piled up, the file cut short), seeded, so a run repeats exactly.

Every outcome is counted: `ok` (read), `clear` (the reader's own error naming the file:
SolutionFormatError, EvalError, DpcnError, CheckpointError) and `uncaught` (anything
else, which would be a traceback at the CLI: must be 0). Prints a table and, with
--json, one JSON object.

    python bench/fuzz_readers.py                 # 100,000 cases per reader
    python bench/fuzz_readers.py --cases 2000 --json out.json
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


def mutate(rng: random.Random, seed: bytes, focus: int) -> bytes:
    """1-6 edits of `seed`, half of them within its first `focus` bytes."""
    data = bytearray(seed)
    for _ in range(rng.randint(1, 6)):
        span = focus if rng.random() < 0.5 else len(data)
        i = rng.randint(0, max(min(span, len(data)), 0))
        op = rng.randrange(6)
        if op == 0 and i < len(data):
            data[i] = rng.randrange(256)
        elif op == 1:
            data[i:i] = rng.choice(PIECES)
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
}


def fuzz(name: str, cases: int, seed: int, tmp: Path) -> dict:
    make_seed, read, clear, focus = READERS[name]
    base = make_seed(tmp)
    rng = random.Random(f"{seed}:{name}")
    path = tmp / f"fuzz-{name}"
    counts: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    first_uncaught: list[str] = []
    t0 = time.perf_counter()
    for _ in range(cases):
        path.write_bytes(mutate(rng, base, focus))
        try:
            read(path)
            counts["ok"] += 1
        except clear as e:
            counts["clear"] += 1
            kinds[type(e).__name__] += 1
            if str(path) not in str(e):
                counts["clear_without_file"] += 1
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
        "errors": dict(kinds.most_common()),
        "first_uncaught": first_uncaught,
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
    for col in ("reader", "cases", "ok", "clear error", "no file named", "uncaught", "cases/s"):
        table.add_column(col, justify="left" if col == "reader" else "right")
    for r in rows:
        table.add_row(
            r["reader"],
            f"{r['cases']:,}",
            f"{r['ok']:,}",
            f"{r['clear']:,}",
            str(r["clear_without_file"]),
            str(r["uncaught"]),
            f"{r['cases_per_s']:,}",
        )
    console = Console()
    console.print(table)
    for r in rows:
        console.print(f"{r['reader']}: {r['errors']}", highlight=False)
        for u in r["first_uncaught"]:
            console.print(f"  uncaught: {u}", highlight=False)
    out = {"cases": args.cases, "seed": args.seed, "readers": rows}
    print(json.dumps(out))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
