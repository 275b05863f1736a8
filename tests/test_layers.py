"""The house has no import circle: the core's modules (Rust, `use crate::...`, tests
left out) and the package's (`import dpcn....`) form a graph without cycles, and no
library module of the package imports the CLI (`dpcn.commands`, `dpcn.cli`)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "crates" / "dpcn-core" / "src"
PKG = ROOT / "python" / "dpcn"


def rust_module(path: Path) -> str:
    rel = path.relative_to(CORE).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "mod":
        parts.pop()
    return "::".join(parts)


def rust_graph() -> dict[str, set[str]]:
    files = [p for p in CORE.rglob("*.rs") if "bin" not in p.parts]
    mods = {rust_module(p): p for p in files}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        text = p.read_text()
        cut = text.find("#[cfg(test)]")
        text = text if cut < 0 else text[:cut]  # a file's tests come last
        here = m.split("::") if m else []
        for path in re.findall(r"\b(crate|super)((?:::\w+)+)", text):
            base = [] if path[0] == "crate" else here[:-1]
            names = base + path[1].strip(":").split("::")
            # the longest prefix that is a module
            for k in range(len(names), 0, -1):
                target = "::".join(names[:k])
                if target in mods:
                    break
            else:
                continue
            if target != m and not m.startswith(target + "::") and target != "":
                graph[m].add(target)
    return graph


def python_graph() -> dict[str, set[str]]:
    mods = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = p
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        for dotted in re.findall(r"^\s*(?:from|import)\s+(dpcn(?:\.\w+)*)", p.read_text(), re.M):
            names = dotted.split(".")
            for k in range(len(names), 0, -1):
                target = ".".join(names[:k])
                if target in mods and target != m:
                    # a package's own __init__ is not an edge for its children
                    if not m.startswith(target + "."):
                        graph[m].add(target)
                    break
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found, state = [], {}

    def visit(n: str, stack: list[str]) -> None:
        state[n] = 1
        for t in sorted(graph.get(n, ())):
            if state.get(t) == 1:
                found.append(stack[stack.index(t) :] + [t])
            elif t not in state:
                visit(t, stack + [t])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    return found


def test_the_core_has_no_import_circle():
    graph = rust_graph()
    assert "planner" in graph and "nets::lacam_shield" in graph
    assert cycles(graph) == []


def test_the_package_has_no_import_circle_and_no_arrow_up_to_the_cli():
    graph = python_graph()
    assert cycles(graph) == []
    up = [
        (m, t)
        for m, ts in graph.items()
        for t in ts
        if not m.startswith(("dpcn.commands", "dpcn.cli"))
        and t.startswith(("dpcn.commands", "dpcn.cli"))
    ]
    assert up == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
