"""AffordanceMap: score, points, and the overlay that draws values as they are unless asked to rescale."""

import numpy as np
import pytest
from PIL import Image

from uad_lite.errors import ConfigError
from uad_lite.maps import AffordanceMap


def _map(values: np.ndarray) -> AffordanceMap:
    return AffordanceMap(values.astype(np.float32), np.full(values.shape + (3,), 128, np.uint8), "handle")


def _blob(h, w, x, y, sigma, height):
    yy, xx = np.mgrid[0:h, 0:w]
    return height * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma ** 2))


def test_score_is_the_maximum():
    m = _map(_blob(60, 80, 30, 20, 5, 0.73))
    assert m.score == pytest.approx(0.73, abs=1e-6) and m.peak() == (30, 20)


def test_points_are_separated_local_maxima_best_first_off_the_border():
    values = _blob(120, 160, 40, 50, 6, 0.9) + _blob(120, 160, 120, 80, 6, 0.6) + _blob(120, 160, 100, 20, 4, 0.3)
    values[0, 0] = 1.0                               # a bright corner pixel: on the border, never a point
    m = _map(values)
    assert m.points() == [(40, 50), (120, 80), (100, 20)]
    assert m.points(2) == [(40, 50), (120, 80)]
    # a second maximum closer than min_distance to a better one is left out
    assert m.points(min_distance=90) == [(40, 50)]
    assert (0, 0) in m.points(border=0)


def test_points_of_a_flat_slope_are_its_one_maximum_not_points_down_the_slope():
    yy, xx = np.mgrid[0:100, 0:100]
    m = _map(1.0 - np.hypot(xx - 50, yy - 50) / 100)
    assert m.points(5) == [(50, 50)]
    assert _map(np.zeros((50, 50))).points() == []


def test_points_on_a_large_map_search_a_coarse_grid_and_refine_to_the_pixel():
    m = _map(_blob(1500, 2100, 1234, 777, 40, 0.8) + _blob(1500, 2100, 300, 1200, 40, 0.5))
    assert m.points(2) == [(1234, 777), (300, 1200)]


@pytest.mark.parametrize("kwargs", [{"k": 0}, {"min_distance": 0}, {"border": -1}])
def test_bad_point_arguments_are_config_errors(kwargs):
    with pytest.raises(ConfigError, match="points"):
        _map(np.zeros((10, 10))).points(**kwargs)


def test_the_overlay_draws_values_as_they_are_and_says_when_it_rescales(tmp_path):
    m = _map(_blob(80, 120, 60, 40, 8, 0.1))
    plain, rescaled = np.asarray(m.overlay()), np.asarray(m.overlay(normalize=True))
    # the faint map barely tints the image as it is; rescaled, its peak is drawn as 1 (dark red: no blue)
    assert np.abs(plain.astype(int) - 128).max() < 30
    assert rescaled[40, 60, 2] < 60 and plain[40, 60, 2] > 120
    assert (rescaled[2:8, 2:60] == 0).mean() > 0.5 and (rescaled[2:8, 2:60] > 200).any(), "the caption"
    assert not (plain[2:8, 2:60] == 0).any()
    m.save(tmp_path / "a.png", normalize=True)
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "a.png")), rescaled)
    m.save(tmp_path / "b.png")
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "b.png")), plain)
