"""The plumbing both trainers share, so that ppo.py and reinforce.py show only their
algorithm: seeding, the run directory, the wall-clock budget that goes on after
--resume, a Ctrl-C that stops at the next iteration with a final checkpoint,
metrics.csv, and the checkpoint cadence.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import random
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dpcn.atomic import write_text
from dpcn.train.config import ArgsError, TrainArgs


def seed_everything(args: TrainArgs) -> torch.Generator:
    """Seed Python, numpy and torch, set torch's threads, and return the generator the
    trainer draws its own randomness from (sampling, minibatch order)."""
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    return torch.Generator().manual_seed(args.seed)


def torch_device(name: str) -> torch.device:
    """``--device`` as a torch device; an ArgsError where torch cannot train on it."""
    try:
        device = torch.device(name)
    except RuntimeError as e:
        raise ArgsError(f"--device {name!r}: expected cpu, cuda or cuda:N") from e
    if device.type == "cpu":
        return device
    if device.type != "cuda":
        raise ArgsError(f"--device {name!r}: expected cpu, cuda or cuda:N")
    if not torch.cuda.is_available():
        raise ArgsError(
            f"--device {name}: torch finds no CUDA GPU here (torch {torch.__version__}, "
            f"CUDA build {torch.version.cuda or 'none'}); use --device cpu"
        )
    if device.index is not None and device.index >= torch.cuda.device_count():
        raise ArgsError(
            f"--device {name}: there are {torch.cuda.device_count()} CUDA devices "
            f"(cuda:0 .. cuda:{torch.cuda.device_count() - 1})"
        )
    return device


def run_dir(args: TrainArgs) -> Path:
    """`--out`, created, with the run's hyperparameters in args.json (what `--config`
    reads back)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "args.json", json.dumps(dataclasses.asdict(args), indent=2))
    return out


def elapsed_of(checkpoint: dict[str, Any]) -> float:
    """Wall seconds the run had spent when `checkpoint` was saved (0 for old files)."""
    return float(checkpoint.get("extra", {}).get("elapsed_s", 0.0))


class Clock:
    """Wall time of a run, counted from before a --resume, against --time-limit-min."""

    def __init__(self, time_limit_min: float, elapsed_before: float = 0.0):
        self.start = time.time() - elapsed_before
        self.limit_s = time_limit_min * 60

    def seconds(self) -> float:
        return time.time() - self.start

    def out_of_time(self) -> bool:
        return bool(self.limit_s) and self.seconds() > self.limit_s


class _Stop:
    requested = False


def stop_requested() -> bool:
    """True once Ctrl-C was pressed under `stop_on_sigint`: the trainers then leave
    their loop after the current iteration (or update) and save final.pt, as when the
    time limit is reached, so the run can go on with --resume."""
    return _Stop.requested


@contextlib.contextmanager
def stop_on_sigint() -> Iterator[None]:
    """While active, the first SIGINT asks the trainer to stop at the end of its current
    iteration (the weights are consistent only there) and save a final checkpoint; a
    second one stops at once (KeyboardInterrupt), keeping the last periodic
    checkpoint. SIGTERM counts as SIGINT. Only the main thread can own the handlers:
    elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum: int, frame: Any) -> None:
        if _Stop.requested:
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        _Stop.requested = True
        print(
            "\ninterrupted: finishing this iteration, then saving a final checkpoint "
            "(Ctrl-C again stops at once, without it)",
            file=sys.stderr,
            flush=True,
        )

    _Stop.requested = False
    previous = signal.signal(signal.SIGINT, handle)
    # SIGTERM (a scheduler's stop) as Ctrl-C: the iteration finishes and is saved.
    previous_term = signal.signal(signal.SIGTERM, handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
        _Stop.requested = False


def checkpoint_due(count: int, every: int) -> bool:
    """After iteration (or update) `count`: is this one of every `every`-th?"""
    return every > 0 and count % every == 0


class MetricsLog:
    """metrics.csv: one row per iteration (or update), flushed as it is written, the
    header from the first row's keys when the file is new.

    With `resume_at` (the checkpoint's iteration), rows past it are removed first,
    atomically: they came after the checkpoint and are about to be run again, and
    `dpcn train curve` would read both copies."""

    def __init__(self, path: Path, resume_at: int | None = None):
        if resume_at is not None and path.is_file():
            with open(path, newline="") as f:
                rows = list(csv.reader(f))
            kept = rows[:1] + [r for r in rows[1:] if r and _int(r[0]) <= resume_at]
            if len(kept) != len(rows):
                buf = io.StringIO()
                csv.writer(buf).writerows(kept)
                write_text(path, buf.getvalue())
        self._f = open(path, "a", newline="")
        self._csv = csv.writer(self._f)

    def write(self, row: dict[str, Any]) -> None:
        if self._f.tell() == 0:
            self._csv.writerow(list(row))
        self._csv.writerow(list(row.values()))
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def _int(s: str) -> int:
    try:
        return int(s)
    except ValueError:
        return 1 << 62  # a torn last line: drop it
