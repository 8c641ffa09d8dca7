import pytest

from tiny import tiny_model


@pytest.fixture(scope="session")
def tiny_torch_model(tmp_path_factory):
    """A random-weight TorchAffordanceModel small enough to export in a second."""
    return tiny_model(tmp_path_factory.mktemp("tiny-text"))


@pytest.fixture(scope="session")
def tiny_bundle(tiny_torch_model, tmp_path_factory):
    """A bundle exported from `tiny_torch_model` (parity-checked like any bundle)."""
    from uad_lite.export.bundle import export_bundle

    out = tmp_path_factory.mktemp("bundles") / "tiny"
    return export_bundle(tiny_torch_model, out, meta={"summary": "random test weights"}, name="tiny")


@pytest.fixture(scope="session")
def default_bundle(tmp_path_factory):
    """The default bundle, built from the shipped head on the real default weights (about a minute)."""
    pytest.importorskip("torch")
    from uad_lite.export.bundle import DEFAULT_CHECKPOINT, build_bundle

    out = tmp_path_factory.mktemp("bundles") / "default"
    return build_bundle(DEFAULT_CHECKPOINT, out, int8=False)
