"""Export the torch modules to the ONNX graphs a bundle holds."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from uad_lite import posembed
from uad_lite.nn.backbones import DinoBackbone
from uad_lite.nn.head import FiLMHead
from uad_lite.nn.text import SentenceEncoder

OPSET = 17


class _BackboneGraph(nn.Module):
    def __init__(self, backbone: DinoBackbone):
        super().__init__()
        self.backbone = backbone

    def forward(self, pixel_values, pos_embed):
        return self.backbone.forward_with_positions(pixel_values, pos_embed)


class _StemGraph(nn.Module):
    def __init__(self, head: FiLMHead):
        super().__init__()
        self.head = head

    def forward(self, features):
        return self.head.stem(features)


class _QueryGraph(nn.Module):
    def __init__(self, head: FiLMHead):
        super().__init__()
        self.head = head

    def forward(self, stem, text):
        return self.head.query(stem, text)


def _export(module: nn.Module, args: tuple, path: Path, inputs: list[str], outputs: list[str], axes: dict) -> Path:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer warnings
        torch.onnx.export(module.eval(), args, str(path), input_names=inputs, output_names=outputs,
                          dynamic_axes=axes, opset_version=OPSET, dynamo=False)
    return path


def export_backbone(backbone: DinoBackbone, path: Path) -> Path:
    """(pixel_values 1x3xHxW, pos_embed 1x(1+rows*cols)xC) -> features 1xCxrowsxcols, any H, W multiple of 14."""
    rows, cols = 6, 8
    x = torch.zeros(1, 3, rows * backbone.spec.patch_size, cols * backbone.spec.patch_size)
    pos = torch.from_numpy(posembed.interpolate(backbone.position_table(), rows, cols, backbone.spec.pos_interpolation))
    return _export(_BackboneGraph(backbone), (x, pos), path, ["pixel_values", "pos_embed"], ["features"],
                   {"pixel_values": {0: "batch", 2: "height", 3: "width"}, "pos_embed": {1: "tokens"},
                    "features": {0: "batch", 2: "rows", 3: "cols"}})


def export_head(head: FiLMHead, stem_path: Path, query_path: Path) -> tuple[Path, Path]:
    """Stem: features -> first convolution. Query: (stem, N text embeddings) -> N x 1 x rows x cols logits."""
    cfg = head.config
    feats = torch.zeros(1, cfg.in_channels, 6, 8)
    _export(_StemGraph(head), (feats,), stem_path, ["features"], ["stem"],
            {"features": {0: "batch", 2: "rows", 3: "cols"}, "stem": {0: "batch", 2: "rows", 3: "cols"}})
    stem = torch.zeros(1, cfg.filters[0], 6, 8)
    text = torch.zeros(2, cfg.lang_dim)
    _export(_QueryGraph(head), (stem, text), query_path, ["stem", "text"], ["logits"],
            {"stem": {0: "batch", 2: "rows", 3: "cols"}, "text": {0: "queries"},
             "logits": {0: "queries", 2: "rows", 3: "cols"}})
    return stem_path, query_path


class _TextGraph(nn.Module):
    def __init__(self, encoder: SentenceEncoder):
        super().__init__()
        self.encoder = encoder

    def forward(self, input_ids, attention_mask):
        return self.encoder(input_ids, attention_mask)


def export_text_encoder(encoder: SentenceEncoder, path: Path, tokenizer_path: Path) -> tuple[Path, Path]:
    """(input_ids, attention_mask), both N x L int64 -> N x D embeddings; writes the tokenizer beside it."""
    ids, mask = encoder.tokenize(["a handle to grasp", "the rim of the cup -- region to drink from"])
    _export(_TextGraph(encoder), (ids, mask), path, ["input_ids", "attention_mask"], ["embedding"],
            {"input_ids": {0: "batch", 1: "length"}, "attention_mask": {0: "batch", 1: "length"},
             "embedding": {0: "batch"}})
    tokenizer = encoder.tokenizer
    tokenizer.no_padding()  # the runtime pads each batch to its longest instruction
    tokenizer.save(str(tokenizer_path))
    tokenizer.enable_padding(pad_id=tokenizer.token_to_id("[PAD]") or 0)
    return path, tokenizer_path


def save_position_table(backbone: DinoBackbone, path: Path) -> Path:
    np.save(path, backbone.position_table())
    return path
