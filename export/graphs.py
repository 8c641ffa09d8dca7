"""ONNX graphs of the bundle's three networks, written from numpy weights with `onnx` alone (no torch).

Each builder takes a state dict in the layout its weights are published in (transformers' DINOv2 and BERT
names, the FiLM head's own) and returns an ``onnx.ModelProto`` with the inputs and outputs that the torch
export (export/onnx.py) gives the same network, so the runtime cannot tell the two apart.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from uad_lite.errors import WeightsError
from uad_lite.nn.headconfig import LEAKY_SLOPE, NORM_EPS, feature_scale

from uad_lite.weights import check_layer

OPSET = 17
DINOV2_LN_EPS = 1e-6


class _Graph:
    """Appends nodes and initializers; every call returns the name of the tensor it made."""

    def __init__(self, name: str):
        self.name = name
        self.nodes: list = []
        self.initializers: list = []
        self._count = 0

    def _fresh(self, hint: str) -> str:
        self._count += 1
        return f"{hint}_{self._count}"

    def const(self, value, name: str | None = None, dtype=np.float32) -> str:
        name = name or self._fresh("const")
        self.initializers.append(numpy_helper.from_array(np.ascontiguousarray(value, dtype), name))
        return name

    def ints(self, *values: int) -> str:
        return self.const(np.asarray(values), dtype=np.int64)

    def op(self, op_type: str, *inputs: str, **attrs) -> str:
        out = self._fresh(op_type.lower())
        self.nodes.append(helper.make_node(op_type, list(inputs), [out], **attrs))
        return out

    def linear(self, x: str, weight: np.ndarray, bias: np.ndarray, prefix: str) -> str:
        """x @ weight.T + bias (weight as torch stores it: out x in)."""
        w = self.const(weight.T, f"{prefix}.weight.T")
        return self.op("Add", self.op("MatMul", x, w), self.const(bias, f"{prefix}.bias"))

    def layer_norm(self, x: str, weight: np.ndarray, bias: np.ndarray, eps: float, prefix: str) -> str:
        return self.op("LayerNormalization", x, self.const(weight, f"{prefix}.weight"),
                       self.const(bias, f"{prefix}.bias"), axis=-1, epsilon=eps)

    def gelu(self, x: str) -> str:
        """Exact (erf) GELU; onnxruntime fuses this pattern into one kernel."""
        erf = self.op("Erf", self.op("Div", x, self.const(np.sqrt(2.0))))
        return self.op("Mul", self.op("Mul", x, self.op("Add", erf, self.const(1.0))), self.const(0.5))

    def attention(self, x: str, state: dict, prefix: str, names: tuple[str, str, str, str], heads: int,
                  dim: int, mask: str | None = None) -> str:
        """Multi-head self-attention of x (batch, tokens, dim); `names` are the q, k, v, output linears."""
        head_dim = dim // heads
        split = self.ints(0, 0, heads, head_dim)
        q, k, v = (self.op("Transpose", self.op("Reshape", self.linear(x, state[f"{prefix}.{n}.weight"],
                                                                       state[f"{prefix}.{n}.bias"], f"{prefix}.{n}"),
                                                split), perm=[0, 2, 1, 3]) for n in names[:3])
        scores = self.op("Mul", self.op("MatMul", q, self.op("Transpose", k, perm=[0, 1, 3, 2])),
                         self.const(1.0 / np.sqrt(head_dim)))
        if mask is not None:
            scores = self.op("Add", scores, mask)
        context = self.op("MatMul", self.op("Softmax", scores, axis=-1), v)
        merged = self.op("Reshape", self.op("Transpose", context, perm=[0, 2, 1, 3]), self.ints(0, 0, dim))
        out = names[3]
        return self.linear(merged, state[f"{prefix}.{out}.weight"], state[f"{prefix}.{out}.bias"], f"{prefix}.{out}")

    def model(self, inputs: list, outputs: list, doc: str) -> onnx.ModelProto:
        graph = helper.make_graph(self.nodes, self.name, inputs, outputs, self.initializers)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                  producer_name="uad-lite", doc_string=doc)
        model.ir_version = 8
        onnx.checker.check_model(model, full_check=True)
        return model


def _tensor(name: str, elem_type: int, shape: list) -> onnx.ValueInfoProto:
    return helper.make_tensor_value_info(name, elem_type, shape)


def dinov2_graph(state: dict, num_heads: int, patch_size: int = 14, layer: int | None = None) -> onnx.ModelProto:
    """DINOv2 (no registers) from transformers-layout weights: (pixel_values B x 3 x H x W, pos_embed
    1 x (1 + rows*cols) x C, the position table already resized to the grid) -> features B x C x rows x cols,
    patch tokens after the final norm; H and W are any multiples of `patch_size`. With `layer`, only the
    first `layer` blocks run and their output is the features, without the final norm."""
    g = _Graph("dinov2")
    dim = state["embeddings.cls_token"].shape[-1]
    layers = sorted({int(k.split(".")[2]) for k in state if k.startswith("encoder.layer.")})
    check_layer(layer, len(layers))
    layers = layers[:layer]
    patches = g.op("Conv", "pixel_values", g.const(state["embeddings.patch_embeddings.projection.weight"]),
                   g.const(state["embeddings.patch_embeddings.projection.bias"]),
                   kernel_shape=[patch_size, patch_size], strides=[patch_size, patch_size])
    tokens = g.op("Transpose", g.op("Reshape", patches, g.ints(0, 0, -1)), perm=[0, 2, 1])
    batch = g.op("Slice", g.op("Shape", tokens), g.ints(0), g.ints(1))
    cls = g.op("Expand", g.const(state["embeddings.cls_token"]),
               g.op("Concat", batch, g.ints(1, dim), axis=0))
    x = g.op("Add", g.op("Concat", cls, tokens, axis=1), "pos_embed")
    for i in layers:
        p = f"encoder.layer.{i}"
        h = g.layer_norm(x, state[f"{p}.norm1.weight"], state[f"{p}.norm1.bias"], DINOV2_LN_EPS, f"{p}.norm1")
        h = g.attention(h, state, p, ("attention.attention.query", "attention.attention.key",
                                      "attention.attention.value", "attention.output.dense"), num_heads, dim)
        x = g.op("Add", x, g.op("Mul", h, g.const(state[f"{p}.layer_scale1.lambda1"])))
        h = g.layer_norm(x, state[f"{p}.norm2.weight"], state[f"{p}.norm2.bias"], DINOV2_LN_EPS, f"{p}.norm2")
        h = g.linear(g.gelu(g.linear(h, state[f"{p}.mlp.fc1.weight"], state[f"{p}.mlp.fc1.bias"], f"{p}.mlp.fc1")),
                     state[f"{p}.mlp.fc2.weight"], state[f"{p}.mlp.fc2.bias"], f"{p}.mlp.fc2")
        x = g.op("Add", x, g.op("Mul", h, g.const(state[f"{p}.layer_scale2.lambda1"])))
    if layer is None:
        x = g.layer_norm(x, state["layernorm.weight"], state["layernorm.bias"], DINOV2_LN_EPS, "layernorm")
    big = np.iinfo(np.int64).max
    grid = g.op("Transpose", g.op("Slice", x, g.ints(1), g.ints(big), g.ints(1)), perm=[0, 2, 1])
    g.nodes.append(helper.make_node("Reshape", [grid, g.op("Shape", patches)], ["features"]))
    return g.model([_tensor("pixel_values", TensorProto.FLOAT, ["batch", 3, "height", "width"]),
                    _tensor("pos_embed", TensorProto.FLOAT, [1, "tokens", dim])],
                   [_tensor("features", TensorProto.FLOAT, ["batch", dim, "rows", "cols"])],
                   (f"DINOv2 patch tokens after block {layer}" if layer else "DINOv2 patch tokens after the final norm")
                   + "; position table as an input")


def _conv(g: _Graph, x: str, weight: np.ndarray, bias: np.ndarray) -> str:
    """A convolution with replicate padding of kernel // 2 (the head's ``padding_mode="replicate"``)."""
    pad = weight.shape[-1] // 2
    if pad:
        x = g.op("Pad", x, g.ints(0, 0, pad, pad, 0, 0, pad, pad), mode="edge")
    return g.op("Conv", x, g.const(weight), g.const(bias), kernel_shape=list(weight.shape[-2:]))


def film_head_graphs(state: dict, config: dict) -> tuple[onnx.ModelProto, onnx.ModelProto]:
    """The FiLM head split at its first convolution, as in :class:`uad_lite.nn.head.FiLMHead`.

    Stem: features B x C x rows x cols -> the first convolution. Query: (stem, text N x D) -> logits
    N x 1 x rows x cols: per layer FiLM ``(1 + gamma(t)) * x + beta(t)``, then LeakyReLU and the next
    convolution, nothing after the last FiLM. `config` is the head section of a checkpoint's config
    (``in_channels``, ``lang_dim``, ``filters``, ``kernels``, optionally ``normalize``: how the features
    are scaled first, one of :data:`uad_lite.nn.headconfig.FEATURE_SCALES`).
    """
    filters, kernels = list(config["filters"]), list(config["kernels"])
    if len(filters) != len(kernels) or not filters:
        raise WeightsError(f"head config needs as many filters as kernels, got {filters} and {kernels}")
    for i, (out, k) in enumerate(zip(filters, kernels)):
        if state[f"convs.{i}.weight"].shape[0] != out or state[f"convs.{i}.weight"].shape[-1] != k:
            raise WeightsError(f"head weights convs.{i} have shape {state[f'convs.{i}.weight'].shape}, "
                             f"the config says {out} filters of {k} x {k}")
    stem = _Graph("film_head_stem")
    x = "features"
    scale = feature_scale(config.get("normalize", "none"))
    if scale != "none":
        length = stem.op("ReduceL2", x, axes=[1], keepdims=1)
        if scale == "image":
            length = stem.op("ReduceMean", length, axes=[2, 3], keepdims=1)
        norm = stem.op("Max", length, stem.const(NORM_EPS))
        x = stem.op("Mul", stem.op("Div", x, norm), stem.const(float(config["in_channels"]) ** 0.5))
    stem.nodes.append(helper.make_node("Identity", [_conv(stem, x, state["convs.0.weight"],
                                                          state["convs.0.bias"])], ["stem"]))
    stem_model = stem.model(
        [_tensor("features", TensorProto.FLOAT, ["batch", config["in_channels"], "rows", "cols"])],
        [_tensor("stem", TensorProto.FLOAT, ["batch", filters[0], "rows", "cols"])], "FiLM head: first convolution")

    q = _Graph("film_head_query")
    x = "stem"
    for i in range(len(filters)):
        f = f"films.{i}"
        gamma = q.op("Gemm", "text", q.const(state[f"{f}.gamma.weight"]), q.const(state[f"{f}.gamma.bias"]), transB=1)
        beta = q.op("Gemm", "text", q.const(state[f"{f}.beta.weight"]), q.const(state[f"{f}.beta.bias"]), transB=1)
        axes = q.ints(2, 3)
        scale = q.op("Add", q.op("Unsqueeze", gamma, axes), q.const(1.0))
        x = q.op("Add", q.op("Mul", scale, x), q.op("Unsqueeze", beta, axes))
        if i < len(filters) - 1:
            x = _conv(q, q.op("LeakyRelu", x, alpha=LEAKY_SLOPE), state[f"convs.{i + 1}.weight"],
                      state[f"convs.{i + 1}.bias"])
    q.nodes.append(helper.make_node("Identity", [x], ["logits"]))
    query_model = q.model(
        [_tensor("stem", TensorProto.FLOAT, ["batch", filters[0], "rows", "cols"]),
         _tensor("text", TensorProto.FLOAT, ["queries", config["lang_dim"]])],
        [_tensor("logits", TensorProto.FLOAT, ["queries", filters[-1], "rows", "cols"])],
        "FiLM head: FiLM, LeakyReLU and convolutions after the first convolution")
    return stem_model, query_model


def bert_sentence_graph(state: dict, config: dict, normalize: bool = True) -> onnx.ModelProto:
    """A BERT sentence encoder from transformers-layout weights and its ``config.json``: (input_ids,
    attention_mask, both N x L int64) -> embedding N x D, the masked mean of the last hidden states
    (L2-normalised with `normalize`), as sentence-transformers computes it with token type 0."""
    if config.get("hidden_act", "gelu") != "gelu" or config.get("position_embedding_type", "absolute") != "absolute":
        raise WeightsError("only BERT with GELU and absolute position embeddings is supported")
    g = _Graph("bert_sentence_encoder")
    dim, heads, eps = config["hidden_size"], config["num_attention_heads"], config.get("layer_norm_eps", 1e-12)
    words = g.op("Gather", g.const(state["embeddings.word_embeddings.weight"]), "input_ids", axis=0)
    length = g.op("Slice", g.op("Shape", "input_ids"), g.ints(1), g.ints(2))
    positions = g.op("Slice", g.const(state["embeddings.position_embeddings.weight"]), g.ints(0), length, g.ints(0))
    token_type = g.const(state["embeddings.token_type_embeddings.weight"][0])
    x = g.op("Add", g.op("Add", words, positions), token_type)
    x = g.layer_norm(x, state["embeddings.LayerNorm.weight"], state["embeddings.LayerNorm.bias"], eps,
                     "embeddings.LayerNorm")
    mask = g.op("Cast", "attention_mask", to=TensorProto.FLOAT)
    # 0 where attended, the float minimum where padded (transformers' additive mask), as N x 1 x 1 x L.
    blocked = g.op("Mul", g.op("Sub", g.const(1.0), g.op("Unsqueeze", mask, g.ints(1, 2))),
                   g.const(np.finfo(np.float32).min))
    layers = sorted({int(k.split(".")[2]) for k in state if k.startswith("encoder.layer.")})
    for i in layers:
        p = f"encoder.layer.{i}"
        h = g.attention(x, state, p, ("attention.self.query", "attention.self.key", "attention.self.value",
                                      "attention.output.dense"), heads, dim, mask=blocked)
        x = g.layer_norm(g.op("Add", h, x), state[f"{p}.attention.output.LayerNorm.weight"],
                         state[f"{p}.attention.output.LayerNorm.bias"], eps, f"{p}.attention.output.LayerNorm")
        h = g.gelu(g.linear(x, state[f"{p}.intermediate.dense.weight"], state[f"{p}.intermediate.dense.bias"],
                            f"{p}.intermediate.dense"))
        h = g.linear(h, state[f"{p}.output.dense.weight"], state[f"{p}.output.dense.bias"], f"{p}.output.dense")
        x = g.layer_norm(g.op("Add", h, x), state[f"{p}.output.LayerNorm.weight"],
                         state[f"{p}.output.LayerNorm.bias"], eps, f"{p}.output.LayerNorm")
    weights = g.op("Unsqueeze", mask, g.ints(2))
    summed = g.op("ReduceSum", g.op("Mul", x, weights), g.ints(1), keepdims=0)
    count = g.op("Clip", g.op("ReduceSum", weights, g.ints(1), keepdims=0), g.const(1e-9))
    pooled = g.op("Div", summed, count)
    if normalize:
        norm = g.op("Max", g.op("ReduceL2", pooled, axes=[1], keepdims=1), g.const(1e-12))
        pooled = g.op("Div", pooled, norm)
    g.nodes.append(helper.make_node("Identity", [pooled], ["embedding"]))
    return g.model([_tensor("input_ids", TensorProto.INT64, ["batch", "length"]),
                    _tensor("attention_mask", TensorProto.INT64, ["batch", "length"])],
                   [_tensor("embedding", TensorProto.FLOAT, ["batch", dim])],
                   "BERT sentence encoder: masked mean pooling" + (", L2-normalised" if normalize else ""))
