"""The uad-lite command: real runs in a subprocess, exit codes, one-line errors."""

import json
import os
import shutil
import subprocess
import sys

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from uad_lite.assets import COFFEE


def run(*args, env=None):
    argv = [a if isinstance(a, bytes) else str(a) for a in args]   # bytes: an argument that is not UTF-8
    return subprocess.run([sys.executable, "-m", "uad_lite", *argv], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **(env or {})})


def assert_one_line_error(done, pattern):
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert pattern in lines[0], lines[0]


def test_query_writes_overlay_and_map(tiny_bundle, tmp_path):
    done = run("query", COFFEE, "handle of the cup -- region to grasp and lift", "--bundle", tiny_bundle.path,
               "--out", tmp_path / "o.png", "--npy", tmp_path / "m.npy", "--json", "--threads", 1)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    arr = np.load(tmp_path / "m.npy")
    assert arr.shape == (400, 600) and arr.dtype == np.float32
    assert Image.open(tmp_path / "o.png").size == (600, 400)
    y, x = np.unravel_index(arr.argmax(), arr.shape)
    assert summary["peak"] == [int(x), int(y)] and summary["size"] == [600, 400]


def test_query_errors_are_one_line(tiny_bundle, tmp_path):
    b = ["--bundle", tiny_bundle.path]
    assert_one_line_error(run("query", tmp_path / "missing.jpg", "x", *b), "image not found")
    (tmp_path / "corrupt.jpg").write_bytes(b"\xff\xd8garbage")
    assert_one_line_error(run("query", tmp_path / "corrupt.jpg", "x", *b), "cannot read image")
    assert_one_line_error(run("query", tmp_path, "x", *b), "is a directory")
    assert_one_line_error(run("query", COFFEE, "   ", *b), "instruction is empty")
    assert_one_line_error(run("query", COFFEE, "x", "--bundle", tmp_path / "none"), "no bundle at")
    assert_one_line_error(run("query", COFFEE, "x", "--threads", 0, *b), "--threads must be between 1 and")
    assert_one_line_error(run("query", COFFEE, "x", "--threads", 100000, *b), "--threads must be between 1 and")
    assert_one_line_error(run("query", COFFEE, b"\xff\xfe handle", *b), "the instruction is not text")
    assert_one_line_error(run("query", COFFEE, "grasp " * 100, *b), "longer than the text encoder's 64 tokens")
    assert_one_line_error(run("query", COFFEE), "required: instruction")
    assert_one_line_error(run("nonsense"), "invalid choice")


def test_bundle_info_and_verify(tiny_bundle, tmp_path):
    info = run("bundle", "info", tiny_bundle.path)
    assert info.returncode == 0 and "parity" in info.stdout and "tiny" in info.stdout
    assert json.loads(run("bundle", "info", tiny_bundle.path, "--json").stdout)["name"] == "tiny"
    ok = run("bundle", "verify", tiny_bundle.path)
    assert ok.returncode == 0 and ok.stdout.startswith("ok: 7 files")
    broken = tmp_path / "broken"
    shutil.copytree(tiny_bundle.path, broken)
    (broken / "tokenizer.json").write_text((broken / "tokenizer.json").read_text().replace("[PAD]", "[PAX]"))
    assert_one_line_error(run("bundle", "verify", broken), "tokenizer.json sha256 does not match")
    (broken / "tokenizer.json").unlink()
    assert_one_line_error(run("bundle", "verify", broken), "tokenizer.json is missing")


def _head_folder(folder, bundle, meta):
    """A released head folder with `bundle`'s head config and the training record `meta`."""
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"model": {"head": bundle.manifest["head"]["config"]}, "meta": meta}))
    (folder / "head.safetensors").write_bytes(b"")
    return folder


def test_bundle_build_if_missing_is_a_no_op_on_a_valid_bundle_of_the_same_head(tiny_bundle, tmp_path):
    from uad_lite.export.builder import built_from

    same = _head_folder(tmp_path / "same", tiny_bundle, {"summary": "random test weights"})
    done = run("bundle", "build", "--if-missing", "--checkpoint", same, "--out", tiny_bundle.path)
    assert done.returncode == 0 and "already present and valid" in done.stdout
    # A package upgrade that ships a retrained head makes the installed bundle stale.
    assert built_from(tiny_bundle, same)
    assert not built_from(tiny_bundle, _head_folder(tmp_path / "retrained", tiny_bundle, {"summary": "retrained"}))


@pytest.mark.parametrize("args, extra, absent", [
    (["robot", "expert", "--task", "pour", "--trials", "1"], "robot", ["mujoco", "placo", "pybullet", "scipy"]),
    (["train", "--data", "{tmp}/data", "--out", "{tmp}/run.pt"], "train", ["torch", "transformers"]),
    (["annotate", "--source", "metaworld", "--out", "{tmp}/out", "--limit", "1"], "annotate",
     ["pluggy", "trimesh", "mujoco", "scipy", "sklearn"]),
    (["eval", "--dataset", "mask:{tmp}/data"], "eval", ["sklearn", "matplotlib"]),
])
def test_commands_without_their_extra_name_it_in_one_line(args, extra, absent, tmp_path):
    """In a process where the extra's packages cannot be imported (as in an install without the extra)."""
    script = (f"import sys; sys.modules.update(dict.fromkeys({absent!r})); "
              "from uad_lite.cli import main; sys.exit(main(sys.argv[1:]))")
    args = [a.format(tmp=tmp_path) for a in args]
    done = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=300)
    assert_one_line_error(done, f"pip install 'uad-lite[{extra}]'")


def test_bad_output_paths_fail_first_in_one_line(tmp_path):
    """Checked before anything is computed: here the bundle does not even exist, and the error is the path's."""
    (tmp_path / "a-file").write_text("x")
    none = ["--bundle", tmp_path / "no-bundle"]
    for option, path, message in [
            ("--out", tmp_path / "missing" / "o.png", "does not exist"),
            ("--out", tmp_path / "a-file" / "o.png", "does not exist"),
            ("--out", tmp_path, "is a folder"),
            ("--out", tmp_path / "o.gif2", "cannot write an overlay as .gif2"),
            ("--out", tmp_path / "o", "without extension"),
            ("--npy", tmp_path / "m.txt", "must end in .npy"),
            ("--npy", tmp_path / "missing" / "m.npy", "does not exist")]:
        assert_one_line_error(run("query", COFFEE, "x", option, path, *none), message)
    assert not (tmp_path / "o.gif2").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_a_missing_or_broken_image_is_reported_before_the_model_loads(tmp_path):
    """Here the bundle does not even exist: the error is the image's, so it came before any model was loaded."""
    none = ["--bundle", tmp_path / "no-bundle"]
    assert_one_line_error(run("query", tmp_path / "missing.jpg", "x", *none), "image not found")
    (tmp_path / "notes.jpg").write_text("not a photo")
    assert_one_line_error(run("query", tmp_path / "notes.jpg", "x", *none), "notes.jpg")


def test_help_is_plain_text():
    done = run("--help")
    assert done.returncode == 0 and "``" not in done.stdout
    assert "Task-conditioned affordance maps from an image and an instruction." in done.stdout


def test_an_unwritable_output_folder_fails_first(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    target = locked / "o.png"
    if os.access(locked, os.W_OK):      # root writes anywhere it may: take a folder the kernel refuses
        target = Path("/sys/uad-lite-test.png")
        if os.access(target.parent, os.W_OK) and _creatable(target):
            pytest.skip("no unwritable folder on this machine")
    assert_one_line_error(run("query", COFFEE, "x", "--out", target, "--bundle", tmp_path / "no-bundle"),
                          "cannot be written")


def _creatable(path):
    try:
        path.open("ab").close()
    except OSError:
        return False
    path.unlink()
    return True


def test_damaged_and_escaping_bundles_are_one_line(tiny_bundle, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(tiny_bundle.path, broken)
    data = bytearray((broken / "backbone.onnx").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (broken / "backbone.onnx").write_bytes(bytes(data))
    assert_one_line_error(run("query", COFFEE, "handle", "--bundle", broken), "backbone.onnx does not match")
    manifest = json.loads((broken / "manifest.json").read_text())
    manifest["files"]["../../etc/passwd"] = {"bytes": 1, "sha256": "0" * 64}
    (broken / "manifest.json").write_text(json.dumps(manifest))
    assert_one_line_error(run("bundle", "verify", broken), "outside its folder")


def test_an_image_over_the_pixel_cap_is_refused_from_its_header(tiny_bundle, tmp_path):
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    for side in (11_000, 30_000):   # above the cap, then above twice Pillow's limit: never decoded
        header = chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 8, 2, 0, 0, 0))
        (tmp_path / "huge.png").write_bytes(b"\x89PNG\r\n\x1a\n" + header + chunk(b"IEND", b""))
        assert_one_line_error(run("query", tmp_path / "huge.png", "handle", "--bundle", tiny_bundle.path),
                              "megapixels, the most uad-lite accepts")


def test_outputs_are_never_written_through_links_fifos_or_left_half_written(tiny_bundle, tmp_path):
    """--out onto a link (to a file, or dangling) or a FIFO is refused before anything runs, the link's
    target untouched; a write that fails half way leaves the previous file whole and no temporary."""
    import uad_lite
    from uad_lite import maps

    b = ["--bundle", tiny_bundle.path]
    target = tmp_path / "precious.png"
    target.write_bytes(b"precious")
    (tmp_path / "link.png").symlink_to(target)
    (tmp_path / "dangling.npy").symlink_to(tmp_path / "nowhere.npy")
    os.mkfifo(tmp_path / "pipe.png")
    assert_one_line_error(run("query", COFFEE, "x", "--out", tmp_path / "link.png", *b), "is a symbolic link")
    assert_one_line_error(run("query", COFFEE, "x", "--npy", tmp_path / "dangling.npy", *b), "is a symbolic link")
    assert_one_line_error(run("query", COFFEE, "x", "--out", tmp_path / "pipe.png", *b), "not a regular file")
    assert_one_line_error(run("query", tmp_path / "pipe.png", "x", *b), "not a regular file")
    assert target.read_bytes() == b"precious" and not (tmp_path / "nowhere.npy").exists()

    result = uad_lite.load(tiny_bundle.path).affordance(COFFEE).query("handle")
    result.save(tmp_path / "o.png")
    whole = (tmp_path / "o.png").read_bytes()

    def killed_half_way(path, bands, width, height):
        with open(path, "wb") as f:
            f.write(whole[:100])
        raise OSError(28, "No space left on device")

    original, maps.write_png = maps.write_png, killed_half_way
    try:
        with pytest.raises(Exception, match="No space left"):
            result.save(tmp_path / "o.png")
    finally:
        maps.write_png = original
    assert (tmp_path / "o.png").read_bytes() == whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling.npy", "link.png", "o.png", "pipe.png", "precious.png"]
