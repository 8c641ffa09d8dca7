"""Every example number in the README and the docs is what the shipped bundle prints
(docs/examples/doc_numbers.py writes them; this test fails when they drift)."""

import hashlib
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def doc_numbers():
    spec = importlib.util.spec_from_file_location("doc_numbers", ROOT / "docs" / "examples" / "doc_numbers.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_spans_are_rewritten_and_drift_is_seen_beyond_float_noise():
    numbers = doc_numbers()
    text = "a\n<!-- numbers:x -->\nold 0.100\n<!-- /numbers:x -->\nb\n<!-- numbers:y -->\nkept\n<!-- /numbers:y -->\n"
    assert numbers.rewrite(text, {"x": "new 0.2\n"}) == text.replace("old 0.100", "new 0.2")
    assert numbers.spans(text) == {"x": "old 0.100\n", "y": "kept\n"}
    assert not numbers.drift('max 0.7461, "seconds": 0.1', 'max 0.7469, "seconds": 2.5')
    assert numbers.drift("max 0.746", "max 0.101") and numbers.drift("peak at 0.1", "peak near 0.1")


@pytest.mark.slow
def test_the_example_numbers_are_the_shipped_bundles(default_bundle):
    import uad_lite

    numbers = doc_numbers()
    blocks = numbers.generate(uad_lite.load(default_bundle.path))
    for path in numbers.FILES:
        written = numbers.spans(path.read_text())
        for name, body in blocks.items():
            if name in written:
                assert not numbers.drift(written[name], body), \
                    f"{path.name}: the {name} example drifted; run python docs/examples/doc_numbers.py\n{body}"
    found = set().union(*(numbers.spans(p.read_text()) for p in numbers.FILES))
    assert set(numbers.EXAMPLES) <= found


def test_the_real_photo_figures_were_measured_with_the_shipped_head():
    numbers = doc_numbers()
    figures = numbers.spans((ROOT / "README.md").read_text())["real-photos"]
    assert f"head sha256 {numbers.head_sha256()}" in figures, \
        "the shipped head changed: rerun python docs/examples/doc_numbers.py --photos DATA/eval"
    assert "UMD-i" in figures and "RoboAfford dev" in figures
