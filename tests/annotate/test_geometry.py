"""Geometric part labellers on synthetic meshes (trimesh) whose parts are known analytically:
a cup with a torus handle, a bottle lying down, a plate, a knife; and the geometry helpers."""

import numpy as np
import pytest
import trimesh

from uad_lite.annotate.assets import Asset
from uad_lite.annotate.fusion import backproject
from uad_lite.annotate.geometry import (
    Cylindrical, change_point, circle_fit, label_views, symmetry_axis, view_normals)
from uad_lite.annotate.pipeline import AnnotateConfig, part_labeller_for
from uad_lite.annotate.render import render_views
from uad_lite.annotate.scene import load_scene
from uad_lite.errors import ConfigError
from uad_lite.plugins.part_labellers import (
    BottleLabeller, ContainerLabeller, ElongatedLabeller, OpenBoxLabeller, PlateLabeller, bounding_rectangle)

VIEWS, SIZE = 8, 160


def mesh_asset(tmp_path, name: str, category: str, mesh: trimesh.Trimesh) -> Asset:
    path = tmp_path / f"{name}.ply"
    mesh.export(path)
    return Asset(f"test/{name}", category, "test", "CC0-1.0", "made by the test", str(path), kind="meshes",
                 meshes=(str(path),))


def cup_with_handle() -> trimesh.Trimesh:
    """Wall 0.036-0.040 m from the axis, floor at 0.006 m, rim at 0.105 m; a torus handle in the xz
    plane centred 0.06 m out (tube radius 6 mm)."""
    wall = trimesh.creation.annulus(r_min=0.036, r_max=0.040, height=0.10)
    wall.apply_translation([0, 0, 0.055])
    base = trimesh.creation.cylinder(radius=0.040, height=0.006)
    base.apply_translation([0, 0, 0.003])
    handle = trimesh.creation.torus(major_radius=0.025, minor_radius=0.006)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.06, 0, 0.055])
    return trimesh.util.concatenate([wall, base, handle])


def labelled(asset, labeller):
    views = render_views(load_scene(asset), VIEWS, SIZE)
    views, params = label_views(views, labeller, asset.category)
    points = [backproject(views, i) for i in range(len(views))]
    xyz = np.concatenate([p[0] for p in points])
    labels = np.concatenate([views.part[i][p[1], p[2]] for i, p in enumerate(points)])
    return xyz, labels, params


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_cup_handle_inside_and_rim_are_found(tmp_path):
    asset = mesh_asset(tmp_path, "cup", "cup", cup_with_handle())
    labeller = part_labeller_for("cup", AnnotateConfig())
    assert isinstance(labeller, ContainerLabeller) and labeller.parts_for("cup") == ["outside", "inside", "rim", "handle"]
    xyz, labels, params = labelled(asset, labeller)
    r = np.linalg.norm(xyz[:, :2], axis=1)
    ring = np.hypot(np.hypot(xyz[:, 0] - 0.06, xyz[:, 2] - 0.055) - 0.025, xyz[:, 1])
    handle_truth = (ring < 0.008) & (r > 0.041)
    inside_truth = (r < 0.0375) & (xyz[:, 2] > 0.005) & (xyz[:, 2] < params["rim_from"])
    assert iou(labels == 3, handle_truth) > 0.8
    assert iou(labels == 1, inside_truth) > 0.8
    assert (labels[xyz[:, 2] > 0.1] == 2).mean() > 0.9                       # the top band is the rim
    outer = (r > 0.0395) & (r < 0.0405) & (xyz[:, 2] > 0.01) & (xyz[:, 2] < 0.09) & ~handle_truth
    assert (labels[outer] == 0).mean() > 0.9                               # the outer wall is outside
    assert np.allclose(params["origin"][:2], 0, atol=0.002)                # the handle did not pull the axis


def test_bowl_gets_no_handle(tmp_path):
    bowl = trimesh.creation.revolve(np.array([[0, 0], [0.04, 0], [0.08, 0.05], [0.076, 0.05], [0.037, 0.005],
                                              [0, 0.005]]))
    xyz, labels, _ = labelled(mesh_asset(tmp_path, "bowl", "bowl", bowl), ContainerLabeller())
    assert ContainerLabeller().parts_for("bowl") == ["outside", "inside", "rim"]
    assert labels.max() <= 2 and (labels == 1).mean() > 0.3


def test_bottle_lying_down_cap_neck_body(tmp_path):
    profile = np.array([[0, 0], [0.03, 0], [0.03, 0.12], [0.012, 0.16], [0.012, 0.19], [0.014, 0.19],
                        [0.014, 0.21], [0, 0.21]])
    bottle = trimesh.creation.revolve(profile)
    bottle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))   # axis along x
    bottle.apply_translation([0, 0, 0.03])
    xyz, labels, params = labelled(mesh_asset(tmp_path, "bottle", "water bottle", bottle), BottleLabeller())
    assert abs(abs(params["axis"][0]) - 1) < 0.02                       # the axis of revolution, not up
    along = xyz[:, 0]                                                  # 0 at the base, 0.21 at the cap's top
    assert iou(labels == 2, along > 0.19) > 0.6
    assert iou(labels == 0, along < 0.133) > 0.85
    assert (labels[(along > 0.165) & (along < 0.185)] == 1).mean() > 0.8


def test_plate_surface_and_edge(tmp_path):
    plate = trimesh.creation.revolve(np.array([[0, 0], [0.08, 0], [0.125, 0.016], [0.125, 0.019], [0.12, 0.019],
                                               [0.078, 0.004], [0, 0.004]]))
    xyz, labels, _ = labelled(mesh_asset(tmp_path, "plate", "plate", plate), PlateLabeller())
    r = np.linalg.norm(xyz[:, :2], axis=1)
    assert (labels[r > 0.105] == 2).mean() > 0.95
    top = (r < 0.09) & (xyz[:, 2] > 0.0035)
    assert (labels[top] == 1).mean() > 0.9


def test_knife_blade_is_the_thin_end(tmp_path):
    blade = trimesh.creation.box((0.15, 0.03, 0.002))
    blade.apply_translation([0.075, 0, 0.008])
    grip = trimesh.creation.box((0.10, 0.022, 0.016))
    grip.apply_translation([-0.05, 0, 0.008])
    knife = trimesh.util.concatenate([blade, grip])
    labeller = part_labeller_for("kitchen knife", AnnotateConfig())
    assert isinstance(labeller, ElongatedLabeller) and labeller.parts_for("kitchen knife") == ["blade", "handle"]
    xyz, labels, _ = labelled(mesh_asset(tmp_path, "knife", "kitchen knife", knife), labeller)
    away = np.abs(xyz[:, 0]) > 0.01
    assert ((labels == 0) == (xyz[:, 0] > 0))[away].mean() > 0.95


def test_open_box_inside(tmp_path):
    slabs = [((0.3, 0.2, 0.01), (0, 0, 0.005)), ((0.01, 0.2, 0.1), (0.145, 0, 0.05)), ((0.01, 0.2, 0.1), (-0.145, 0, 0.05)),
             ((0.3, 0.01, 0.1), (0, 0.095, 0.05)), ((0.3, 0.01, 0.1), (0, -0.095, 0.05))]
    box = trimesh.util.concatenate([trimesh.creation.box(size, transform=trimesh.transformations.translation_matrix(at))
                                    for size, at in slabs])
    xyz, labels, _ = labelled(mesh_asset(tmp_path, "bin", "bin", box), OpenBoxLabeller())
    within = (np.abs(xyz[:, 0]) < 0.1405) & (np.abs(xyz[:, 1]) < 0.0905) & (xyz[:, 2] > 0.009) & (xyz[:, 2] < 0.09)
    assert iou(labels == 1, within) > 0.8


def test_view_normals_of_a_sphere(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    sphere.apply_translation([0, 0, 0.05])
    views = render_views(load_scene(mesh_asset(tmp_path, "ball", "ball", sphere)), 3, 128)
    for i in range(3):
        xyz, rows, cols = backproject(views, i)
        n = view_normals(views, i)[rows, cols]
        truth = (xyz - [0, 0, 0.05]) / np.linalg.norm(xyz - [0, 0, 0.05], axis=1, keepdims=True)
        angle = np.degrees(np.arccos(np.clip(np.sum(n * truth, 1), -1, 1)))
        assert np.median(angle) < 3 and np.percentile(angle, 90) < 10


def test_geometry_helpers():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 2 * np.pi, 400)
    circle = np.column_stack([0.1 + 0.05 * np.cos(a), -0.2 + 0.05 * np.sin(a)])
    handle = rng.normal([0.19, -0.2], 0.01, size=(80, 2))
    centre, radius = circle_fit(np.concatenate([circle, handle]))
    assert np.allclose(centre, [0.1, -0.2], atol=0.003) and radius == pytest.approx(0.05, abs=0.003)

    t = rng.uniform(0, 0.3, 3000)
    side = rng.uniform(0, np.pi, 3000)                              # the upper half of a lying cylinder
    lying = np.column_stack([t, 0.04 * np.cos(side), 0.04 * np.sin(side)])
    axis = symmetry_axis(lying)
    assert abs(abs(axis[0]) - 1) < 1e-3
    tt, r, _ = Cylindrical.fit(lying, axis).coords(lying)
    assert np.allclose(r, 0.04, atol=2e-3)

    assert change_point(np.array([1.0] * 12 + [3.0] * 20)) == 12
    rect_centre, frame, half = bounding_rectangle(np.array([[0, 0], [2, 0], [2, 1], [0, 1], [1, 0.5]]) @
                                                  np.array([[0.8, 0.6], [-0.6, 0.8]]))
    assert np.allclose(sorted(half), [0.5, 1.0]) and np.allclose(rect_centre, np.array([1, 0.5]) @
                                                                  np.array([[0.8, 0.6], [-0.6, 0.8]]))


def test_choosing_a_labeller():
    config = AnnotateConfig()
    assert isinstance(part_labeller_for("coffee mug", config), ContainerLabeller)
    assert isinstance(part_labeller_for("frying pan", config), ContainerLabeller)
    assert isinstance(part_labeller_for("desk caddy", config), OpenBoxLabeller)
    assert isinstance(part_labeller_for("ketchup bottle", config), BottleLabeller)
    assert part_labeller_for("plate with hole", config) is None            # the head noun decides
    assert part_labeller_for("mug", AnnotateConfig(part_labeller="off")) is None
    assert isinstance(part_labeller_for("stick", AnnotateConfig(part_labeller="elongated")), ElongatedLabeller)
    with pytest.raises(ConfigError, match="no part-labeller plugin named"):
        part_labeller_for("mug", AnnotateConfig(part_labeller="nope"))
    with pytest.raises(ConfigError):
        ContainerLabeller(rim=0.7)
