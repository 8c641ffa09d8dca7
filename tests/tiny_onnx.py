"""Tiny random-weight bundles made without torch: numpy weights in the layouts the weights are published in,
written as ONNX by export/graphs.py and given their manifest by export/builder.py, as `uad-lite bundle build`
does with the real ones. The runtime tier's bundles (it runs where torch is not installed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uad_lite.bundle import Bundle
from uad_lite.export import builder, graphs
from uad_lite.nn.headconfig import HeadConfig
from uad_lite.preprocess import Preprocess

DIM, LANG, PATCH, HEADS, LAYERS = 32, 24, 14, 2, 2
MAX_LENGTH = 64
# The tokenizer's whole words; any other word is spelled out a character at a time.
WORDS = ("a an and the of to on in at for with from by it its this that is be top side left right front back "
         "handle mug cup rim lid spout kettle knife blade pan pot bowl bottle cap door drawer knob button cat head "
         "region grasp lift hold pour drink open close turn push pull press cut pick place put pet part area "
         "where would you grab what which object red blue green black white small large").split()
CHARACTERS = "abcdefghijklmnopqrstuvwxyz0123456789-.,;:!?'\"()/"


def _noise(rng: np.random.Generator, *shape: int, std: float = 0.2) -> np.ndarray:
    return (rng.standard_normal(shape) * std).astype(np.float32)


def dinov2_state(rng: np.random.Generator, side: int = 16) -> dict[str, np.ndarray]:
    """A 2-block DINOv2 in transformers' layout, every weight noise (no layer scale or norm is a no-op)."""
    state = {"embeddings.cls_token": _noise(rng, 1, 1, DIM),
             "embeddings.position_embeddings": _noise(rng, 1, 1 + side * side, DIM),
             "embeddings.patch_embeddings.projection.weight": _noise(rng, DIM, 3, PATCH, PATCH, std=0.05),
             "embeddings.patch_embeddings.projection.bias": _noise(rng, DIM),
             "layernorm.weight": 1 + _noise(rng, DIM), "layernorm.bias": _noise(rng, DIM)}
    for i in range(LAYERS):
        p = f"encoder.layer.{i}"
        for name in ("attention.attention.query", "attention.attention.key", "attention.attention.value",
                     "attention.output.dense"):
            state[f"{p}.{name}.weight"], state[f"{p}.{name}.bias"] = _noise(rng, DIM, DIM), _noise(rng, DIM)
        for norm in ("norm1", "norm2"):
            state[f"{p}.{norm}.weight"], state[f"{p}.{norm}.bias"] = 1 + _noise(rng, DIM), _noise(rng, DIM)
        state[f"{p}.mlp.fc1.weight"], state[f"{p}.mlp.fc1.bias"] = _noise(rng, 4 * DIM, DIM), _noise(rng, 4 * DIM)
        state[f"{p}.mlp.fc2.weight"], state[f"{p}.mlp.fc2.bias"] = _noise(rng, DIM, 4 * DIM), _noise(rng, DIM)
        state[f"{p}.layer_scale1.lambda1"] = _noise(rng, DIM)
        state[f"{p}.layer_scale2.lambda1"] = _noise(rng, DIM)
    return state


def head_state(rng: np.random.Generator, config: HeadConfig) -> dict[str, np.ndarray]:
    """The FiLM head's weights (its own layout: ``convs.i``, ``films.i.gamma`` / ``.beta``)."""
    state, channels = {}, config.in_channels
    for i, (filters, kernel) in enumerate(zip(config.filters, config.kernels)):
        state[f"convs.{i}.weight"] = _noise(rng, filters, channels, kernel, kernel)
        state[f"convs.{i}.bias"] = _noise(rng, filters)
        for film in ("gamma", "beta"):
            state[f"films.{i}.{film}.weight"] = _noise(rng, filters, config.lang_dim)
            state[f"films.{i}.{film}.bias"] = _noise(rng, filters)
        channels = filters
    return state


def bert_state(rng: np.random.Generator, vocab: int) -> tuple[dict[str, np.ndarray], dict]:
    """A 2-layer BERT in transformers' layout and its config.json."""
    hidden = 2 * LANG
    config = {"hidden_size": LANG, "num_attention_heads": 2, "intermediate_size": hidden, "hidden_act": "gelu",
              "layer_norm_eps": 1e-12, "vocab_size": vocab, "max_position_embeddings": MAX_LENGTH}
    state = {"embeddings.word_embeddings.weight": _noise(rng, vocab, LANG, std=0.5),
             "embeddings.position_embeddings.weight": _noise(rng, MAX_LENGTH, LANG, std=0.1),
             "embeddings.token_type_embeddings.weight": _noise(rng, 2, LANG, std=0.1),
             "embeddings.LayerNorm.weight": 1 + _noise(rng, LANG), "embeddings.LayerNorm.bias": _noise(rng, LANG)}
    for i in range(LAYERS):
        p = f"encoder.layer.{i}"
        for name in ("attention.self.query", "attention.self.key", "attention.self.value", "attention.output.dense"):
            state[f"{p}.{name}.weight"], state[f"{p}.{name}.bias"] = _noise(rng, LANG, LANG), _noise(rng, LANG)
        state[f"{p}.intermediate.dense.weight"] = _noise(rng, hidden, LANG)
        state[f"{p}.intermediate.dense.bias"] = _noise(rng, hidden)
        state[f"{p}.output.dense.weight"], state[f"{p}.output.dense.bias"] = _noise(rng, LANG, hidden), _noise(rng, LANG)
        for norm in ("attention.output.LayerNorm", "output.LayerNorm"):
            state[f"{p}.{norm}.weight"], state[f"{p}.{norm}.bias"] = 1 + _noise(rng, LANG), _noise(rng, LANG)
    return state, config


def write_tokenizer(path: Path) -> int:
    """A BERT-style WordPiece tokenizer of `WORDS` and single characters (truncating at `MAX_LENGTH`, no
    padding, as bundles store it); returns its vocabulary size."""
    from tokenizers import Tokenizer, models, normalizers, pre_tokenizers, processors

    tokens = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", *CHARACTERS, *(f"##{c}" for c in CHARACTERS), *WORDS]
    vocab = {token: i for i, token in enumerate(dict.fromkeys(tokens))}
    tokenizer = Tokenizer(models.WordPiece(vocab, unk_token="[UNK]"))
    tokenizer.normalizer = normalizers.BertNormalizer(lowercase=True)
    tokenizer.pre_tokenizer = pre_tokenizers.BertPreTokenizer()
    tokenizer.post_processor = processors.TemplateProcessing(single="[CLS] $A [SEP]",
                                                             special_tokens=[("[CLS]", 2), ("[SEP]", 3)])
    tokenizer.enable_truncation(max_length=MAX_LENGTH)
    tokenizer.save(str(path))
    return len(vocab)


def tiny_bundle(out: Path, name: str = "tiny", seed: int = 0, int8: bool = True,
                head_seed: int | None = None) -> Bundle:
    """A bundle of random weights at `out`: a 2-block DINOv2 (32 channels), a small FiLM head and a 2-layer BERT
    (24 dims), each graph written by export/graphs.py; `head_seed` draws the head apart (the same backbone as
    `seed`'s, another head)."""
    rng = np.random.default_rng(seed)
    head = HeadConfig(in_channels=DIM, lang_dim=LANG, filters=(16, 8, 1))
    with builder.bundle_folder(out, force=False) as tmp:
        backbone = dinov2_state(rng)
        builder._save(graphs.dinov2_graph(backbone, HEADS, PATCH), tmp / "backbone.onnx")
        np.save(tmp / "pos_embed.npy", backbone["embeddings.position_embeddings"])
        if int8:
            builder.quantize_backbone(tmp / "backbone.onnx", tmp / "backbone.int8.onnx")
        head_rng = rng if head_seed is None else np.random.default_rng(head_seed)
        stem, query = graphs.film_head_graphs(head_state(head_rng, head), head.to_dict())
        builder._save(stem, tmp / "head_stem.onnx")
        builder._save(query, tmp / "head_query.onnx")
        text, config = bert_state(rng, write_tokenizer(tmp / "tokenizer.json"))
        builder._save(graphs.bert_sentence_graph(text, config), tmp / "text_encoder.onnx")
        content = builder.manifest(
            tmp, name, Preprocess(max_side=224).to_dict(),
            {"name": "tiny", "file": "backbone.onnx", "pos_embed": "pos_embed.npy", "pos_interpolation": "bicubic",
             "dim": DIM, "registers": 0, "patch_size": PATCH, **({"int8_file": "backbone.int8.onnx"} if int8 else {}),
             "provenance": {"backbone": "tiny", "source": "random"}},
            {"stem": "head_stem.onnx", "query": "head_query.onnx", "config": head.to_dict(),
             "provenance": {"summary": "random test weights"}},
            {"kind": "onnx", "name": "tiny-text", "file": "text_encoder.onnx", "tokenizer": "tokenizer.json",
             "dim": LANG, "max_length": MAX_LENGTH, "normalize": True,
             "provenance": {"text_encoder": "tiny", "licence": "MIT"}})
        content["exporter"] = "onnx"
        builder.write_manifest(tmp, content)
    return Bundle.open(out)
