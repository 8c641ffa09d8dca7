"""Training targets as the authors process them: threshold at 0.5, Gaussian blur, area-downsample."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def gaussian_kernel(size: int = 3, sigma: float = 1.0) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    k = torch.exp(-(x ** 2) / (2 * sigma ** 2))
    k = k / k.sum()
    return torch.outer(k, k)


def process_targets(maps: np.ndarray, grid: tuple[int, int], threshold: float = 0.5, kernel: int = 3,
                    sigma: float = 1.0) -> np.ndarray:
    """(N, H, W) maps in [0, 1] -> (N, rows, cols) targets.

    Values <= `threshold` become 0 and the rest are kept (not binarised); a `kernel` x `kernel` Gaussian
    blur (reflect padding, as torchvision's GaussianBlur) softens the cut; area interpolation brings the
    map to the patch grid, where the loss is computed.
    """
    x = torch.from_numpy(np.asarray(maps, np.float32))[:, None]
    x = torch.where(x <= threshold, torch.zeros_like(x), x)
    pad = kernel // 2
    x = F.conv2d(F.pad(x, (pad, pad, pad, pad), mode="reflect"), gaussian_kernel(kernel, sigma)[None, None])
    return F.interpolate(x, size=grid, mode="area")[:, 0].numpy()
