"""uad_lite.metrics on hand-worked arrays, against scikit-learn, and on degenerate inputs."""

import math

import numpy as np
import pytest

from uad_lite import metrics
from uad_lite.errors import MetricError, UADError

LN_1E12 = math.log(1e12)  # 27.631021...


# --- KLD and SIM: p = pred / sum, g = gt / sum --------------------------------------------------------

def test_kld_and_sim_hand_worked():
    # p = [1, 3] / 4 = [0.25, 0.75]; g = [1, 1] / 2 = [0.5, 0.5]
    # KLD = 0.5 ln(0.5 / 0.25) + 0.5 ln(0.5 / 0.75) = 0.5 ln(4/3) = 0.143841
    # SIM = min(0.25, 0.5) + min(0.75, 0.5) = 0.75
    pred, gt = np.array([[1.0, 3.0]]), np.array([[1.0, 1.0]])
    assert metrics.kld(pred, gt) == pytest.approx(0.5 * math.log(4 / 3), abs=1e-9)
    assert metrics.kld(pred, gt) == pytest.approx(0.143841, abs=1e-6)
    assert metrics.sim(pred, gt) == pytest.approx(0.75, abs=1e-9)


def test_kld_ignores_pixels_outside_the_ground_truth():
    # p = [0.25, 0.25, 0.5], g = [0, 0.5, 0.5]: KLD = 0 + 0.5 ln(0.5/0.25) + 0.5 ln(0.5/0.5) = 0.5 ln 2
    assert metrics.kld(np.array([[1.0, 1.0, 2.0]]), np.array([[0.0, 1.0, 1.0]])) == pytest.approx(
        0.5 * math.log(2), abs=1e-9)


def test_kld_of_a_zero_prediction_where_the_truth_is_positive_follows_the_reference_epsilon():
    # p = [0, 1], g = [0.5, 0.5]: 0.5 ln(0.5 / 1e-12 + 1e-12) + 0.5 ln(0.5 / 1) = 0.5 ln(1e12) + ln 0.5 = 13.122363
    value = metrics.kld(np.array([[0.0, 1.0]]), np.array([[1.0, 1.0]]))
    assert value == pytest.approx(0.5 * LN_1E12 + math.log(0.5), rel=1e-9)
    assert value == pytest.approx(13.122363, abs=1e-5)


def test_kld_is_zero_and_sim_one_for_identical_maps_at_any_scale():
    rng = np.random.default_rng(0)
    gt = rng.random((7, 9))
    assert metrics.kld(3.0 * gt, gt) == pytest.approx(0.0, abs=1e-9)
    assert metrics.sim(3.0 * gt, gt) == pytest.approx(1.0, abs=1e-9)


def test_sim_of_disjoint_maps_is_zero():
    assert metrics.sim(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])) == 0.0


# --- NSS: z-scored prediction averaged over gt fixations (min-max normalised gt > threshold) -----------

def test_nss_hand_worked_at_both_thresholds():
    # pred [0, 1, 2, 3]: mean 1.5, population std sqrt(1.25); z = [-3, -1, 1, 3] / sqrt(5)
    # gt [0, 0.05, 0.5, 1] is its own min-max; > 0.1 -> the last two: NSS = (1 + 3) / 2 / sqrt(5) = 0.894427
    # > 0.5 (strictly: 0.5 itself is out) -> the last one: NSS-0.5 = 3 / sqrt(5) = 1.341641
    pred, gt = np.array([[0.0, 1.0, 2.0, 3.0]]), np.array([[0.0, 0.05, 0.5, 1.0]])
    assert metrics.nss(pred, gt) == pytest.approx(2 / math.sqrt(5), abs=1e-9)
    assert metrics.nss(pred, gt, threshold=0.5) == pytest.approx(3 / math.sqrt(5), abs=1e-9)
    assert metrics.nss(pred, gt) == pytest.approx(0.894427, abs=1e-6)


def test_nss_normalises_the_ground_truth_range():
    # gt [10, 10.5, 15, 20] -> min-max [0, 0.05, 0.5, 1]: the same fixations as above
    pred = np.array([[0.0, 1.0, 2.0, 3.0]])
    assert metrics.nss(pred, np.array([[10.0, 10.5, 15.0, 20.0]])) == pytest.approx(2 / math.sqrt(5), abs=1e-9)


# --- AUC: Mann-Whitney with ties counted half, as roc_auc_score ----------------------------------------

def test_auc_hand_worked():
    # positives {0.35, 0.8} vs negatives {0.1, 0.4}: wins 0.35>0.1, 0.8>0.1, 0.8>0.4; loss 0.35<0.4 -> 3/4
    pred, mask = np.array([[0.1, 0.4, 0.35, 0.8]]), np.array([[0, 0, 1, 1]], bool)
    assert metrics.auc(pred, mask) == pytest.approx(0.75)


def test_auc_counts_ties_half():
    # positives {0.5, 0.9} vs negatives {0.5, 0.5}: 0.5 ties twice (1/2 + 1/2), 0.9 wins twice -> 3/4
    pred, mask = np.array([[0.5, 0.5, 0.5, 0.9]]), np.array([[0, 1, 0, 1]])
    assert metrics.auc(pred, mask) == pytest.approx(0.75)


@pytest.mark.parametrize("seed", range(8))
def test_auc_equals_scikit_learn_with_and_without_ties(seed):
    roc_auc_score = pytest.importorskip("sklearn.metrics").roc_auc_score
    rng = np.random.default_rng(seed)
    mask = rng.random((19, 23)) < 0.2
    mask[0, 0], mask[0, 1] = True, False
    tied = rng.integers(0, 4, size=mask.shape) / 3.0  # four values: many ties
    smooth = rng.random(mask.shape).astype(np.float32) + mask  # informative, no ties
    for pred in (tied, smooth):
        assert metrics.auc(pred, mask) == pytest.approx(roc_auc_score(mask.ravel(), pred.ravel()), abs=1e-12)


def test_auc_of_a_perfect_and_a_reversed_map():
    mask = np.zeros((4, 4), bool)
    mask[1:3, 1:3] = True
    assert metrics.auc(mask.astype(float), mask) == 1.0
    assert metrics.auc(1.0 - mask, mask) == 0.0


# --- Judd's AUC: thresholds at the map's values on mask pixels -----------------------------------------

def test_auc_judd_hand_worked():
    # thresholds 0.8 and 0.35 (the mask pixels' scores):
    #   t = 0.8:  TPR 1/2, FPR 0/2;   t = 0.35: TPR 2/2, FPR 1/2 (0.4 >= 0.35)
    # curve (0,0) (0,.5) (.5,1) (1,1): area 0 + 0.5 * (0.5 + 1) / 2 + 0.5 * (1 + 1) / 2 = 0.875
    pred, mask = np.array([[0.1, 0.4, 0.35, 0.8]]), np.array([[0, 0, 1, 1]])
    assert metrics.auc_judd(pred, mask) == pytest.approx(0.875)


def test_auc_judd_treats_tied_scores_as_one_threshold():
    # thresholds 0.9 (TPR 1/2, FPR 0) and 0.5 (TPR 1, FPR 1): (0,0) (0,.5) (1,1) (1,1) -> 1 * 1.5 / 2 = 0.75
    pred, mask = np.array([[0.5, 0.5, 0.5, 0.9]]), np.array([[0, 1, 0, 1]])
    assert metrics.auc_judd(pred, mask) == pytest.approx(0.75)


# --- peak hit and top precision --------------------------------------------------------------------

def test_peak_hit_unique_and_tied_maxima():
    mask = np.array([[0, 1], [0, 0]])
    assert metrics.peak_hit(np.array([[0.2, 0.9], [0.3, 0.1]]), mask) == 1.0
    assert metrics.peak_hit(np.array([[0.95, 0.9], [0.3, 0.1]]), mask) == 0.0
    # two pixels share the maximum 0.9, one of them in the mask -> 1/2
    assert metrics.peak_hit(np.array([[0.2, 0.9], [0.9, 0.1]]), mask) == 0.5


def test_top_precision_hand_worked():
    pred = np.array([[0.9, 0.8, 0.7, 0.6], [0.5, 0.4, 0.3, 0.2]])
    mask = np.array([[1, 0, 1, 0], [0, 0, 0, 0]])
    # frac 0.25 of 8 pixels -> k = 2: {0.9 in, 0.8 out} -> 1/2
    assert metrics.top_precision(pred, mask, frac=0.25) == pytest.approx(0.5)
    # frac 0.375 -> k = 3: {0.9 in, 0.8 out, 0.7 in} -> 2/3
    assert metrics.top_precision(pred, mask, frac=0.375) == pytest.approx(2 / 3)
    # frac 0.01 of 8 -> k = ceil(0.08) = 1: {0.9 in} -> 1
    assert metrics.top_precision(pred, mask) == 1.0


def test_top_precision_shares_the_last_places_among_ties():
    # k = 2: 0.9 (out) is above the 2nd-highest value 0.5; the last place goes to the three 0.5 pixels,
    # one of which is in the mask: (0 + 1 * 1/3) / 2 = 1/6
    pred = np.array([[0.9, 0.5, 0.5, 0.5], [0.1, 0.1, 0.1, 0.1]])
    mask = np.array([[0, 1, 0, 0], [0, 0, 0, 0]])
    assert metrics.top_precision(pred, mask, frac=0.25) == pytest.approx(1 / 6)


def test_top_precision_takes_exactly_one_percent_of_a_camera_image():
    # 0.01 * 640 * 480 = 3072 pixels exactly (no off-by-one from floating point): the 3072 best are the mask
    pred = np.zeros((480, 640))
    pred.ravel()[:3072] = 1.0
    mask = pred.astype(bool)
    mask.ravel()[3072] = True  # one more mask pixel, scored 0: precision stays 1
    assert metrics.top_precision(pred, mask) == 1.0


# --- degenerate inputs: one documented answer each -------------------------------------------------

def test_a_constant_prediction_scores_chance():
    flat = np.full((4, 4), 0.3)
    mask = np.zeros((4, 4), bool)
    mask[0, :] = True  # a quarter of the image
    assert metrics.nss(flat, mask) == 0.0
    assert metrics.auc(flat, mask) == 0.5
    assert metrics.auc_judd(flat, mask) == 0.5
    assert metrics.peak_hit(flat, mask) == 0.25
    assert metrics.top_precision(flat, mask, frac=0.5) == pytest.approx(0.25)
    # as distributions: p = 1/16 everywhere, g = 1/4 on the mask: KLD = ln 4, SIM = 4 * 1/16
    assert metrics.kld(flat, mask) == pytest.approx(math.log(4), abs=1e-9)
    assert metrics.sim(flat, mask) == pytest.approx(0.25)


@pytest.mark.parametrize("fn", [metrics.auc, metrics.auc_judd, metrics.peak_hit, metrics.top_precision])
def test_an_empty_mask_is_a_typed_error(fn):
    with pytest.raises(MetricError, match="empty"):
        fn(np.random.default_rng(0).random((3, 3)), np.zeros((3, 3), bool))


@pytest.mark.parametrize("fn", [metrics.auc, metrics.auc_judd])
def test_a_full_mask_has_no_auc(fn):
    with pytest.raises(MetricError, match="every pixel"):
        fn(np.random.default_rng(0).random((3, 3)), np.ones((3, 3), bool))


def test_a_full_mask_still_has_a_peak_and_a_precision():
    pred = np.random.default_rng(0).random((3, 3))
    assert metrics.peak_hit(pred, np.ones((3, 3))) == 1.0
    assert metrics.top_precision(pred, np.ones((3, 3))) == 1.0


def test_distribution_metrics_reject_an_all_zero_or_negative_ground_truth():
    pred = np.ones((2, 2))
    for fn in (metrics.kld, metrics.sim):
        with pytest.raises(MetricError, match="all zero"):
            fn(pred, np.zeros((2, 2)))
        with pytest.raises(MetricError, match="non-negative"):
            fn(pred, np.array([[1.0, -1.0], [0.0, 0.0]]))


def test_nss_rejects_a_constant_ground_truth():
    with pytest.raises(MetricError, match="constant"):
        metrics.nss(np.random.default_rng(0).random((3, 3)), np.full((3, 3), 0.7))


@pytest.mark.parametrize("pred, gt, message", [
    (np.ones((2, 3)), np.ones((3, 2)), "shape"),
    (np.ones(4), np.ones(4), "H x W"),
    (np.array([[np.nan, 1.0]]), np.ones((1, 2)), "NaN"),
    (np.array([["a", "b"]]), np.ones((1, 2)), "numeric"),
])
def test_bad_arrays_are_typed_errors(pred, gt, message):
    for fn in (metrics.kld, metrics.sim, metrics.nss, metrics.auc):
        with pytest.raises(MetricError, match=message):
            fn(pred, gt)


def test_masks_must_be_binary_and_frac_in_range():
    with pytest.raises(MetricError, match="binary"):
        metrics.auc(np.ones((1, 2)), np.array([[0.0, 0.5]]))
    with pytest.raises(MetricError, match="frac"):
        metrics.top_precision(np.ones((1, 2)), np.array([[0, 1]]), frac=0.0)


def test_metric_errors_are_uad_errors_and_value_errors():
    assert issubclass(MetricError, UADError) and issubclass(MetricError, ValueError)
