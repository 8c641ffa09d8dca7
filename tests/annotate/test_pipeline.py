"""The whole pipeline on a small synthetic mug: files, reader, resumability, failures, executors."""

import json
import os
from dataclasses import replace

import numpy as np
import pytest

from uad_lite.annotate.assets import Asset
from uad_lite.annotate.dataset import MANIFEST, AnnotationDataset, read_meta
from uad_lite.annotate.fusion import backproject
from uad_lite.annotate.pipeline import AnnotateConfig, annotate_object, run
from uad_lite.errors import ConfigError
from wire import ScriptedServer

HANDLE = "handle of the mug -- region to grasp and lift"
GOOD = 'ANSWER: {"%s": "Red"}' % HANDLE
# what the offline `parts` provider asks of the test mug: its use (on the body) and its handle
MUG_TASKS = {"the mug -- object to drink hot coffee from": "body", HANDLE: "handle"}
ROWS = 4 * len(MUG_TASKS)                                 # the mug's manifest rows: 4 views x its tasks


def openai_config(config, base_url, tmp_path, **options):
    """`config` with the openai provider at `base_url` (a local server speaking its wire format)."""
    return replace(config, vlm="openai", vlm_options={"base_url": base_url, "api_key": "test-key", "max_asks": 1,
                                                       "backoff": 0.01, "cache": str(tmp_path / "vlm-cache"),
                                                       **options})


def test_one_object_end_to_end(mug_asset, small_config, tmp_path):
    result = annotate_object(mug_asset, small_config, tmp_path)
    assert result.status == "done", result.reason
    assert result.instructions == len(MUG_TASKS) and result.views == 4
    meta = json.loads((tmp_path / "objects" / "test__mug" / "meta.json").read_text())
    assert meta["named_parts"] == ["body", "handle"] and meta["licence"] == "CC0-1.0"
    assert {i["text"]: i["part"] for i in meta["instructions"]} == MUG_TASKS
    for ins in meta["instructions"]:                      # each chosen region is mostly its part
        assert ins["region_parts"][ins["part"]] > 0.5

    ds = AnnotationDataset(tmp_path)
    assert len(ds) == 4 * len(MUG_TASKS) and ds.objects() == ["test/mug"] and ds.categories() == ["mug"]
    handle_seen = 0
    for item in (item for item in ds if item.instruction == HANDLE):
        rgb, mask, amap, depth = item.rgb(), item.mask(), item.affordance(), item.depth()
        assert rgb.shape == (64, 64, 3) and amap.dtype == np.float32
        assert 0 <= amap.min() and amap.max() <= 1 and not amap[~mask].any()
        assert ((depth > 0) == mask).all()
        parts = item.part_masks()
        assert set(parts) == {"body", "handle"} and ((parts["body"] | parts["handle"]) == mask).all()
        target = item.target_mask()
        assert (target == parts["handle"]).all()
        if target.sum() > 5:                               # the map is higher on the handle than on the body
            handle_seen += 1
            assert amap[target].mean() > amap[parts["body"]].mean()
        # the stored camera maps the stored depth back onto the object (the mug stands at z 0.05..0.15)
        k, pose = item.camera.intrinsics, item.camera.cam_to_world
        rows, cols = np.nonzero(mask)
        z = depth[rows, cols]
        cam = np.stack([(cols + 0.5 - k[0, 2]) / k[0, 0] * z, (rows + 0.5 - k[1, 2]) / k[1, 1] * z, z], 1)
        world = cam @ pose[:3, :3].T + pose[:3, 3]
        assert world[:, 2].min() > 0.04 and world[:, 2].max() < 0.16
        assert np.abs(world[:, :2]).max() < 0.08
    assert handle_seen >= 2


def test_run_resumes_and_records_failures(mug_asset, small_config, tmp_path):
    broken = Asset("test/broken", "mug", "test", "CC0-1.0", "test", str(tmp_path / "missing.xml"))
    summary = run([mug_asset, broken], small_config, tmp_path / "out", jobs=1, progress=False)
    assert (summary.done, summary.failed) == (1, 1)
    out = tmp_path / "out"
    failure = json.loads((out / "failed" / "test__broken.json").read_text())
    assert "does not exist" in failure["reason"] and failure["stage"] == "load"
    rows = (out / MANIFEST).read_text().splitlines()
    assert len(rows) == ROWS and json.loads(rows[0])["licence"] == "CC0-1.0"
    meta = out / "objects" / "test__mug" / "meta.json"
    stamp = meta.stat().st_mtime_ns

    # a killed run: a half-written object and a torn manifest line; the rerun repairs both, redoes nothing
    (out / ".partial" / "test__mug.999").mkdir(parents=True)
    with open(out / MANIFEST, "a") as f:
        f.write('{"object": "test/mu')
    again = run([mug_asset, broken], small_config, out, jobs=1, progress=False)
    assert (again.done, again.failed, again.skipped) == (0, 0, 2)
    assert meta.stat().st_mtime_ns == stamp
    assert not (out / ".partial").exists()
    assert len((out / MANIFEST).read_text().splitlines()) == ROWS

    retried = run([mug_asset, broken], small_config, out, jobs=1, retry_failed=True, progress=False)
    assert (retried.done, retried.failed, retried.skipped) == (0, 1, 1)
    assert "1 failed" in retried.text()


def test_object_without_parts_fails_early_with_the_parts_provider(small_config, tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text('<mujoco><worldbody><body name="ball"><geom type="sphere" size="0.05"/></body></worldbody></mujoco>')
    result = annotate_object(Asset("test/ball", "ball", "test", "CC0", "test", str(path)), small_config, tmp_path / "o")
    assert result.status == "failed" and "not split into named parts" in result.reason
    assert result.timings["render"] == 0.0


def test_invisible_object_fails_cleanly(small_config, tmp_path):
    path = tmp_path / "ghost.xml"
    path.write_text('<mujoco><worldbody><body name="g"><geom name="handle" type="box" size=".1 .1 .1" rgba="1 1 1 0"/>'
                    '</body></worldbody></mujoco>')
    result = annotate_object(Asset("test/ghost", "box", "test", "CC0", "test", str(path)), small_config, tmp_path)
    assert result.status == "failed" and "no visible geoms" in result.reason


def test_duplicate_ids_are_rejected(mug_asset, small_config, tmp_path):
    with pytest.raises(ConfigError, match="share an id"):
        run([mug_asset, mug_asset], small_config, tmp_path, progress=False)


def test_process_pool(mug_asset, small_config, tmp_path):
    second = replace(mug_asset, id="test/mug2")
    summary = run([mug_asset, second], small_config, tmp_path, jobs=2, progress=False)
    assert summary.done == 2, summary.failures
    assert len(AnnotationDataset(tmp_path).objects()) == 2


def test_ray_executor(mug_asset, small_config, tmp_path):
    pytest.importorskip("ray")
    second = replace(mug_asset, id="test/mug2")
    summary = run([mug_asset, second], small_config, tmp_path, executor="ray", jobs=2, progress=False)
    assert summary.done == 2, summary.failures
    again = run([mug_asset, second], small_config, tmp_path, executor="ray", jobs=2, progress=False)
    assert again.skipped == 2 and again.done == 0


def test_views_backproject_consistently(mug_asset):
    from uad_lite.annotate.render import render_views
    from uad_lite.annotate.scene import load_scene
    from uad_lite.annotate.fusion import visibility

    views = render_views(load_scene(mug_asset), k=6, size=96)
    pts, _, _ = backproject(views, 0)
    seen, _, _ = visibility(views, pts, mu=0.002)
    assert seen[0].mean() > 0.97              # a view's own points pass its depth test
    assert seen[1:].any(0).mean() > 0.5       # and most are seen again from other views
    assert os.environ["MUJOCO_GL"] == "egl"


@pytest.mark.parametrize("damage", ['{"id": "test/mu', "[]", '{"id": "test/mug"}', "\udcff"])
def test_a_finished_object_whose_meta_is_damaged_is_done_again(mug_asset, small_config, tmp_path, damage):
    assert run([mug_asset], small_config, tmp_path, jobs=1, progress=False).done == 1
    meta = tmp_path / "objects" / "test__mug" / "meta.json"
    meta.write_bytes(damage.encode("utf-8", "surrogateescape"))
    again = run([mug_asset], small_config, tmp_path, jobs=1, progress=False)
    assert (again.done, again.skipped) == (1, 0)
    assert read_meta(meta.parent)["id"] == "test/mug"
    assert len((tmp_path / MANIFEST).read_text().splitlines()) == ROWS and len(AnnotationDataset(tmp_path)) == ROWS


def test_retry_failed_asks_the_vlm_again(mug_asset, small_config, tmp_path):
    with ScriptedServer("openai", [("answer", "I cannot tell")]) as server:
        config = openai_config(small_config, server.url + "/v1", tmp_path)
        assert run([mug_asset], config, tmp_path / "out", jobs=1, progress=False).failed == 1
        assert run([mug_asset], config, tmp_path / "out", jobs=1, progress=False).skipped == 1
        assert len(server.requests) == 1
        server.script = [("answer", GOOD)]
        retried = run([mug_asset], config, tmp_path / "out", jobs=1, retry_failed=True, progress=False)
        assert retried.done == 1 and len(server.requests) == 2      # asked, not served the cached refusal
    meta = read_meta(tmp_path / "out" / "objects" / "test__mug")
    assert meta["vlm"]["usage"] == {"asks": 1, "cached": 0} and not list((tmp_path / "out" / "failed").glob("*.json"))
    assert [i["text"] for i in meta["instructions"]] == [HANDLE]


def test_credentials_in_a_base_url_are_never_written(mug_asset, small_config, tmp_path, capsys):
    import socket

    with socket.socket() as s:                    # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        closed = s.getsockname()[1]
    broken = openai_config(small_config, f"http://alice:s3cret@127.0.0.1:{closed}/v1?key=k3y", tmp_path, retries=0)
    summary = run([mug_asset], broken, tmp_path / "out", jobs=1, progress=False)
    (reason,) = summary.failures.values()
    assert "cannot reach openai at http://***@127.0.0.1" in reason and "s3cret" not in summary.text()
    with ScriptedServer("openai", [("answer", GOOD)]) as server:
        port = server.url.rsplit(":", 1)[1]
        config = openai_config(small_config, f"http://alice:s3cret@127.0.0.1:{port}/v1", tmp_path)
        assert run([mug_asset], config, tmp_path / "out", jobs=1, retry_failed=True, progress=False).done == 1
    meta = read_meta(tmp_path / "out" / "objects" / "test__mug")
    assert meta["settings"]["vlm_options"]["base_url"] == f"http://***@127.0.0.1:{port}/v1"
    written = [p for p in (tmp_path / "out").rglob("*") if p.is_file() and p.suffix in (".json", ".jsonl")]
    assert len(written) >= 3
    for path in written + list((tmp_path / "vlm-cache").rglob("*.json")):
        text = path.read_text()
        assert "s3cret" not in text and "k3y" not in text and "test-key" not in text, path


def test_a_runaway_answer_is_capped(mug_asset, small_config, tmp_path):
    pairs = ", ".join(f'"part {i} of the mug -- region to touch": "Red"' for i in range(500))
    with ScriptedServer("openai", [("answer", "ANSWER: {" + pairs + "}")]) as server:
        result = annotate_object(mug_asset, openai_config(small_config, server.url + "/v1", tmp_path), tmp_path)
    assert result.status == "done" and result.instructions == 16
    assert len(list((tmp_path / "objects" / "test__mug" / "maps").iterdir())) == 16 * 4


@pytest.mark.parametrize("threads", [0, -1, 2.5, 100_000])
def test_bad_thread_counts_fail_before_any_work(threads):
    with pytest.raises(ConfigError, match="threads must be"):
        AnnotateConfig(threads=threads)
