"""Built-in clusterers: ``meanshift`` (the paper's default) and ``kmeans``."""

from __future__ import annotations

import numpy as np

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.errors import ConfigError


class MeanShiftClusterer:
    """MeanShift on the PCA features (bandwidth 0.2); k-means with `min_clusters` when it finds fewer,
    and k-means with the cap when it finds more than the palette can name."""

    name = "meanshift"

    def __init__(self, bandwidth: float = 0.2, min_clusters: int = 5, max_iter: int = 100, seed: int = 0):
        self.bandwidth, self.min_clusters = float(bandwidth), int(min_clusters)
        self.max_iter, self.seed = int(max_iter), int(seed)
        if self.bandwidth <= 0 or self.min_clusters < 1:
            raise ConfigError("meanshift needs bandwidth > 0 and min_clusters >= 1")

    def cluster(self, x: np.ndarray, max_clusters: int) -> np.ndarray:
        from sklearn.cluster import MeanShift

        labels = MeanShift(bandwidth=self.bandwidth, bin_seeding=True, max_iter=self.max_iter).fit_predict(x)
        n = len(np.unique(labels))
        want = min(self.min_clusters, max_clusters) if n < self.min_clusters else max_clusters if n > max_clusters else 0
        return _kmeans(x, want, self.seed) if want else labels


class KMeansClusterer:
    """k-means with a fixed number of clusters (`k`, default 8)."""

    name = "kmeans"

    def __init__(self, k: int = 8, seed: int = 0):
        self.k, self.seed = int(k), int(seed)
        if self.k < 1:
            raise ConfigError(f"kmeans needs k >= 1, got {k}")

    def cluster(self, x: np.ndarray, max_clusters: int) -> np.ndarray:
        return _kmeans(x, min(self.k, max_clusters), self.seed)


def _kmeans(x: np.ndarray, k: int, seed: int) -> np.ndarray:
    from sklearn.cluster import KMeans

    k = max(1, min(k, len(np.unique(x, axis=0))))
    return KMeans(n_clusters=k, n_init=4, random_state=seed).fit_predict(x)


@hookimpl
def uad_lite_clusterers():
    return [MeanShiftClusterer, KMeansClusterer]
