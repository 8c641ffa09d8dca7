"""Model bundles: a folder of ONNX graphs, a tokenizer and a manifest that the runtime loads.

Where bundles live: ``$UAD_LITE_BUNDLE`` names the default bundle folder outright; otherwise it is
``$UAD_LITE_HOME/bundles/<DEFAULT_BUNDLE>`` with ``$UAD_LITE_HOME`` defaulting to
``$XDG_CACHE_HOME/uad-lite`` (``~/.cache/uad-lite``). ``uad-lite bundle build`` or ``bundle pull`` writes it
there; any other folder can be passed to :func:`uad_lite.load`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from .errors import BundleError, BundleVerificationError

FORMAT = "uad-lite-bundle"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
DEFAULT_BUNDLE = "uad-dinov2s-minilm"
REQUIRED_SECTIONS = ("preprocess", "backbone", "head", "text_encoder", "files")


def home() -> Path:
    """Folder for uad-lite's caches and bundles: ``$UAD_LITE_HOME``, else ``$XDG_CACHE_HOME/uad-lite``,
    else ``~/.cache/uad-lite``."""
    if os.environ.get("UAD_LITE_HOME"):
        return Path(os.environ["UAD_LITE_HOME"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "uad-lite"


def default_bundle_path() -> Path:
    """Folder of the default bundle (``$UAD_LITE_BUNDLE`` if set)."""
    override = os.environ.get("UAD_LITE_BUNDLE")
    return Path(override) if override else home() / "bundles" / DEFAULT_BUNDLE


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


@dataclass
class Bundle:
    """An opened bundle folder and its manifest."""

    path: Path
    manifest: dict

    @classmethod
    def open(cls, path: str | os.PathLike | None = None) -> "Bundle":
        """Open a bundle (the default one when `path` is None), checking the manifest and file sizes.

        A full sha256 check is :meth:`verify`; sizes alone catch missing and truncated files cheaply.
        """
        folder = Path(path) if path is not None else default_bundle_path()
        hint = "" if path is not None else (": make it with `uad-lite bundle build` (no torch needed) or "
                                            "`uad-lite bundle pull hf://OWNER/NAME`, or set UAD_LITE_BUNDLE")
        if not folder.is_dir():
            raise BundleError(f"no bundle at {folder}{hint}")
        manifest_path = folder / MANIFEST
        if not manifest_path.is_file():
            raise BundleError(f"{folder} is not a bundle: {MANIFEST} is missing")
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise BundleError(f"unreadable bundle manifest {manifest_path}: {e}") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise BundleError(f"{manifest_path} is not a {FORMAT} manifest")
        if manifest.get("format_version") != FORMAT_VERSION:
            raise BundleError(
                f"bundle format version {manifest.get('format_version')} is not supported "
                f"(this uad-lite reads version {FORMAT_VERSION}); rebuild the bundle")
        missing = [k for k in REQUIRED_SECTIONS if k not in manifest]
        if missing:
            raise BundleError(f"bundle manifest {manifest_path} lacks {', '.join(missing)}")
        bundle = cls(folder, manifest)
        problems = bundle._problems(hash_files=False)
        if problems:
            raise BundleVerificationError(f"bundle {folder} is damaged: " + "; ".join(problems))
        return bundle

    def file(self, name: str) -> Path:
        """Path of a file listed in the manifest."""
        if name not in self.manifest["files"]:
            raise BundleError(f"bundle {self.path} lists no file {name!r}")
        return self.path / name

    def verify(self) -> None:
        """Check every file's size and sha256 against the manifest; raise on any mismatch."""
        problems = self._problems(hash_files=True)
        if problems:
            raise BundleVerificationError(f"bundle {self.path} failed verification: " + "; ".join(problems))

    def _problems(self, hash_files: bool) -> list[str]:
        problems = []
        for name, meta in self.manifest["files"].items():
            path = self.path / name
            if not path.is_file():
                problems.append(f"{name} is missing")
            elif path.stat().st_size != meta["bytes"]:
                problems.append(f"{name} has {path.stat().st_size} bytes, expected {meta['bytes']} (truncated?)")
            elif hash_files and sha256_file(path) != meta["sha256"]:
                problems.append(f"{name} sha256 does not match the manifest (altered)")
        return problems

    @property
    def name(self) -> str:
        return self.manifest.get("name", self.path.name)


@contextlib.contextmanager
def replace_folder(out: Path):
    """Yield an empty folder beside `out` to fill; if the block succeeds it becomes `out` (replacing
    what was there), else it is removed: a killed or failed write leaves no half folder."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
