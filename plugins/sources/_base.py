"""What the built-in asset sources share: finding a package's files without importing it."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from uad_lite.annotate.assets import Asset
from uad_lite.errors import ConfigError
from uad_lite.weights import package_folder


class PackageSource:
    """Assets read from the files of an installed registry package (never imported: several of these
    packages pin dependencies that conflict with this project's, so they are installed ``--no-deps``)."""

    name = ""
    package = ""        # import name, located with uad_lite.weights.package_folder
    distribution = ""   # pip name
    licence = ""
    description = ""

    def __init__(self, **options):
        if options:
            raise ConfigError(f"source {self.name} takes no options (got {', '.join(options)})")

    def unavailable(self) -> str | None:
        if package_folder(self.package) is None:
            return f"package {self.distribution} is not installed (pip install --no-deps {self.distribution})"
        return None

    @property
    def root(self) -> Path:
        folder = package_folder(self.package)
        if folder is None:
            raise ConfigError(self.unavailable() or f"cannot locate {self.package}")
        return folder

    def version(self) -> str:
        try:
            return importlib.metadata.version(self.distribution)
        except importlib.metadata.PackageNotFoundError:
            return "unknown"

    def asset(self, name: str, category: str, rel: str, **fields) -> Asset:
        """An asset whose model is `rel` under the package folder."""
        path = self.root / rel
        fields.setdefault("licence", self.licence)
        return Asset(id=f"{self.name}/{name}", category=category, source=self.name,
                     origin=f"{self.distribution}=={self.version()} (PyPI): {self.package}/{rel}",
                     model=str(path), **fields)

    def assets(self) -> list[Asset]:
        raise NotImplementedError
