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
ORT_ERROR = 3  # onnxruntime's log severity: errors only (its warnings would reach the user's terminal)


def default_num_threads() -> int:
    """``$UAD_LITE_NUM_THREADS``, else the number of CPUs this process may run on."""
    env = os.environ.get("UAD_LITE_NUM_THREADS")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ConfigError(f"UAD_LITE_NUM_THREADS must be an integer, got {env!r}") from None
        if n < 1:
            raise ConfigError(f"UAD_LITE_NUM_THREADS must be at least 1, got {n}")
        return n
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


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
    options.log_severity_level = ORT_ERROR
    return options


def cache_folder() -> Path:
    from .bundle import home

    return home() / "sessions"


def _cache_key(path: Path, sha256: str | None) -> str:
    """Names the optimised form of one graph for this onnxruntime and CPU (the optimised graph may use
    kernels and layouts specific to both)."""
    import onnxruntime as ort

    stat = path.stat()
    source = sha256 or f"{path.resolve()}:{stat.st_size}:{stat.st_mtime_ns}"
    machine = f"{platform.machine()}:{_cpu_model()}:{ort.__version__}"
    return hashlib.sha256(f"{source}|{machine}".encode()).hexdigest()[:32]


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


def create_session(path: str | os.PathLike, *, num_threads: int | None = None,
                   providers: Sequence[str] | None = None, sha256: str | None = None, cache: bool = True):
    """An ``onnxruntime.InferenceSession`` of the graph at `path`.

    `providers` are onnxruntime names as :func:`resolve_providers` returns them (default: the CPU).
    With `cache`, CPU-only sessions load the graph's saved optimised form, writing it first if it is not
    there yet; `sha256` (the bundle manifest's) identifies the graph, else its path, size and mtime do.
    """
    import onnxruntime as ort

    path = Path(path)
    providers = list(providers or [CPU])
    options = session_options(num_threads)
    if not cache or providers != [CPU]:
        return ort.InferenceSession(str(path), options, providers=providers)
    saved = cache_folder() / f"{_cache_key(path, sha256)}.onnx"
    if saved.is_file():
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
        try:
            return ort.InferenceSession(str(saved), options, providers=providers)
        except Exception as e:  # onnxruntime raises its own exception types for a damaged file
            log.warning("ignoring the damaged optimised graph %s (%s)", saved, e)
            saved.unlink(missing_ok=True)
            options = session_options(num_threads)
    try:
        saved.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        log.debug("no session cache (%s)", e)
        return ort.InferenceSession(str(path), options, providers=providers)
    partial = saved.with_name(f".{saved.stem}.{os.getpid()}.onnx")
    options.optimized_model_filepath = str(partial)
    session = ort.InferenceSession(str(path), options, providers=providers)
    try:
        partial.replace(saved)
    except OSError as e:
        log.debug("could not save the optimised graph of %s (%s)", path, e)
        partial.unlink(missing_ok=True)
    return session
