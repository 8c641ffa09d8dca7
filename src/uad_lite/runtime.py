"""The ONNX runtime: load a bundle once, compute image features once per image, answer queries cheaply."""

from __future__ import annotations

import io
import os
import threading
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Sequence, overload

import numpy as np
from PIL import Image

from . import posembed
from .bundle import Bundle
from .errors import BundleError, ConfigError
from .image import BAND_PIXELS, ImageLike, load_image
from .maps import AffordanceMap
from .preprocess import Preprocess
from .sessions import check_num_threads, default_num_threads, resolve_providers, session_of_bundle_file
from .text import TextEncoder, check_instruction, check_instructions, text_encoder_from_manifest

TEXT_CACHE_SIZE = 4096
TEXT_BATCH = 64             # instructions encoded per text encoder call (bounds its memory)
POSITION_CACHE_SIZE = 64    # position tables kept, one per patch grid
PRECISIONS = ("fp32", "int8")
# Makes text encoders in the background: onnxruntime releases the GIL while it loads a graph.
_LOADER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="uad-lite-loader")
# The inputs each graph of a bundle takes: a graph in the wrong role is refused when the bundle loads.
GRAPH_INPUTS = {"backbone": ("pixel_values", "pos_embed"), "stem": ("features",), "query": ("stem", "text"),
                "text": ("input_ids", "attention_mask")}


class LRU:
    """A thread-safe dict of at most `size` entries that forgets the least recently used first."""

    def __init__(self, size: int):
        self.size, self._items, self._lock = size, OrderedDict(), threading.Lock()

    def get(self, key):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
            return self._items.get(key)

    def put(self, key, value) -> None:
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        return len(self._items)


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (np.tanh(0.5 * x) + 1.0)  # overflow-free form of 1 / (1 + exp(-x))


def upsample_bilinear(grid: np.ndarray, height: int, width: int, out: np.ndarray | None = None) -> np.ndarray:
    """Bilinear resize of a float map to (height, width), like torch's ``align_corners=False``.

    Enlarging, the usual case, is written into `out` (a new float32 array if None) a band of rows at a time,
    so a huge output needs no temporary of its size; shrinking is Pillow's (antialiased) bilinear filter.
    """
    grid = np.asarray(grid, np.float32)
    if height < grid.shape[0] or width < grid.shape[1]:
        shrunk = Image.fromarray(np.ascontiguousarray(grid), mode="F").resize((width, height), Image.BILINEAR)
        if out is None:
            return np.asarray(shrunk, np.float32)
        out[...] = np.asarray(shrunk, np.float32)
        return out
    out = np.empty((height, width), np.float32) if out is None else out
    x0, x1, wx = _taps(grid.shape[1], width)
    wide = grid[:, x0] * (1.0 - wx) + grid[:, x1] * wx      # rows x width: small
    y0, y1, wy = _taps(grid.shape[0], height)
    rows = max(1, BAND_PIXELS // width)
    for top in range(0, height, rows):
        band = slice(top, top + rows)
        w = wy[band, None]
        np.add(wide[y0[band]] * (1.0 - w), wide[y1[band]] * w, out=out[band])
    return out


def _taps(n_in: int, n_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Source indices and weight of linear interpolation from n_in to n_out samples (half-pixel centres)."""
    src = np.clip((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0, n_in - 1)
    lo = np.floor(src).astype(np.intp)
    return lo, np.minimum(lo + 1, n_in - 1), (src - lo).astype(np.float32)


@dataclass
class ImageFeatures:
    """What the backbone computed for one image: reused by every query on it."""

    image: np.ndarray      # H x W x 3 uint8, the input as given
    features: np.ndarray   # 1 x C x rows x cols, DINOv2 patch tokens (the bundle's backbone output)
    stem: np.ndarray       # 1 x F x rows x cols, the head's first convolution (text-independent)

    @property
    def grid(self) -> tuple[int, int]:
        return self.features.shape[2], self.features.shape[3]


class Model:
    """A loaded bundle: the backbone, the two halves of the FiLM head and the text encoder on onnxruntime.

    Use :func:`uad_lite.load` to get one; it is thread-safe and meant to be shared.
    """

    def __init__(self, bundle: Bundle, num_threads: int | None = None, precision: str = "fp32",
                 max_side: int | None = None, providers: str | Sequence[str] | None = None):
        self.bundle = bundle
        manifest = bundle.manifest
        self.num_threads = default_num_threads() if num_threads is None else check_num_threads(num_threads)
        self.precision = precision
        self.providers = resolve_providers(providers)
        self.preprocess = Preprocess.from_dict(manifest["preprocess"])
        if max_side is not None:
            self.preprocess = replace(self.preprocess, max_side=max_side)
        backbone = manifest["backbone"]
        if precision not in PRECISIONS:
            raise ConfigError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        if precision == "int8" and "int8_file" not in backbone:
            raise ConfigError(f"bundle {bundle.path} has no int8 backbone (rebuild it with int8 enabled)")
        self._backbone = self._session("backbone", backbone["int8_file" if precision == "int8" else "file"])
        self._pos_table = _position_table(bundle, backbone["pos_embed"])
        self._pos_mode = backbone["pos_interpolation"]
        head = manifest["head"]
        self._stem = self._session("stem", head["stem"])
        self._query = self._session("query", head["query"])
        self._text_encoder: Future | None = None  # made when first needed, see `text_encoder`
        self._pos_cache = LRU(POSITION_CACHE_SIZE)
        self._text_cache = LRU(TEXT_CACHE_SIZE)
        self._lock = threading.Lock()

    def _session(self, role: str, name: str):
        """A session of the bundle's graph `name`, refused unless it takes the inputs of its `role`."""
        graph = session_of_bundle_file(self.bundle, name, num_threads=self.num_threads, providers=self.providers)
        inputs = sorted(i.name for i in graph.get_inputs())
        if inputs != sorted(GRAPH_INPUTS[role]):
            raise BundleError(f"bundle {self.bundle.path}: {name} takes inputs {inputs}, the {role} graph takes "
                              f"{sorted(GRAPH_INPUTS[role])} (does the manifest name the right file?)")
        return graph

    @property
    def text_encoder(self) -> TextEncoder:
        """The bundle's instruction encoder (an ONNX session, or OpenAI's API), created when first needed."""
        return self._load_text_encoder().result()

    def _load_text_encoder(self) -> Future:
        """Start making the text encoder in the background (once), so that it loads while the backbone runs."""
        with self._lock:
            if self._text_encoder is None:
                self._text_encoder = _LOADER.submit(text_encoder_from_manifest, self.bundle,
                                                     lambda name: self._session("text", name))
            return self._text_encoder

    @property
    def session_providers(self) -> list[str]:
        """The execution providers the backbone's session runs on, as onnxruntime reports them: a provider asked
        for that could not start (CUDA without its libraries) is missing here, the CPU fallback taking over."""
        return self._backbone.get_providers()

    def __repr__(self) -> str:
        return (f"Model({self.bundle.name!r} at {self.bundle.path}, threads={self.num_threads}, {self.precision}, "
                f"{', '.join(self.providers)})")

    def _positions(self, rows: int, cols: int) -> np.ndarray:
        pos = self._pos_cache.get((rows, cols))
        if pos is None:
            pos = np.ascontiguousarray(posembed.interpolate(self._pos_table, rows, cols, self._pos_mode), np.float32)
            self._pos_cache.put((rows, cols), pos)
        return pos

    def features(self, image: ImageLike, preprocess: Preprocess | None = None) -> ImageFeatures:
        """Run the backbone and the head's text-independent first layer on an image.

        `preprocess` overrides the bundle's (e.g. a larger `max_side` for finer features).
        """
        rgb = load_image(image)
        preprocess = preprocess or self.preprocess
        x = preprocess(rgb)
        rows, cols = x.shape[2] // preprocess.patch_size, x.shape[3] // preprocess.patch_size
        (feats,) = self._backbone.run(None, {"pixel_values": x, "pos_embed": self._positions(rows, cols)})
        (stem,) = self._stem.run(None, {"features": feats})
        return ImageFeatures(rgb, feats, stem)

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        """(N, D) embeddings of instructions, each string encoded once per process (LRU cache)."""
        found = {t: v for t in dict.fromkeys(texts) if (v := self._text_cache.get(t)) is not None}
        missing = [t for t in dict.fromkeys(texts) if t not in found]
        for i in range(0, len(missing), TEXT_BATCH):
            batch = missing[i:i + TEXT_BATCH]
            for text, vec in zip(batch, self.text_encoder.encode(batch)):
                found[text] = vec
                self._text_cache.put(text, vec)
        return np.stack([found[t] for t in texts])

    def logits(self, feats: ImageFeatures, embeddings: np.ndarray) -> np.ndarray:
        """(N, rows, cols) patch-level logits for N instruction embeddings."""
        (out,) = self._query.run(None, {"stem": feats.stem, "text": np.ascontiguousarray(embeddings, np.float32)})
        return out[:, 0]

    def maps(self, feats: ImageFeatures, texts: Sequence[str]) -> np.ndarray:
        """(N, H, W) affordance in [0, 1] at the input image's resolution."""
        return self.maps_from_embeddings(feats, self.embed(texts))

    def maps_from_embeddings(self, feats: ImageFeatures, embeddings: np.ndarray) -> np.ndarray:
        h, w = feats.image.shape[:2]
        logits = self.logits(feats, embeddings)
        maps = np.empty((len(logits), h, w), np.float32)
        for grid, out in zip(logits, maps):
            upsample_bilinear(sigmoid(grid), h, w, out=out)
        return maps

    def affordance(self, image: ImageLike) -> "Affordance":
        """Set an image (runs the backbone once) and return an object to query it."""
        return Affordance(image, model=self)


def _position_table(bundle: Bundle, name: str) -> np.ndarray:
    """The pretrained position table (1 x tokens x C float), read without pickle."""
    try:
        table = np.load(io.BytesIO(bundle.read(name)), allow_pickle=False)
    except (ValueError, EOFError, OSError) as e:
        raise BundleError(f"bundle {bundle.path}: {name} is not a numpy table: {e}") from None
    if not isinstance(table, np.ndarray) or table.ndim != 3 or table.shape[0] != 1 or table.dtype.kind != "f":
        raise BundleError(f"bundle {bundle.path}: {name} is not a 1 x tokens x channels position table")
    return table


_MODELS: dict[tuple, Model] = {}
_MODELS_LOCK = threading.Lock()


def load(bundle: str | os.PathLike | None = None, num_threads: int | None = None, precision: str | None = None,
         max_side: int | None = None, providers: str | Sequence[str] | None = None) -> Model:
    """Load a bundle once per process and return the shared model.

    `bundle` is a folder, ``hf://owner/name[@revision]`` (a bundle published on the Hugging Face Hub,
    fetched into its cache and checked against the manifest's sha256 once), or None for the default
    bundle (``$UAD_LITE_BUNDLE``, which may also be an ``hf://`` address).
    `precision` is ``fp32`` (default; matches the torch model to 1e-4) or ``int8`` (the bundle's
    quantized backbone: faster, slightly different maps); ``$UAD_LITE_PRECISION`` sets the default.
    `max_side` overrides the bundle's cap on the image's longest side (pixels after upsampling), trading
    speed for detail. `providers` names onnxruntime execution providers (``"cuda"``, ``["coreml"]``,
    onnxruntime's own names; default ``$UAD_LITE_PROVIDERS``, else the CPU), the CPU always the fallback.
    """
    from .hub import open_bundle

    if num_threads is not None:
        check_num_threads(num_threads)
    opened = open_bundle(bundle)
    precision = precision or os.environ.get("UAD_LITE_PRECISION") or "fp32"
    resolved = tuple(resolve_providers(providers))
    key = (str(opened.path.resolve()), num_threads, precision, max_side, resolved)
    with _MODELS_LOCK:
        if key not in _MODELS:
            _MODELS[key] = Model(opened, num_threads=num_threads, precision=precision, max_side=max_side,
                                 providers=resolved)
        return _MODELS[key]


class Affordance:
    """An image ready for queries: ``Affordance(img).query("handle of the mug -- region to grasp")``.

    The backbone runs once, here; each :meth:`query` runs only the text encoder (cached per string) and
    the head. `image` is a path, a PIL image or an H x W x 3 uint8 array; `model` defaults to the
    default bundle loaded by :func:`load`.
    """

    def __init__(self, image: ImageLike, model: Model | None = None):
        self.model = model or load()
        self.model._load_text_encoder()  # a query follows: the first one's text encoder loads meanwhile
        self.features = self.model.features(image)

    @property
    def image(self) -> np.ndarray:
        return self.features.image

    @overload
    def query(self, instruction: str) -> AffordanceMap: ...

    @overload
    def query(self, instruction: list[str]) -> list[AffordanceMap]: ...

    def query(self, instruction):
        """Affordance map(s) for one instruction (a string) or several (a list, answered in one pass)."""
        single = isinstance(instruction, str)
        texts = [check_instruction(instruction)] if single else check_instructions(instruction)
        maps = [AffordanceMap(m, self.image, t) for m, t in zip(self.model.maps(self.features, texts), texts)]
        return maps[0] if single else maps
