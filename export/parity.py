"""Check that a bundle on onnxruntime reproduces the torch model it was exported from."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from uad_lite.bundle import Bundle
from uad_lite.image import load_image
from uad_lite.runtime import Model

from .builder import PARITY_INSTRUCTIONS

if TYPE_CHECKING:
    from uad_lite.nn.model import TorchAffordanceModel


def check_parity(model: TorchAffordanceModel, bundle: Bundle, images, instructions=PARITY_INSTRUCTIONS) -> dict:
    """Max abs differences between torch and the bundle: features, text embeddings, and final maps
    (also of the int8 backbone, when the bundle has one).

    Both sides get the same instruction embeddings (from the torch side's encoder); the bundle's own
    text encoder is compared separately, when it is an ONNX graph.
    """
    runtime = Model(bundle)
    quantized = Model(bundle, precision="int8") if "int8_file" in bundle.manifest["backbone"] else None
    texts = list(instructions)
    embeddings = np.asarray(model.text_encoder.encode(texts), np.float32)
    report = {"images": [], "instructions": texts, "max_abs_features": 0.0, "max_abs_map": 0.0}
    if quantized:
        report["max_abs_map_int8"] = 0.0
    if bundle.manifest["text_encoder"]["kind"] == "onnx":
        report["max_abs_text"] = float(np.abs(runtime.text_encoder.encode(texts) - embeddings).max())
    for image in images:
        rgb = load_image(image)
        feats = runtime.features(rgb)
        report["max_abs_features"] = max(report["max_abs_features"],
                                         float(np.abs(feats.features - model.backbone_features(rgb).numpy()).max()))
        reference = model.predict_from_embeddings(rgb, embeddings)
        diff = runtime.maps_from_embeddings(feats, embeddings) - reference
        report["max_abs_map"] = max(report["max_abs_map"], float(np.abs(diff).max()))
        if quantized:
            diff = quantized.maps_from_embeddings(quantized.features(rgb), embeddings) - reference
            report["max_abs_map_int8"] = max(report["max_abs_map_int8"], float(np.abs(diff).max()))
        report["images"].append(getattr(image, "name", str(image)))
    return report
