"""The ONNX runtime: load a bundle once, compute image features once per image, answer queries cheaply."""

from __future__ import annotations

import copy
import io
import os
import threading
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence, overload

import numpy as np
from numpy.lib import format as npy_format
from PIL import Image

from . import posembed
from .bundle import MANIFEST, Bundle, default_bundle_path
from .calibration import Calibration
from .errors import BundleError, ConfigError
from .image import BAND_PIXELS, ImageLike, load_image
from .maps import AffordanceMap
from .preprocess import Preprocess
from .sessions import check_num_threads, default_num_threads, resolve_providers, session_of_bundle_file
from .text import TextEncoder, check_instruction, check_instructions, text_encoder_from_manifest

TEXT_CACHE_SIZE = 4096
TEXT_BATCH = 64             # instructions encoded per text encoder call (bounds its memory)
POSITION_CACHE_SIZE = 64    # position tables kept, one per patch grid
MODEL_CACHE_SIZE = 4        # models `load` keeps (each holds its graphs), the least recently used let go first
VIEW_CACHE_SIZE = 16        # `max_side` values of one model kept (they share its graphs)
PRECISIONS = ("fp32", "int8")
# Makes text encoders in the background: onnxruntime releases the GIL while it loads a graph.
_LOADER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="uad-lite-loader")
# The inputs (and their types) each graph of a bundle takes, and it gives one output: a graph in the wrong
# role is refused when the bundle loads.
FLOAT, INT64 = "tensor(float)", "tensor(int64)"
GRAPH_INPUTS = {"backbone": {"pixel_values": FLOAT, "pos_embed": FLOAT}, "stem": {"features": FLOAT},
                "query": {"stem": FLOAT, "text": FLOAT}, "text": {"input_ids": INT64, "attention_mask": INT64}}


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


class _Released:
    """Stands in for the graphs of a closed model: any use says so."""

    def run(self, *args, **kwargs):
        raise ConfigError("this model was closed (Model.close()); load the bundle again")


@dataclass
class _Graphs:
    """A model's onnxruntime sessions, shared by its views (other `max_side` values), let go by `close`."""

    backbone: object
    stem: object
    query: object
    text_encoder: Future | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    views: LRU = field(default_factory=lambda: LRU(VIEW_CACHE_SIZE))


class Model:
    """A loaded bundle: the backbone, the two halves of the FiLM head and the text encoder on onnxruntime.

    Use :func:`uad_lite.load` to get one; it is thread-safe and meant to be shared. :meth:`close` lets go of
    its graphs (``with uad_lite.load(...) as model:`` does it at the end of the block).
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
        backbone_graph = self._session("backbone", backbone["int8_file" if precision == "int8" else "file"])
        channels = {i.name: i.shape for i in backbone_graph.get_inputs()}["pos_embed"][-1]
        self._pos_table = _position_table(bundle, backbone["pos_embed"], channels if isinstance(channels, int) else None)
        self._pos_mode = backbone["pos_interpolation"]
        head = manifest["head"]
        try:
            self.calibration = Calibration.from_dict(head.get("calibration"))
        except ConfigError as e:
            raise BundleError(f"bundle {bundle.path}: {e}") from None
        # text_encoder: made when first needed, see `text_encoder`
        self._graphs = _Graphs(backbone_graph, self._session("stem", head["stem"]), self._session("query", head["query"]))
        self._pos_cache = LRU(POSITION_CACHE_SIZE)
        self._text_cache = LRU(TEXT_CACHE_SIZE)

    _backbone = property(lambda self: self._graphs.backbone)
    _stem = property(lambda self: self._graphs.stem)
    _query = property(lambda self: self._graphs.query)

    def with_max_side(self, max_side: int | None) -> "Model":
        """This model with another cap on the image's longest side: the same graphs and caches, no copy."""
        view = self._graphs.views.get(max_side)
        if view is None:
            view = copy.copy(self)
            view.preprocess = replace(self.preprocess, max_side=max_side)
            self._graphs.views.put(max_side, view)
        return view

    def close(self) -> None:
        """Let go of the graphs (of this model and of its other `max_side` views) and drop it from
        :func:`load`'s cache; using it afterwards raises :class:`ConfigError`."""
        _MODELS.drop(lambda model: model._graphs is self._graphs)
        graphs = self._graphs
        with graphs.lock:
            graphs.backbone = graphs.stem = graphs.query = _Released()
            graphs.text_encoder = _LOADER.submit(_raise_closed)
            graphs.views.clear()
        self._pos_cache.clear()
        self._text_cache.clear()

    def __enter__(self) -> "Model":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _session(self, role: str, name: str):
        """A session of the bundle's graph `name`, refused unless it takes the inputs of its `role` and gives one
        output."""
        graph = session_of_bundle_file(self.bundle, name, num_threads=self.num_threads, providers=self.providers)
        inputs = {i.name: i.type for i in graph.get_inputs()}
        outputs = graph.get_outputs()
        if inputs != GRAPH_INPUTS[role] or len(outputs) != 1:
            raise BundleError(f"bundle {self.bundle.path}: {name} takes {inputs} and gives {len(outputs)} output(s); "
                              f"the {role} graph takes {GRAPH_INPUTS[role]} and gives one (does the manifest name "
                              f"the right file?)")
        return graph

    @property
    def text_encoder(self) -> TextEncoder:
        """The bundle's instruction encoder (an ONNX session, or OpenAI's API), created when first needed."""
        return self._load_text_encoder().result()

    def _load_text_encoder(self) -> Future:
        """Start making the text encoder in the background (once), so that it loads while the backbone runs."""
        graphs = self._graphs
        with graphs.lock:
            if graphs.text_encoder is None:
                graphs.text_encoder = _LOADER.submit(text_encoder_from_manifest, self.bundle,
                                                     lambda name: self._session("text", name))
            return graphs.text_encoder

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
        return self.features_of(rgb, self.run_backbone((preprocess or self.preprocess)(rgb)))

    def run_backbone(self, pixel_values: np.ndarray) -> np.ndarray:
        """1 x C x rows x cols patch tokens of a preprocessed 1 x 3 x H x W image (sides multiples of the patch)."""
        patch = self.preprocess.patch_size
        rows, cols = pixel_values.shape[2] // patch, pixel_values.shape[3] // patch
        (feats,) = self._backbone.run(None, {"pixel_values": pixel_values, "pos_embed": self._positions(rows, cols)})
        return feats

    def features_of(self, image: np.ndarray, features: np.ndarray) -> ImageFeatures:
        """The :class:`ImageFeatures` of backbone `features` (1 x C x rows x cols) of the H x W x 3 `image`: the
        head's text-independent first layer run on them."""
        (stem,) = self._stem.run(None, {"features": features})
        return ImageFeatures(image, features, stem)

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
        if not np.isfinite(out).all():
            raise BundleError(f"bundle {self.bundle.path}: the head gave NaN or infinite logits (damaged weights, or "
                              "a text encoder that gave such embeddings)")
        return out[:, 0]

    def maps(self, feats: ImageFeatures, texts: Sequence[str]) -> np.ndarray:
        """(N, H, W) affordance in [0, 1] at the input image's resolution."""
        return self.maps_from_embeddings(feats, self.embed(texts))

    def maps_from_embeddings(self, feats: ImageFeatures, embeddings: np.ndarray) -> np.ndarray:
        h, w = feats.image.shape[:2]
        logits = self.logits(feats, embeddings)
        maps = np.empty((len(logits), h, w), np.float32)
        for grid, out in zip(logits, maps):
            upsample_bilinear(sigmoid(self.calibration.logits(grid)), h, w, out=out)
        return maps

    def affordance(self, image: ImageLike) -> "Affordance":
        """Set an image (runs the backbone once) and return an object to query it."""
        return Affordance(image, model=self)


def _position_table(bundle: Bundle, name: str, channels: int | None) -> np.ndarray:
    """The pretrained position table (1 x (1 + S*S) x `channels` finite floats: the class slot, then an
    S x S grid), read without pickle; its header is checked against the file's length before any array
    is made."""
    data = bundle.read(name)
    where = f"bundle {bundle.path}: {name}"
    try:
        buffer = io.BytesIO(data)
        version = npy_format.read_magic(buffer)
        read_header = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0}.get(version)
        if read_header is None:
            raise ValueError(f"npy format version {version} is not read here")
        shape, _, dtype = read_header(buffer)
        if dtype.kind != "f" or dtype.hasobject or len(data) - buffer.tell() != int(np.prod(shape)) * dtype.itemsize:
            raise ValueError(f"its header says {dtype} {shape}, which is not what its {len(data)} bytes hold")
        table = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, EOFError, OSError, TypeError) as e:
        raise BundleError(f"{where} is not a numpy table: {e}") from None
    side = round(max(table.shape[1] - 1, 0) ** 0.5) if table.ndim == 3 else 0
    if table.ndim != 3 or table.shape[0] != 1 or side < 1 or side * side + 1 != table.shape[1]:
        raise BundleError(f"{where} is not a 1 x (1 + S*S) x channels position table (shape {table.shape})")
    if channels is not None and table.shape[2] != channels:
        raise BundleError(f"{where} has {table.shape[2]} channels, the backbone takes {channels}")
    if not np.isfinite(table).all():
        raise BundleError(f"{where} holds NaN or infinite values")
    return table


def _raise_closed():
    raise ConfigError("this model was closed (Model.close()); load the bundle again")


class _ModelCache(LRU):
    """`load`'s models, at most MODEL_CACHE_SIZE, by the identity of their bundle and their settings."""

    def drop(self, which) -> None:
        """Forget the models for which `which(model)` is true."""
        with self._lock:
            for key in [k for k, model in self._items.items() if which(model)]:
                del self._items[key]


_MODELS = _ModelCache(MODEL_CACHE_SIZE)
_MODELS_LOCK = threading.Lock()


def clear_cache() -> None:
    """Close every model :func:`load` keeps (a later `load` opens its bundle again)."""
    with _MODELS._lock:
        models = list(_MODELS._items.values())
    for model in models:
        model.close()


def _bundle_identity(spec) -> tuple | None:
    """What names a bundle without opening it: a remote address as written, a folder by its resolved path and
    its manifest's file identity (a rebuilt bundle is another); None where there is no manifest to name."""
    from .hub import is_remote

    if spec is None:
        spec = os.environ.get("UAD_LITE_BUNDLE") or default_bundle_path()
    if is_remote(spec):
        return ("remote", spec)
    try:
        folder = Path(spec).resolve()
        st = (folder / MANIFEST).stat()
    except (OSError, TypeError, ValueError):
        return None
    return (str(folder), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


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

    The model is looked up by the bundle's identity (its address, or its folder and manifest file) before
    anything is opened: loading it again parses nothing and asks no hub. At most `MODEL_CACHE_SIZE`
    models are kept; :meth:`Model.close` or :func:`clear_cache` let them go.
    """
    from .hub import open_bundle

    if num_threads is not None:
        check_num_threads(num_threads)
    precision = precision or os.environ.get("UAD_LITE_PRECISION") or "fp32"
    resolved = tuple(resolve_providers(providers))
    with _MODELS_LOCK:
        identity = _bundle_identity(bundle)
        model = _MODELS.get((identity, num_threads, precision, resolved)) if identity else None
        if model is None:
            model = Model(open_bundle(bundle), num_threads=num_threads, precision=precision, providers=resolved)
            _MODELS.put((identity or _bundle_identity(model.bundle.path), num_threads, precision, resolved), model)
    return model if max_side is None else model.with_max_side(max_side)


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

    @classmethod
    def from_features(cls, features: ImageFeatures, model: Model) -> "Affordance":
        """An image whose features `model` computed already (``model.features(image)``): no backbone pass."""
        affordance = cls.__new__(cls)
        affordance.model, affordance.features = model, features
        return affordance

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
