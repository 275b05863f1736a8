"""Getting the benchmark files: `dpcn maps get pogema|movingai [DIR]`.

What is fetched, from where, and the SHA-256 of every file is pinned in
``benchmark_files.json`` (written by ``scripts/benchmark_manifest.py``):

- ``pogema``: the POGEMA benchmark's MAPF and lifelong instances and the per-instance
  results its authors published (github.com/Cognitive-AI-Systems/pogema-benchmark at one
  commit), with the MAPF-GPT authors' published results (github.com/Cognitive-AI-Systems/
  MAPF-GPT-DDG, branch ``metrics``, at one commit), file by file.
- ``movingai``: the three MovingAI MAPF benchmark maps the paper evaluates on and their
  25 random scenario files each, unpacked from the benchmark's two zip files
  (``mapf-map.zip``, ``mapf-scen-random.zip``). The zips themselves are not pinned (they
  hold every map of the benchmark); the files taken from them are, checked after
  unpacking.

Every file is written under a temporary name beside its final one (`dpcn.atomic`) and
renamed only once its hash matches, so an interrupted or failed run leaves no
half-written file; files already present with the pinned hash are kept and not fetched
again. The default DIR is the one the evaluation suites look in last (`data_dir`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import IO, Any

from dpcn.atomic import atomic_open

#: Seconds a connection may stay silent before the download is given up.
TIMEOUT_S = 60
CHUNK = 1 << 16


class DownloadError(Exception):
    """A benchmark file could not be fetched or did not match its pinned hash."""


@dataclass(frozen=True)
class PinnedFile:
    """One file of a benchmark: where it goes under DIR, its SHA-256, and where it comes
    from (a URL of the file itself, or of a zip file that holds it by this base name)."""

    path: str
    sha256: str
    url: str | None = None
    zip: str | None = None


@dataclass(frozen=True)
class Benchmark:
    name: str
    folder: str  # its folder under the data directory
    source: str
    files: tuple[PinnedFile, ...]


@lru_cache(maxsize=1)
def benchmarks() -> dict[str, Benchmark]:
    """The pinned benchmarks, by the name `dpcn maps get` takes."""
    text = (Path(__file__).parent / "benchmark_files.json").read_text(encoding="utf-8")
    return {
        name: Benchmark(name, b["folder"], b["source"], tuple(PinnedFile(**f) for f in b["files"]))
        for name, b in json.loads(text).items()
    }


def data_dir() -> Path:
    """Where `dpcn maps get` writes by default and the suites look last:
    ``$XDG_DATA_HOME/dpcn``, else ``~/.local/share/dpcn``."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "dpcn"


def default_dir(name: str) -> Path:
    """The default folder of benchmark `name` (``pogema`` or ``movingai``)."""
    return data_dir() / benchmarks()[name].folder


def shared_bases() -> tuple[Path, ...]:
    """The folders whose ``../shared`` a development checkout keeps the benchmarks in:
    the repository's and the working directory's."""
    return (Path(__file__).resolve().parents[2], Path.cwd())


def find_dir(name: str, env: str) -> Path | None:
    """Where the suites read benchmark `name` from when no --maps is given: ``$env``, else
    ``../shared/FOLDER`` beside the repository or the working directory, else the folder
    `dpcn maps get` writes by default; None when none of these exists."""
    if os.environ.get(env):
        return Path(os.environ[env])
    folder = benchmarks()[name].folder
    for cand in (*(base.parent / "shared" / folder for base in shared_bases()), default_dir(name)):
        if cand.is_dir():
            return cand
    return None


def mirrored(url: str, mirror: str | None) -> str:
    """`url` fetched from `mirror` instead: the mirror's address followed by the
    original's path (its host left out), e.g. a local copy served over HTTP."""
    if not mirror:
        return url
    return mirror.rstrip("/") + urllib.parse.urlsplit(url).path


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def is_current(path: Path, want: str) -> bool:
    return path.is_file() and sha256_of(path) == want


@contextlib.contextmanager
def _temporary(folder: Path, name: str) -> Iterator[tuple[IO[bytes], Path]]:
    """A new temporary file in `folder` (so the final rename stays on one file system);
    removed on every exit unless the caller renamed it away."""
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=folder)
    path = Path(tmp)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh, path
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _named(e: OSError, path: Path) -> OSError:
    """A write error that names no file (a full disk, a file-size limit) names `path`."""
    if e.filename is None:
        return OSError(e.errno, e.strerror or str(e), str(path))
    return e


class Progress:
    """A rich progress bar of bytes per download, on a terminal and unless `quiet`."""

    def __init__(self, quiet: bool = False) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            DownloadColumn,
            TextColumn,
            TimeRemainingColumn,
            TransferSpeedColumn,
        )
        from rich.progress import Progress as RichProgress

        self.console = Console(stderr=True, quiet=quiet)
        self.bar = RichProgress(
            TextColumn("{task.description}", markup=False),
            BarColumn(),
            DownloadColumn(),
            TransferSpeedColumn(),
            TimeRemainingColumn(),
            console=self.console,
            transient=True,
            # A log or a pipe gets no bar (it would be frozen frames), only the summary.
            disable=quiet or not self.console.is_terminal,
        )

    def __enter__(self) -> Progress:
        self.bar.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.bar.__exit__(*exc)


def _download(url: str, out: IO[bytes], label: str, progress: Progress) -> str:
    """Stream `url` into `out`; return the SHA-256 of what was written."""
    request = urllib.request.Request(url, headers={"User-Agent": "dpcn maps get"})
    try:
        response = urllib.request.urlopen(request, timeout=TIMEOUT_S)
    except urllib.error.HTTPError as e:
        raise DownloadError(f"cannot download {url}: HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, OSError) as e:
        reason = getattr(e, "reason", None) or e
        raise DownloadError(
            f"cannot download {url}: {reason} (no network? --mirror URL fetches from a copy)"
        ) from None
    digest = hashlib.sha256()
    with response:
        size = response.headers.get("Content-Length")
        task = progress.bar.add_task(label, total=int(size) if size and size.isdigit() else None)
        try:
            while True:
                try:
                    block = response.read(CHUNK)
                except OSError as e:
                    raise DownloadError(f"cannot download {url}: {e}") from None
                if not block:
                    break
                out.write(block)
                digest.update(block)
                progress.bar.advance(task, len(block))
        finally:
            progress.bar.remove_task(task)
    return digest.hexdigest()


def _check(got: str, f: PinnedFile, origin: str) -> None:
    if got != f.sha256:
        raise DownloadError(
            f"{f.path} from {origin} has SHA-256 {got}, not the pinned {f.sha256}; "
            "the file is not kept (a changed or damaged source)"
        )


def _get_file(f: PinnedFile, root: Path, mirror: str | None, progress: Progress) -> None:
    assert f.url is not None
    url = mirrored(f.url, mirror)
    target = root / f.path
    target.parent.mkdir(parents=True, exist_ok=True)
    # atomic_open renames the temporary file over `target` only when the block ends
    # cleanly: a bad hash raises inside it and nothing is kept.
    with atomic_open(target, "wb") as fh:
        _check(_download(url, fh, f.path, progress), f, url)


def _unpack(
    archive: zipfile.ZipFile, member: zipfile.ZipInfo, f: PinnedFile, root: Path, url: str
) -> None:
    target = root / f.path
    target.parent.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256()
    with atomic_open(target, "wb") as out:
        try:
            with archive.open(member) as src:
                for block in iter(lambda: src.read(CHUNK), b""):
                    out.write(block)
                    digest.update(block)
        except (zipfile.BadZipFile, EOFError) as e:
            raise DownloadError(f"{url}: {f.path} cannot be unpacked ({e})") from None
        _check(digest.hexdigest(), f, url)


def _get_zip(
    url: str, wanted: list[PinnedFile], root: Path, mirror: str | None, progress: Progress
) -> None:
    url = mirrored(url, mirror)
    name = Path(urllib.parse.urlsplit(url).path).name or "download.zip"
    # The zip itself is only a means: a temporary file in DIR, removed on every exit.
    with _temporary(root, name) as (fh, zpath):
        try:
            _download(url, fh, name, progress)
            fh.flush()
        except OSError as e:
            raise _named(e, root / name) from None
        try:
            archive = zipfile.ZipFile(zpath)
        except zipfile.BadZipFile as e:
            raise DownloadError(f"{url} is not a zip file ({e})") from None
        with archive:
            # The benchmark's zips hold the files in a folder of their own: take each
            # pinned file by its base name, wherever it is.
            members = {Path(i.filename).name: i for i in archive.infolist() if not i.is_dir()}
            missing = [f.path for f in wanted if Path(f.path).name not in members]
            if missing:
                raise DownloadError(
                    f"{url} lacks {len(missing)} of the pinned files: {', '.join(missing[:5])}"
                )
            for f in wanted:
                _unpack(archive, members[Path(f.path).name], f, root, url)


def get(name: str, root: Path, mirror: str | None = None, quiet: bool = False) -> tuple[int, int]:
    """Fetch benchmark `name` into `root`; return (files fetched, files already there).
    Raises `DownloadError` (no network, an HTTP error, a bad hash) or `OSError` naming the
    path (a folder that cannot be written, a full disk)."""
    bench = benchmarks()[name]
    root.mkdir(parents=True, exist_ok=True)
    if not os.access(root, os.W_OK):
        raise PermissionError(13, "cannot write here", str(root))
    todo = [f for f in bench.files if not is_current(root / f.path, f.sha256)]
    with Progress(quiet) as progress:
        for f in todo:
            if f.url is not None:
                _get_file(f, root, mirror, progress)
        zips: dict[str, list[PinnedFile]] = {}
        for f in todo:
            if f.zip is not None:
                zips.setdefault(f.zip, []).append(f)
        for url, wanted in zips.items():
            _get_zip(url, wanted, root, mirror, progress)
    return len(todo), len(bench.files) - len(todo)


def check_pinned(name: str, root: Path, path: Path) -> None:
    """Refuse `path` (a file of benchmark `name` under `root`) when its SHA-256 is not
    the pinned one: results on an edited file would be compared with published ones made
    on other instances. Files the benchmark does not pin are not checked. Raises
    ValueError naming the file and both hashes."""
    try:
        rel = Path(path).resolve().relative_to(Path(root).resolve()).as_posix()
    except ValueError:
        return
    want = next((f.sha256 for f in benchmarks()[name].files if f.path == rel), None)
    if want is None:
        return
    got = sha256_of(Path(path))
    if got != want:
        raise ValueError(
            f"{path}: SHA-256 {got[:16]}... is not the pinned {want[:16]}... of the "
            f"{name} benchmark: the file was edited, and results on it would be set beside "
            f"published ones made on other instances; `dpcn maps get {name} {root}` restores "
            f"it (`dpcn maps check {name} {root}` lists every such file)"
        )


def check(name: str, root: Path) -> list[str]:
    """The pinned files of benchmark `name` that are missing in `root` or differ."""
    return [f.path for f in benchmarks()[name].files if not is_current(root / f.path, f.sha256)]
