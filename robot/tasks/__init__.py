"""The three tasks of the paper's simulation study: pour, open, insert."""

from __future__ import annotations

import importlib

from ... import errors
from .. import SETTINGS, TASKS
from .base import Scene, Step, Success, Task


def get_task(name: str) -> Task:
    """A fresh task definition by name; unknown names raise `ConfigError`."""
    if name not in TASKS:
        raise errors.ConfigError(f"unknown task {name!r}; choose from {', '.join(TASKS)}")
    module = importlib.import_module(f"{__name__}.{name}")
    return getattr(module, f"{name.capitalize()}Task")()


__all__ = ["SETTINGS", "TASKS", "Scene", "Step", "Success", "Task", "get_task"]
