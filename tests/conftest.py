import importlib.util
from pathlib import Path

import pytest

# The runtime tier: these files need neither torch nor any extra. `.ci/run` runs them first in a venv without
# torch, where pytest collects them alone; everywhere they carry the `runtime` mark (pytest -m runtime).
RUNTIME_TIER = frozenset({
    "test_atomic.py", "test_cli.py", "test_fuzz.py", "test_house.py", "test_hub.py", "test_image.py",
    "test_lift.py", "test_maps.py", "test_metrics.py", "test_runtime.py", "test_serve.py", "test_serve_limits.py",
    "test_sessions.py",
})
HAS_TORCH = importlib.util.find_spec("torch") is not None
TESTS = Path(__file__).parent


def pytest_ignore_collect(collection_path, config):
    """Without torch, only the runtime tier is collected (the other files import torch or an extra)."""
    if HAS_TORCH or collection_path == TESTS:
        return None
    return collection_path.is_dir() or collection_path.name not in RUNTIME_TIER


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.parent == TESTS and item.path.name in RUNTIME_TIER:
            item.add_marker(pytest.mark.runtime)


@pytest.fixture(scope="session")
def tiny_bundle(tmp_path_factory):
    """A bundle of random weights written from numpy by export/graphs.py (no torch; see tiny_onnx.py)."""
    from tiny_onnx import tiny_bundle

    return tiny_bundle(tmp_path_factory.mktemp("bundles") / "tiny")


@pytest.fixture(scope="session")
def tiny_torch_model(tmp_path_factory):
    """A random-weight TorchAffordanceModel small enough to export in a second."""
    from tiny import tiny_model

    return tiny_model(tmp_path_factory.mktemp("tiny-text"))


@pytest.fixture(scope="session")
def tiny_torch_bundle(tiny_torch_model, tmp_path_factory):
    """A bundle exported from `tiny_torch_model` through torch (parity-checked like any bundle)."""
    from uad_lite.export.bundle import export_bundle

    out = tmp_path_factory.mktemp("bundles") / "tiny-torch"
    return export_bundle(tiny_torch_model, out, meta={"summary": "random test weights"}, name="tiny")


@pytest.fixture(scope="session")
def default_bundle(tmp_path_factory):
    """The default bundle, built from the shipped head on the real default weights (about a minute)."""
    pytest.importorskip("torch")
    from uad_lite.export.bundle import DEFAULT_CHECKPOINT, build_bundle

    out = tmp_path_factory.mktemp("bundles") / "default"
    return build_bundle(DEFAULT_CHECKPOINT, out, int8=False)
