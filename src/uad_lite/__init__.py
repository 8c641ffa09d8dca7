"""uad-lite: task-conditioned affordance maps (UAD) from an RGB image and a free-form instruction.

    >>> import uad_lite
    >>> m = uad_lite.Affordance("kitchen.jpg").query("handle of the mug -- region to grasp and lift")
    >>> m.array  # float32 H x W in [0, 1]

The runtime needs only onnxruntime, numpy, pillow and tokenizers; torch is used by training and export.
"""

from . import errors
from .bundle import Bundle, default_bundle_path
from .image import load_image
from .lift import LiftedMap, Target, camera_matrix, depth_to_points, lift
from .maps import AffordanceMap
from .preprocess import Preprocess
from .runtime import Affordance, ImageFeatures, Model, load

__version__ = "0.1.0"

__all__ = [
    "Affordance", "AffordanceMap", "Bundle", "ImageFeatures", "LiftedMap", "Model", "Preprocess", "Target",
    "camera_matrix", "default_bundle_path", "depth_to_points", "errors", "lift", "load", "load_image", "__version__",
]
