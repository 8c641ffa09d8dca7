"""Files that are either absent, their old version, or complete: written to a temporary file beside the
target, synced, then renamed onto it. Every part of uad-lite that writes results goes through here.

>>> with atomic_path("runs/chart.png") as tmp:
...     fig.savefig(tmp, format="png")
>>> write_json("runs/results.json", {"success_rate": 0.8})
"""

from __future__ import annotations

import json
import os
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside `path` (its folder is made); when the block ends it is synced and renamed onto
    `path`, or removed if the block raised.

    A link at `path` is replaced, never written through. The temporary name is hidden and ends in ``.tmp`` (``.NAME.PID-XXXXXXXX.tmp``), so no glob for the real
    files matches a leftover of a killed process; writers that pick a format by the suffix need it named
    (``savefig(tmp, format="png")``, ``image.save(tmp, format="GIF")``, ``np.save`` to an open file).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    # Made here, new (never a link or a file someone put there first): the writer fills this very file.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o666))
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write text (UTF-8) or bytes to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)


def write_json(path: str | os.PathLike, obj, indent: int | None = 1) -> None:
    """Write `obj` as JSON to `path` atomically."""
    write_atomic(path, json.dumps(obj, indent=indent))
