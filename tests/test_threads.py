"""One --threads default and help in every command that runs the core (eval, solve,
rollout, train, bench env) and in the Python API: `argtypes.THREADS_DEFAULT`."""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import io

import pytest

from dpcn import argtypes
from dpcn.cli import build_parser

#: Each command with the least argv its parser takes.
COMMANDS = {
    "eval": ["eval"],
    "solve": ["solve", "--map", "m.map", "--scen", "m.scen", "--agents", "2"],
    "rollout": ["rollout"],
    "bench env": ["bench", "env"],
}


def words(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_the_one_default_and_says_it(name):
    parser = build_parser()
    args, _ = parser.parse_known_args(COMMANDS[name])
    assert args.threads == argtypes.THREADS_DEFAULT == 0
    sub = parser
    for word in name.split():
        sub = next(a.choices[word] for a in sub._actions if word in (a.choices or {}))
    assert words(argtypes.THREADS_HELP) in words(sub.format_help())


@pytest.mark.parametrize("stage", ["intention", "pnse"])
def test_train_has_the_one_default_and_says_it(stage):
    from dpcn.train.config import PPOArgs, ReinforceArgs

    cls = PPOArgs if stage == "intention" else ReinforceArgs
    assert cls().threads == argtypes.THREADS_DEFAULT
    from dpcn import cli

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        cli.main(["train", stage, "--help"])
    text = words(out.getvalue())
    assert "one per CPU core" in text and "results do not depend on it" in text


def test_the_python_api_has_the_one_default():
    from dpcn.env import EnvConfig
    from dpcn.eval.planner import RunOptions
    from dpcn.solve import solve

    assert inspect.signature(solve).parameters["threads"].default == argtypes.THREADS_DEFAULT
    assert RunOptions(suite="quick").threads == argtypes.THREADS_DEFAULT
    fields = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
    assert fields["threads"] == argtypes.THREADS_DEFAULT
