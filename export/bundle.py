"""Build a bundle folder from a checkpoint: ONNX graphs, tokenizer, position table, manifest, parity check."""

from __future__ import annotations

import datetime as dt
import json
import os
import shutil
from pathlib import Path

import uad_lite
from uad_lite.assets import EXAMPLES
from uad_lite.atomic import write_atomic
from uad_lite.bundle import DEFAULT_BUNDLE, FORMAT, FORMAT_VERSION, MANIFEST, Bundle, sha256_file
from uad_lite.errors import UADError
from uad_lite.nn.model import Checkpoint, TorchAffordanceModel, load_checkpoint
from uad_lite.nn.text import SentenceEncoder

from . import onnx as onnx_export
from .parity import PARITY_INSTRUCTIONS, check_parity

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "default_model"
PARITY_TOLERANCE = 1e-4


class ExportError(UADError):
    """The exported bundle does not reproduce the torch model."""


def build_bundle(checkpoint: str | os.PathLike | Checkpoint = DEFAULT_CHECKPOINT, out: str | os.PathLike | None = None,
                 **kwargs) -> Bundle:
    """Load a checkpoint (a training file or a head folder) and export it with :func:`export_bundle`."""
    ckpt = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
    log = kwargs.get("log", print)
    log("loading the torch model ...")
    return export_bundle(TorchAffordanceModel.from_checkpoint(ckpt), out, meta=ckpt.meta, **kwargs)


def export_bundle(model: TorchAffordanceModel, out: str | os.PathLike | None = None, *, meta: dict | None = None,
                  name: str = DEFAULT_BUNDLE, parity_images=EXAMPLES, tolerance: float = PARITY_TOLERANCE,
                  int8: bool = True, force: bool = False, log=print) -> Bundle:
    """Export a torch model to a bundle folder `out` (default: :func:`uad_lite.default_bundle_path`).

    `meta` is the head's provenance (training data, recipe, metrics, licence). The folder appears
    atomically, and only once the bundle's maps match the torch model within `tolerance` (max abs) on
    `parity_images`. With `int8`, the bundle also holds an int8-quantized backbone (the runtime's
    ``precision="int8"``), whose deviation from torch is measured and recorded but not held to `tolerance`.
    """
    out = Path(out) if out is not None else uad_lite.default_bundle_path()
    if out.exists() and not force:
        raise ExportError(f"{out} exists; pass force=True (--force) to replace it")
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        manifest = _export_all(model, meta or {}, tmp, name, int8, log)
        log("checking parity with the torch model ...")
        parity = check_parity(model, Bundle(tmp, manifest), parity_images, PARITY_INSTRUCTIONS)
        parity["tolerance"] = tolerance
        manifest["parity"] = parity
        _write_manifest(tmp, manifest)
        if parity["max_abs_map"] > tolerance:
            raise ExportError(f"bundle maps differ from the torch model by {parity['max_abs_map']:.2e} "
                              f"(tolerance {tolerance:g})")
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log(f"bundle written to {out} (max abs map difference to torch: {parity['max_abs_map']:.1e})")
    return Bundle.open(out)


def _export_all(model: TorchAffordanceModel, meta: dict, folder: Path, name: str, int8: bool, log) -> dict:
    backbone, head, text = model.backbone, model.head, model.text_encoder
    log(f"exporting the backbone ({backbone.spec.name}) ...")
    onnx_export.export_backbone(backbone, folder / "backbone.onnx")
    onnx_export.save_position_table(backbone, folder / "pos_embed.npy")
    if int8:
        log("quantizing the backbone to int8 ...")
        onnx_export.quantize_backbone(folder / "backbone.onnx", folder / "backbone.int8.onnx")
    log("exporting the head ...")
    onnx_export.export_head(head, folder / "head_stem.onnx", folder / "head_query.onnx")
    if isinstance(text, SentenceEncoder):
        log(f"exporting the text encoder ({text.spec.name}) ...")
        onnx_export.export_text_encoder(text, folder / "text_encoder.onnx", folder / "tokenizer.json")
        text_section = {"kind": "onnx", "name": text.spec.name, "file": "text_encoder.onnx",
                        "tokenizer": "tokenizer.json", "dim": text.dim, "max_length": text.spec.max_length,
                        "normalize": text.normalize, "provenance": text.provenance}
    else:  # OpenAI embeddings: nothing to export, the runtime calls the API
        text_section = {"kind": "openai", "model": text.model, "dimensions": text.dimensions, "dim": text.dim,
                        "provenance": {"text_encoder": text.model, "licence": "OpenAI API terms"}}
    files = {}
    for path in sorted(folder.iterdir()):
        files[path.name] = {"bytes": path.stat().st_size, "sha256": sha256_file(path)}
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": name,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "uad_lite_version": uad_lite.__version__,
        "preprocess": model.preprocess.to_dict(),
        "backbone": {"name": backbone.spec.name, "file": "backbone.onnx", "pos_embed": "pos_embed.npy",
                     "pos_interpolation": backbone.spec.pos_interpolation, "dim": backbone.dim,
                     "registers": backbone.spec.registers, "patch_size": backbone.spec.patch_size,
                     **({"int8_file": "backbone.int8.onnx"} if int8 else {}), "provenance": backbone.provenance},
        "head": {"stem": "head_stem.onnx", "query": "head_query.onnx", "config": head.config.to_dict(),
                 "provenance": meta},
        "text_encoder": text_section,
        "licences": {"backbone": backbone.provenance.get("licence"), "text_encoder":
                     text_section["provenance"].get("licence"), "head": meta.get("licence", "MIT")},
        "files": files,
    }


def _write_manifest(folder: Path, manifest: dict) -> None:
    write_atomic(folder / MANIFEST, json.dumps(manifest, indent=2) + "\n")
