"""Fit a trained head's calibration on rendered views no head trained on (the cache's ``val`` rooms).

For every instruction slot of those views: the head's largest patch logit, and the outcome, 1 when that
peak lies on the asked part and 0 when it does not or when the asked object is absent from the view (the
cache's negative slots). A one-feature logistic regression of outcome on logit gives ``scale`` and
``bias`` (:class:`uad_lite.calibration.Calibration`): afterwards a map's maximum reads as the probability
that its peak is on the asked part. The fit and its checks are kept in the checkpoint's meta.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..calibration import Calibration, expected_calibration_error, reliability
from ..errors import ConfigError
from ..nn.head import FiLMHead
from ..nn.model import load_checkpoint
from ..nn.statefile import load_state, save_state
from ..runtime import sigmoid
from .cache import FeatureCache
from .trainer import cache_batch, phrasing_table

ABSENT_SCORE = 0.2   # an absent object's map should stay below this maximum ...
ABSENT_SHARE = 0.9   # ... in at least this share of the validation queries
BATCH_SCENES = 16


def peak_outcomes(head: FiLMHead, cache: FeatureCache, groups: tuple[str, ...] = ("val",)) -> dict[str, np.ndarray]:
    """Per slot of the scenes in `groups`, asked with its first phrasing: ``logit`` (the largest patch logit),
    ``present`` (the asked part is in the view) and ``hit`` (the peak patch lies on it)."""
    scenes = cache.split(*groups)
    if len(scenes) == 0:
        raise ConfigError(f"the feature cache has no scenes in {', '.join(groups)}")
    phrasings = phrasing_table(cache)
    logits, present, hits = [], [], []
    head.eval()
    for i in range(0, len(scenes), BATCH_SCENES):
        feats, owner, lang, targets = cache_batch(cache, scenes[i:i + BATCH_SCENES], phrasings, None)
        with torch.no_grad():
            out = head.query(head.stem(feats)[owner], lang)[:, 0].flatten(1)
        flat = targets.flatten(1)
        peak = out.argmax(1)
        logits.append(out.max(1).values.numpy())
        present.append((flat.sum(1) > 0).numpy())
        hits.append((flat[torch.arange(len(peak)), peak] > 0).numpy())
    return {"logit": np.concatenate(logits).astype(np.float64), "present": np.concatenate(present),
            "hit": np.concatenate(hits)}


def load_head(checkpoint: str | Path) -> FiLMHead:
    """The trained head of a checkpoint (a training file or a released head folder), in eval mode."""
    loaded = load_checkpoint(checkpoint)
    head = FiLMHead(loaded.config.head)
    head.load_state_dict(loaded.head_state)
    return head.eval()


def fit(logits: np.ndarray, outcomes: np.ndarray) -> Calibration:
    """``sigmoid(scale * logit + bias)`` fitted to the outcomes by (nearly unregularised) logistic regression."""
    from sklearn.linear_model import LogisticRegression

    outcomes = np.asarray(outcomes, bool)
    if outcomes.all() or not outcomes.any():
        raise ConfigError("calibration needs both hits and misses among the validation queries")
    model = LogisticRegression(C=1e6, max_iter=1000).fit(np.asarray(logits, np.float64)[:, None], outcomes)
    return Calibration(float(model.coef_[0, 0]), float(model.intercept_[0]))


def calibration_record(outcomes: dict[str, np.ndarray], calibration: Calibration) -> dict:
    """What the fit gives on the queries it was fitted on: ECE before and after, the reliability bins, and
    how often an absent object's maximum stays below ABSENT_SCORE."""
    y = outcomes["hit"] & outcomes["present"]
    before = sigmoid(outcomes["logit"])
    after = sigmoid(calibration.logits(outcomes["logit"]))
    absent = ~outcomes["present"]
    return {"queries": int(len(y)), "absent": int(absent.sum()), "peak_hit": float(y[outcomes["present"]].mean()),
            "ece_before": round(expected_calibration_error(before, y), 4),
            "ece": round(expected_calibration_error(after, y), 4),
            "absent_below": {"score": ABSENT_SCORE, "share": round(float((after[absent] < ABSENT_SCORE).mean()), 4)
                             if absent.any() else None},
            "reliability": reliability(after, y)}


def calibrate_checkpoint(checkpoint: str | Path, cache: FeatureCache, groups: tuple[str, ...] = ("val",)) -> dict:
    """Fit `checkpoint`'s calibration on `cache`'s `groups` and write it into the checkpoint's meta
    (``calibration``: scale and bias; ``calibration_fit``: :func:`calibration_record`), atomically; a training
    file or a released head folder. Returns the fit record."""
    import json

    from ..atomic import write_atomic

    checkpoint = Path(checkpoint)
    outcomes = peak_outcomes(load_head(checkpoint), cache, groups)
    calibration = fit(outcomes["logit"], outcomes["hit"] & outcomes["present"])
    record = {"groups": list(groups), **calibration_record(outcomes, calibration)}
    released = checkpoint.is_dir()  # a head folder's config.json, written as save_head_folder writes it
    doc = json.loads((checkpoint / "config.json").read_text()) if released else load_state(checkpoint)
    doc["meta"] = {**doc.get("meta", {}), "calibration": calibration.to_dict(), "calibration_fit": record}
    if released:
        write_atomic(checkpoint / "config.json", json.dumps(doc, indent=2) + "\n")
    else:
        save_state(checkpoint, doc)
    return record
