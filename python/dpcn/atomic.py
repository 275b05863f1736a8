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
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    except OSError as e:
        # A read-only folder: name the file asked for, not the temporary one.
        raise OSError(e.errno, f"cannot write here ({e.strerror})", str(path)) from e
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
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError) and e.filename is None:
            # A failed write (full disk, file-size limit) names no file by itself.
            raise OSError(e.errno, e.strerror or str(e), str(path)) from e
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


class FileLockedError(OSError):
    """Another live process holds the lock of a result file."""


def _pid_alive(pid: int) -> bool:
    if pid <= 0:  # 0 and -1 would address process groups, not one process
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    except (OverflowError, ValueError):
        return False
    return True


@contextlib.contextmanager
def file_lock(path) -> Iterator[Path]:
    """Hold ``PATH.lock`` while a run writes ``path``, so that a second run aimed at the
    same file is refused instead of silently overwriting the first one's results.

    The lock file holds the owner's pid and host. It is stale, and taken over, when
    that pid no longer runs on this host (a run killed with SIGKILL or a crash leaves
    it behind); a lock of another host is never taken over, since its pid cannot be
    checked from here. Raises FileLockedError naming the owner."""
    import json
    import socket
    import time

    path = Path(path)
    lock = path.with_name(path.name + ".lock")
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    lock.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                owner = json.loads(lock.read_text(encoding="utf-8"))
                pid, host = int(owner["pid"]), str(owner["host"])
            except (OSError, ValueError, KeyError, TypeError):
                # Unreadable: a writer between create and write (live for a moment),
                # or one killed there (stale once it is a few seconds old).
                fresh = False
                with contextlib.suppress(OSError):
                    fresh = time.time() - lock.stat().st_mtime < 10
                if fresh:
                    raise FileLockedError(
                        f"{path} is being locked by another dpcn run ({lock} was created "
                        "moments ago and holds no owner yet); wait for that run to finish "
                        f"or use another file (if no run is writing it, delete {lock})"
                    ) from None
                pid, host = -1, me["host"]
            if host != me["host"] or _pid_alive(pid):
                where = f"pid {pid}" + ("" if host == me["host"] else f" on {host}")
                raise FileLockedError(
                    f"{path} is being written by another dpcn run ({where}); wait for it "
                    f"to finish or use another file (if that run is gone, delete {lock})"
                ) from None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(lock)  # stale: its owner is gone
            continue
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(me, fh)
        except OSError as e:
            # A full disk or a file-size limit: no empty lock left behind, and the
            # error names the lock (the output file cannot be written there either).
            with contextlib.suppress(OSError):
                os.unlink(lock)
            raise OSError(e.errno, f"cannot write the lock ({e.strerror})", str(lock)) from e
        break
    else:
        raise FileLockedError(f"{path}: could not take {lock} (another run took it first)")
    try:
        yield lock
    finally:
        # Only our own lock: never one a later run took over.
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            if json.loads(lock.read_text(encoding="utf-8"))["pid"] == me["pid"]:
                os.unlink(lock)
