import numpy as np
import pytest
import torch

from uad_lite import posembed
from uad_lite.errors import ConfigError
from uad_lite.preprocess import IMAGENET_MEAN, IMAGENET_STD, Preprocess


@pytest.mark.parametrize("size, max_side, grid", [
    ((480, 640), None, (69, 91)),    # x2 upsample, rounded to multiples of 14: 960x1280 -> 966x1274
    ((480, 640), 448, (24, 32)),     # capped: longest side 448 = 32 patches
    ((100, 100), 448, (14, 14)),     # small image: x2 = 200 px -> 14 patches of 14 px
    ((3000, 4000), 448, (24, 32)),   # a 12-megapixel photo costs what a VGA one does
    ((1, 4000), 448, (1, 32)),       # degenerate strip keeps at least one patch row
    ((447, 447), 447, (31, 31)),     # 447 / 14 = 31.9 rounds to 32, but 32 * 14 px would exceed the cap
])
def test_grid(size, max_side, grid):
    assert Preprocess(max_side=max_side).grid(*size) == grid


def test_output_is_normalised_network_input():
    rgb = np.full((40, 60, 3), 255, np.uint8)
    x = Preprocess(max_side=448)(rgb)
    assert x.shape == (1, 3, 84, 126) and x.dtype == np.float32  # 80x120 -> 6x9 patches
    np.testing.assert_allclose(x[0, :, 0, 0], (1 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD), rtol=1e-5)


def test_round_trip_and_validation():
    p = Preprocess(max_side=518)
    assert Preprocess.from_dict(p.to_dict()) == p
    with pytest.raises(ConfigError):
        Preprocess(max_side=10)
    with pytest.raises(ConfigError):
        Preprocess(upsample=0)


@pytest.mark.parametrize("mode, antialias", [("bicubic", False), ("bicubic_aa", True)])
@pytest.mark.parametrize("rows, cols", [(37, 37), (32, 24), (24, 32), (16, 16), (1, 5), (64, 48), (91, 68)])
def test_position_interpolation_matches_torch(mode, antialias, rows, cols):
    """What transformers does to the position grid (Dinov2Model: bicubic; with registers: antialiased)."""
    table = np.random.default_rng(0).standard_normal((1, 1 + 37 * 37, 8)).astype(np.float32)
    grid = torch.from_numpy(table[:, 1:]).reshape(1, 37, 37, 8).permute(0, 3, 1, 2)
    ref = torch.nn.functional.interpolate(grid, size=(rows, cols), mode="bicubic", align_corners=False,
                                          antialias=antialias).permute(0, 2, 3, 1).reshape(1, -1, 8).numpy()
    ours = posembed.interpolate(table, rows, cols, mode)
    np.testing.assert_array_equal(ours[:, :1], table[:, :1])
    np.testing.assert_allclose(ours[:, 1:], ref, atol=3e-5)
