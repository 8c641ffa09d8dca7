"""Published bundles: pulled over HTTP and from a server speaking the Hugging Face Hub's file protocol
(both on 127.0.0.1), each file checked against the manifest; truncated and altered downloads refused."""

import hashlib
import json
import os
import re
import subprocess
import sys
import urllib.parse

import numpy as np
import pytest

import uad_lite
from httpserver import Reply, ScriptedServer
from uad_lite.assets import COFFEE
from uad_lite.errors import BundleError, BundleVerificationError
from uad_lite.hub import pull

COMMIT = "0123456789abcdef0123456789abcdef01234567"
QUERY = "handle of the cup -- region to grasp and lift"


def _files(bundle):
    return {p.name: p.read_bytes() for p in bundle.path.iterdir()}


def _altered(data: bytes) -> bytes:
    flipped = bytearray(data)
    flipped[len(flipped) // 2] ^= 0xFF
    return bytes(flipped)


def folder_server(files: dict, prefix="/bundles/tiny/", cut=None):
    """Serves `files` as a folder under `prefix`; `cut` names a file whose body is cut off half way."""
    def answer(request):
        name = urllib.parse.unquote(request["path"][len(prefix):]) if request["path"].startswith(prefix) else None
        if name not in files:
            return Reply(status=404, body="no such file", headers={"content-type": "text/plain"})
        data = files[name]
        return Reply(body=data, headers={"content-type": "application/octet-stream"},
                     cut_after=len(data) // 2 if name == cut else None)
    return ScriptedServer(answer)


def hub_server(files: dict, repo="owner/tiny", short=None):
    """The Hugging Face Hub's file endpoints (``/{repo}/resolve/{revision}/{file}``, HEAD then GET) for
    one commit; `short` names a file whose GET answers half of it (as a bad proxy or CDN would)."""
    def answer(request):
        m = re.fullmatch(rf"/{repo}/resolve/([^/]+)/(.+)", request["path"])
        name = urllib.parse.unquote(m.group(2)) if m else None
        if name not in files:
            return Reply(status=404, body={"error": "Entry not found"}, headers={"x-error-code": "EntryNotFound"})
        data = files[name]
        if name == short and request["method"] == "GET":
            data = data[:len(data) // 2]
        return Reply(body=data, headers={"content-type": "application/octet-stream", "x-repo-commit": COMMIT,
                                         "etag": f'"{hashlib.sha256(files[name]).hexdigest()}"'})
    return ScriptedServer(answer)


# -- plain HTTP -----------------------------------------------------------------------------------------------

def test_pull_over_http_and_load_a_url(tiny_bundle, tmp_path, monkeypatch):
    monkeypatch.setenv("UAD_LITE_HOME", str(tmp_path / "home"))
    with folder_server(_files(tiny_bundle)) as server:
        url = f"{server.url}/bundles/tiny/"
        pulled = pull(url, tmp_path / "b")
        pulled.verify()
        assert sorted(p.name for p in pulled.path.iterdir()) == sorted(p.name for p in tiny_bundle.path.iterdir())
        with pytest.raises(BundleError, match="exists; pass --force"):
            pull(url, tmp_path / "b")
        pull(url + "manifest.json", tmp_path / "b", force=True)  # the manifest's own URL works too
        model = uad_lite.load(url)  # downloaded once into $UAD_LITE_HOME/bundles/remote
        assert model.bundle.path.parent == tmp_path / "home" / "bundles" / "remote"
        requests = len(server.requests)
        assert uad_lite.load(url) is model and len(server.requests) == requests
    reference = uad_lite.load(tiny_bundle.path).affordance(COFFEE).query(QUERY).array
    # The same graphs; onnxruntime may run them as its saved optimised form: equal to float rounding.
    np.testing.assert_allclose(model.affordance(COFFEE).query(QUERY).array, reference, atol=1e-6)


@pytest.mark.parametrize("damage, error, message", [
    ("cut", BundleVerificationError, r"backbone.onnx from .* has \d+ bytes, expected \d+ \(truncated download\)"),
    ("short", BundleVerificationError, r"backbone.onnx from .* has \d+ bytes, expected \d+ \(truncated download\)"),
    ("altered", BundleVerificationError, r"backbone.onnx from .*sha256 does not match the manifest \(altered\)"),
    ("longer", BundleVerificationError, r"backbone.onnx is longer than the manifest says"),
])
def test_damaged_http_downloads_are_refused_and_leave_nothing(tiny_bundle, tmp_path, damage, error, message):
    files = _files(tiny_bundle)
    data = files["backbone.onnx"]
    files["backbone.onnx"] = {"cut": data, "short": data[:-100], "altered": _altered(data),
                              "longer": data + b"\0" * 10}[damage]
    with folder_server(files, cut="backbone.onnx" if damage == "cut" else None) as server:
        with pytest.raises(error, match=message):
            pull(f"{server.url}/bundles/tiny", tmp_path / "b")
    assert list(tmp_path.iterdir()) == []


def test_bad_remote_manifests(tiny_bundle, tmp_path):
    files = _files(tiny_bundle)
    manifest = json.loads(files["manifest.json"])
    manifest["files"]["../escape.onnx"] = manifest["files"].pop("head_stem.onnx")
    with folder_server({**files, "manifest.json": json.dumps(manifest).encode()}) as server:
        with pytest.raises(BundleError, match="unsafe file name '../escape.onnx'"):
            pull(f"{server.url}/bundles/tiny/", tmp_path / "b")
    with folder_server({"manifest.json": b'{"format": "something", "files": {}}'}) as server:
        with pytest.raises(BundleError, match="is not a uad-lite-bundle manifest"):
            pull(f"{server.url}/bundles/tiny/", tmp_path / "b")
    with folder_server({}) as server:
        with pytest.raises(BundleError, match="HTTP 404"):
            pull(f"{server.url}/bundles/tiny/", tmp_path / "b")
    with pytest.raises(BundleError, match="give hf://owner/name"):
        pull("ftp://example.org/b", tmp_path / "b")
    assert not (tmp_path / "b").exists()


# -- the Hugging Face Hub, in fresh processes (huggingface_hub reads HF_* settings when imported) ----------------

def _run(args, env, code=None):
    """`uad-lite ARGS`, or the Python `code`, in a fresh process."""
    cmd = [sys.executable, *(["-c", code] if code else ["-m", "uad_lite"]), *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ, **env})


def _hub_env(tmp_path, server=None, offline=False):
    env = {"HF_HOME": str(tmp_path / "hf"), "UAD_LITE_HOME": str(tmp_path / "home"),
           "HF_HUB_DISABLE_PROGRESS_BARS": "1", "HF_HUB_ETAG_TIMEOUT": "5", "HF_HUB_DOWNLOAD_TIMEOUT": "10"}
    if server is not None:
        env["HF_ENDPOINT"] = server.url
    if offline:
        env.update(HF_HUB_OFFLINE="1", HF_ENDPOINT="http://127.0.0.1:9")
    return env


LOAD = ("import sys, uad_lite; m = uad_lite.load('hf://owner/tiny'); a = m.affordance(sys.argv[1]); "
        "print(m.bundle.path); print(a.query('handle of the cup').peak())")


def test_hf_bundle_pulled_loaded_and_used_offline(tiny_bundle, tmp_path):
    files = _files(tiny_bundle)
    with hub_server(files) as server:
        env = _hub_env(tmp_path, server)
        done = _run(["bundle", "pull", "hf://owner/tiny", "--out", tmp_path / "pulled"], env)
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith("ok: 7 files of hf://owner/tiny match their sha256")
        loaded = _run([COFFEE], env, LOAD)
        assert loaded.returncode == 0, loaded.stderr
        heads = [r for r in server.requests if r["method"] == "HEAD"]
        assert {r["path"] for r in heads} >= {f"/owner/tiny/resolve/{COMMIT}/backbone.onnx",
                                              "/owner/tiny/resolve/main/manifest.json"}
    snapshot = loaded.stdout.splitlines()[0]
    assert snapshot.endswith(f"models--owner--tiny/snapshots/{COMMIT}")  # used from Hugging Face's cache
    assert len(list((tmp_path / "home" / "verified").iterdir())) == 6  # each file the model loads, hashed once
    offline = _run([COFFEE], _hub_env(tmp_path, offline=True), LOAD)
    assert offline.returncode == 0, offline.stderr
    assert offline.stdout.splitlines()[:2] == loaded.stdout.splitlines()[:2]
    expected = uad_lite.load(tiny_bundle.path).affordance(COFFEE).query("handle of the cup").peak()
    assert offline.stdout.splitlines()[1] == str(expected)
    empty = _run(["query", COFFEE, "x", "--bundle", "hf://owner/tiny"], _hub_env(tmp_path / "other", offline=True))
    assert empty.returncode == 2 and len(empty.stderr.strip().splitlines()) == 1, empty.stderr
    assert "cannot fetch manifest.json of hf://owner/tiny from the Hugging Face Hub" in empty.stderr


@pytest.mark.parametrize("damage, message", [
    ("altered", "backbone.onnx sha256 does not match the manifest (altered)"),
    ("short", "cannot fetch backbone.onnx of hf://owner/tiny from the Hugging Face Hub"),
])
def test_damaged_hf_downloads_are_refused(tiny_bundle, tmp_path, damage, message):
    files = _files(tiny_bundle)
    if damage == "altered":
        files["backbone.onnx"] = _altered(files["backbone.onnx"])
    with hub_server(files, short="backbone.onnx" if damage == "short" else None) as server:
        env = _hub_env(tmp_path, server)
        for _ in range(2):  # refused again: a damaged snapshot is never marked as checked
            done = _run(["bundle", "pull", "hf://owner/tiny", "--out", tmp_path / "pulled"], env)
            assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
            assert message in done.stderr
            query = _run(["query", COFFEE, "x", "--bundle", "hf://owner/tiny"], env)
            at_load = "backbone.onnx does not match its size and sha256" if damage == "altered" else message
            assert query.returncode == 2 and at_load in query.stderr, query.stderr  # hashed as it is read
    assert not (tmp_path / "pulled").exists()


def test_bad_hf_addresses(tmp_path):
    for bad in ("hf://just-a-name", "hf://owner/name/extra", "hf://../x"):
        with pytest.raises(BundleError, match="is not hf://owner/name"):
            uad_lite.load(bad)


def test_a_trickling_server_meets_a_deadline(tmp_path, monkeypatch):
    """One byte every 0.2 s never trips a per-read timeout; the pull's deadline (TIMEOUT + size at
    MIN_BYTES_PER_SECOND) still ends it, and nothing is left at the target."""
    import threading
    import time
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    from uad_lite import hub

    class Trickle(BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802
            self.send_response(200)
            self.send_header("Content-Length", "1000")
            self.end_headers()
            try:
                for _ in range(1000):
                    self.wfile.write(b" ")
                    self.wfile.flush()
                    time.sleep(0.2)
            except OSError:
                pass

        def log_message(self, *args):
            pass

    monkeypatch.setattr(hub, "TIMEOUT", 1.0)
    monkeypatch.setattr(hub, "MIN_BYTES_PER_SECOND", 1e9)
    server = ThreadingHTTPServer(("127.0.0.1", 0), Trickle)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        start = time.monotonic()
        with pytest.raises(BundleError, match="too slow"):
            pull(f"http://127.0.0.1:{server.server_address[1]}/b/", tmp_path / "b")
        assert time.monotonic() - start < 10 and list(tmp_path.iterdir()) == []
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.parametrize("target", ["other-origin", "ftp://127.0.0.1:9/manifest.json"])
def test_redirects_leave_the_origin_never(tiny_bundle, tmp_path, target):
    with folder_server(_files(tiny_bundle)) as other:
        location = f"{other.url}/bundles/tiny/manifest.json" if target == "other-origin" else target
        with ScriptedServer([Reply(status=302, headers={"location": location})]) as server:
            with pytest.raises(BundleError, match="another origin: not followed"):
                pull(f"{server.url}/bundles/tiny/", tmp_path / "b")
        assert other.requests == [] and list(tmp_path.iterdir()) == []
