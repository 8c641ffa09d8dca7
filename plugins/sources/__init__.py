"""The built-in asset sources (registry packages, a local object_sim clone, your own folder)."""

from __future__ import annotations

from uad_lite.annotate.hookspecs import hookimpl

from .adroit import AdroitSource
from .folder import FolderSource
from .kitchen import KitchenSource
from .libero import LiberoSource
from .metaworld import MetaWorldSource
from .object_sim import ObjectSimSource
from .procedural import ProceduralSource
from .pybullet import PybulletSource
from .robosuite import RobosuiteSource


@hookimpl
def uad_lite_asset_sources():
    return [MetaWorldSource, KitchenSource, AdroitSource, RobosuiteSource, PybulletSource, LiberoSource, ObjectSimSource,
            ProceduralSource, FolderSource]
