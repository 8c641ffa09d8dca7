"""Model bundles: a folder of ONNX graphs, a tokenizer and a manifest that the runtime loads.

Where bundles live: ``$UAD_LITE_BUNDLE`` names the default bundle folder outright; otherwise it is
``$UAD_LITE_HOME/bundles/<DEFAULT_BUNDLE>`` with ``$UAD_LITE_HOME`` defaulting to
``$XDG_CACHE_HOME/uad-lite`` (``~/.cache/uad-lite``). ``uad-lite bundle build`` or ``bundle pull`` writes it
there; any other folder can be passed to :func:`uad_lite.load`.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import hashlib
import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from .atomic import write_atomic
from .errors import BundleError, BundleVerificationError, ConfigError

FORMAT = "uad-lite-bundle"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
DEFAULT_BUNDLE = "uad-dinov2s-minilm"
REQUIRED_SECTIONS = ("preprocess", "backbone", "head", "text_encoder", "files")
SHA256 = re.compile(r"[0-9a-f]{64}")
MAX_TEXT_SIZE = 1 << 16  # the largest text embedding width or token count a manifest may name
# The files each section names: (section, key, required). Every one must be listed under "files".
FILE_ROLES = (("backbone", "file", True), ("backbone", "pos_embed", True), ("backbone", "int8_file", False),
              ("head", "stem", True), ("head", "query", True))
TEXT_ENCODER_FILES = {"onnx": ("file", "tokenizer"), "openai": ()}
# The keys a text encoder section may hold. A bundle is data: it names no host and no credential (an
# OpenAI-compatible server is the user's choice, ``$OPENAI_BASE_URL``, never the bundle's).
TEXT_ENCODER_KEYS = {"onnx": {"kind", "name", "file", "tokenizer", "dim", "max_length", "normalize", "provenance"},
                     "openai": {"kind", "name", "model", "dimensions", "dim", "provenance"}}
# The graphs of a bundle, (section, key): each is checked to keep no weights in files outside itself.
GRAPH_ROLES = (("backbone", "file"), ("backbone", "int8_file"), ("head", "stem"), ("head", "query"),
               ("text_encoder", "file"))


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
    links_within: Path | None = None  # where its symbolic links may point (default: the folder itself)

    @classmethod
    def open(cls, path: str | os.PathLike | None = None, links_within: str | os.PathLike | None = None) -> "Bundle":
        """Open a bundle (the default one when `path` is None), checking the manifest's shape, that every
        file it lists stays inside the folder (or, for links, `links_within`: a Hugging Face snapshot's
        files link to its repository's blobs), and their sizes.

        Each file the runtime loads is hashed as it is read (:meth:`read`); :meth:`verify` hashes them all.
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
        version = manifest.get("format_version")
        if not _is_count(version):
            raise BundleError(f"{manifest_path}: format_version must be an integer, got {version!r}")
        if version != FORMAT_VERSION:
            raise BundleError(f"bundle format version {version} is not supported "
                              f"(this uad-lite reads version {FORMAT_VERSION}); rebuild the bundle")
        bundle = cls(folder, manifest, Path(links_within) if links_within is not None else None)
        bundle._check_manifest()
        problems = bundle._problems(hash_files=False)
        if problems:
            raise BundleVerificationError(f"bundle {folder} is damaged: " + "; ".join(problems))
        return bundle

    def file(self, name: str) -> Path:
        """Path of a file listed in the manifest, confined to the bundle folder.

        A name must be a plain file name; a symbolic link must stay inside the folder.
        """
        if not isinstance(name, str) or name not in self.manifest["files"]:
            raise BundleError(f"bundle {self.path} lists no file {name!r}")
        if name in ("", ".", "..") or any(c in name for c in "/\\\0"):
            raise BundleError(f"bundle {self.path} names a file outside its folder: {name!r}")
        path = self.path / name
        target = path.resolve()
        if target.parent != self.path.resolve() and not (
                self.links_within is not None and target.is_relative_to(self.links_within.resolve())):
            raise BundleError(f"bundle {self.path}: {name} is a link to a file outside the bundle")
        return path

    def read(self, name: str) -> bytes:
        """The bytes of a listed file, once its size and sha256 match the manifest's.

        The runtime loads every graph and table through here, so what it runs is what was hashed. A match
        is remembered (:meth:`is_verified`) against the file's identity as it was before the read.
        """
        path = self.file(name)
        try:
            before = _identity(path)
            data = path.read_bytes()
        except OSError as e:
            raise BundleVerificationError(f"bundle {self.path}: cannot read {name}: {e.strerror}") from None
        meta = self.manifest["files"][name]
        if len(data) != meta["bytes"] or hashlib.sha256(data).hexdigest() != meta["sha256"]:
            raise BundleVerificationError(f"bundle {self.path}: {name} does not match its size and sha256 in the "
                                          f"manifest (damaged or altered); rebuild the bundle")
        with contextlib.suppress(OSError):  # a read-only cache only costs the next process a hash
            write_atomic(_stamp_path(path), f"{meta['sha256']} {before}")
        return data

    def is_verified(self, name: str) -> bool:
        """Whether a listed file is unchanged since :meth:`read` found it matching the manifest's sha256:
        the same device, inode, size, modification and change time (any write to the file, or a file put
        in its place, changes its change time, which no user call can set back)."""
        path = self.file(name)
        try:
            return _stamp_path(path).read_text() == f"{self.manifest['files'][name]['sha256']} {_identity(path)}"
        except OSError:
            return False

    def verify(self) -> None:
        """Check every file's size and sha256 against the manifest, and that no graph refers to a file
        outside itself; raise on any mismatch."""
        problems = self._problems(hash_files=True)
        if problems:
            raise BundleVerificationError(f"bundle {self.path} failed verification: " + "; ".join(problems))
        for name in self.graph_files():
            self._check_graph(name, self.file(name).read_bytes())

    def graph_files(self) -> list[str]:
        """The files the manifest names as ONNX graphs."""
        return [self.manifest[section][key] for section, key in GRAPH_ROLES if key in self.manifest[section]
                and (section, self.manifest[section].get("kind")) != ("text_encoder", "openai")]

    def read_graph(self, name: str) -> bytes:
        """The bytes of a listed ONNX graph (:meth:`read`), refused if any of its tensors is stored outside
        it: onnxruntime would read such a file from wherever the graph says (the working folder, ...)."""
        data = self.read(name)
        self._check_graph(name, data)
        return data

    def _check_graph(self, name: str, data: bytes) -> None:
        import onnx

        try:
            model = onnx.ModelProto.FromString(data)
        except Exception as e:  # protobuf's DecodeError, and whatever onnx raises on a damaged graph
            raise BundleVerificationError(f"bundle {self.path}: {name} is not an ONNX graph ({type(e).__name__})") from None
        if any(tensor.data_location == onnx.TensorProto.EXTERNAL or tensor.external_data
               for tensor in _tensors(model.graph)):
            raise BundleVerificationError(f"bundle {self.path}: {name} keeps tensors in files outside itself; a "
                                          "bundle's graphs must hold their own weights")

    def _check_manifest(self) -> None:
        """Raise BundleError unless every section has the shape the runtime reads."""
        from . import posembed
        from .preprocess import Preprocess

        m, where = self.manifest, f"bundle manifest {self.path / MANIFEST}"
        missing = [k for k in REQUIRED_SECTIONS if k not in m]
        if missing:
            raise BundleError(f"{where} lacks {', '.join(missing)}")
        not_tables = [k for k in REQUIRED_SECTIONS if not isinstance(m[k], dict)]
        if not_tables:
            raise BundleError(f"{where}: {', '.join(not_tables)} must be a table (a JSON object)")
        for name, meta in m["files"].items():
            if not (isinstance(meta, dict) and _is_count(meta.get("bytes"))
                    and isinstance(meta.get("sha256"), str) and SHA256.fullmatch(meta["sha256"])):
                raise BundleError(f"{where}: files[{name!r}] must give its size (\"bytes\") and sha256")
            self.file(name)
        try:
            Preprocess.from_dict(m["preprocess"])
        except ConfigError as e:
            raise BundleError(f"{where}: bad preprocess section: {e}") from None
        kind = m["text_encoder"].get("kind")
        if not isinstance(kind, str) or kind not in TEXT_ENCODER_FILES:
            raise BundleError(f"{where} names an unknown text encoder kind {kind!r}")
        extra = sorted(set(m["text_encoder"]) - TEXT_ENCODER_KEYS[kind])
        if extra:
            raise BundleError(f"{where}: text_encoder has key(s) {', '.join(map(repr, extra))} that a {kind} text "
                              f"encoder does not take (a bundle names no server or credential)")
        if kind == "openai" and not (isinstance(m["text_encoder"].get("model"), str)
                                     and _is_count(m["text_encoder"].get("dim"), least=1)
                                     and m["text_encoder"].get("dimensions") in (None, m["text_encoder"]["dim"])):
            raise BundleError(f"{where}: an openai text encoder needs model (a name), dim (a positive integer) and "
                              "dimensions equal to dim or null")
        roles = FILE_ROLES + tuple(("text_encoder", key, True) for key in TEXT_ENCODER_FILES[kind])
        for section, key, required in roles:
            if key in m[section] or required:
                name = m[section].get(key)
                if not isinstance(name, str) or name not in m["files"]:
                    raise BundleError(f"{where}: {section}.{key} names {name!r}, which is not among its files")
        if m["backbone"].get("pos_interpolation") not in posembed.MODES:
            raise BundleError(f"{where}: backbone.pos_interpolation must be one of {', '.join(posembed.MODES)}")
        if kind == "onnx" and not all(_is_count(m["text_encoder"].get(k, 1), least=1) and m["text_encoder"].get(k, 1)
                                      <= MAX_TEXT_SIZE for k in ("dim", "max_length")):
            raise BundleError(f"{where}: text_encoder.dim and max_length must be positive integers")

    def _problems(self, hash_files: bool) -> list[str]:
        problems = []
        for name, meta in self.manifest["files"].items():
            path = self.file(name)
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
    """Yield an empty folder beside `out` to fill; if the block succeeds it becomes `out`, else it is removed:
    a failed or killed build or pull leaves what was there before.

    Only a bundle is replaced (anything else at `out` is refused, untouched), and in one step where the
    system can swap two folders (Linux); what killed writers left beside `out` is removed first.
    """
    out = Path(out)
    if out.is_symlink() or (out.exists() and not (out / MANIFEST).is_file()):
        raise BundleError(f"{out} exists and is not a bundle: not replacing it (remove it, or choose another --out)")
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
        if not out.exists():
            tmp.rename(out)
        elif not _exchange(tmp, out):  # no atomic swap here: two renames
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # after a swap, the previous bundle


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where the system cannot."""
    import ctypes

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    if ctypes.get_errno() in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(ctypes.get_errno(), f"cannot swap {a} and {b}: {os.strerror(ctypes.get_errno())}")


def _remove_leftovers(out: Path) -> None:
    """Remove the ``.NAME.partial-PID`` and ``.NAME.old-PID`` folders of writers that are no longer running
    (an old bundle whose writer died before putting the new one in its place goes back to `out`)."""
    for leftover in sorted(out.parent.glob(f".{glob.escape(out.name)}.*-*")):
        kind, _, pid = leftover.name[len(out.name) + 2:].rpartition("-")
        if kind in ("partial", "old") and pid.isdigit() and not _is_running(int(pid)):
            if kind == "old" and not out.exists() and (leftover / MANIFEST).is_file():
                leftover.rename(out)
            else:
                shutil.rmtree(leftover, ignore_errors=True)


def _is_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _tensors(graph):
    """Every tensor of an ONNX graph: its initializers and those of its nodes' attributes, subgraphs included."""
    yield from graph.initializer
    for sparse in graph.sparse_initializer:
        yield sparse.values
        yield sparse.indices
    for node in graph.node:
        for attribute in node.attribute:
            if attribute.HasField("t"):
                yield attribute.t
            yield from attribute.tensors
            for sub in ([attribute.g] if attribute.HasField("g") else []) + list(attribute.graphs):
                yield from _tensors(sub)


def _identity(path: Path) -> str:
    st = path.stat()
    return f"{st.st_dev}:{st.st_ino}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}"


def _stamp_path(path: Path) -> Path:
    """Where :meth:`Bundle.read` remembers that the file at `path` matched its manifest."""
    return home() / "verified" / hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:32]


def _is_count(value, least: int = 0) -> bool:
    """A JSON integer >= `least` (not a bool, not a string of digits)."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= least
