"""What the built-in asset sources share: finding a package's files without importing it."""

from __future__ import annotations

import importlib.metadata
import importlib.util
from pathlib import Path

from uad_lite.annotate.assets import Asset
from uad_lite.errors import ConfigError


class PackageSource:
    """Assets read from the files of an installed registry package (never imported: several of these
    packages pin dependencies that conflict with this project's, so they are installed ``--no-deps``)."""

    name = ""
    package = ""        # import name, located with importlib.util.find_spec
    distribution = ""   # pip name
    licence = ""
    description = ""

    def __init__(self, **options):
        if options:
            raise ConfigError(f"source {self.name} takes no options (got {', '.join(options)})")

    def unavailable(self) -> str | None:
        if importlib.util.find_spec(self.package) is None:
            return f"package {self.distribution} is not installed (pip install --no-deps {self.distribution})"
        return None

    @property
    def root(self) -> Path:
        spec = importlib.util.find_spec(self.package)
        if spec is None or not spec.submodule_search_locations:
            raise ConfigError(self.unavailable() or f"cannot locate {self.package}")
        return Path(list(spec.submodule_search_locations)[0])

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
