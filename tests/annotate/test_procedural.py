"""The procedural factory: every category builds, its parts are labelled, closed shapes are watertight,
objects are seeded, and the `procedural` source serves them as GLB assets that both renderers read."""

import numpy as np
import pytest
import trimesh

from uad_lite.annotate.registry import registry
from uad_lite.annotate.rooms import load_pieces
from uad_lite.annotate.scene import load_scene
from uad_lite.plugins.parts import function_of, phrasings
from uad_lite.plugins.procedural import CATEGORIES, generate
from uad_lite.plugins.procedural.shapes import box, lathe, tube


@pytest.mark.parametrize("category", sorted(CATEGORIES))
def test_every_category_builds_labelled_closed_parts(category):
    for seed in (0, 1):
        obj = generate(category, seed, textures=False)
        assert obj.parts and set(obj.parts) <= set(CATEGORIES[category].parts)
        lo, hi = obj.bounds()
        assert np.all(hi - lo > 0.005) and np.all(hi - lo < 2.0), "sizes are in metres, as the real objects"
        assert abs(lo[2]) < 0.03, "objects stand on z = 0"
        for shape, _ in obj.components:   # every component is a closed surface
            mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=True)
            assert mesh.is_watertight, f"{category} seed {seed}: a component is open"
        assert sum(len(shape.faces) for shape, _ in obj.components) < 4000, "light enough to render by the thousand"
    declared = CATEGORIES[category].parts
    has_task = [bool(phrasings(p, category)) for p in declared]
    assert has_task == sorted(has_task, reverse=True), f"{category}: the parts with a task come first"
    function = function_of(category)
    assert function and function.part in declared and phrasings(function.part, category), f"{category}: what is it for?"


def test_the_factory_covers_homes_and_offices():
    assert len(CATEGORIES) >= 120
    asked = {"computer mouse", "keyboard", "remote control", "game controller", "headphones", "book", "notebook", "pen",
             "towel", "sponge", "toothpaste", "soap bar", "apple", "toy", "ball", "toy block", "lamp", "window", "plate",
             "can", "box", "broom", "chair", "door", "scissors", "lemon", "soda can", "milk carton"}
    assert asked <= set(CATEGORIES)


def test_every_category_is_asked_about_by_what_it_is_for():
    shared: dict[str, set[str]] = {}
    for category, spec in CATEGORIES.items():
        texts = [t for p in spec.parts for t in phrasings(p, category)]
        assert texts and not any("{" in t or "}" in t for t in texts), category
        function = phrasings(function_of(category).part, category)
        assert f"the {category}" in function, "the name alone"
        questions = [t for t in function if t.endswith("?") and f"the {category}" not in t]
        assert questions and any(t.startswith(("What can", "Which object", "What do you need")) for t in questions), category
        for t in questions:
            shared.setdefault(t, set()).add(category)
    assert not {t: c for t, c in shared.items() if len(c) > 1}, "a question without the name points at one category only"


def test_objects_are_seeded_and_varied():
    a, b, c = generate("mug", 3, textures=False), generate("mug", 3, textures=False), generate("mug", 4, textures=False)
    assert np.array_equal(a.components[0][0].vertices, b.components[0][0].vertices)
    assert not np.array_equal(a.components[0][0].vertices, c.components[0][0].vertices)
    styles = {len(generate("mug", s, textures=False).components[1][0].vertices) for s in range(12)}
    assert len(styles) > 1, "handle styles vary"


def test_shapes_are_closed():
    for shape in (lathe([(0, 0), (1, 0), (1, 1), (0, 1)], ["a", "b", "c"]), tube([(0, 0, 0), (1, 0, 0), (1, 1, 0)], 0.1, "t"),
                  box((1, 2, 3), "b")):
        mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=True)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0


def test_every_phrasing_list_starts_with_the_template_and_has_a_question():
    for category, spec in CATEGORIES.items():
        for part in spec.parts:
            texts = phrasings(part, category)
            if len(texts) > 2:
                assert " -- " in texts[0] and any(t.endswith("?") for t in texts), (category, part)


def test_procedural_source_writes_glb_assets_the_loaders_read(tmp_path):
    source = registry().create("source", "procedural", {"count": 1, "folder": str(tmp_path), "categories": "mug,cabinet"})
    assets = source.assets()
    assert [a.category for a in assets] == ["mug", "cabinet"] and all(a.licence.startswith("MIT") for a in assets)
    again = registry().create("source", "procedural", {"count": 1, "folder": str(tmp_path), "categories": "mug,cabinet"})
    assert again.assets() == assets                        # files are reused, the asset records equal
    mug = load_pieces(assets[0])
    assert {"handle", "inside", "rim", "body"} == set(mug.parts)
    scene = load_scene(assets[0])                          # the single-object pipeline's loader
    assert {"handle", "inside", "rim", "body"} == set(scene.parts)
    with pytest.raises(Exception, match="unknown categories"):
        registry().create("source", "procedural", {"categories": "spaceship"})
