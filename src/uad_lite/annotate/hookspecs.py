"""The annotation pipeline's plugin hooks (pluggy, project name ``uad_lite``) and the contracts of the plugins.

A plugin is a module (or object) with functions marked ``@hookimpl``; each hook returns a list of classes.
Every class has a unique ``name``, takes its options as keyword arguments, and its instances follow one of
the protocols below (the registry refuses an instance that lacks a method of its kind):

- `AssetSource`; optional ``unavailable() -> str | None`` (why it cannot be used here, e.g. a package
  that is not installed).
- `VLMProvider`; optional ``skip_reason(asset, parts) -> str | None`` to turn an object down before it is
  rendered and ``target_part(instruction, request) -> str | None``. Chat APIs subclass
  :class:`uad_lite.annotate.vlm.ChatProvider` and implement only ``complete``.
- `Clusterer`, `ViewSelector`, `PartLabeller` (parts from geometric rules, for assets their package did not
  split; see :mod:`uad_lite.annotate.geometry`).

Third-party packages register a module under the entry-point group ``uad_lite.annotate``::

    [project.entry-points."uad_lite.annotate"]
    my_vlm = "my_package.plugin"
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import pluggy

if TYPE_CHECKING:
    import numpy as np

    from .assets import Asset
    from .geometry import Surface
    from .render import Views
    from .vlm import RegionRequest

PROJECT = "uad_lite"
ENTRY_POINT_GROUP = "uad_lite.annotate"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@runtime_checkable
class AssetSource(Protocol):
    """Where objects come from (``--source NAME``)."""

    name: str

    def assets(self) -> list[Asset]:
        """Every object the source holds."""


@runtime_checkable
class VLMProvider(Protocol):
    """Names an object's regions (``--vlm NAME``)."""

    name: str

    def propose(self, request: RegionRequest) -> dict[str, str]:
        """Instructions for the object and the region each is about: ``{instruction: colour name}``."""


@runtime_checkable
class Clusterer(Protocol):
    """Splits one rigid link's points into regions (``--clusterer NAME``)."""

    name: str

    def cluster(self, points: np.ndarray, max_clusters: int) -> np.ndarray:
        """`points` (N x 3 PCA-reduced features in [0, 1]) -> N labels, at most `max_clusters` distinct."""


@runtime_checkable
class ViewSelector(Protocol):
    """Picks the view the VLM sees (``--view-selector NAME``)."""

    name: str

    def rank(self, views: Views, labels: list[np.ndarray], category: str) -> list[int]:
        """View indices, best first; `labels` is each view's region-label image (-1: background)."""


@runtime_checkable
class PartLabeller(Protocol):
    """Names the parts of an unsplit object from its shape (``--part-labeller auto|NAME``)."""

    name: str

    def applies_to(self, category: str) -> bool:
        """Whether the rule knows objects of `category` (``auto`` uses the first labeller that does)."""

    def parts_for(self, category: str) -> list[str]:
        """The part names the labels index."""

    def fit(self, surface: Surface, category: str) -> dict:
        """The rule's parameters (JSON-able) from the visible surface of every view."""

    def label(self, surface: Surface, params: dict) -> np.ndarray:
        """N indices into `parts_for(category)`, one per point of `surface`."""


class AnnotateSpec:
    """Hook specifications; each returns a list of plugin classes."""

    @hookspec
    def uad_lite_asset_sources(self) -> list[type]:
        """Asset source classes (``name``, ``assets()``)."""

    @hookspec
    def uad_lite_vlm_providers(self) -> list[type]:
        """VLM provider classes (``name``, ``propose(request)``)."""

    @hookspec
    def uad_lite_clusterers(self) -> list[type]:
        """Clusterer classes (``name``, ``cluster(points, max_clusters)``)."""

    @hookspec
    def uad_lite_view_selectors(self) -> list[type]:
        """View selector classes (``name``, ``rank(views, labels, category)``)."""

    @hookspec
    def uad_lite_part_labellers(self) -> list[type]:
        """Part labeller classes (``name``, ``applies_to``, ``parts_for``, ``fit``, ``label``)."""
