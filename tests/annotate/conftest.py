import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))   # wire.py

from uad_lite.annotate.assets import Asset  # noqa: E402
from uad_lite.annotate.pipeline import AnnotateConfig  # noqa: E402

MUG = """<mujoco model="test mug">
  <asset><material name="glaze" rgba="0.8 0.3 0.2 1"/><material name="grip" rgba="0.2 0.3 0.8 1"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="mug" pos="0 0 0.1">
      <geom name="mug_body" type="cylinder" size="0.04 0.05" material="glaze"/>
      <geom name="mug_handle" type="box" pos="0.052 0 0" size="0.012 0.008 0.03" material="grip"/>
      <geom name="collision" type="cylinder" size="0.045 0.055" group="3"/>
    </body>
  </worldbody>
</mujoco>"""


@pytest.fixture(scope="session")
def mug_asset(tmp_path_factory) -> Asset:
    path = tmp_path_factory.mktemp("assets") / "mug.xml"
    path.write_text(MUG)
    return Asset("test/mug", "mug", "test", "CC0-1.0", "written by the test", str(path), bodies=("mug",))


@pytest.fixture(scope="session")
def small_config(tiny_torch_bundle) -> AnnotateConfig:
    """Four small views and a tiny backbone: a whole object in about a second."""
    return AnnotateConfig(views=4, size=64, feature_side=56, max_points=1500, bundle=str(tiny_torch_bundle.path), threads=1)
