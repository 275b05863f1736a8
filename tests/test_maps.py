"""`dpcn maps get`: the benchmark files from a local HTTP server on 127.0.0.1 that serves
copies made from ../shared (laid out as the public sources are), their pinned SHA-256,
the suites finding what it wrote, and clear errors: a bad hash, HTTP 404, no server, a
folder that cannot be written, a full disk. Nothing half-written is ever left behind."""

from __future__ import annotations

import functools
import hashlib
import http.server
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
import urllib.parse
import zipfile
from pathlib import Path

import pytest

from dpcn import cli, maps

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
POGEMA = SHARED / "pogema-benchmark"
MOVINGAI = SHARED / "mapf-benchmark"

needs_pogema = pytest.mark.skipif(
    not (POGEMA / "01-random" / "maps.yaml").is_file(),
    reason="no ../shared/pogema-benchmark: the copies to serve are absent",
)
needs_movingai = pytest.mark.skipif(
    not (MOVINGAI / "room-32-32-4.map").is_file(),
    reason="no ../shared/mapf-benchmark: the copies to serve are absent",
)


def url_path(url: str) -> str:
    return urllib.parse.urlsplit(url).path.lstrip("/")


def pogema_tree(root: Path, edit: str | None = None) -> None:
    """The POGEMA files at their public URLs' paths under `root`; `edit` (a file's path)
    gets one byte more, as a changed source would."""
    for f in maps.benchmarks()["pogema"].files:
        dest = root / url_path(f.url)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(POGEMA / f.path, dest)
        if f.path == edit:
            with open(dest, "ab") as fh:
                fh.write(b"\n")


def movingai_tree(root: Path, edit: str | None = None) -> None:
    """The MovingAI benchmark's two zip files, each file in a folder of its own as the
    published zips hold them, plus one map dpcn does not use."""
    by_zip: dict[str, list[maps.PinnedFile]] = {}
    for f in maps.benchmarks()["movingai"].files:
        by_zip.setdefault(f.zip, []).append(f)
    for url, files in by_zip.items():
        dest = root / url_path(url)
        dest.parent.mkdir(parents=True, exist_ok=True)
        inner = Path(dest.name).stem
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(f"{inner}/", "")
            z.writestr(f"{inner}/empty-8-8.map", "type octile\nheight 1\nwidth 1\nmap\n.\n")
            for f in files:
                data = (MOVINGAI / f.path).read_bytes()
                z.writestr(f"{inner}/{f.path}", data + (b"x" if f.path == edit else b""))


class Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture
def serve():
    """serve(folder) -> the base URL of an HTTP server on 127.0.0.1 serving `folder`."""
    servers = []

    def start(folder: Path) -> str:
        handler = functools.partial(Quiet, directory=str(folder))
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_address[1]}"

    yield start
    for s in servers:
        s.shutdown()
        s.server_close()


def dead_url() -> str:
    """An address on 127.0.0.1 where nothing listens."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def leftovers(folder: Path) -> list[str]:
    """Temporary files: the downloads' (`.part`) and the atomic writes' (`.tmp`)."""
    return sorted(str(p) for p in folder.rglob(".*") if p.suffix in (".part", ".tmp"))


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_manifest_pins_every_file_as_the_shared_copies_hold_it():
    """Each pin is the SHA-256 of the file in ../shared (the POGEMA copies were checked
    against the git blobs of the pinned commits): a pin that drifted from them fails."""
    for name, folder in (("pogema", POGEMA), ("movingai", MOVINGAI)):
        if not folder.is_dir():
            pytest.skip(f"no {folder}: the pins cannot be compared with the copies")
        bench = maps.benchmarks()[name]
        pinned = {f.path for f in bench.files}
        held = {
            p.relative_to(folder).as_posix()
            for p in folder.rglob("*")
            if p.is_file() and p.name != "README.md"
        }
        assert pinned == held, name
        for f in bench.files:
            got = hashlib.sha256((folder / f.path).read_bytes()).hexdigest()
            assert got == f.sha256, f.path
            assert (f.url is None) != (f.zip is None), f.path
    commits = {url_path(f.url).split("/")[2] for f in maps.benchmarks()["pogema"].files}
    assert len(commits) == 2 and all(len(c) == 40 for c in commits), commits


@needs_pogema
def test_get_pogema_writes_every_pinned_file_and_the_suite_reads_it(
    tmp_path, serve, capsys, monkeypatch
):
    pogema_tree(tmp_path / "srv")
    mirror = serve(tmp_path / "srv")
    data = tmp_path / "data"
    monkeypatch.setenv("XDG_DATA_HOME", str(data))
    code, _, err = run(capsys, "maps", "get", "pogema", "--mirror", mirror)
    assert code == 0, err
    out_dir = data / "dpcn" / "pogema-benchmark"
    assert "61 files fetched, 0 already there" in err and str(out_dir) in err
    assert maps.check("pogema", out_dir) == []
    assert leftovers(out_dir) == []
    assert run(capsys, "maps", "check", "pogema")[0] == 0

    # The suites find the download folder when neither --maps nor $DPCN_POGEMA nor
    # ../shared is there.
    monkeypatch.delenv("DPCN_POGEMA", raising=False)
    monkeypatch.setattr(maps, "shared_bases", lambda: ())
    from dpcn.eval import pogema

    assert pogema.resolve_dir(None) == out_dir
    out = tmp_path / "r.json"
    argv = ["eval", "--suite", "pogema-random", "--settings", "random_8a", "--instances", "2"]
    code, _, err = run(capsys, *argv, "--policy", "lacam", "--quiet", "--json", str(out))
    assert code == 0, err
    recs = json.loads(out.read_text())["settings"][0]["per_instance"]
    names = [r["map_name"] for r in recs]
    assert names == ["validation-random-seed-000", "validation-random-seed-001"]

    # A second run fetches nothing: it needs no server.
    code, _, err = run(capsys, "maps", "get", "pogema", "--mirror", dead_url())
    assert code == 0 and "0 files fetched, 61 already there" in err


@needs_movingai
def test_get_movingai_unpacks_the_pinned_files_from_the_zips(tmp_path, serve, capsys, monkeypatch):
    movingai_tree(tmp_path / "srv")
    mirror = serve(tmp_path / "srv")
    out_dir = tmp_path / "data" / "dpcn" / "mapf-benchmark"  # named, though the default's
    code, _, err = run(capsys, "maps", "get", "movingai", str(out_dir), "--mirror", mirror)
    assert code == 0, err
    assert maps.check("movingai", out_dir) == []
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == sorted(f.path for f in maps.benchmarks()["movingai"].files)  # no zip, no extra
    umask = os.umask(0)
    os.umask(umask)
    assert (out_dir / "room-32-32-4.map").stat().st_mode & 0o777 == 0o666 & ~umask  # not 0600

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "nothing"))
    monkeypatch.delenv("DPCN_MAPS", raising=False)
    monkeypatch.setattr(maps, "shared_bases", lambda: ())
    out = tmp_path / "r.json"
    argv = ["eval", "--suite", "benchmark", "--settings", "room-32-32-4_50a", "--instances", "1"]
    code, _, err = run(capsys, *argv, "--policy", "lacam", "--quiet", "--json", str(out))
    assert code == 2 and "dpcn maps get movingai" in err  # nothing found: says what to run
    code, _, err = run(capsys, *argv, "--maps", str(out_dir), "--policy", "lacam", "--quiet")
    assert code == 0, err
    from dpcn.eval.suites import resolve_maps_dir

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    assert resolve_maps_dir(None) == out_dir  # the default folder is found without --maps


@needs_movingai
def test_a_zip_member_with_another_hash_is_not_kept(tmp_path, serve, capsys):
    movingai_tree(tmp_path / "srv", edit="room-32-32-4-random-7.scen")
    mirror = serve(tmp_path / "srv")
    out_dir = tmp_path / "movingai"
    code, _, err = run(capsys, "maps", "get", "movingai", str(out_dir), "--mirror", mirror)
    assert code == 2
    assert "room-32-32-4-random-7.scen" in err and "not kept" in err
    assert "mapf-scen-random.zip" in err
    assert not (out_dir / "room-32-32-4-random-7.scen").exists()
    assert leftovers(out_dir) == [] and not list(out_dir.glob("*.zip*"))


@needs_pogema
def test_a_file_with_another_hash_is_not_kept(tmp_path, serve, capsys):
    pogema_tree(tmp_path / "srv", edit="02-mazes/maps.yaml")
    mirror = serve(tmp_path / "srv")
    out_dir = tmp_path / "p"
    code, _, err = run(capsys, "maps", "get", "pogema", str(out_dir), "--mirror", mirror)
    assert code == 2
    assert err.startswith("dpcn maps: error: 02-mazes/maps.yaml from http://127.0.0.1:")
    assert "not kept" in err and "Traceback" not in err
    assert not (out_dir / "02-mazes" / "maps.yaml").exists()
    assert (out_dir / "01-random" / "maps.yaml").is_file()  # the files before it stay
    assert leftovers(out_dir) == []
    code, out, _ = run(capsys, "maps", "check", "pogema", str(out_dir))
    assert code == 1 and "02-mazes/maps.yaml" in out


def test_http_404_names_the_url(tmp_path, serve, capsys):
    (tmp_path / "srv").mkdir()
    mirror = serve(tmp_path / "srv")
    code, _, err = run(capsys, "maps", "get", "pogema", str(tmp_path / "p"), "--mirror", mirror)
    first = maps.mirrored(maps.benchmarks()["pogema"].files[0].url, mirror)
    assert code == 2
    assert err.strip() == f"dpcn maps: error: cannot download {first}: HTTP 404 File not found"
    assert leftovers(tmp_path) == []


def test_no_server_says_so_and_names_the_url(tmp_path, capsys):
    mirror = dead_url()
    code, _, err = run(capsys, "maps", "get", "movingai", str(tmp_path / "m"), "--mirror", mirror)
    assert code == 2
    assert f"cannot download {mirror}/benchmarks/mapf/mapf-map.zip:" in err
    assert "no network?" in err and "Traceback" not in err
    assert leftovers(tmp_path) == []


def test_a_folder_that_cannot_be_written(tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    target = tmp_path / "file" / "maps"
    code, _, err = run(capsys, "maps", "get", "pogema", str(target), "--mirror", dead_url())
    assert code == 2
    assert err.startswith(f"dpcn maps: error: {target}") and "Errno" not in err


@needs_pogema
@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="no RLIMIT_FSIZE here")
def test_a_full_disk_names_the_file_and_leaves_nothing_half_written(tmp_path, serve):
    """A file-size limit stands in for a full disk: the write fails part-way."""
    pogema_tree(tmp_path / "srv")
    mirror = serve(tmp_path / "srv")
    out_dir = tmp_path / "p"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (500_000, 500_000))

    env = {k: v for k, v in os.environ.items() if k != "DPCN_TRACEBACK"}
    proc = subprocess.run(
        [sys.executable, "-m", "dpcn.cli", "maps", "get", "pogema", str(out_dir)]
        + ["--mirror", mirror, "--quiet"],
        capture_output=True,
        text=True,
        preexec_fn=limit,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith(f"dpcn maps: error: {out_dir}/01-random/01-random-lmapf.yaml:")
    assert "file too large" in proc.stderr
    assert not (out_dir / "01-random" / "01-random-lmapf.yaml").exists()
    assert leftovers(out_dir) == []


def test_mirrored_keeps_the_path_and_drops_the_host():
    url = "https://movingai.com/benchmarks/mapf/mapf-map.zip"
    assert maps.mirrored(url, None) == url
    assert maps.mirrored(url, "http://h:1/m/") == "http://h:1/m/benchmarks/mapf/mapf-map.zip"
