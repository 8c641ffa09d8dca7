"""Finds the plugins: the built-ins in :mod:`uad_lite.plugins` and any entry point of the
``uad_lite.annotate`` group, and builds them by name with their options."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from functools import lru_cache

import pluggy

from ..errors import ConfigError
from .hookspecs import (ENTRY_POINT_GROUP, PROJECT, AnnotateSpec, AssetSource, Clusterer, PartLabeller, ViewSelector,
                        VLMProvider)

BUILTIN_PLUGINS = (
    "uad_lite.plugins.sources",
    "uad_lite.plugins.openai",
    "uad_lite.plugins.anthropic",
    "uad_lite.plugins.gemini",
    "uad_lite.plugins.parts",
    "uad_lite.plugins.clusterers",
    "uad_lite.plugins.views",
    "uad_lite.plugins.part_labellers",
)
KINDS = {  # kind -> (hook, the protocol its instances follow)
    "source": ("uad_lite_asset_sources", AssetSource),
    "vlm": ("uad_lite_vlm_providers", VLMProvider),
    "clusterer": ("uad_lite_clusterers", Clusterer),
    "view-selector": ("uad_lite_view_selectors", ViewSelector),
    "part-labeller": ("uad_lite_part_labellers", PartLabeller),
}


@dataclass(frozen=True)
class Registry:
    """Plugin classes by kind and name, with the plugin (module) each came from."""

    classes: dict[str, dict[str, type]]
    origins: dict[tuple[str, str], str]

    def names(self, kind: str) -> list[str]:
        return sorted(self.classes[kind])

    def get(self, kind: str, name: str) -> type:
        try:
            return self.classes[kind][name]
        except KeyError:
            known = ", ".join(self.names(kind)) or "none"
            raise ConfigError(f"no {kind} plugin named {name!r} (known: {known})") from None

    def create(self, kind: str, name: str, options: dict | None = None):
        """An instance of plugin `name` of `kind`; unknown or bad options, or an instance that does not follow
        its kind's protocol, raise ConfigError."""
        cls = self.get(kind, name)
        try:
            plugin = cls(**(options or {}))
        except TypeError as e:
            raise ConfigError(f"bad options for {kind} {name!r}: {e}") from None
        protocol = KINDS[kind][1]
        if not isinstance(plugin, protocol):
            missing = [m for m in _members(protocol) if not hasattr(plugin, m)]
            raise ConfigError(f"{kind} plugin {name!r} from {self.origins[(kind, name)]} lacks "
                              f"{', '.join(missing)} (see uad_lite.annotate.hookspecs.{protocol.__name__})")
        return plugin


def _members(protocol: type) -> list[str]:
    """The names a protocol asks for (its annotated attributes and its methods)."""
    methods = [k for k, v in vars(protocol).items() if callable(v) and not k.startswith("_")]
    return [*protocol.__annotations__, *methods]


def plugin_manager(extra: tuple = (), entry_points: bool = True) -> pluggy.PluginManager:
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(AnnotateSpec)
    for module in BUILTIN_PLUGINS:
        pm.register(importlib.import_module(module), name=module)
    for plugin in extra:
        pm.register(plugin)
    if entry_points:
        pm.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
    return pm


def build_registry(pm: pluggy.PluginManager) -> Registry:
    classes: dict[str, dict[str, type]] = {kind: {} for kind in KINDS}
    origins: dict[tuple[str, str], str] = {}
    for kind, (hook, _) in KINDS.items():
        caller = getattr(pm.hook, hook)
        for impl in caller.get_hookimpls():
            origin = pm.get_name(impl.plugin) or repr(impl.plugin)
            for cls in impl.function() or []:
                name = getattr(cls, "name", None)
                if not isinstance(name, str) or not name:
                    raise ConfigError(f"{kind} plugin {cls!r} from {origin} has no name")
                if name in classes[kind]:
                    raise ConfigError(f"two {kind} plugins are named {name!r}: "
                                      f"{origins[(kind, name)]} and {origin}")
                classes[kind][name] = cls
                origins[(kind, name)] = origin
    return Registry(classes, origins)


@lru_cache(maxsize=1)
def registry() -> Registry:
    """The process-wide registry (built-ins and installed entry points)."""
    return build_registry(plugin_manager())
