"""Published bundles: ``hf://owner/name[@revision]`` on the Hugging Face Hub, or any HTTP(S) folder.

A published bundle is the bundle folder itself (``manifest.json`` beside the files it lists). Every file
is checked against the manifest's size and sha256 before the bundle is used:

- ``hf://`` bundles are fetched with ``huggingface_hub`` into its cache (``$HF_HOME``, ``$HF_HUB_CACHE``;
  ``$HF_HUB_OFFLINE=1`` uses what is cached, ``$HF_TOKEN`` for private repositories) and used from there;
  each file is hashed when it is first loaded, then again only if it changes (:meth:`Bundle.is_verified`).
- URL bundles are downloaded into a folder (:func:`pull`; :func:`open_bundle` keeps them under
  ``$UAD_LITE_HOME/bundles/remote``) that appears only once every file matches.
"""

from __future__ import annotations

import hashlib
import http.client
import json
import logging
import os
import re
import shutil
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from .bundle import (FORMAT, FORMAT_VERSION, MANIFEST, Bundle, default_bundle_path, home, replace_folder,
                     sha256_file)
from .errors import BundleError, BundleVerificationError

log = logging.getLogger(__name__)

HF_PREFIX = "hf://"
URL_PREFIXES = ("http://", "https://")
HF_REPO = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*/[A-Za-z0-9][A-Za-z0-9._-]*$")
MAX_MANIFEST_BYTES = 4 << 20
TIMEOUT = 60.0              # the longest wait for any one read
MIN_BYTES_PER_SECOND = 100_000  # a file must arrive within TIMEOUT + its size at this rate (no endless trickle)
CHUNK = 1 << 20


def is_remote(spec) -> bool:
    return isinstance(spec, str) and spec.startswith((HF_PREFIX, *URL_PREFIXES))


def open_bundle(spec: str | os.PathLike | None = None) -> Bundle:
    """Open a bundle given as a folder, ``hf://owner/name[@revision]`` or a URL; None is the default bundle
    (``$UAD_LITE_BUNDLE`` may be any of these)."""
    if spec is None and is_remote(os.environ.get("UAD_LITE_BUNDLE")):
        spec = os.environ["UAD_LITE_BUNDLE"]
    if isinstance(spec, str) and spec.startswith(HF_PREFIX):
        return hf_snapshot(spec)
    if isinstance(spec, str) and spec.startswith(URL_PREFIXES):
        folder = home() / "bundles" / "remote" / hashlib.sha256(spec.encode()).hexdigest()[:16]
        return Bundle.open(folder) if (folder / MANIFEST).is_file() else pull(spec, folder)
    return Bundle.open(spec)


def pull(source: str, out: str | os.PathLike | None = None, force: bool = False) -> Bundle:
    """Fetch a published bundle into the folder `out` (default: the default bundle's), every file checked.

    The folder appears only once every file matches the manifest; an existing one is replaced only
    with `force`.
    """
    out = Path(out) if out is not None else default_bundle_path()
    if out.exists() and not force:
        raise BundleError(f"{out} exists; pass --force to replace it")
    if source.startswith(HF_PREFIX):
        snapshot = hf_snapshot(source)
        with replace_folder(out) as tmp:
            for name in [MANIFEST, *snapshot.manifest["files"]]:
                shutil.copyfile(snapshot.path / name, tmp / name)
            Bundle.open(tmp).verify()
    elif source.startswith(URL_PREFIXES):
        with replace_folder(out) as tmp:
            _download_folder(source, tmp)
    else:
        raise BundleError(f"cannot pull {source!r}: give hf://owner/name[@revision] or an http(s) URL")
    log.info("bundle %s written to %s", source, out)
    return Bundle.open(out)


# -- the Hugging Face Hub -----------------------------------------------------------------------------------------

def hf_snapshot(spec: str) -> Bundle:
    """Fetch ``hf://owner/name[@revision]`` (the manifest, then the files it lists, all from the
    manifest's commit) into the Hugging Face cache and open it there (sizes checked, not hashes)."""
    repo, _, revision = spec[len(HF_PREFIX):].partition("@")
    if not HF_REPO.match(repo):
        raise BundleError(f"{spec!r} is not hf://owner/name[@revision]")
    manifest_path = Path(_hf_download(spec, repo, MANIFEST, revision or None))
    folder, commit = manifest_path.parent, manifest_path.parent.name
    try:
        names = list(json.loads(manifest_path.read_text())["files"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise BundleError(f"{spec}: unreadable {MANIFEST}: {e}") from None
    for name in names:
        _check_name(name, spec)
        _hf_download(spec, repo, name, commit)
    return Bundle.open(folder, links_within=folder.parent.parent)  # snapshots/COMMIT -> the repository's cache


def _hf_download(spec: str, repo: str, filename: str, revision: str | None) -> str:
    from huggingface_hub import hf_hub_download

    try:
        return hf_hub_download(repo, filename, revision=revision)
    except Exception as e:  # network, HTTP, offline-and-not-cached, consistency errors of huggingface_hub
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise BundleError(f"cannot fetch {filename} of {spec} from the Hugging Face Hub: {first}") from None


# -- plain HTTP(S) ------------------------------------------------------------------------------------------------

def _download_folder(url: str, dest: Path) -> None:
    base = url.removesuffix(MANIFEST)
    base = base if base.endswith("/") else base + "/"
    raw = _get(base + MANIFEST, dest / MANIFEST, limit=MAX_MANIFEST_BYTES)
    try:
        manifest = json.loads(raw.read_text())
        files = manifest["files"]
        sizes = {name: (int(meta["bytes"]), str(meta["sha256"])) for name, meta in files.items()}
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise BundleError(f"{base}{MANIFEST} is not a bundle manifest: {e!r}") from None
    if manifest.get("format") != FORMAT or manifest.get("format_version") != FORMAT_VERSION:
        raise BundleError(f"{base}{MANIFEST} is not a {FORMAT} manifest of version {FORMAT_VERSION}")
    total = sum(size for size, _ in sizes.values())
    log.info("downloading %d files (%.1f MB) from %s ...", len(sizes), total / 1e6, base)
    for name, (size, sha256) in sizes.items():
        _check_name(name, url)
        path = _get(base + urllib.parse.quote(name), dest / name, limit=size)
        if path.stat().st_size != size:
            raise BundleVerificationError(f"{name} from {base} has {path.stat().st_size} bytes, expected {size} "
                                          "(truncated download)")
        if sha256_file(path) != sha256:
            raise BundleVerificationError(f"{name} from {base}: sha256 does not match the manifest (altered)")
    Bundle.open(dest)


class _SameOrigin(urllib.request.HTTPRedirectHandler):
    """Follows a redirect only to the same scheme, host and port: a bundle's files come from where it is."""

    def redirect_request(self, req, fp, code, msg, headers, newurl):
        old, new = urllib.parse.urlsplit(req.full_url), urllib.parse.urlsplit(urllib.parse.urljoin(req.full_url, newurl))
        if (old.scheme, old.netloc) != (new.scheme, new.netloc):
            raise BundleError(f"{req.full_url} redirects to {new.scheme}://{new.netloc}, another origin: not followed")
        return super().redirect_request(req, fp, code, msg, headers, newurl)


_OPENER = urllib.request.build_opener(_SameOrigin)


def _get(url: str, path: Path, limit: int) -> Path:
    """Stream `url` into `path`, refusing more than `limit` bytes, or taking longer than TIMEOUT plus
    `limit` at MIN_BYTES_PER_SECOND."""
    received = 0
    deadline = time.monotonic() + TIMEOUT + limit / MIN_BYTES_PER_SECOND
    try:
        with _OPENER.open(url, timeout=TIMEOUT) as response, open(path, "wb") as f:
            while block := response.read1(CHUNK):  # read1: whatever has arrived, so the deadline is checked
                received += len(block)
                if received > limit:
                    raise BundleVerificationError(f"{url} is longer than the manifest says ({limit} bytes)")
                if time.monotonic() > deadline:
                    raise BundleError(f"cannot download {url}: too slow ({received} bytes in "
                                      f"{TIMEOUT + limit / MIN_BYTES_PER_SECOND:.0f} s)")
                f.write(block)
    except urllib.error.HTTPError as e:
        raise BundleError(f"cannot download {url}: HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, http.client.HTTPException, OSError, ValueError) as e:  # refused, timed out, cut off
        reason = getattr(e, "reason", None) or e
        raise BundleError(f"cannot download {url}: {reason} (after {received} bytes)") from None
    return path


def _check_name(name: str, source: str) -> None:
    """Manifest entries are plain file names: nothing that could land outside the bundle folder."""
    if not isinstance(name, str) or name in ("", ".", "..") or name != Path(name).name or "\\" in name:
        raise BundleError(f"{source}: the manifest lists an unsafe file name {name!r}")
