"""The annotation pipeline's plugin hooks (pluggy, project name ``uad_lite``).

A plugin is a module (or object) with functions marked ``@hookimpl``; each hook returns a list of
classes. Every class has a unique ``name`` and takes its options as keyword arguments:

- asset sources: ``assets() -> list[Asset]``; optional ``unavailable() -> str | None`` (why it cannot
  be used here, e.g. a package that is not installed).
- VLM providers: ``propose(request: RegionRequest) -> dict[str, str]`` (instruction -> colour name);
  optional ``skip_reason(asset, parts) -> str | None`` to turn an object down before it is rendered.
  Chat APIs subclass :class:`uad_lite.annotate.vlm.ChatProvider` and implement only ``complete``.
- clusterers: ``cluster(points: N x 3 array, max_clusters: int) -> N labels``.
- view selectors: ``rank(views, labels_per_view, category) -> list[int]`` (best view first).
- part labellers (parts from geometric rules, for assets their package did not split):
  ``applies_to(category) -> bool``, ``parts_for(category) -> list[str]``,
  ``fit(surface, category) -> dict`` (JSON-able parameters) and ``label(surface, params) -> N`` indices
  into ``parts_for(category)``; see :mod:`uad_lite.annotate.geometry`.

Third-party packages register a module under the entry-point group ``uad_lite.annotate``::

    [project.entry-points."uad_lite.annotate"]
    my_vlm = "my_package.plugin"
"""

from __future__ import annotations

import pluggy

PROJECT = "uad_lite"
ENTRY_POINT_GROUP = "uad_lite.annotate"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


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
