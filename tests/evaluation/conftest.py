"""Fixtures: tiny evaluation datasets built in the test (see evalsets.py)."""

import pytest
from evalsets import make_agd20k, make_mask_dataset


@pytest.fixture
def mask_dataset(tmp_path):
    return make_mask_dataset(tmp_path / "maskset")


@pytest.fixture
def agd20k_root(tmp_path):
    return make_agd20k(tmp_path / "AGD20K")
