"""The uad-lite command: real runs in a subprocess, exit codes, one-line errors."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from uad_lite.assets import COFFEE


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "uad_lite", *map(str, args)], capture_output=True, text=True,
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
    assert_one_line_error(run("query", COFFEE, "x", "--threads", 0, *b), "--threads must be at least 1")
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


def test_bundle_build_if_missing_is_a_no_op_on_a_valid_bundle(tiny_bundle):
    done = run("bundle", "build", "--if-missing", "--out", tiny_bundle.path)
    assert done.returncode == 0 and "already present and valid" in done.stdout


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
