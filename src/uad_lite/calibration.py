"""Calibrated map values: the head's logits through ``sigmoid(scale * logit + bias)``.

The two numbers are fitted after training (:mod:`uad_lite.train.calibrate`) so that a map's maximum reads
as the probability that its peak lies on the asked part, with instructions for absent objects counted as
misses. The mapping is monotone, so it changes no ranking metric (AUC, peak hit): only what the values say.
A bundle without a ``calibration`` entry uses the identity (scale 1, bias 0), the plain sigmoid.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .errors import ConfigError

SCALE_RANGE = (1e-3, 1e3)   # a fitted scale outside this says the fit failed
BIAS_LIMIT = 1e3
RELIABILITY_BINS = 10


@dataclass(frozen=True)
class Calibration:
    """``sigmoid(scale * logit + bias)``; the identity by default."""

    scale: float = 1.0
    bias: float = 0.0

    def __post_init__(self):
        for name, value, ok in (("scale", self.scale, lambda v: SCALE_RANGE[0] <= v <= SCALE_RANGE[1]),
                                ("bias", self.bias, lambda v: abs(v) <= BIAS_LIMIT)):
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or not ok(value):
                raise ConfigError(f"calibration {name} must be a finite number in range, got {value!r}")

    def logits(self, logits: np.ndarray) -> np.ndarray:
        """Logits of the calibrated probabilities."""
        if self.scale == 1.0 and self.bias == 0.0:
            return logits
        return logits * np.float32(self.scale) + np.float32(self.bias)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict | None) -> "Calibration":
        if d is None:
            return cls()
        if not isinstance(d, dict) or set(d) - {"scale", "bias"}:
            raise ConfigError(f"calibration must be {{'scale': ..., 'bias': ...}}, got {d!r}")
        return cls(d.get("scale", 1.0), d.get("bias", 0.0))


def reliability(probabilities, outcomes, bins: int = RELIABILITY_BINS) -> list[dict]:
    """Equal-width bins of predicted probability: each bin's count, mean prediction and observed rate."""
    p, y = np.asarray(probabilities, np.float64).ravel(), np.asarray(outcomes, np.float64).ravel()
    if p.shape != y.shape:
        raise ConfigError(f"{p.size} probabilities but {y.size} outcomes")
    index = np.minimum((p * bins).astype(int), bins - 1)
    rows = []
    for b in range(bins):
        inside = index == b
        if inside.any():
            rows.append({"low": b / bins, "high": (b + 1) / bins, "n": int(inside.sum()),
                         "predicted": float(p[inside].mean()), "observed": float(y[inside].mean())})
    return rows


def expected_calibration_error(probabilities, outcomes, bins: int = RELIABILITY_BINS) -> float:
    """ECE: the count-weighted mean gap between predicted and observed rates over the reliability bins."""
    rows = reliability(probabilities, outcomes, bins)
    total = sum(r["n"] for r in rows)
    return float(sum(r["n"] * abs(r["predicted"] - r["observed"]) for r in rows) / total) if total else 0.0
