"""Every command's --help reads as a newcomer needs it: no `%%` (a formatting slip), no
"(default: None)" or a default said twice, no references to documents outside the
repository, and one line per choice of the planner flags."""

import argparse
import contextlib
import io
import re

import pytest

from dpcn import _core
from dpcn.cli import build_parser

BAD = [
    (r"%%", "a doubled percent sign"),
    (r"\(default: None\)", "a default of None"),
    (r"default:[^()\[\]-]{0,40}\(default:", "a default said twice"),
    (r"DESIGN|[Ii]ssue \d", "a reference to a document outside the repository"),
]


def parsers() -> dict[str, argparse.ArgumentParser]:
    out = {"dpcn": build_parser()}
    stack = [("dpcn", out["dpcn"])]
    while stack:
        name, p = stack.pop()
        for a in p._actions:  # noqa: SLF001
            if isinstance(a, argparse._SubParsersAction):  # noqa: SLF001
                for sub, sp in a.choices.items():
                    out[f"{name} {sub}"] = sp
                    stack.append((f"{name} {sub}", sp))
    return out


HELP = {name: p.format_help() for name, p in parsers().items()}


@pytest.mark.parametrize("name", sorted(HELP))
def test_help_has_no_slips(name):
    text = " ".join(HELP[name].split())  # argparse wraps lines
    for pattern, what in BAD:
        m = re.search(pattern, text)
        assert m is None, (
            f"`{name} --help` has {what}: ...{text[max(m.start() - 60, 0) : m.end() + 20]}"
        )


def test_the_checker_catches_each_slip():
    for pattern, _ in BAD:
        assert any(
            re.search(pattern, s)
            for s in [
                "30%%",
                "(default: None)",
                "default: 10 (default: 10)",
                "DESIGN §6",
                "issue 15",
            ]
        )


@pytest.mark.parametrize("name", ["dpcn eval", "dpcn solve"])
def test_every_shield_and_engine_choice_is_explained(name):
    text = " ".join(HELP[name].split())
    for choice, line in {**_core.SHIELD_HELP, **_core.ENGINE_HELP}.items():
        assert f"{choice}: {' '.join(line.split())}" in text, choice


def test_train_stages_print_their_help_without_a_traceback():
    from dpcn.cli import main

    for stage in ("intention", "pnse"):
        out = io.StringIO()
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as e:
            main(["train", stage, "--help"])
        assert e.value.code == 0 and "--out" in out.getvalue()
