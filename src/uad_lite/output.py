"""What a command writes: its result on stdout, and the checks on the files it is asked to write."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from .errors import ConfigError


def print_result(as_json: bool, result, text: str) -> None:
    """Print what a command found: `result` as one JSON line with ``--json``, else `text` for people."""
    print(json.dumps(result) if as_json else text)


def check_output(path: Path, option: str) -> None:
    """Raise ConfigError unless `path` can be written: checked before a command computes anything, so a bad
    path costs nothing. The file is written beside `path` and renamed onto it (`uad_lite.atomic`), so the
    check touches no file at `path`; a link, a FIFO or a device there is refused."""
    if path.is_symlink():
        raise ConfigError(f"{option} {path} is a symbolic link; uad-lite writes no file through a link (name "
                          "its target, or remove the link)")
    if path.is_dir():
        raise ConfigError(f"{option} {path} is a folder, not a file")
    if path.exists() and not path.is_file():
        raise ConfigError(f"{option} {path} is not a regular file (a FIFO or a device?)")
    if not path.parent.is_dir():
        raise ConfigError(f"{option} {path}: the folder {path.parent} does not exist")
    try:
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"):
            pass
    except OSError as e:
        raise ConfigError(f"{option} {path} cannot be written: {e.strerror}") from None
