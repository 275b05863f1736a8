"""Atomic file writes: write a temporary file beside the target, flush it to disk, then
rename it over the target. A crash, Ctrl-C or a full disk leaves either the old file or
the new one under the final name, never a truncated mix (``os.replace`` is atomic on
POSIX and Windows within one file system)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file for writing; on a clean exit it replaces ``path``, on an
    exception it is removed and ``path`` is left untouched."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file 0600; the result gets the permissions a plain open would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> None:
    """Replace ``path`` with ``text`` atomically."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)


def write_with(path, write: Callable[[IO], None], mode: str = "wb") -> None:
    """Replace ``path`` atomically with what ``write(fh)`` writes (e.g. ``torch.save``)."""
    with atomic_open(path, mode) as fh:
        write(fh)


def check_writable(path) -> None:
    """Fail now, before hours of work, when ``path`` cannot be written: a directory, a
    parent that cannot be made, or a read-only place. Makes missing parent directories.
    Raises ``OSError`` naming the path."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(21, "is a directory, not a file", str(path))
    parent = path.parent
    parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=parent)
    except OSError as e:
        raise OSError(e.errno, f"cannot write here ({e.strerror})", str(path)) from e
    os.close(fd)
    os.unlink(tmp)
