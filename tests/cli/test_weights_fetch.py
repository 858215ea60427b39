"""``vprbench weights get``: downloads against a local HTTP server on 127.0.0.1 (tiny files): success,
resume, clean restart, and one-line refusals (size, hash, 404, dropped connection, web page)."""

from __future__ import annotations

import hashlib
import http.server
import threading

import pytest
from click.testing import CliRunner

from vprbench.cli.main import cli
from vprbench.core.errors import UserError
from vprbench.data import weights
from vprbench.data.weights import WeightsFile, check_url, fetch

CONTENT = bytes(range(256)) * 8  # 2048 bytes
SHA = hashlib.sha256(CONTENT).hexdigest()


class Handler(http.server.BaseHTTPRequestHandler):
    seen: list = []  # (path, Range header) of every request
    drops: dict = {}  # path -> how many more requests to cut short

    def log_message(self, *args) -> None:
        pass

    def do_GET(self) -> None:
        Handler.seen.append((self.path, self.headers.get("Range")))
        if self.path == "/missing.bin":
            self.send_error(404, "Not Found")
            return
        if self.path == "/page.bin":
            body = b"<html>confirm the download</html>"
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
            return
        start = 0
        ranged = self.headers.get("Range") if self.path != "/norange.bin" else None
        if ranged:
            start = int(ranged.split("=")[1].rstrip("-"))
        body = CONTENT[start:]
        self.send_response(206 if ranged else 200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if Handler.drops.get(self.path, 0) > 0:
            Handler.drops[self.path] -= 1
            self.wfile.write(body[:700])
            self.wfile.flush()
            self.connection.shutdown(2)  # the connection drops mid-file
            return
        self.wfile.write(body)


@pytest.fixture(scope="module")
def server():
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture(autouse=True)
def fresh(tmp_path, monkeypatch):
    monkeypatch.setenv("VPRBENCH_CACHE", str(tmp_path / "cache"))
    Handler.seen.clear()
    Handler.drops.clear()


def entry(server, path="/ok.bin", size=None, sha256=None, name="tiny.pth") -> WeightsFile:
    return WeightsFile(name, "cosplace", server + path, size=size, sha256=sha256)


def only_final(folder):
    return sorted(p.name for p in folder.iterdir())


def test_download_checks_size_and_hash_and_lands_atomically(server, tmp_path):
    out = fetch(entry(server, size=len(CONTENT), sha256=SHA), tmp_path / "w")
    assert out.read_bytes() == CONTENT and only_final(tmp_path / "w") == ["tiny.pth"]
    n = len(Handler.seen)
    assert fetch(entry(server, size=len(CONTENT), sha256=SHA), tmp_path / "w") == out  # kept, not fetched
    assert len(Handler.seen) == n


def test_a_wrong_hash_or_size_is_refused_and_nothing_is_left(server, tmp_path):
    with pytest.raises(UserError, match="not the released file .*SHA-256") as err:
        fetch(entry(server, sha256="0" * 64), tmp_path / "w")
    assert "\n" not in str(err.value) and only_final(tmp_path / "w") == []
    with pytest.raises(UserError, match="has 2048 bytes, the release has 2000"):
        fetch(entry(server, size=2000), tmp_path / "w")
    assert only_final(tmp_path / "w") == []


def test_404_and_a_web_page_are_one_line_each(server, tmp_path):
    with pytest.raises(UserError, match=r"failed: the server answered 404 Not Found$"):
        fetch(entry(server, "/missing.bin"), tmp_path / "w")
    with pytest.raises(UserError, match="returned a web page, not tiny.pth"):
        fetch(entry(server, "/page.bin"), tmp_path / "w")
    assert not (tmp_path / "w" / "tiny.pth").exists()
    with pytest.raises(UserError, match="failed: .*check the network"):
        fetch(WeightsFile("x.pth", "cosplace", "http://127.0.0.1:9/x.pth"), tmp_path / "w", timeout=2)


def test_a_dropped_connection_resumes_with_a_range_request(server, tmp_path):
    Handler.drops["/ok.bin"] = 1
    with pytest.raises(UserError, match=r"interrupted after 700 of 2048 bytes .*run the same command again"):
        fetch(entry(server, sha256=SHA), tmp_path / "w")
    assert only_final(tmp_path / "w") == [".tiny.pth.part"]  # nothing under the final name
    out = fetch(entry(server, sha256=SHA), tmp_path / "w")
    assert out.read_bytes() == CONTENT and only_final(tmp_path / "w") == ["tiny.pth"]
    assert Handler.seen[-1] == ("/ok.bin", "bytes=700-")


def test_a_server_without_ranges_restarts_cleanly(server, tmp_path):
    Handler.drops["/norange.bin"] = 1
    with pytest.raises(UserError, match="interrupted"):
        fetch(entry(server, "/norange.bin"), tmp_path / "w")
    out = fetch(entry(server, "/norange.bin", sha256=SHA), tmp_path / "w")
    assert out.read_bytes() == CONTENT  # not 700 old bytes + the whole file


def test_only_https_except_for_localhost():
    check_url("https://github.com/x.pth")
    check_url("http://127.0.0.1:8000/x.pth")
    check_url("http://localhost/x.pth")
    for url in ("http://example.com/x.pth", "ftp://127.0.0.1/x", "file:///etc/passwd"):
        with pytest.raises(UserError, match="only https://"):
            check_url(url)


def test_cli_get_and_list(server, tmp_path, monkeypatch):
    files = {"tiny.pth": entry(server, size=len(CONTENT), sha256=SHA)}
    monkeypatch.setattr(weights, "catalog", lambda: files)
    runner = CliRunner()
    result = runner.invoke(cli, ["weights", "list", "--json"])
    assert result.exit_code == 0 and '"present": false' in result.output
    result = runner.invoke(cli, ["weights", "get", "tiny.pth"])
    assert result.exit_code == 0, result.output
    assert f"sha256 {SHA}" in result.output and (tmp_path / "cache" / "weights" / "tiny.pth").is_file()
    assert '"present": true' in runner.invoke(cli, ["weights", "list", "--json"]).output
    result = runner.invoke(cli, ["weights", "get", "tiny.pth", "--to", str(tmp_path / "elsewhere")])
    assert result.exit_code == 0 and (tmp_path / "elsewhere" / "tiny.pth").read_bytes() == CONTENT
    Handler.drops["/ok.bin"] = 1
    result = runner.invoke(cli, ["weights", "get", "tiny.pth", "--to", str(tmp_path / "third")])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "interrupted after 700 of 2048 bytes" in result.output
    result = runner.invoke(cli, ["weights", "get", "nothing-like-it"])
    assert result.exit_code == 1 and "no known weights file 'nothing-like-it'" in result.output


@pytest.mark.slow
def test_the_real_catalog_names_every_method_default():
    files = weights.catalog()
    for method, name in weights.DEFAULT_FILES.items():
        assert files[name].method == method and files[name].url.startswith("https://")
    assert weights.lookup("cosplace").name == "ResNet50_2048_cosplace.pth"
