"""Result files: the JSON result (schema in `schema.json`, docs/results-schema.md), a small
validator for the JSON Schema subset that file uses, and the CSV writer."""

from __future__ import annotations

import csv
import functools
import json
import platform
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dpcn.atomic import atomic_open, write_text

SCHEMA_VERSION = 1
SCHEMA_PATH = Path(__file__).with_name("schema.json")


def versions() -> dict[str, Any]:
    """Versions of everything that can change a result."""
    import numpy

    out: dict[str, Any] = {
        "dpcn": _dpcn_version(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "torch": None,
        "platform": platform.platform(),
        "git_commit": None,
        "git_dirty": None,
    }
    try:
        # Without importing torch (0.5 GB resident), which native evaluations never
        # load: the loaded module's version where a torch policy ran, else the
        # installed distribution's (no local tag such as +cpu).
        if "torch" in sys.modules:
            out["torch"] = str(sys.modules["torch"].__version__)
        else:
            from importlib.metadata import version

            out["torch"] = version("torch")
    except Exception:  # torch is optional for the greedy harness
        pass
    out["git_commit"], out["git_dirty"] = _git_state()
    return out


def _dpcn_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("dpcn")
    except Exception:
        return None


def _git_state() -> tuple[str | None, bool | None]:
    repo = Path(__file__).resolve().parents[3]
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        return commit or None, bool(dirty)
    except Exception:
        return None, None


def make_result(
    config: dict[str, Any], settings: list[dict[str, Any]], complete: bool = True
) -> dict[str, Any]:
    """``complete`` is false while a suite is still running (or was interrupted): the
    file then holds the settings finished so far, and ``dpcn eval --resume`` goes on."""
    return {
        "schema_version": SCHEMA_VERSION,
        "complete": complete,
        "config": config,
        "settings": settings,
    }


def write_json(path: str | Path, result: dict[str, Any]) -> None:
    """Atomically (temp file + rename): an interrupted write leaves the previous file."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(result, indent=1, allow_nan=False) + "\n")


#: Deepest nesting of arrays and objects a JSON input may have. Our files nest 5 deep;
#: Python's parser recurses per level and fails with a RecursionError near 1000.
MAX_JSON_DEPTH = 64
_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


def json_depth(text: str) -> int:
    """The deepest nesting of `[`/`{` in JSON `text` (strings skipped), in vectorized
    passes over 1 MiB slices (memory a few times the slice, not the text): cheap enough to
    run before every parse."""
    bare = _JSON_STRING.sub("", text).encode("utf-8", "surrogatepass")
    depth = deepest = 0
    for start in range(0, len(bare), _DEPTH_SLICE):
        b = np.frombuffer(bare, np.uint8, min(_DEPTH_SLICE, len(bare) - start), start)
        step = np.isin(b, OPEN).astype(np.int32) - np.isin(b, CLOSE).astype(np.int32)
        running = np.cumsum(step, dtype=np.int64) + depth
        deepest = max(deepest, int(running.max()))
        depth = int(running[-1])
    return deepest


_DEPTH_SLICE = 1 << 20
#: Largest result file the readers take (--resume, plot, report): dpcn's own are a few
#: MB (the largest suite with every per-instance row); reading one costs about ten times
#: its size in memory.
MAX_RESULT_BYTES = 64 << 20


OPEN = np.frombuffer(b"[{", np.uint8)
CLOSE = np.frombuffer(b"]}", np.uint8)


def parse_json_bounded(text: str, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """`json.loads(text)` after checking its nesting depth (a ValueError past
    `max_depth`, never a RecursionError); NaN and Infinity, which the files never hold,
    are refused too."""
    depth = json_depth(text)
    if depth > max_depth:
        raise ValueError(f"JSON nested {depth} deep, more than the {max_depth} allowed")

    def constant(name: str) -> Any:
        raise ValueError(f"JSON holds {name}, which result files never do")

    return json.loads(text, parse_constant=constant)


def load_json(path: str | Path) -> dict[str, Any]:
    """Read and check an eval result; a file that is not one (not UTF-8, not JSON,
    nested too deeply, off the schema) raises EvalError naming it."""
    from dpcn.eval import EvalError

    with open(path, "rb") as f:
        data = f.read(MAX_RESULT_BYTES + 1)
    if len(data) > MAX_RESULT_BYTES:
        raise EvalError(
            f"{path}: more than {MAX_RESULT_BYTES:,} bytes, larger than any dpcn eval "
            "result (a few MB): not read"
        )
    try:
        result = parse_json_bounded(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise EvalError(f"{path}: not UTF-8 text (byte {e.start}): not an eval result") from None
    except ValueError as e:  # json.JSONDecodeError included
        raise EvalError(f"{path}: not JSON: {e}") from None
    errors = validate(result)
    if errors:
        raise EvalError(f"{path}: not a dpcn eval result: " + "; ".join(errors[:5]))
    if result["schema_version"] != SCHEMA_VERSION:
        raise EvalError(
            f"{path}: schema_version {result['schema_version']}, but this dpcn reads "
            f"version {SCHEMA_VERSION} only"
        )
    return result


# --- schema validation (the subset of JSON Schema that schema.json uses) -------------

_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "null": lambda v: v is None,
}


def _summary_property(key: str) -> dict[str, Any]:
    if key == "sr":
        return {"type": "number", "minimum": 0, "maximum": 1}
    if key in (
        "el",
        "el_std",
        "tm",
        "tm_std",
        "et",
        "el_lb",
        "soc_lb",
        "soc",
        "el_over_lb",
        "off_goal_unsolved",
        "throughput",
        "goals_per_agent",
    ):
        return {"type": ["number", "null"], "minimum": 0}
    if key.endswith("_per_step"):
        return {"type": "number", "minimum": 0}
    return {"type": "integer", "minimum": 0}


def _record_property(field: str) -> dict[str, Any]:
    if field in ("solved", "lifelong"):
        return {"type": "boolean"}
    if field == "agents":
        return {"type": "integer", "minimum": 1}
    if field == "et":
        return {"type": "number", "minimum": 0}
    return {"type": "integer", "minimum": 0}


def derive_schema(schema: dict[str, Any]) -> dict[str, Any]:
    """`schema` with its metric parts derived from the one definition of the names: the
    summary keys (`metrics.SUMMARY_KEYS`, from the core) of each setting and the fields of
    each per-instance record (`metrics.RECORD_FIELDS`, from the core's episode record, plus
    `index` and `et`) are required, with their types, except `metrics.LATER_KEYS` (typed,
    not required: results written before them stay readable). schema.json itself must already
    agree (a test checks), so tools that read the file see the same."""
    from dpcn._core import MODES, WINNER_RULES
    from dpcn.eval.metrics import LATER_KEYS, RECORD_FIELDS, SUMMARY_KEYS

    out = json.loads(json.dumps(schema))
    config = out["properties"]["config"]["properties"]
    config["winner"]["enum"] = list(WINNER_RULES)
    config["mode"]["enum"] = list(MODES)
    setting = out["properties"]["settings"]["items"]
    record = setting["properties"]["per_instance"]["items"]
    for part, keys, prop in (
        (setting, SUMMARY_KEYS, _summary_property),
        (record, ("index", *RECORD_FIELDS, "et"), _record_property),
    ):
        part["required"] += [k for k in keys if k not in part["required"] + list(LATER_KEYS)]
        for k in keys:
            part["properties"][k] = prop(k)
    return out


@functools.lru_cache(maxsize=1)
def load_schema() -> dict[str, Any]:
    """The result schema, read once per process (treat it as read-only)."""
    with open(SCHEMA_PATH) as f:
        return derive_schema(json.load(f))


def validate(value: Any, schema: dict[str, Any] | None = None) -> list[str]:
    """Errors of `value` against `schema` (default: the result schema); [] when valid.

    Supports type (one or a list), enum, required, properties, items, minimum, maximum."""
    return list(_check(value, schema if schema is not None else load_schema(), "$"))


def _check(v: Any, s: dict[str, Any], where: str) -> Iterator[str]:
    types = s.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(_TYPES[t](v) for t in types):
            yield f"{where}: expected {' or '.join(types)}, got {type(v).__name__} {v!r:.40}"
            return
    if "enum" in s and v not in s["enum"]:
        yield f"{where}: {v!r} is not one of {s['enum']}"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        if "minimum" in s and v < s["minimum"]:
            yield f"{where}: {v} < minimum {s['minimum']}"
        if "maximum" in s and v > s["maximum"]:
            yield f"{where}: {v} > maximum {s['maximum']}"
        if isinstance(v, float) and v != v:
            yield f"{where}: NaN (use null)"
    if isinstance(v, dict):
        for k in s.get("required", []):
            if k not in v:
                yield f"{where}: missing required key {k!r}"
        for k, sub in s.get("properties", {}).items():
            if k in v:
                yield from _check(v[k], sub, f"{where}.{k}")
    if isinstance(v, list) and "items" in s:
        for i, item in enumerate(v):
            yield from _check(item, s["items"], f"{where}[{i}]")


# --- CSV -------------------------------------------------------------------------------


def _flat_config(config: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in config.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                out[f"{k}.{k2}"] = v2
        elif isinstance(v, list):
            out[k] = ",".join(map(str, v))
        else:
            out[k] = v
    return out


def write_csv(path: str | Path, result: dict[str, Any], per_instance: bool = False) -> None:
    """One row per setting (or per instance) with every number of the setting record and
    the whole config and versions (prefixed `config.`) on each row, so any row alone says
    how to rerun it."""
    cfg = {f"config.{k}": v for k, v in _flat_config(result["config"]).items()}
    rows = []
    for s in result["settings"]:
        base = {k: v for k, v in s.items() if k != "per_instance"}
        if per_instance:
            for r in s["per_instance"]:
                rows.append(
                    {"setting": s["setting"], **{f"instance.{k}": v for k, v in r.items()}, **cfg}
                )
        else:
            rows.append({**base, **cfg})
    fields: list[str] = []
    for r in rows:
        for k in r:
            if k not in fields:
                fields.append(k)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})


def run_command() -> str:
    return " ".join(["dpcn", *sys.argv[1:]]) if sys.argv else "dpcn"
