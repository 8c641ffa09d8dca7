"""DINOv2 position embeddings resized to a patch grid, in numpy.

The exported backbone takes the position embeddings as an input, so the runtime computes them once per
grid size here instead of running a cubic resize inside every forward pass. The two modes reproduce
exactly what transformers does: ``bicubic`` is torch's ``interpolate(mode="bicubic",
align_corners=False)`` (``Dinov2Model``) and ``bicubic_aa`` adds ``antialias=True``
(``Dinov2WithRegistersModel``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

MODES = ("bicubic", "bicubic_aa")


def _cubic(x: np.ndarray, a: float) -> np.ndarray:
    x = np.abs(x)
    near = ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0
    far = ((a * x - 5.0 * a) * x + 8.0 * a) * x - 4.0 * a
    return np.where(x <= 1.0, near, np.where(x < 2.0, far, 0.0))


@lru_cache(maxsize=256)
def resize_matrix(n_in: int, n_out: int, mode: str) -> np.ndarray:
    """(n_out, n_in) matrix M with ``resized = M @ signal`` along one axis."""
    scale = n_in / n_out
    m = np.zeros((n_out, n_in), np.float64)
    if mode == "bicubic":  # torch upsample_bicubic2d: A = -0.75, border taps clamped
        for i in range(n_out):
            src = scale * (i + 0.5) - 0.5
            base = int(np.floor(src))
            t = src - base
            weights = _cubic(np.array([t + 1.0, t, 1.0 - t, 2.0 - t]), -0.75)
            for k, w in zip(range(base - 1, base + 3), weights):
                m[i, min(max(k, 0), n_in - 1)] += w
    elif mode == "bicubic_aa":  # torch _upsample_bicubic2d_aa (Pillow's filter): a = -0.5, taps renormalised
        support = 2.0 * scale if scale >= 1.0 else 2.0
        invscale = 1.0 / scale if scale >= 1.0 else 1.0
        for i in range(n_out):
            center = scale * (i + 0.5)
            lo = max(int(center - support + 0.5), 0)
            hi = min(int(center + support + 0.5), n_in)
            weights = _cubic((np.arange(lo, hi) - center + 0.5) * invscale, -0.5)
            m[i, lo:hi] = weights / weights.sum()
    else:
        raise ValueError(f"unknown position interpolation {mode!r}; expected one of {MODES}")
    return m


def interpolate(pos_embed: np.ndarray, rows: int, cols: int, mode: str) -> np.ndarray:
    """Resize a (1, 1 + S*S, C) position table (class slot first) to (1, 1 + rows*cols, C)."""
    side = int(round((pos_embed.shape[1] - 1) ** 0.5))
    cls, grid = pos_embed[:, :1], pos_embed[0, 1:].reshape(side, side, -1).astype(np.float64)
    # Rows, then columns, as two matrix products (a single three-operand einsum takes about a second).
    resized = np.matmul(resize_matrix(side, cols, mode), np.tensordot(resize_matrix(side, rows, mode), grid, 1))
    return np.concatenate([cls, resized.reshape(1, rows * cols, -1).astype(pos_embed.dtype)], axis=1)
