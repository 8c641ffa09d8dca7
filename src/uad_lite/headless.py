"""Headless rendering: MuJoCo draws offscreen through EGL (Mesa's llvmpipe on a plain CPU) unless the user chose
another backend in ``MUJOCO_GL``. mujoco reads the variable once, when it is first imported, so the packages
that render (`uad_lite.annotate`, `uad_lite.robot`) call `use_headless_gl` as they are imported."""

from __future__ import annotations

import os

DEFAULT_GL = "egl"


def use_headless_gl() -> str:
    """Set ``MUJOCO_GL`` to `DEFAULT_GL` unless it is set; returns the backend in use."""
    return os.environ.setdefault("MUJOCO_GL", DEFAULT_GL)
