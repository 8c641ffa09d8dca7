"""Candidate regions: PCA of the fused features, clustering per rigid link, named colours, overlays."""

from __future__ import annotations

import numpy as np
from PIL import Image

# Twenty colours that stay distinct from one another (after Sasha Trubetskoy's list), named the way
# the prompt asks the VLM to answer: first letter capitalised, the rest lower case.
PALETTE: dict[str, tuple[int, int, int]] = {
    "Red": (230, 25, 75), "Green": (60, 180, 75), "Yellow": (255, 225, 25), "Blue": (0, 130, 200),
    "Orange": (245, 130, 48), "Purple": (145, 30, 180), "Cyan": (70, 240, 240), "Magenta": (240, 50, 230),
    "Lime": (210, 245, 60), "Pink": (250, 190, 212), "Teal": (0, 128, 128), "Lavender": (220, 190, 255),
    "Brown": (170, 110, 40), "Beige": (255, 250, 200), "Maroon": (128, 0, 0), "Mint": (170, 255, 195),
    "Olive": (128, 128, 0), "Apricot": (255, 215, 180), "Navy": (0, 0, 128), "Grey": (128, 128, 128),
}
COLOUR_NAMES = tuple(PALETTE)
MIN_LINK_POINTS = 50   # links with fewer points are one region each


def reduce_features(features: np.ndarray, dims: int = 3) -> np.ndarray:
    """PCA to `dims`, then one global min-max over all dimensions together, into [0, 1]."""
    from sklearn.decomposition import PCA

    dims = min(dims, features.shape[0], features.shape[1])
    reduced = PCA(n_components=dims, random_state=0).fit_transform(features.astype(np.float64))
    lo, hi = reduced.min(), reduced.max()
    return ((reduced - lo) / max(hi - lo, 1e-12)).astype(np.float32)


def cluster_links(reduced: np.ndarray, link: np.ndarray, clusterer, max_regions: int = len(PALETTE)) -> np.ndarray:
    """Region label (0..M-1) of each point: `clusterer` runs on each rigid link's points on its own
    (articulated objects), with at most `max_regions` regions over the whole object."""
    links = [l for l in np.unique(link) if l >= 0]
    labels = np.full(len(reduced), -1, np.int64)
    big = [l for l in links if (link == l).sum() >= MIN_LINK_POINTS]
    budget = max(1, (max_regions - (len(links) - len(big))) // max(len(big), 1))
    offset = 0
    for l in links:
        idx = np.nonzero(link == l)[0]
        if l in big:
            local = np.asarray(clusterer.cluster(reduced[idx], max_clusters=budget))
            _, local = np.unique(local, return_inverse=True)   # dense labels 0..m-1
        else:
            local = np.zeros(len(idx), np.int64)
        labels[idx] = local + offset
        offset += int(local.max()) + 1
    if (labels < 0).any():            # points on no link join their nearest labelled neighbour
        from scipy.spatial import cKDTree

        ok = labels >= 0
        labels[~ok] = labels[ok][cKDTree(reduced[ok]).query(reduced[~ok])[1]]
    return labels


def colour_names(n: int) -> list[str]:
    if n > len(COLOUR_NAMES):
        raise ValueError(f"{n} regions but only {len(COLOUR_NAMES)} named colours")
    return list(COLOUR_NAMES[:n])


def overlay(rgb: np.ndarray, labels: np.ndarray, alpha: float = 1.0) -> Image.Image:
    """Colour every labelled pixel (label >= 0) by its region's palette colour, over `rgb`."""
    colours = np.array(list(PALETTE.values()), np.float32)
    out = rgb.astype(np.float32).copy()
    fg = labels >= 0
    out[fg] = (1 - alpha) * out[fg] + alpha * colours[labels[fg]]
    return Image.fromarray((out + 0.5).astype(np.uint8))
