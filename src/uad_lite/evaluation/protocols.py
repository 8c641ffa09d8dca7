"""Protocols: how an item is shown to every method, how each map is finished, and how it is scored.

Every method (the model and each baseline) gets the same image and the same post-processing, so the
numbers in one report are comparable.

- ``mask`` (mask datasets): the image as it is, the bundle's own preprocessing, the map at the image's
  size; scored with auc, auc_judd, peak_hit, top_precision (1 %), and KLD/SIM/NSS against the mask.
- ``uad`` (AGD20K, the paper's protocol): the image at its size, the backbone input a multiple of 14 with
  the longest side <= 672 px, the map at the original size clipped to [1e-3, 1 - 1e-3]; KLD, SIM, NSS,
  NSS-0.5 against the heatmap.
- ``locate`` (AGD20K, LOCATE's protocol): image and heatmap resized to 224 x 224, the map min-max
  normalised; KLD, SIM, NSS, NSS-0.5.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from PIL import Image

from .. import metrics
from ..errors import ConfigError, DatasetError, MetricError
from ..preprocess import Preprocess
from ..runtime import upsample_bilinear

UAD_MAX_SIDE = 672
UAD_CLIP = 1e-3
LOCATE_SIZE = 224
TOP_FRACTION = 0.01


def resize_bilinear(values: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bilinear resize without antialiasing (half-pixel centres, edges replicated), as ``cv2.resize`` does."""
    def taps(n_out: int, n_in: int):
        x = np.clip((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0, n_in - 1)
        lo = np.floor(x).astype(np.int64)
        return lo, np.minimum(lo + 1, n_in - 1), (x - lo)

    y0, y1, ty = taps(height, values.shape[0])
    x0, x1, tx = taps(width, values.shape[1])
    v = values.astype(np.float64)
    top = v[y0][:, x0] * (1 - tx) + v[y0][:, x1] * tx
    bottom = v[y1][:, x0] * (1 - tx) + v[y1][:, x1] * tx
    return (top * (1 - ty[:, None]) + bottom * ty[:, None]).astype(np.float32)


class Protocol:
    """Base class: the image as it is, the bundle's preprocessing, the map at the image's size."""

    name = ""
    metrics: tuple[str, ...] = ()

    def view_image(self, rgb: np.ndarray) -> np.ndarray:
        """The image every method sees."""
        return rgb

    def view_target(self, target: np.ndarray, image_shape: tuple[int, int]) -> np.ndarray:
        """The ground truth the maps are scored against (`image_shape`: the original image's H, W)."""
        return target

    def preprocess(self, bundle_preprocess: Preprocess) -> Preprocess:
        """The backbone preprocessing under this protocol."""
        return bundle_preprocess

    def finish(self, pred: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Post-process a method's map (H x W in [0, 1] at the viewed image's size) before scoring."""
        return pred

    def check_target(self, target: np.ndarray) -> None:
        """Raise MetricError if no map could be scored against this ground truth."""

    def score(self, pred: np.ndarray, target: np.ndarray) -> dict[str, float]:
        raise NotImplementedError


class MaskProtocol(Protocol):
    name = "mask"
    metrics = ("auc", "auc_judd", "peak_hit", "top_precision", "kld", "sim", "nss")

    def view_target(self, target, image_shape):
        if target.shape != tuple(image_shape):
            raise DatasetError(f"a mask is {target.shape[1]}x{target.shape[0]} but its image is "
                               f"{image_shape[1]}x{image_shape[0]}")
        return target

    def check_target(self, target):
        if not target.any():
            raise MetricError("the mask is empty")
        if target.all():
            raise MetricError("the mask covers the whole image")

    def score(self, pred, target):
        gt = target.astype(np.float64)
        return {"auc": metrics.auc(pred, target), "auc_judd": metrics.auc_judd(pred, target),
                "peak_hit": metrics.peak_hit(pred, target),
                "top_precision": metrics.top_precision(pred, target, TOP_FRACTION),
                "kld": metrics.kld(pred, gt), "sim": metrics.sim(pred, gt), "nss": metrics.nss(pred, gt)}


class _HeatmapProtocol(Protocol):
    metrics = ("kld", "sim", "nss", "nss_0.5")

    def check_target(self, target):
        if target.max() == target.min():
            raise MetricError("the ground-truth heatmap is constant")

    def score(self, pred, target):
        return {"kld": metrics.kld(pred, target), "sim": metrics.sim(pred, target),
                "nss": metrics.nss(pred, target), "nss_0.5": metrics.nss(pred, target, threshold=0.5)}


class UADProtocol(_HeatmapProtocol):
    name = "uad"

    def preprocess(self, bundle_preprocess):
        return replace(bundle_preprocess, max_side=UAD_MAX_SIDE)

    def finish(self, pred, target):
        if pred.shape != target.shape:  # the heatmap file is the original size
            pred = upsample_bilinear(pred, *target.shape)
        return np.clip(pred, UAD_CLIP, 1.0 - UAD_CLIP)


class LocateProtocol(_HeatmapProtocol):
    name = "locate"

    def view_image(self, rgb):
        return np.asarray(Image.fromarray(rgb).resize((LOCATE_SIZE, LOCATE_SIZE), Image.BILINEAR))

    def view_target(self, target, image_shape):
        return resize_bilinear(target, LOCATE_SIZE, LOCATE_SIZE)

    def finish(self, pred, target):
        if pred.shape != (LOCATE_SIZE, LOCATE_SIZE):
            pred = resize_bilinear(pred, LOCATE_SIZE, LOCATE_SIZE)
        return (pred - pred.min()) / (pred.max() - pred.min() + 1e-10)


PROTOCOLS = {p.name: p for p in (MaskProtocol, UADProtocol, LocateProtocol)}


def protocol_for(dataset, name: str | None = None) -> Protocol:
    """The named protocol (default: the dataset's first), checked to suit the dataset."""
    name = name or dataset.protocols[0]
    if name not in dataset.protocols:
        raise ConfigError(f"protocol {name!r} does not apply to {dataset.kind} datasets "
                          f"(choose {' or '.join(dataset.protocols)})")
    return PROTOCOLS[name]()
