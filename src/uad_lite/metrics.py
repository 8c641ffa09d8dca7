"""Scores of an affordance map against its ground truth (numpy only).

Two families, each function taking a prediction `pred` and a ground truth of the same H x W shape:

- Distribution metrics of the AGD20K benchmark, computed exactly as its reference code (Cross-View-AG,
  LOCATE) does: :func:`kld`, :func:`sim`, :func:`nss` (NSS-0.5 is ``nss(pred, gt, threshold=0.5)``).
  `gt` is a heatmap (or a binary mask, read as 0/1).
- Mask metrics for a binary ground truth: :func:`auc` (ROC AUC of the map as a per-pixel classifier,
  equal to scikit-learn's ``roc_auc_score`` including ties), :func:`auc_judd`, :func:`peak_hit`,
  :func:`top_precision`.

Degenerate inputs have one documented answer each. A metric that is undefined for its inputs raises
:class:`~uad_lite.errors.MetricError`: shapes differ, a value is NaN or infinite, a distribution metric
gets a negative value or an all-zero ground truth, NSS gets a constant ground truth (no fixation pixel),
a mask metric gets an empty mask, and the two AUCs get a mask that covers every pixel. A constant
prediction is legal and scores chance level: NSS 0 (the reference code divides by a zero std and returns
NaN), both AUCs 0.5, and peak hit and top precision the fraction of the image the mask covers (ties are
broken fairly, see each function).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import MetricError

EPS = 1e-12  # the reference code's epsilon

HIGHER_IS_BETTER = {"kld": False, "sim": True, "nss": True, "nss_0.5": True, "auc": True, "auc_judd": True,
                    "peak_hit": True, "top_precision": True}


def _map(values, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 2 or arr.size == 0:
        raise MetricError(f"{name} must be a non-empty H x W array, got shape {arr.shape}")
    if arr.dtype == bool:
        arr = arr.astype(np.float64)
    if not np.issubdtype(arr.dtype, np.number):
        raise MetricError(f"{name} must be numeric, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        raise MetricError(f"{name} contains NaN or infinity")
    return arr


def _pair(pred, gt, gt_name: str = "gt") -> tuple[np.ndarray, np.ndarray]:
    p, g = _map(pred, "pred"), _map(gt, gt_name)
    if p.shape != g.shape:
        raise MetricError(f"pred has shape {p.shape} but {gt_name} has shape {g.shape}")
    return p, g


def _with_mask(pred, mask, need_negatives: bool) -> tuple[np.ndarray, np.ndarray]:
    p, m = _pair(pred, mask, "mask")
    if not np.isin(m, (0.0, 1.0)).all():
        raise MetricError("mask must be binary (bool, or numbers that are all 0 or 1)")
    m = m.astype(bool)
    if not m.any():
        raise MetricError("mask is empty: the metric is undefined without positive pixels")
    if need_negatives and m.all():
        raise MetricError("mask covers every pixel: an AUC is undefined without negative pixels")
    return p, m


def _distributions(pred, gt) -> tuple[np.ndarray, np.ndarray]:
    p, g = _pair(pred, gt)
    if (p < 0).any() or (g < 0).any():
        raise MetricError("KLD and SIM need non-negative maps")
    if not g.any():
        raise MetricError("ground truth is all zero: it is not a distribution")
    return p / (p.sum() + EPS), g / (g.sum() + EPS)


def kld(pred, gt) -> float:
    """KL divergence of the prediction from the ground truth, both normalised to sum 1 (lower is better).

    ``sum(g * log(g / (p + eps) + eps))`` with eps = 1e-12. An all-zero prediction is scored as the
    formula says (a large value), not rejected.
    """
    p, g = _distributions(pred, gt)
    return float(np.sum(g * np.log(g / (p + EPS) + EPS)))


def sim(pred, gt) -> float:
    """Histogram intersection ``sum(minimum(p, g))`` of the two maps normalised to sum 1 (1 is identical)."""
    p, g = _distributions(pred, gt)
    return float(np.sum(np.minimum(p, g)))


def nss(pred, gt, threshold: float = 0.1) -> float:
    """Normalised scanpath saliency: the mean z-scored prediction over the ground truth's fixation pixels.

    The prediction is standardised with its mean and population std; the fixation pixels are those where
    the min-max normalised ground truth exceeds `threshold` (strictly). A constant prediction scores 0.
    """
    p, g = _pair(pred, gt)
    fixations = ((g - g.min()) / (g.max() - g.min() + EPS) > threshold).astype(np.float64)
    if not fixations.any():
        raise MetricError(f"ground truth has no pixel above {threshold} of its range (it is constant)")
    std = p.std()
    if std == 0:
        return 0.0
    z = (p - p.mean()) / std
    return float(np.sum(z * fixations) / np.sum(fixations + EPS))


def _average_ranks(values: np.ndarray) -> np.ndarray:
    """1-based ranks of a 1-D array, tied values sharing the mean of their ranks."""
    _, inverse, counts = np.unique(values, return_inverse=True, return_counts=True)
    last = np.cumsum(counts)
    return (last - (counts - 1) / 2.0)[inverse.ravel()]


def auc(pred, mask) -> float:
    """ROC AUC of the map as a per-pixel classifier of the mask.

    Computed as the Mann-Whitney statistic with tied scores counted half, which is what scikit-learn's
    ``roc_auc_score`` computes: the probability that a random mask pixel outscores a random other pixel.
    """
    p, m = _with_mask(pred, mask, need_negatives=True)
    ranks = _average_ranks(p.ravel())
    n_pos = int(m.sum())
    n_neg = m.size - n_pos
    return float((ranks[m.ravel()].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def auc_judd(pred, mask) -> float:
    """Judd's AUC: the ROC curve with thresholds only at the map's values on mask pixels.

    At each distinct such value t, the true positive rate is the fraction of mask pixels with a score
    >= t and the false positive rate that of the other pixels; the curve runs from (0, 0) to (1, 1) and
    its area is taken by the trapezoid rule. Tied scores form one threshold (the MIT benchmark's code
    adds random jitter to break them instead), so the value is deterministic.
    """
    p, m = _with_mask(pred, mask, need_negatives=True)
    positives, negatives = np.sort(p[m]), np.sort(p[~m])
    thresholds = np.unique(positives)[::-1]
    tpr = (positives.size - np.searchsorted(positives, thresholds, side="left")) / positives.size
    fpr = (negatives.size - np.searchsorted(negatives, thresholds, side="left")) / negatives.size
    tpr = np.concatenate([[0.0], tpr, [1.0]])
    fpr = np.concatenate([[0.0], fpr, [1.0]])
    return float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2.0))


def peak_hit(pred, mask) -> float:
    """1 if the map's maximum lies in the mask, else 0.

    When several pixels share the maximum, the fraction of them inside the mask (the expected hit of a
    random choice among them).
    """
    p, m = _with_mask(pred, mask, need_negatives=False)
    return float(m[p == p.max()].mean())


def top_precision(pred, mask, frac: float = 0.01) -> float:
    """Fraction of the map's top `frac` of pixels (k = ceil(frac * pixels), at least 1) inside the mask.

    Pixels tied with the k-th highest score share the remaining places in proportion, so the value does
    not depend on how a sort orders ties.
    """
    if not 0.0 < frac <= 1.0:
        raise MetricError(f"frac must lie in (0, 1], got {frac}")
    p, m = _with_mask(pred, mask, need_negatives=False)
    flat, hits = p.ravel(), m.ravel()
    k = max(1, math.ceil(frac * flat.size - 1e-9))
    kth = np.partition(flat, flat.size - k)[flat.size - k]
    above, tied = flat > kth, flat == kth
    inside = hits[above].sum() + (k - above.sum()) * hits[tied].mean()
    return float(inside / k)
