"""`uad-lite annotate ...` from the command line: a folder of meshes to a dataset and a contact sheet."""

import json
import subprocess
import sys

import pytest
from PIL import Image

from uad_lite.annotate.dataset import AnnotationDataset
from uad_lite.cli import main


@pytest.fixture
def mesh_folder(tmp_path):
    import trimesh

    obj = tmp_path / "meshes" / "mug" / "m1"
    obj.mkdir(parents=True)
    trimesh.creation.cylinder(radius=0.04, height=0.1).export(obj / "body.obj")
    trimesh.creation.box((0.024, 0.016, 0.06),
                         transform=trimesh.transformations.translation_matrix([0.052, 0, 0])).export(obj / "handle.obj")
    return tmp_path / "meshes"


def annotate_args(mesh_folder, out, tiny_bundle):
    return ["annotate", "--source", "folder", "--source-option", f"path={mesh_folder}", "--out", str(out),
            "--views", "3", "--size", "64", "--feature-side", "56", "--bundle", str(tiny_bundle.path),
            "--jobs", "1", "--no-progress"]


def test_annotate_and_show(mesh_folder, tmp_path, tiny_bundle, capsys):
    out = tmp_path / "data"
    assert main(annotate_args(mesh_folder, out, tiny_bundle) + ["--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 1 and summary["instructions"] == 1 and summary["views"] == 3
    assert main(annotate_args(mesh_folder, out, tiny_bundle)) == 0          # rerun: nothing to do
    assert "0 done, 0 failed, 1 already finished" in capsys.readouterr().out
    ds = AnnotationDataset(out)
    assert ds.instructions() == ["handle of the mug -- region to grasp and lift"]
    assert main(["annotate", "show", str(out), "folder/mug/m1"]) == 0
    sheet = Image.open(out / "sheets" / "folder__mug__m1.png")
    assert sheet.width == 3 * 160 and sheet.height > 3 * 160      # views, regions, one map row
    assert main(["annotate", "list"]) == 0
    assert "parts" in capsys.readouterr().out


@pytest.mark.parametrize("extra,message", [
    (["--source", "nope"], "no source plugin named 'nope'"),
    (["--vlm", "nope"], "no vlm plugin named 'nope'"),
    (["--vlm-option", "min_points"], "KEY=VALUE"),
    (["--limit", "0"], "--limit must be at least 1"),
])
def test_bad_input_is_one_line_and_exit_2(extra, message, mesh_folder, tmp_path, tiny_bundle):
    args = annotate_args(mesh_folder, tmp_path / "o", tiny_bundle) + extra
    proc = subprocess.run([sys.executable, "-m", "uad_lite", *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if "GLFW" not in l and "warnings.warn" not in l]
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_show_unknown_object(tmp_path):
    (tmp_path / "objects").mkdir()
    proc = subprocess.run([sys.executable, "-m", "uad_lite", "annotate", "show", str(tmp_path), "x/y"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no finished object 'x/y'" in proc.stderr


def test_killed_run_resumes_without_losing_or_redoing_work(tmp_path, tiny_bundle):
    """SIGKILL the real command once an object is finished; the rerun keeps it and does the rest."""
    import os
    import signal
    import time

    import trimesh

    meshes = tmp_path / "meshes" / "mug"
    for i in range(3):
        obj = meshes / f"m{i}"
        obj.mkdir(parents=True)
        trimesh.creation.cylinder(radius=0.04, height=0.1 + 0.01 * i).export(obj / "body.obj")
        trimesh.creation.box((0.024, 0.016, 0.06),
                             transform=trimesh.transformations.translation_matrix([0.052, 0, 0])).export(obj / "handle.obj")
    out = tmp_path / "data"
    cmd = [sys.executable, "-m", "uad_lite", *annotate_args(tmp_path / "meshes", out, tiny_bundle)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "objects").glob("*/meta.json")):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p.parent.name: p.stat().st_mtime_ns for p in (out / "objects").glob("*/meta.json")}
    assert 1 <= len(finished) < 3
    rerun = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout.strip().splitlines()[-1])
    assert summary["done"] == 3 - len(finished) and summary["skipped"] == len(finished)
    assert {n: (out / "objects" / n / "meta.json").stat().st_mtime_ns for n in finished} == finished
    assert len(AnnotationDataset(out)) == 3 * 3 and not (out / ".partial").exists()
    assert len((out / "manifest.jsonl").read_text().splitlines()) == 9
