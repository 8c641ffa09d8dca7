"""`uad-lite annotate ...` from the command line: a folder of meshes to a dataset and a contact sheet."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
from PIL import Image

from uad_lite.annotate.dataset import AnnotationDataset
from uad_lite.cli import main
from wire import ScriptedServer

GOOD = 'ANSWER: {"handle of the mug -- region to grasp and lift": "Red"}'


@pytest.fixture
def mesh_folder(tmp_path):
    return mug_meshes(tmp_path / "meshes", ["m1"])


def annotate_args(mesh_folder, out, tiny_torch_bundle):
    return ["annotate", "--source", "folder", "--source-option", f"path={mesh_folder}", "--out", str(out),
            "--views", "3", "--size", "64", "--feature-side", "56", "--bundle", str(tiny_torch_bundle.path),
            "--jobs", "1", "--no-progress"]


def test_annotate_and_show(mesh_folder, tmp_path, tiny_torch_bundle, capsys):
    out = tmp_path / "data"
    assert main(annotate_args(mesh_folder, out, tiny_torch_bundle) + ["--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 1 and summary["instructions"] == 2 and summary["views"] == 3
    assert main(annotate_args(mesh_folder, out, tiny_torch_bundle)) == 0          # rerun: nothing to do
    assert "0 done, 0 failed, 1 already finished" in capsys.readouterr().out
    ds = AnnotationDataset(out)
    assert sorted(ds.instructions()) == ["handle of the mug -- region to grasp and lift",   # its part, its use
                                         "the mug -- object to drink hot coffee from"]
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
    (["--threads", "0"], "threads must be between 1 and"),
    (["--threads", "100000"], "threads must be between 1 and"),
])
def test_bad_input_is_one_line_and_exit_2(extra, message, mesh_folder, tmp_path, tiny_torch_bundle):
    args = annotate_args(mesh_folder, tmp_path / "o", tiny_torch_bundle) + extra
    proc = subprocess.run([sys.executable, "-m", "uad_lite", *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = [l for l in proc.stderr.splitlines() if "GLFW" not in l and "warnings.warn" not in l]
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_show_unknown_object(tmp_path):
    (tmp_path / "objects").mkdir()
    proc = subprocess.run([sys.executable, "-m", "uad_lite", "annotate", "show", str(tmp_path), "x/y"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no finished object 'x/y'" in proc.stderr


def mug_meshes(folder, names):
    """A folder source of mugs (a cylinder body, a box handle), one a little taller than the one before."""
    import trimesh

    for i, name in enumerate(names):
        obj = folder / "mug" / name
        obj.mkdir(parents=True)
        trimesh.creation.cylinder(radius=0.04, height=0.1 + 0.01 * i).export(obj / "body.obj")
        trimesh.creation.box((0.024, 0.016, 0.06),
                             transform=trimesh.transformations.translation_matrix([0.052, 0, 0])).export(obj / "handle.obj")
    return folder


def live_in_group(pgid):
    """Pids of the processes of a process group that still live (zombies excluded), from /proc."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            state, _, group = stat.read_text().rsplit(")", 1)[1].split()[:3]
        except (OSError, ValueError):
            continue
        if int(group) == pgid and state != "Z":
            pids.append(int(stat.parent.name))
    return pids


def where_it_hangs(proc):
    """A hung process's signal masks (from /proc) and every thread's Python stack (faulthandler, on SIGABRT)."""
    masks = [line for line in Path(f"/proc/{proc.pid}/status").read_text().splitlines() if line.startswith("Sig")]
    os.kill(proc.pid, signal.SIGABRT)
    _, err = proc.communicate(timeout=60)
    return "\n".join(masks) + "\n" + err


def wait_for(condition, seconds=600):
    deadline = time.time() + seconds
    while not condition() and time.time() < deadline:
        time.sleep(0.05)
    return condition()


def vlm_args(server):
    """The openai provider against the local server, without cache, one ask per object."""
    return ["--vlm", "openai", "--vlm-option", f"base_url={server.url}/v1", "--vlm-option", "api_key=k",
            "--vlm-option", "cache=off", "--vlm-option", "max_asks=1"]


@pytest.mark.parametrize("jobs", [1, 2])
def test_killed_run_leaves_no_process_and_resumes_without_losing_or_redoing_work(tmp_path, tiny_torch_bundle, jobs):
    """SIGKILL the real command once one object is finished and every job waits on the VLM (a local server
    that answers the first request and holds the others): no worker outlives it, and the rerun keeps the
    finished object and does the rest. The kill comes at a known point, however fast the machine is."""
    out, gate = tmp_path / "data", threading.Event()
    with ScriptedServer("openai", [("answer", GOOD), ("block", gate, GOOD)]) as server:
        meshes = mug_meshes(tmp_path / "meshes", ["m0", "m1", "m2"])
        cmd = [sys.executable, "-m", "uad_lite", *annotate_args(meshes, out, tiny_torch_bundle), "--jobs", str(jobs),
               *vlm_args(server)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            assert wait_for(lambda: list((out / "objects").glob("*/meta.json")) and len(server.requests) == jobs + 1)
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
        assert wait_for(lambda: not live_in_group(proc.pid), 60), live_in_group(proc.pid)   # workers died too
        gate.set()
        finished = {p.parent.name: p.stat().st_mtime_ns for p in (out / "objects").glob("*/meta.json")}
        assert len(finished) == 1 and len(server.requests) == jobs + 1
        rerun = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout.strip().splitlines()[-1])
    assert summary["done"] == 2 and summary["skipped"] == 1
    assert {n: (out / "objects" / n / "meta.json").stat().st_mtime_ns for n in finished} == finished
    assert len(AnnotationDataset(out)) == 3 * 3 and not (out / ".partial").exists()
    assert len((out / "manifest.jsonl").read_text().splitlines()) == 9


@contextmanager
def sigint_caught():
    """SIGINT caught in this process while it starts a child, so the child starts with SIGINT at its default
    (a caught signal resets at exec): a shell starts background jobs, pytest among them, with SIGINT ignored,
    and an ignored signal stays ignored in every child, where Ctrl-C would then do nothing."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def test_ctrl_c_stops_the_workers_and_ends_in_one_line(tmp_path, tiny_torch_bundle):
    gate = threading.Event()
    with ScriptedServer("openai", [("block", gate, GOOD)]) as server:
        meshes = mug_meshes(tmp_path / "meshes", ["m0", "m1"])
        cmd = [sys.executable, "-m", "uad_lite", *annotate_args(meshes, tmp_path / "d", tiny_torch_bundle), "--jobs", "2",
               *vlm_args(server)]
        with sigint_caught():
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                    start_new_session=True, env={**os.environ, "PYTHONFAULTHANDLER": "1"})
        try:
            assert wait_for(lambda: len(server.requests) == 2)      # both workers wait on the VLM
            os.killpg(proc.pid, signal.SIGINT)                      # what Ctrl-C in a terminal does
            try:
                _, err = proc.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                pytest.fail(f"still running 120 s after Ctrl-C\n{where_it_hangs(proc)}")
        finally:
            proc.kill()
            gate.set()
    assert proc.returncode == 130
    lines = [line for line in err.splitlines() if "GLFW" not in line and "warnings.warn" not in line]
    assert lines == ["uad-lite: interrupted"], err
    assert wait_for(lambda: not live_in_group(proc.pid), 60)
