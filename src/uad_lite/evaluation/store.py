"""A report folder that makes a run resumable: finished items survive a killed run.

- ``run.json``: what is evaluated (dataset, protocol, model, methods); a rerun into the same folder
  resumes only if it evaluates the same thing.
- ``items.jsonl``: one line per finished item, appended and synced as each item finishes (a line cut
  short by a kill is dropped on the next start).
- ``maps/<index>.npz``: image, ground truth and every method's map for the items drawn for the figures.

Everything else the report writes goes through :func:`uad_lite.atomic.write_atomic` (a temp file, then a
rename).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..errors import ConfigError

RUN, ITEMS, MAPS = "run.json", "items.jsonl", "maps"


class MemoryStore:
    """No folder: results live for one run (``uad-lite eval`` without ``--report``)."""

    def __init__(self):
        self.records: dict[str, dict] = {}
        self.figures: dict[int, dict] = {}

    def add(self, record: dict) -> None:
        self.records[record["id"]] = record

    def save_maps(self, index: int, arrays: dict[str, np.ndarray]) -> None:
        self.figures[index] = arrays

    def load_maps(self, index: int) -> dict[str, np.ndarray] | None:
        return self.figures.get(index)


class ResultStore(MemoryStore):
    """Results kept in a report folder, resumed when the same run is started again."""

    def __init__(self, folder: str | os.PathLike, run: dict, restart: bool = False):
        super().__init__()
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise ConfigError(f"--report {self.folder} is a file, not a folder")
        run_file = self.folder / RUN
        if restart:
            for name in (RUN, ITEMS):
                (self.folder / name).unlink(missing_ok=True)
            shutil.rmtree(self.folder / MAPS, ignore_errors=True)
        elif run_file.is_file():
            try:
                previous = json.loads(run_file.read_text())
            except (OSError, json.JSONDecodeError):
                previous = None
            if previous != run:
                keys = sorted(k for k in set(run) | set(previous or {}) if (previous or {}).get(k) != run.get(k))
                raise ConfigError(f"{self.folder} holds results of a different run (differs in "
                                  f"{', '.join(keys) or 'run.json'}): pass --restart to discard them, "
                                  "or choose another --report folder")
        write_atomic(run_file, json.dumps(run, indent=2) + "\n")
        self._load_items()

    def _load_items(self) -> None:
        path = self.folder / ITEMS
        if not path.is_file():
            return
        data = path.read_bytes()
        complete = data[: data.rfind(b"\n") + 1]
        if len(complete) != len(data):  # the last line was cut short: drop it before appending again
            write_atomic(path, complete)
        for line in complete.decode().splitlines():
            if line.strip():
                record = json.loads(line)
                self.records[record["id"]] = record

    def add(self, record: dict) -> None:
        with open(self.folder / ITEMS, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
        super().add(record)

    def _maps_path(self, index: int) -> Path:
        return self.folder / MAPS / f"{index:06d}.npz"

    def save_maps(self, index: int, arrays: dict[str, np.ndarray]) -> None:
        import io

        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        write_atomic(self._maps_path(index), buffer.getvalue())

    def load_maps(self, index: int) -> dict[str, np.ndarray] | None:
        path = self._maps_path(index)
        if not path.is_file():
            return None
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
