"""Resuming a training run: the metrics log is cut back to the checkpoint it resumes
from (rows past it would be logged twice, and `train curve` would read both), and the
elapsed time travels in the checkpoint so `--time-limit-min` and the seconds column go
on where they stopped."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import IO

from dpcn.atomic import write_text


def open_metrics(path: Path, header: list[str], resume_at: int | None) -> IO[str]:
    """`path` opened for appending, with `header` written when the file is new. With
    `resume_at`, rows whose first column (the iteration or update) is past it are
    removed first, atomically."""
    if resume_at is not None and path.is_file():
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        kept = rows[:1] + [r for r in rows[1:] if r and _int(r[0]) <= resume_at]
        if len(kept) != len(rows):
            buf = io.StringIO()
            csv.writer(buf).writerows(kept)
            write_text(path, buf.getvalue())
    f = open(path, "a", newline="")
    if f.tell() == 0:
        csv.writer(f).writerow(header)
    return f


def _int(s: str) -> int:
    try:
        return int(s)
    except ValueError:
        return 1 << 62  # a torn last line: drop it
