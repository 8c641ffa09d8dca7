"""Unsupervised annotation (UAD Sec. III-A): 3D objects -> <image, instruction, affordance map> triples.

Objects come from asset-source plugins, regions from DINOv2 features fused on the object's point
cloud and clustered, instructions and their regions from a VLM provider plugin (or the offline
``parts`` provider), maps from feature similarity projected back to every view. See
docs/annotation.md; the dataset is read with :class:`AnnotationDataset`.
"""

from .assets import Asset
from .dataset import AnnotationDataset, AnnotationItem

__all__ = ["Asset", "AnnotationDataset", "AnnotationItem"]
