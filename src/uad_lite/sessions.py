"""onnxruntime sessions: the one place uad-lite creates them (the runtime's graphs, the saliency baseline).

Execution providers are named by short name (``cpu``, ``cuda``, ``tensorrt``, ``coreml``, ``directml``,
``openvino``, ``rocm``) or by onnxruntime's own name; the CPU provider is always appended as the
fallback. On the CPU, each graph's optimised form is saved in the cache (``$UAD_LITE_HOME/sessions``)
the first time, so later processes skip onnxruntime's graph optimisation.
"""

from __future__ import annotations

import hashlib
import logging
import os
import platform
from numbers import Integral
from pathlib import Path
from typing import Sequence

from .errors import ConfigError

log = logging.getLogger(__name__)

PROVIDERS = {
    "cpu": "CPUExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "tensorrt": "TensorrtExecutionProvider",
    "coreml": "CoreMLExecutionProvider",
    "directml": "DmlExecutionProvider",
    "openvino": "OpenVINOExecutionProvider",
    "rocm": "ROCMExecutionProvider",
}
CPU = PROVIDERS["cpu"]
THREADS_PER_CPU = 4  # the most threads a session may have, per CPU this process may run on
ORT_ERROR = 3  # onnxruntime's log severity: errors only (its warnings would reach the user's terminal)


def available_cpus() -> int:
    """The number of CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def check_num_threads(n, name: str = "num_threads") -> int:
    """`n` if it is an integer from 1 to four per CPU, else :class:`ConfigError` (`name` says which setting)."""
    limit = THREADS_PER_CPU * available_cpus()
    if not isinstance(n, Integral) or isinstance(n, bool):
        raise ConfigError(f"{name} must be an integer, got {n!r}")
    if not 1 <= n <= limit:
        raise ConfigError(f"{name} must be between 1 and {limit} ({THREADS_PER_CPU} per CPU here), got {n}")
    return int(n)


def default_num_threads() -> int:
    """``$UAD_LITE_NUM_THREADS``, else the number of CPUs this process may run on."""
    env = os.environ.get("UAD_LITE_NUM_THREADS")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ConfigError(f"UAD_LITE_NUM_THREADS must be an integer, got {env!r}") from None
        return check_num_threads(n, "UAD_LITE_NUM_THREADS")
    return available_cpus()


def resolve_providers(providers: str | Sequence[str] | None = None) -> list[str]:
    """onnxruntime provider names for `providers` (default ``$UAD_LITE_PROVIDERS``, else the CPU), each
    installed, the CPU last; raises :class:`ConfigError` for an unknown or missing provider."""
    import onnxruntime as ort

    if providers is None:
        providers = os.environ.get("UAD_LITE_PROVIDERS") or "cpu"
    if isinstance(providers, str):
        providers = [p.strip() for p in providers.split(",") if p.strip()]
    available = ort.get_available_providers()
    names = []
    for given in providers:
        name = PROVIDERS.get(given.lower(), given)
        if name not in PROVIDERS.values() and name not in available:
            raise ConfigError(f"unknown execution provider {given!r}; choose from {', '.join(PROVIDERS)}")
        if name not in available:
            raise ConfigError(f"execution provider {given!r} ({name}) is not in this onnxruntime (it has "
                              f"{', '.join(available)}); install the onnxruntime build that provides it")
        if name not in names:
            names.append(name)
    return [n for n in names if n != CPU] + [CPU]


def session_options(num_threads: int | None = None):
    """Options shared by every session: `num_threads` intra-op threads (default
    :func:`default_num_threads`), full graph optimisation, no spinning, onnxruntime's warnings off."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = num_threads or default_num_threads()
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Sessions are called in turn (backbone, head, text): spinning threads would steal each other's cores.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    # Images come in many sizes: a memory pattern per input shape would grow without bound (bench/soak.py).
    options.enable_mem_pattern = False
    options.log_severity_level = ORT_ERROR
    return options


def cache_folder() -> Path:
    from .bundle import home

    return home() / "sessions"


def _cache_key(sha256: str) -> str:
    """Names the optimised form of the graph of this sha256 for this onnxruntime and CPU (the optimised
    graph may use kernels and layouts specific to both)."""
    import onnxruntime as ort

    machine = f"{platform.machine()}:{_cpu_model()}:{ort.__version__}"
    return hashlib.sha256(f"{sha256}|{machine}".encode()).hexdigest()[:32]


def _cpu_model() -> str:
    """The CPU's model name and instruction set flags (Linux), else what `platform` knows."""
    wanted = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "flags"):
                    wanted.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return " ".join(wanted.values()) or platform.processor()


def saved_session(sha256: str, *, num_threads: int | None = None, providers: Sequence[str] | None = None):
    """The session of the saved optimised form of the graph of this sha256 (CPU only), or None."""
    import onnxruntime as ort

    if list(providers or [CPU]) != [CPU]:
        return None
    saved = cache_folder() / f"{_cache_key(sha256)}.onnx"
    if not saved.is_file():
        return None
    options = session_options(num_threads)
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    try:
        return ort.InferenceSession(str(saved), options, providers=[CPU])
    except Exception as e:  # onnxruntime raises its own exception types for a damaged file
        log.warning("ignoring the damaged optimised graph %s (%s)", saved, e)
        saved.unlink(missing_ok=True)
        return None


def create_session(graph: str | os.PathLike | bytes, *, num_threads: int | None = None,
                   providers: Sequence[str] | None = None, sha256: str | None = None, cache: bool = True):
    """An ``onnxruntime.InferenceSession`` of `graph` (a path, or the graph's bytes).

    `providers` are onnxruntime names as :func:`resolve_providers` returns them (default: the CPU).
    With `cache`, CPU-only sessions load the graph's saved optimised form, writing it first if it is not
    there yet; `sha256` (the bundle manifest's, else computed) names the graph.
    """
    import onnxruntime as ort

    providers = list(providers or [CPU])
    source = graph if isinstance(graph, bytes) else str(graph)
    if not cache or providers != [CPU]:
        return ort.InferenceSession(source, session_options(num_threads), providers=providers)
    if sha256 is None:
        sha256 = hashlib.sha256(graph if isinstance(graph, bytes) else Path(graph).read_bytes()).hexdigest()
    found = saved_session(sha256, num_threads=num_threads)
    if found is not None:
        return found
    options = session_options(num_threads)
    saved = cache_folder() / f"{_cache_key(sha256)}.onnx"
    try:
        saved.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        log.debug("no session cache (%s)", e)
        return ort.InferenceSession(source, options, providers=providers)
    partial = saved.with_name(f".{saved.stem}.{os.getpid()}.onnx")
    options.optimized_model_filepath = str(partial)
    session = ort.InferenceSession(source, options, providers=providers)
    try:
        partial.replace(saved)
    except OSError as e:
        log.debug("could not save the optimised graph (%s)", e)
        partial.unlink(missing_ok=True)
    return session


def session_of_bundle_file(bundle, name: str, *, num_threads: int | None = None,
                           providers: Sequence[str] | None = None):
    """A session of the bundle's graph `name`, run only once its bytes matched the manifest's sha256.

    A later process whose file is unchanged since it was hashed (:meth:`Bundle.is_verified`) loads the
    saved optimised graph without reading or hashing the file again.
    """
    from .errors import BundleError

    sha256 = bundle.manifest["files"][name]["sha256"]
    if bundle.is_verified(name):
        found = saved_session(sha256, num_threads=num_threads, providers=providers)
        if found is not None:
            return found
    data = bundle.read_graph(name)
    try:
        return create_session(data, num_threads=num_threads, providers=providers, sha256=sha256)
    except Exception as e:  # onnxruntime raises its own classes (InvalidProtobuf, Fail, ...), all bare
        raise BundleError(f"bundle {bundle.path}: {name} is not a graph onnxruntime can load: {e}") from None
