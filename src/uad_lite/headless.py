"""Headless rendering: MuJoCo draws offscreen through EGL (Mesa's llvmpipe on a plain CPU) unless the user chose
another backend in ``MUJOCO_GL``. mujoco reads the variable once, when it is first imported, so uad-lite's modules
import it through :func:`import_mujoco`, which sets the default then and only if the user has not; importing
`uad_lite.annotate` or `uad_lite.robot` changes no environment variable."""

from __future__ import annotations

import os

DEFAULT_GL = "egl"


def use_headless_gl() -> str:
    """Set ``MUJOCO_GL`` to `DEFAULT_GL` unless it is set; returns the backend in use."""
    return os.environ.setdefault("MUJOCO_GL", DEFAULT_GL)


def import_mujoco():
    """The mujoco module, first imported with ``MUJOCO_GL`` defaulted (see `use_headless_gl`)."""
    use_headless_gl()
    import mujoco

    return mujoco
