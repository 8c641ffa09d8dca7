"""Training targets as the authors process them: threshold at 0.5, Gaussian blur, area-downsample."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def gaussian_kernel_1d(size: int = 3, sigma: float = 1.0) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    k = torch.exp(-(x ** 2) / (2 * sigma ** 2))
    return k / k.sum()


def gaussian_kernel(size: int = 3, sigma: float = 1.0) -> torch.Tensor:
    k = gaussian_kernel_1d(size, sigma)
    return torch.outer(k, k)


def area_pool(maps: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """(N, H, W) -> (N, rows, cols) by area interpolation (the share of each patch a mask covers)."""
    maps = np.asarray(maps, np.float32)
    (n, h, w), (rows, cols) = maps.shape, grid
    if h % rows == 0 and w % cols == 0:   # whole blocks: the mean of each
        return maps.reshape(n, rows, h // rows, cols, w // cols).mean(axis=(2, 4))
    return F.interpolate(torch.from_numpy(maps)[:, None], size=grid, mode="area")[:, 0].numpy()


def process_targets(maps: np.ndarray, grid: tuple[int, int], threshold: float = 0.5, kernel: int = 3,
                    sigma: float = 1.0) -> np.ndarray:
    """(N, H, W) maps in [0, 1] -> (N, rows, cols) targets.

    Values <= `threshold` become 0 and the rest are kept (not binarised); a `kernel` x `kernel` Gaussian
    blur (reflect padding, as torchvision's GaussianBlur) softens the cut; area interpolation brings the
    map to the patch grid, where the loss is computed.
    """
    from scipy.ndimage import convolve1d

    x = np.asarray(maps, np.float32)
    x = np.where(x <= threshold, np.float32(0), x)
    k = gaussian_kernel_1d(kernel, sigma).numpy()   # the 2-D Gaussian is separable: two 1-D passes
    x = convolve1d(convolve1d(x, k, axis=2, mode="mirror"), k, axis=1, mode="mirror")   # torch's "reflect"
    return area_pool(x, grid)
