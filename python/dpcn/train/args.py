"""Command-line flags from a hyperparameter dataclass: one flag per field, its help the
field's docstring (the line under it), as CleanRL's Args read with tyro."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
from typing import Any


def field_docs(cls: type) -> dict[str, str]:
    """The string literal under each field of a dataclass's source."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:] + [None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                docs[node.target.id] = " ".join(str(nxt.value.value).split())
    return docs


def add_dataclass_flags(parser: argparse.ArgumentParser, cls: type) -> None:
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        helptext = docs.get(f.name, "") + f" [default: {default}]"
        if isinstance(default, bool):
            parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=helptext
            )
        else:
            parser.add_argument(flag, type=type(default), default=default, help=helptext)
    parser.add_argument(
        "--config",
        default=None,
        help="JSON file of field values; flags given on the command line win",
    )


def dataclass_from_args(cls: type, ns: argparse.Namespace, argv_flags: set[str]) -> Any:
    values = {f.name: getattr(ns, f.name) for f in dataclasses.fields(cls)}
    if getattr(ns, "config", None):
        with open(ns.config) as fh:
            from_file = json.load(fh)
        unknown = set(from_file) - set(values)
        if unknown:
            raise ValueError(f"{ns.config}: unknown fields {sorted(unknown)}")
        for k, v in from_file.items():
            if "--" + k.replace("_", "-") not in argv_flags:
                values[k] = v
    return cls(**values)
