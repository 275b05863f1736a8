"""The ``dpcn`` command line: a table of contents of subcommands.

Each module in ``COMMANDS`` exposes ``add_parser(subparsers)``, which registers its
subcommand and sets ``func`` (args -> exit code). Add a command by adding its module.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Iterator
from typing import Any

COMMANDS = [
    "dpcn.commands.rollout",  # dpcn rollout: headless runs of the env from Python
    "dpcn.commands.instances",  # dpcn instances export: .map + .scen files
    "dpcn.commands.eval",  # dpcn eval: the paper's evaluation suites
    "dpcn.commands.solve",  # dpcn solve: one instance -> plan, metrics, animation
    "dpcn.commands.validate",  # dpcn validate: check a solution file (LaCAM3 format)
    "dpcn.commands.plot",  # dpcn plot: Figs. D1-D4 from eval results
    "dpcn.commands.bench",  # dpcn bench env: throughput beside POGEMA
    "dpcn.commands.train",  # dpcn train intention: stage 1 (PPO + imitation)
    "dpcn.commands.export",  # dpcn export-weights: .safetensors for the native planner
    "dpcn.commands.maps",  # dpcn maps get: the benchmark files, pinned by SHA-256
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dpcn",
        description="DPCN multi-agent path finding: decentralized planning, centralized "
        "negotiation. Run `dpcn COMMAND --help` for a command's options.",
    )
    from dpcn import __version__

    parser.add_argument("--version", action="version", version=f"dpcn {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(name).add_parser(sub)
    _whole_words(parser)
    return parser


class _WholeWords:
    """argparse wraps help at hyphens ("pibt-" / "sample"); choices and flags are names
    a reader copies, so lines break between words only."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        import textwrap

        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def _whole_words(parser: argparse.ArgumentParser) -> None:
    """`_WholeWords` in the formatter of `parser` and of every subcommand below it."""
    if not issubclass(parser.formatter_class, _WholeWords):
        base = parser.formatter_class
        parser.formatter_class = type(base.__name__, (_WholeWords, base), {})  # type: ignore[assignment]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for p in action.choices.values():
                _whole_words(p)


#: Exceptions that mean bad input (a file, a flag's value, the disk) rather than a bug:
#: each becomes `dpcn CMD: error: MESSAGE` and exit code 2. ValueError covers the
#: checkpoint, trainer-argument and JSON decoding errors and UnicodeDecodeError;
#: OverflowError an integer the core cannot hold; RecursionError a JSON file nested
#: past what the parser can follow; MemoryError an input that asks for more memory
#: than there is.
USER_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    ValueError,
    OverflowError,
    RecursionError,
    MemoryError,
)


def _user_errors() -> tuple[type[BaseException], ...]:
    from dpcn import DpcnError
    from dpcn.eval import EvalError
    from dpcn.maps import DownloadError

    return (DpcnError, EvalError, DownloadError, *USER_ERRORS)


def error_message(e: BaseException) -> str:
    """The one line a user sees for `e`: its message, with what kind of problem it is
    where the message alone would not say (an OS error's strerror already does)."""
    text = " ".join(str(e).split()) or type(e).__name__
    if isinstance(e, UnicodeDecodeError):
        return f"not UTF-8 text ({e.reason} at byte {e.start})"
    if isinstance(e, OverflowError):
        return f"a value out of range: {text}"
    if isinstance(e, RecursionError):
        return "input nested too deeply to read"
    if isinstance(e, MemoryError):
        return "not enough memory for this input" + (f" ({text})" if str(e) else "")
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        # "FILE: No such file or directory", not Python's "[Errno 2] ...: 'FILE'".
        return f"{e.filename}: {e.strerror.lower()}"
    return text


#: The optional dependencies and the extra that installs each: a plain `pip install dpcn`
#: runs the native planner (eval, solve, validate, rollout) without them.
EXTRAS = {
    "torch": (
        "train",
        "PyTorch (training, --engine torch, .pt checkpoints, export-weights, train curve)",
    ),
    "matplotlib": ("plot", "matplotlib (dpcn plot, GIF animations)"),
    "pettingzoo": ("rl", "PettingZoo and Gymnasium (dpcn.pettingzoo)"),
    "gymnasium": ("rl", "PettingZoo and Gymnasium (dpcn.pettingzoo)"),
}


def missing_extra(e: ModuleNotFoundError) -> str | None:
    """The advice for an optional dependency that is not installed; None for any other
    missing module (a bug)."""
    top = (e.name or "").split(".")[0]
    if top not in EXTRAS:
        return None
    extra, what = EXTRAS[top]
    return (
        f"this needs {what}, which is not installed: pip install 'dpcn[{extra}]' "
        f"(or pip install {top})"
    )


#: Commands whose core searches stop at once on Ctrl-C or SIGTERM (see
#: `signals_as_interrupts`). Training is not one: its first Ctrl-C lets the iteration
#: (and its teacher's searches) finish, then saves.
INTERRUPTIBLE = ("solve", "eval", "rollout", "bench")


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def signals_as_interrupts(command: str) -> Iterator[None]:
    """SIGTERM handled as SIGINT (a KeyboardInterrupt: what a command saves on Ctrl-C
    it saves on SIGTERM, its locks are removed, `dpcn eval` prints the resume command),
    and for the `INTERRUPTIBLE` commands both signals reach the core's searches at once:
    the core runs with the GIL released, where no Python handler can act, so the signal
    is also written to a pipe (`signal.set_wakeup_fd`) that a thread of the core watches
    (`_core.watch_interrupts`); every search then stops within a fraction of a second.
    Only the main thread may set handlers: elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous_term = signal.signal(signal.SIGTERM, _interrupt)
    pipe = None
    previous_fd = -1
    if command in INTERRUPTIBLE and hasattr(os, "pipe"):
        from dpcn import _core

        r, w = os.pipe()
        os.set_blocking(w, False)
        try:
            previous_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except ValueError:  # a platform whose wakeup fd must be a socket: no watching
            os.close(r)
            os.close(w)
        else:
            _core.watch_interrupts(r)  # the core's thread owns r and closes it
            pipe = w
    try:
        yield
    finally:
        if pipe is not None:
            signal.set_wakeup_fd(previous_fd)
            os.close(pipe)
        signal.signal(signal.SIGTERM, previous_term)


def run_command(command: str, func, *args) -> int:
    """Run one command's function with the CLI's error mapping: bad input (see
    `USER_ERRORS`) becomes `dpcn COMMAND: error: ...` on stderr and exit code 2, and so
    does an optional dependency that is not installed (naming its extra, `EXTRAS`); Ctrl-C
    exit code 130, and SIGTERM too (`signals_as_interrupts`); anything else is a bug,
    reported in one line as an internal error (exit code 3) with its traceback when
    DPCN_TRACEBACK=1. Warnings print as `dpcn COMMAND: warning: ...`."""

    def show(message: Any, category: Any, filename: str, lineno: int, *_: Any) -> None:
        print(f"dpcn {command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings(), signals_as_interrupts(command):
            warnings.showwarning = show
            return int(func(*args) or 0)
    except KeyboardInterrupt:
        print(f"dpcn {command}: interrupted", file=sys.stderr)
        return 130
    except _user_errors() as e:
        print(f"dpcn {command}: error: {error_message(e)}", file=sys.stderr)
        return 2
    except Exception as e:
        advice = missing_extra(e) if isinstance(e, ModuleNotFoundError) else None
        if advice is not None:
            print(f"dpcn {command}: error: {advice}", file=sys.stderr)
            return 2
        if os.environ.get("DPCN_TRACEBACK") == "1":
            traceback.print_exc()
        print(
            f"dpcn {command}: error: internal error ({type(e).__name__}: "
            f"{error_message(e)}); this is a bug, please report it (DPCN_TRACEBACK=1 "
            "prints the traceback)",
            file=sys.stderr,
        )
        return 3


def main(argv: list[str] | None = None) -> int:
    """Run one command. The one error handler of the CLI (`run_command`): a user-facing
    error (bad input reported by the core, an evaluation error, a file that cannot be
    read or written, a value out of range) becomes one line on stderr and exit code 2."""
    parser = build_parser()
    # `dpcn train STAGE` takes its flags from a dataclass (tyro): argparse leaves them
    # unparsed for it; every other command refuses what it does not know, as parse_args.
    args, rest = parser.parse_known_args(argv)
    if rest and not getattr(args, "takes_flags", False):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    args.flags = rest
    return run_command(args.command, args.func, args)


if __name__ == "__main__":
    sys.exit(main())
