"""An independent numpy implementation of the DINOv2 ViT forward pass, from the published formulas.

Weight loaders are checked against this, not against the torch model they build.
"""

from __future__ import annotations

import numpy as np
from scipy.special import erf

EPS = 1e-6


def layer_norm(x, w, b):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + EPS) * w + b


def gelu(x):
    return 0.5 * x * (1.0 + erf(x / np.sqrt(2.0)))


def silu(x):
    return x / (1.0 + np.exp(-x))


def patch_tokens(p: dict, image: np.ndarray, heads: int, registers: int = 0, patch: int = 14,
                 layer: int | None = None) -> np.ndarray:
    """(rows*cols, C) normalised patch tokens of a 3 x H x W image at the checkpoint's native grid; with
    `layer`, the output of that block instead (not normalised).

    `p` holds float64 arrays: patch_w (C,3,14,14), patch_b, cls (C,), pos (1+S*S, C), reg (R, C),
    norm_w, norm_b, and `layers`, a list of dicts with norm1_w/b, q_w/b, k_w/b, v_w/b, proj_w/b, ls1,
    norm2_w/b, ls2 and either fc1_w/b + fc2_w/b or (SwiGLU) w12_w/b + w3_w/b.
    """
    c, h, w = image.shape
    rows, cols = h // patch, w // patch
    assert rows * cols + 1 == p["pos"].shape[0], "the reference works at the native grid only"
    patches = image.reshape(c, rows, patch, cols, patch).transpose(1, 3, 0, 2, 4).reshape(rows * cols, -1)
    x = patches @ p["patch_w"].reshape(p["patch_w"].shape[0], -1).T + p["patch_b"]
    x = np.concatenate([p["cls"][None], x], 0) + p["pos"]
    if registers:
        x = np.concatenate([x[:1], p["reg"], x[1:]], 0)
    dim = x.shape[1]
    d = dim // heads
    for lp in p["layers"][:layer]:
        y = layer_norm(x, lp["norm1_w"], lp["norm1_b"])
        q, k, v = (y @ lp[f"{n}_w"].T + lp[f"{n}_b"] for n in "qkv")
        out = np.zeros_like(x)
        for i in range(heads):
            s = slice(i * d, (i + 1) * d)
            scores = q[:, s] @ k[:, s].T / np.sqrt(d)
            scores = np.exp(scores - scores.max(1, keepdims=True))
            out[:, s] = (scores / scores.sum(1, keepdims=True)) @ v[:, s]
        x = x + lp["ls1"] * (out @ lp["proj_w"].T + lp["proj_b"])
        y = layer_norm(x, lp["norm2_w"], lp["norm2_b"])
        if "w12_w" in lp:
            x1, x2 = np.split(y @ lp["w12_w"].T + lp["w12_b"], 2, axis=-1)
            mlp = (silu(x1) * x2) @ lp["w3_w"].T + lp["w3_b"]
        else:
            mlp = gelu(y @ lp["fc1_w"].T + lp["fc1_b"]) @ lp["fc2_w"].T + lp["fc2_b"]
        x = x + lp["ls2"] * mlp
    if layer is None:
        x = layer_norm(x, p["norm_w"], p["norm_b"])
    return x[1 + registers:]


def random_official_checkpoint(dim: int, depth: int, grid: int, registers: int = 0, swiglu: bool = False,
                               seed: int = 0) -> dict:
    """A random-weight state dict in the official DINOv2 layout (numpy float32)."""
    rng = np.random.default_rng(seed)

    def r(*shape, scale=0.05):
        return (rng.standard_normal(shape) * scale).astype(np.float32)

    sd = {"cls_token": r(1, 1, dim, scale=0.5), "pos_embed": r(1, 1 + grid * grid, dim, scale=0.5),
          "mask_token": r(1, dim), "patch_embed.proj.weight": r(dim, 3, 14, 14, scale=0.02),
          "patch_embed.proj.bias": r(dim), "norm.weight": 1 + r(dim, scale=0.1), "norm.bias": r(dim)}
    if registers:
        sd["register_tokens"] = r(1, registers, dim, scale=0.5)
    hidden = 4 * dim
    if swiglu:
        hidden = (int(hidden * 2 / 3) + 7) // 8 * 8
    for i in range(depth):
        b = f"blocks.{i}."
        sd.update({b + "norm1.weight": 1 + r(dim, scale=0.1), b + "norm1.bias": r(dim),
                   b + "attn.qkv.weight": r(3 * dim, dim), b + "attn.qkv.bias": r(3 * dim),
                   b + "attn.proj.weight": r(dim, dim), b + "attn.proj.bias": r(dim),
                   b + "ls1.gamma": 1 + r(dim, scale=0.3), b + "norm2.weight": 1 + r(dim, scale=0.1),
                   b + "norm2.bias": r(dim), b + "ls2.gamma": 1 + r(dim, scale=0.3)})
        if swiglu:
            sd.update({b + "mlp.w12.weight": r(2 * hidden, dim), b + "mlp.w12.bias": r(2 * hidden),
                       b + "mlp.w3.weight": r(dim, hidden), b + "mlp.w3.bias": r(dim)})
        else:
            sd.update({b + "mlp.fc1.weight": r(hidden, dim), b + "mlp.fc1.bias": r(hidden),
                       b + "mlp.fc2.weight": r(dim, hidden), b + "mlp.fc2.bias": r(dim)})
    return sd


def reference_params_from_official(sd: dict, depth: int) -> dict:
    """Reference inputs read from an official-layout state dict (fused qkv split by rows)."""
    f = {k: np.asarray(v, np.float64) for k, v in sd.items()}
    p = {"patch_w": f["patch_embed.proj.weight"], "patch_b": f["patch_embed.proj.bias"], "cls": f["cls_token"][0, 0],
         "pos": f["pos_embed"][0], "norm_w": f["norm.weight"], "norm_b": f["norm.bias"], "layers": []}
    if "register_tokens" in f:
        p["reg"] = f["register_tokens"][0]
    for i in range(depth):
        b = f"blocks.{i}."
        dim = f[b + "attn.proj.weight"].shape[0]
        qkv_w, qkv_b = f[b + "attn.qkv.weight"], f[b + "attn.qkv.bias"]
        lp = {"norm1_w": f[b + "norm1.weight"], "norm1_b": f[b + "norm1.bias"],
              "proj_w": f[b + "attn.proj.weight"], "proj_b": f[b + "attn.proj.bias"], "ls1": f[b + "ls1.gamma"],
              "norm2_w": f[b + "norm2.weight"], "norm2_b": f[b + "norm2.bias"], "ls2": f[b + "ls2.gamma"]}
        for j, n in enumerate("qkv"):
            lp[f"{n}_w"], lp[f"{n}_b"] = qkv_w[j * dim:(j + 1) * dim], qkv_b[j * dim:(j + 1) * dim]
        for n in ("fc1", "fc2", "w12", "w3"):
            if b + f"mlp.{n}.weight" in f:
                lp[f"{n}_w"], lp[f"{n}_b"] = f[b + f"mlp.{n}.weight"], f[b + f"mlp.{n}.bias"]
        p["layers"].append(lp)
    return p
