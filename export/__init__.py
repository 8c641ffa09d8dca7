"""Bundles from heads: :func:`build_bundle` picks the way.

A released head folder whose backbone and text encoder come from the weight packages is written without
torch (:mod:`uad_lite.export.builder`); anything else (a training checkpoint, another backbone or text
encoder) is exported through torch (:mod:`uad_lite.export.bundle`, the export extra).
"""

from __future__ import annotations

import os

from uad_lite.bundle import Bundle
from uad_lite.errors import UADError

from .builder import DEFAULT_CHECKPOINT, built_from, unsupported

__all__ = ["DEFAULT_CHECKPOINT", "build_bundle", "built_from"]


def build_bundle(checkpoint=DEFAULT_CHECKPOINT, out: str | os.PathLike | None = None, **kwargs) -> Bundle:
    """Build the bundle of `checkpoint` (a head folder, a training checkpoint file or a loaded ``Checkpoint``)
    into `out`: without torch where the builder can (:func:`~uad_lite.export.builder.unsupported` says
    why not), else through the torch export. Keyword arguments (``name``, ``int8``, ``force``,
    ``tolerance``) go to the one chosen."""
    if isinstance(checkpoint, (str, os.PathLike)) and unsupported(checkpoint) is None:
        from .builder import build_bundle as build

        return build(checkpoint, out, **kwargs)
    try:
        from .bundle import build_bundle as export
    except ImportError as e:
        raise UADError(f"exporting {checkpoint} needs the export extra (pip install 'uad-lite[export]'): {e}") from None
    return export(checkpoint, out, **kwargs)
