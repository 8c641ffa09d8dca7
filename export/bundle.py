"""Build a bundle folder from a checkpoint: ONNX graphs, tokenizer, position table, manifest, parity check."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import uad_lite
from uad_lite.assets import EXAMPLES
from uad_lite.bundle import DEFAULT_BUNDLE, Bundle
from uad_lite.nn.model import Checkpoint, TorchAffordanceModel, load_checkpoint
from uad_lite.nn.text import SentenceEncoder

from . import onnx as onnx_export
from .builder import (DEFAULT_CHECKPOINT, PARITY_INSTRUCTIONS, PARITY_TOLERANCE, ExportError, bundle_folder,
                      manifest, quantize_backbone, write_manifest)
from .parity import check_parity

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_CHECKPOINT", "ExportError", "build_bundle", "export_bundle"]


def build_bundle(checkpoint: str | os.PathLike | Checkpoint = DEFAULT_CHECKPOINT, out: str | os.PathLike | None = None,
                 **kwargs) -> Bundle:
    """Load a checkpoint (a training file or a head folder) and export it with :func:`export_bundle`."""
    ckpt = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
    log.info("loading the torch model ...")
    return export_bundle(TorchAffordanceModel.from_checkpoint(ckpt), out, meta=ckpt.meta, **kwargs)


def export_bundle(model: TorchAffordanceModel, out: str | os.PathLike | None = None, *, meta: dict | None = None,
                  name: str = DEFAULT_BUNDLE, parity_images=EXAMPLES, tolerance: float = PARITY_TOLERANCE,
                  int8: bool = True, force: bool = False) -> Bundle:
    """Export a torch model to a bundle folder `out` (default: :func:`uad_lite.default_bundle_path`).

    `meta` is the head's provenance (training data, recipe, metrics, licence). The folder appears
    atomically, and only once the bundle's maps match the torch model within `tolerance` (max abs) on
    `parity_images`. With `int8`, the bundle also holds an int8-quantized backbone (the runtime's
    ``precision="int8"``), whose deviation from torch is measured and recorded but not held to `tolerance`.
    """
    out = Path(out) if out is not None else uad_lite.default_bundle_path()
    with bundle_folder(out, force) as tmp:
        content = _export_all(model, meta or {}, tmp, name, int8)
        log.info("checking parity with the torch model ...")
        parity = check_parity(model, Bundle(tmp, content), parity_images, PARITY_INSTRUCTIONS)
        parity["tolerance"] = tolerance
        content["parity"] = parity
        write_manifest(tmp, content)
        if parity["max_abs_map"] > tolerance:
            raise ExportError(f"bundle maps differ from the torch model by {parity['max_abs_map']:.2e} "
                              f"(tolerance {tolerance:g})")
    log.info("bundle written to %s (max abs map difference to torch: %.1e)", out, parity["max_abs_map"])
    return Bundle.open(out)


def _export_all(model: TorchAffordanceModel, meta: dict, folder: Path, name: str, int8: bool) -> dict:
    backbone, head, text = model.backbone, model.head, model.text_encoder
    log.info("exporting the backbone (%s) ...", backbone.spec.name)
    onnx_export.export_backbone(backbone, folder / "backbone.onnx")
    onnx_export.save_position_table(backbone, folder / "pos_embed.npy")
    if int8:
        log.info("quantizing the backbone to int8 ...")
        quantize_backbone(folder / "backbone.onnx", folder / "backbone.int8.onnx")
    log.info("exporting the head ...")
    onnx_export.export_head(head, folder / "head_stem.onnx", folder / "head_query.onnx")
    if isinstance(text, SentenceEncoder):
        log.info("exporting the text encoder (%s) ...", text.spec.name)
        onnx_export.export_text_encoder(text, folder / "text_encoder.onnx", folder / "tokenizer.json")
        text_section = {"kind": "onnx", "name": text.spec.name, "file": "text_encoder.onnx",
                        "tokenizer": "tokenizer.json", "dim": text.dim, "max_length": text.spec.max_length,
                        "normalize": text.normalize, "provenance": text.provenance}
    else:  # OpenAI embeddings: nothing to export, the runtime calls the API
        text_section = {"kind": "openai", "model": text.model, "dimensions": text.dimensions, "dim": text.dim,
                        "provenance": {"text_encoder": text.model, "licence": "OpenAI API terms"}}
    content = manifest(
        folder, name, model.preprocess.to_dict(),
        {"name": backbone.spec.name, "file": "backbone.onnx", "pos_embed": "pos_embed.npy",
         "pos_interpolation": backbone.spec.pos_interpolation, "dim": backbone.dim,
         "registers": backbone.spec.registers, "patch_size": backbone.spec.patch_size,
         **({"int8_file": "backbone.int8.onnx"} if int8 else {}),
         **({"layer": backbone.layer} if backbone.layer else {}), "provenance": backbone.provenance},
        {"stem": "head_stem.onnx", "query": "head_query.onnx", "config": head.config.to_dict(), "provenance": meta},
        text_section)
    content["exporter"] = "torch"
    return content
