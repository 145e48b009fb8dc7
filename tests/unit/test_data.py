"""Example data: found via $KNEETRIBO_DATA (never downloaded), or fetched into a cache.

Downloads are exercised against a real HTTP server on localhost (the machine that runs the
tests has no internet), so pooch's own download, hash check and retry paths run unchanged.
"""

from __future__ import annotations

import hashlib
import http.server
import re
import socket
import subprocess
import sys
import threading
import urllib.parse
from pathlib import Path

import pooch
import pytest
from click.testing import CliRunner

from kneetribo import data
from kneetribo.cli.main import cli
from kneetribo.errors import InputError

URL = re.compile(r"https://raw\.githubusercontent\.com/[\w.-]+/[\w.-]+/[0-9a-f]{40}/[\w.%/-]+")


class _Origin:
    """A folder served over HTTP on localhost; counts the GET requests per path."""

    def __init__(self, root: Path):
        self.root = root
        self.hits: dict[str, int] = {}
        origin = self

        class Handler(http.server.SimpleHTTPRequestHandler):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, directory=str(root), **kwargs)

            def do_GET(self):  # noqa: N802 (http.server's naming)
                origin.hits[self.path] = origin.hits.get(self.path, 0) + 1
                super().do_GET()

            def log_message(self, *args):  # keep the test output clean
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.base = f"http://127.0.0.1:{self.server.server_address[1]}/"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def put(self, name: str, content: bytes) -> str:
        """Serve ``content`` at ``name``; returns its URL."""
        path = self.root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
        return self.base + urllib.parse.quote(name)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def origin(tmp_path):
    served = _Origin(tmp_path / "origin")
    (tmp_path / "origin").mkdir(exist_ok=True)
    yield served
    served.close()


@pytest.fixture
def cache_mode(tmp_path, monkeypatch):
    """$KNEETRIBO_DATA unset, the cache in a temporary folder, no retry pauses."""
    monkeypatch.delenv(data.DATA_ENV_VAR, raising=False)
    cache = tmp_path / "cache"
    monkeypatch.setenv(data.CACHE_ENV_VAR, str(cache))
    monkeypatch.setattr(data, "_RETRIES", 0)
    return cache


def _sha(content: bytes) -> str:
    return "sha256:" + hashlib.sha256(content).hexdigest()


def _use_registry(monkeypatch, entries: list[data.RegistryEntry]) -> None:
    monkeypatch.setattr(data, "load_registry", lambda: {e.path: e for e in entries})


def _forbid_downloads(monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("a download was attempted")

    monkeypatch.setattr(pooch.Pooch, "fetch", boom)
    monkeypatch.setattr(pooch, "retrieve", boom)
    monkeypatch.setattr(data, "_download", boom)


# ------------------------------------------------------------------ $KNEETRIBO_DATA set


def test_env_var_set_uses_folder_and_never_downloads(tmp_path, monkeypatch):
    root = tmp_path / "mydata"
    (root / "sub").mkdir(parents=True)
    (root / "sub" / "a.txt").write_text("A")
    monkeypatch.setenv(data.DATA_ENV_VAR, str(root))
    _use_registry(monkeypatch, [data.RegistryEntry("sub/a.txt", _sha(b"A"), "https://x/a")])
    _forbid_downloads(monkeypatch)

    assert data.data_root() == root.resolve()
    assert data.example_file("sub/a.txt") == root.resolve() / "sub" / "a.txt"
    assert data.fetch_example_data() == root.resolve()


def test_env_var_set_missing_file_names_variable_folder_and_file(tmp_path, monkeypatch):
    monkeypatch.setenv(data.DATA_ENV_VAR, str(tmp_path))
    _use_registry(monkeypatch, [data.RegistryEntry("sub/b.txt", _sha(b"B"), "https://x/b")])
    _forbid_downloads(monkeypatch)

    with pytest.raises(InputError) as err:
        data.example_file("sub/b.txt")
    message = str(err.value)
    assert data.DATA_ENV_VAR in message and str(tmp_path) in message and "sub/b.txt" in message

    with pytest.raises(InputError, match=r"1 example data file\(s\) missing.*sub/b\.txt"):
        data.fetch_example_data()


def test_env_var_set_to_missing_folder_is_an_input_error(tmp_path, monkeypatch):
    missing = tmp_path / "nowhere"
    monkeypatch.setenv(data.DATA_ENV_VAR, str(missing))
    _forbid_downloads(monkeypatch)
    for call in (data.data_root, lambda: data.example_file("opensim-models/x.osim")):
        with pytest.raises(InputError) as err:
            call()
        assert data.DATA_ENV_VAR in str(err.value) and str(missing) in str(err.value)


def test_environment_is_not_read_at_import(tmp_path):
    # A bad setting must only fail when data are asked for, not when kneetribo is imported;
    # and importing must not download, so pooch is not even loaded.
    code = (
        "import sys, kneetribo.data as d\n"
        "assert 'pooch' not in sys.modules\n"
        "try:\n    d.data_root()\nexcept d.InputError:\n    print('late')\n"
    )
    env = {"KNEETRIBO_DATA": str(tmp_path / "nowhere"), "PATH": ""}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "late"


# ------------------------------------------------------------------ download into the cache


def test_unset_env_var_fetches_into_cache_and_verifies(origin, cache_mode, monkeypatch):
    a, b = b"first file\n", b"second file\n" * 1000
    entries = [
        data.RegistryEntry("dm/a.txt", _sha(a), origin.put("repo/a.txt", a)),
        # a space, as in the origin's "Femoral Component contact.stl"
        data.RegistryEntry("dm/deep/b.txt", _sha(b), origin.put("repo/b c.txt", b)),
    ]
    _use_registry(monkeypatch, entries)

    assert not cache_mode.exists()  # nothing happens before a file is asked for
    path = data.example_file("dm/a.txt")
    assert path == cache_mode / "dm" / "a.txt"
    assert path.read_bytes() == a
    assert not (cache_mode / "dm" / "deep" / "b.txt").exists()  # only what was asked for

    assert data.example_file("dm/a.txt") == path
    assert origin.hits == {"/repo/a.txt": 1}  # second call served from the cache

    assert data.fetch_example_data() == cache_mode
    assert (cache_mode / "dm" / "deep" / "b.txt").read_bytes() == b
    assert data.data_root() == cache_mode


def test_corrupt_cached_file_is_downloaded_again(origin, cache_mode, monkeypatch):
    content = b"good\n"
    entry = data.RegistryEntry("f.txt", _sha(content), origin.put("f.txt", content))
    _use_registry(monkeypatch, [entry])
    path = data.example_file("f.txt")
    path.write_bytes(b"tampered\n")
    assert data.example_file("f.txt").read_bytes() == content
    assert origin.hits["/f.txt"] == 2


def test_checksum_mismatch_is_an_input_error(origin, cache_mode, monkeypatch):
    url = origin.put("f.txt", b"not what the registry says\n")
    _use_registry(monkeypatch, [data.RegistryEntry("x/f.txt", _sha(b"expected\n"), url)])
    with pytest.raises(InputError) as err:
        data.example_file("x/f.txt")
    message = str(err.value)
    assert "checksum" in message and "x/f.txt" in message and url in message
    assert "set KNEETRIBO_DATA to a folder holding the example data or check the network" in (
        message
    )
    assert not (cache_mode / "x" / "f.txt").exists()  # a bad download is not kept


def test_no_network_is_an_input_error(cache_mode, monkeypatch):
    with socket.socket() as sock:  # a port nobody listens on: connection refused
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    url = f"http://127.0.0.1:{port}/f.txt"
    _use_registry(monkeypatch, [data.RegistryEntry("f.txt", _sha(b"x"), url)])
    with pytest.raises(InputError) as err:
        data.example_file("f.txt")
    message = str(err.value)
    assert "could not download" in message and "f.txt" in message and url in message
    assert "set KNEETRIBO_DATA to a folder holding the example data or check the network" in (
        message
    )


def test_missing_file_at_origin_is_an_input_error(origin, cache_mode, monkeypatch):
    _use_registry(monkeypatch, [data.RegistryEntry("g.txt", _sha(b"x"), origin.base + "no.txt")])
    with pytest.raises(InputError, match=r"could not download.*g\.txt.*404"):
        data.example_file("g.txt")


def test_subset_and_folder_fetch_only_their_files(origin, cache_mode, monkeypatch):
    files = {"a/1.txt": b"1", "a/2.txt": b"2", "b/3.txt": b"3"}
    _use_registry(
        monkeypatch,
        [data.RegistryEntry(p, _sha(c), origin.put(p, c)) for p, c in files.items()],
    )
    assert data.fetch_example_data("a/") == cache_mode
    assert (cache_mode / "a" / "2.txt").is_file() and not (cache_mode / "b").exists()
    assert data.example_file("b") == cache_mode / "b"
    assert (cache_mode / "b" / "3.txt").read_bytes() == b"3"
    with pytest.raises(InputError, match="no example data file under 'c/'"):
        data.fetch_example_data("c/")
    with pytest.raises(InputError, match="not a known example data file"):
        data.example_file("a/9.txt")


def test_real_registry_entries_download_and_verify(shared_data, origin, cache_mode, monkeypatch):
    # Two real entries, served from copies of the real files: the registry's own checksums go
    # through pooch's verification exactly as on a user's machine.
    real = data.load_registry()
    names = ["grand-challenge-dm/model/DM_markers.xml", "opensim-models/Rajagopal/README.txt"]
    served = []
    for name in names:
        url = origin.put(name, (shared_data / name).read_bytes())
        served.append(data.RegistryEntry(name, real[name].sha256, url))
    _use_registry(monkeypatch, served)
    for name in names:
        assert data.example_file(name).read_bytes() == (shared_data / name).read_bytes()


# ------------------------------------------------------------------ the registry itself


def test_registry_is_well_formed():
    text = (Path(data.__file__).parent / data.REGISTRY_RESOURCE).read_text(encoding="utf-8")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(lines) == 55
    paths = []
    for line in lines:
        path, digest, url = line.split()
        assert not path.startswith("/") and ".." not in path.split("/") and "\\" not in path
        assert re.fullmatch(r"sha256:[0-9a-f]{64}", digest), line
        assert URL.fullmatch(url), line
        paths.append(path)
    assert len(set(paths)) == len(paths)
    assert {p.split("/")[0] for p in paths} == {
        "grand-challenge-dm",
        "knee-healthy",
        "opensim-models",
    }
    assert data.load_registry().keys() == set(paths)


def test_registry_checksums_match_the_data_folder(shared_data):
    # Catches drift: a data file replaced without updating the registry (or the reverse).
    wrong = [
        entry.path
        for entry in data.load_registry().values()
        if "sha256:" + hashlib.sha256((shared_data / entry.path).read_bytes()).hexdigest()
        != entry.sha256
    ]
    assert wrong == []


def test_parse_registry_rejects_bad_lines():
    good = "a/b.txt sha256:" + "0" * 64 + " https://h/x\n"
    assert list(data.parse_registry("# c\n\n" + good)) == ["a/b.txt"]
    for bad in ("a/b.txt sha256:12 https://h/x", "a/b.txt https://h/x", good + good):
        with pytest.raises(ValueError):
            data.parse_registry(bad)


# ------------------------------------------------------------------ command line


def test_cli_where_and_fetch_with_env_var(shared_data, monkeypatch):
    monkeypatch.setenv(data.DATA_ENV_VAR, str(shared_data))
    _forbid_downloads(monkeypatch)
    runner = CliRunner()
    where = runner.invoke(cli, ["data", "where"])
    assert where.exit_code == 0, where.output
    assert str(shared_data) in where.output and "55 of 55" in where.output
    fetched = runner.invoke(cli, ["data", "fetch", "--only", "grand-challenge-dm/"])
    assert fetched.exit_code == 0, fetched.output
    count = sum(p.startswith("grand-challenge-dm/") for p in data.load_registry())
    assert count == 35 and f"{count} example data file(s) present" in fetched.output


def test_cli_fetch_reports_input_errors(tmp_path, monkeypatch):
    monkeypatch.setenv(data.DATA_ENV_VAR, str(tmp_path / "nowhere"))
    result = CliRunner().invoke(cli, ["data", "fetch"])
    assert result.exit_code == 2
    assert data.DATA_ENV_VAR in result.output


def test_cli_fetch_downloads_in_cache_mode(origin, cache_mode, monkeypatch):
    _use_registry(monkeypatch, [data.RegistryEntry("a.txt", _sha(b"a"), origin.put("a.txt", b"a"))])
    result = CliRunner().invoke(cli, ["data", "fetch"])
    assert result.exit_code == 0, result.output
    assert (cache_mode / "a.txt").read_bytes() == b"a"
    assert "1 example data file(s) present" in result.output and "(cache)" in result.output
