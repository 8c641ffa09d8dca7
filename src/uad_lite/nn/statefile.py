"""Checkpoints without pickle: training states (nested dicts, lists and tuples of tensors, numbers, strings)
saved as one safetensors file, the tensors as its tensors and everything else as JSON in its metadata.

Loading a file runs no code from it: safetensors is a JSON header and raw tensor bytes, and the structure
around the tensors is plain JSON. Files that earlier versions wrote with ``torch.save`` are still read, by
``torch.load(weights_only=True)``, torch's loader that refuses anything but tensors and plain containers;
the next save rewrites them in this format.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from ..atomic import atomic_path
from ..errors import WeightsError

FORMAT = "uad-lite-state"
FORMAT_VERSION = 1
METADATA_KEY = "uad_lite_state"
ZIP_MAGIC = b"PK\x03\x04"      # what torch.save writes
# How values JSON cannot hold are written: {"__tensor__": name}, {"__tuple__": [...]}, and
# {"__items__": [[key, value], ...]} for a dict whose keys are not all strings (an optimizer's state).
TENSOR, TUPLE, ITEMS = "__tensor__", "__tuple__", "__items__"


def save_state(path: str | os.PathLike, state: dict) -> None:
    """Write `state` to `path` atomically (`uad_lite.atomic`)."""
    from safetensors.torch import save_file

    path = Path(path)
    tensors: dict[str, torch.Tensor] = {}
    doc = {"format": FORMAT, "format_version": FORMAT_VERSION, "state": _encode(state, tensors)}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={METADATA_KEY: json.dumps(doc)})


def load_state(path: str | os.PathLike) -> dict:
    """The state saved in `path`; :class:`WeightsError` for a file that is not one."""
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(len(ZIP_MAGIC))
    except OSError as e:
        raise WeightsError(f"cannot read checkpoint {path}: {e.strerror}") from None
    if magic == ZIP_MAGIC:
        return _load_legacy(path)
    try:
        with safe_open(str(path), framework="pt") as f:
            doc = json.loads((f.metadata() or {})[METADATA_KEY])
            tensors = {name: f.get_tensor(name) for name in f.keys()}
        if doc.get("format") != FORMAT or doc.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"format {doc.get('format')!r} version {doc.get('format_version')!r}")
        state = _decode(doc["state"], tensors)
    except (SafetensorError, OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as e:
        raise WeightsError(f"{path} is not a uad-lite checkpoint ({type(e).__name__}: {str(e)[:200]})") from None
    if not isinstance(state, dict):
        raise WeightsError(f"{path} is not a uad-lite checkpoint (its state is not a table)")
    return state


def _load_legacy(path: Path) -> dict:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle.UnpicklingError for anything but tensors and containers, zip errors ...
        raise WeightsError(f"cannot read checkpoint {path} (an old torch.save file; only tensors and plain "
                           f"values are accepted): {str(e).splitlines()[0]}") from None
    if not isinstance(state, dict):
        raise WeightsError(f"{path} is not a uad-lite checkpoint (its state is not a table)")
    return state


def _encode(value, tensors: dict):
    if isinstance(value, torch.Tensor):
        name = str(len(tensors))
        # a contiguous copy of its own: safetensors refuses shared storage and strides
        tensors[name] = value.detach().cpu().clone(memory_format=torch.contiguous_format)
        return {TENSOR: name}
    if isinstance(value, dict):
        if all(isinstance(k, str) for k in value) and not {TENSOR, TUPLE, ITEMS} & value.keys():
            return {k: _encode(v, tensors) for k, v in value.items()}
        return {ITEMS: [[_encode(k, tensors), _encode(v, tensors)] for k, v in value.items()]}
    if isinstance(value, tuple):
        return {TUPLE: [_encode(v, tensors) for v in value]}
    if isinstance(value, list):
        return [_encode(v, tensors) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"a checkpoint cannot hold a {type(value).__name__}")


def _decode(value, tensors: dict):
    if isinstance(value, list):
        return [_decode(v, tensors) for v in value]
    if not isinstance(value, dict):
        return value
    if value.keys() == {TENSOR}:
        return tensors[value[TENSOR]]
    if value.keys() == {TUPLE}:
        return tuple(_decode(v, tensors) for v in value[TUPLE])
    if value.keys() == {ITEMS}:
        return {_decode(k, tensors): _decode(v, tensors) for k, v in value[ITEMS]}
    return {k: _decode(v, tensors) for k, v in value.items()}
