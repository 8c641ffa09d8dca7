"""Affordance scores of an object's points for one region: how alike each point's fused feature is to
the region's mean feature.

- ``cosine``: the paper's recipe, cosine similarity of the raw features, negatives set to 0.
- ``centred`` (the default): the same after subtracting the object's mean fused feature from every
  point and from the region's mean. The backbone's features of one object share a large common
  component, so raw cosine is 0.8-0.95 almost everywhere on the object and a 0.5 threshold keeps the
  whole object; centred, the scores spread over [0, 1] and the part stands out (measured in
  docs/annotation.md, "Similarity").
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

SIMILARITIES = ("centred", "cosine")
DEFAULT_SIMILARITY = "centred"


def check_similarity(name: str) -> str:
    if name not in SIMILARITIES:
        raise ConfigError(f"similarity must be one of {', '.join(SIMILARITIES)}, not {name!r}")
    return name


def affordance_scores(features: np.ndarray, in_region: np.ndarray, similarity: str = DEFAULT_SIMILARITY) -> np.ndarray:
    """N scores in [0, 1] (float32): `similarity` of each point's feature (N x C) to the mean feature of
    the points where `in_region` (N bools) is set, negatives set to 0."""
    check_similarity(similarity)
    x = np.asarray(features, np.float32)
    if not np.any(in_region):
        raise ConfigError("the region has no points")
    if similarity == "centred":
        x = x - x.mean(0)
    ref = x[in_region].mean(0)
    norms = np.maximum(np.linalg.norm(x, axis=1), 1e-12)
    score = (x @ ref) / (norms * max(float(np.linalg.norm(ref)), 1e-12))
    return np.clip(score, 0.0, 1.0).astype(np.float32)
