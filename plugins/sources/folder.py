"""``folder``: your own meshes (OBJ, GLB/glTF, STL, PLY, OFF ... whatever trimesh reads).

Layout under ``path``:

- ``CATEGORY/NAME.obj``: one object per file; its category is the folder name (or the ``category``
  option). A GLB/glTF whose nodes are named after parts ("handle", "lid") keeps them as parts.
- ``CATEGORY/NAME/*.obj``: one object made of several files, each a part named after its file stem
  (``mug/cup_03/body.obj``, ``mug/cup_03/handle.obj``).
- An optional ``NAME.json`` beside a file or inside an object folder overrides ``category``,
  ``licence``, ``origin`` and ``scale`` (a number or [x, y, z]).
"""

from __future__ import annotations

import json
from pathlib import Path

from uad_lite.annotate.assets import Asset, humanize
from uad_lite.annotate.scene import MESH_SUFFIXES
from uad_lite.errors import ConfigError


class FolderSource:
    name = "folder"
    description = "your own mesh files, one folder per category"

    def __init__(self, path: str | None = None, category: str | None = None, licence: str = "unknown (user-supplied)",
                 scale: float = 1.0):
        if not path:
            raise ConfigError("source folder needs --source-option path=DIR")
        self.path, self.category, self.licence, self.scale = Path(path).expanduser(), category, licence, float(scale)

    def unavailable(self) -> str | None:
        return None if self.path.is_dir() else f"folder {self.path} does not exist"

    def assets(self) -> list[Asset]:
        if not self.path.is_dir():
            raise ConfigError(f"folder {self.path} does not exist")
        out = []
        for entry in sorted(self.path.rglob("*")):
            if entry.is_file() and entry.suffix.lower() in MESH_SUFFIXES and not _in_object_folder(entry):
                out.append(self._asset(entry, (entry,), ()))
            elif entry.is_dir() and _is_object_folder(entry):
                files = sorted(f for f in entry.iterdir() if f.suffix.lower() in MESH_SUFFIXES)
                out.append(self._asset(entry, tuple(files), tuple(f.stem for f in files)))
        return out

    def _asset(self, entry: Path, files: tuple[Path, ...], parts: tuple[str, ...]) -> Asset:
        rel = entry.relative_to(self.path)
        sidecar = entry.with_suffix(".json") if entry.is_file() else entry / f"{entry.name}.json"
        meta = {}
        if sidecar.is_file():
            try:
                meta = json.loads(sidecar.read_text())
            except ValueError as e:
                raise ConfigError(f"{sidecar} is not valid JSON: {e}") from None
        folder = rel.parent
        category = meta.get("category") or self.category or (humanize(folder.name) if folder.name else humanize(entry.stem))
        scale = meta.get("scale", self.scale)
        scale = tuple(float(s) for s in (scale if isinstance(scale, list) else [scale] * 3))
        return Asset(id=f"folder/{rel.with_suffix('') if entry.is_file() else rel}".replace("\\", "/"),
                     category=category, source=self.name, licence=meta.get("licence", self.licence),
                     origin=meta.get("origin", f"file {entry}"), model=str(files[0]), kind="meshes",
                     meshes=tuple(str(f) for f in files), mesh_parts=parts, scale=scale)


def _is_object_folder(folder: Path) -> bool:
    """A folder of mesh files only (no subfolders of meshes): one object made of parts."""
    meshes = [f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in MESH_SUFFIXES]
    return len(meshes) > 1 and not any(p.is_dir() for p in folder.iterdir())


def _in_object_folder(file: Path) -> bool:
    return _is_object_folder(file.parent)
