"""Typed errors. Every error the library raises on bad input is a :class:`UADError`.

The CLI turns any of them into a one-line message and exit code 2.
"""


class UADError(Exception):
    """Base class of every error uad-lite raises on purpose."""


class ImageError(UADError, ValueError):
    """The image is missing, unreadable, corrupt, empty, or an array of the wrong dtype or shape."""


class InstructionError(UADError, ValueError):
    """The instruction is not a non-empty string."""


class BundleError(UADError):
    """A model bundle is missing or malformed."""


class BundleVerificationError(BundleError):
    """A bundle file is missing, truncated or altered (its sha256 does not match the manifest)."""


class WeightsError(UADError):
    """Weights could not be found or do not fit the architecture they are loaded into."""


class ProviderError(UADError):
    """A remote service (embeddings, VLM) failed or answered something unusable."""


class ConfigError(UADError, ValueError):
    """An option or configuration value is invalid."""


class DatasetError(UADError):
    """An evaluation dataset is missing, malformed, or names files that are not there."""


class MetricError(UADError, ValueError):
    """A metric is undefined for its inputs (shape mismatch, NaN, an empty mask, a constant ground truth)."""


class AssetError(UADError):
    """A 3D asset's model or meshes cannot be loaded, or it has nothing visible to render."""


class DepthError(ImageError):
    """A depth image is not an H x W array of numbers, is not aligned with its map, or has no valid depth where
    it is needed."""
