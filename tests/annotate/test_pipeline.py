"""The whole pipeline on a small synthetic mug: files, reader, resumability, failures, executors."""

import json
import os
from dataclasses import replace

import numpy as np
import pytest

from uad_lite.annotate.assets import Asset
from uad_lite.annotate.dataset import MANIFEST, AnnotationDataset
from uad_lite.annotate.fusion import backproject
from uad_lite.annotate.pipeline import annotate_object, run
from uad_lite.errors import ConfigError


def test_one_object_end_to_end(mug_asset, small_config, tmp_path):
    result = annotate_object(mug_asset, small_config, tmp_path)
    assert result.status == "done", result.reason
    assert result.instructions == 1 and result.views == 4
    meta = json.loads((tmp_path / "objects" / "test__mug" / "meta.json").read_text())
    assert meta["named_parts"] == ["body", "handle"] and meta["licence"] == "CC0-1.0"
    (ins,) = meta["instructions"]
    assert ins["text"] == "handle of the mug -- region to grasp and lift" and ins["part"] == "handle"
    assert ins["region_parts"]["handle"] > 0.5            # the chosen region is mostly the handle

    ds = AnnotationDataset(tmp_path)
    assert len(ds) == 4 and ds.objects() == ["test/mug"] and ds.categories() == ["mug"]
    handle_seen = 0
    for item in ds:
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
    assert len(rows) == 4 and json.loads(rows[0])["licence"] == "CC0-1.0"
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
    assert len((out / MANIFEST).read_text().splitlines()) == 4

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
