"""The annotation pipeline (UAD Sec. III-A): one object -> views, regions, instructions, maps.

:func:`annotate_object` does one object in the current process; :func:`run` does many, resumably,
with a process pool (``local``) or a Ray cluster (``ray``), a progress bar and a summary.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..atomic import write_json
from ..errors import ConfigError, ProviderError, UADError
from ..headless import use_headless_gl
from ..redact import public_options, redact
from ..sessions import available_cpus, check_num_threads
from . import dataset as ds
from .assets import Asset
from .hookspecs import PartLabeller
from .similarity import DEFAULT_SIMILARITY, affordance_scores, check_similarity
from .vlm import MAX_INSTRUCTIONS

PR_SET_PDEATHSIG = 1       # prctl(2): the signal a process gets when its parent dies
STAGES = ("load", "render", "parts", "backbone", "fusion", "clustering", "vlm", "maps", "write")


@dataclass(frozen=True)
class AnnotateConfig:
    """Settings of a run (all picklable: they travel to the workers).

    `feature_side` caps the longest side of the backbone's input (the runtime's Preprocess
    `max_side`): 448 gives a 32 x 32 patch grid on the 448-pixel views. `mu` is the depth-agreement
    threshold of fusion as a fraction of the object's bounding radius. `similarity` makes the maps
    (:mod:`uad_lite.annotate.similarity`). `part_labeller` names the parts of assets that their package
    did not split from geometric rules: ``auto`` picks the rule for the category (if any), ``off``
    never, any other value is a labeller's name used for every unsplit asset.
    """

    vlm: str = "parts"
    vlm_options: dict = field(default_factory=dict)
    clusterer: str = "meanshift"
    clusterer_options: dict = field(default_factory=dict)
    view_selector: str = "coverage"
    view_selector_options: dict = field(default_factory=dict)
    part_labeller: str = "auto"
    part_labeller_options: dict = field(default_factory=dict)
    similarity: str = DEFAULT_SIMILARITY
    views: int = 14
    size: int = 448
    feature_side: int = 448
    voxels: int = 96
    max_points: int = 8000
    mu: float = 0.01
    bundle: str | None = None
    threads: int | None = None
    seed: int = 0

    def public(self) -> dict:
        """The settings as a dict fit to be written down: secrets (api keys, tokens, a URL's password) left out."""
        d = asdict(self)
        d.pop("threads")
        for key in ("vlm_options", "view_selector_options", "clusterer_options", "part_labeller_options"):
            d[key] = public_options(d[key])
        return d

    def __post_init__(self):
        if self.views < 1 or self.size < 32 or self.feature_side < 14 or self.max_points < 10 or self.mu <= 0:
            raise ConfigError("need views >= 1, size >= 32, feature_side >= 14, max_points >= 10 and mu > 0")
        check_similarity(self.similarity)
        if self.threads is not None:
            check_num_threads(self.threads, "threads")


@dataclass
class ObjectResult:
    id: str
    slug: str
    status: str                 # done | failed | skipped (already done or failed before)
    reason: str = ""
    instructions: int = 0
    views: int = 0
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)


_PLUGINS: dict = {}


def _plugin(kind: str, name: str, options: dict):
    """Plugin instances are built once per process and configuration."""
    from .registry import registry

    key = (kind, name, repr(sorted(options.items())))
    if key not in _PLUGINS:
        _PLUGINS[key] = registry().create(kind, name, options)
    return _PLUGINS[key]


def part_labeller_for(category: str, config: AnnotateConfig) -> PartLabeller | None:
    """The part labeller for an unsplit asset of `category` under `config` (None: no rule applies)."""
    from .registry import registry

    if config.part_labeller == "off":
        return None
    if config.part_labeller != "auto":
        return _plugin("part-labeller", config.part_labeller, config.part_labeller_options)
    for name in registry().names("part-labeller"):
        labeller = _plugin("part-labeller", name, {})
        if labeller.applies_to(category):
            return labeller
    return None


def annotate_object(asset: Asset, config: AnnotateConfig, out: str | os.PathLike) -> ObjectResult:
    """Annotate one object into `out`; failures are recorded in ``out/failed`` and returned, not raised."""
    out = Path(out)
    start = time.perf_counter()
    timings = {s: 0.0 for s in STAGES}
    state = {"stage": "load", "writer": None}
    try:
        meta = _annotate(asset, config, out, timings, state)
        writer = state["writer"]
        t = time.perf_counter()
        writer.commit(meta)
        state["writer"] = None
        timings["write"] += time.perf_counter() - t
        (out / ds.FAILED / f"{asset.slug}.json").unlink(missing_ok=True)
        return ObjectResult(asset.id, asset.slug, "done", instructions=len(meta["instructions"]),
                            views=len(meta["views"]), seconds=time.perf_counter() - start, timings=timings)
    except Exception as e:  # any failure of one object is recorded, and the run goes on
        if state["writer"] is not None:
            state["writer"].abort()
        reason = str(e) if isinstance(e, UADError) else f"{type(e).__name__}: {e}"
        if not isinstance(e, UADError):
            frame = traceback.extract_tb(e.__traceback__)[-1]
            reason += f" (at {Path(frame.filename).name}:{frame.lineno})"
        reason = redact(reason)
        write_json(out / ds.FAILED / f"{asset.slug}.json",
                      {"id": asset.id, "category": asset.category, "source": asset.source, "reason": reason,
                       "stage": state["stage"],
                       "time": datetime.now(timezone.utc).isoformat(timespec="seconds")})
        return ObjectResult(asset.id, asset.slug, "failed", reason, seconds=time.perf_counter() - start,
                            timings=timings)


def _annotate(asset: Asset, config: AnnotateConfig, out: Path, timings: dict, state: dict) -> dict:
    from .. import load
    from .fusion import PixelIndex, fuse_features, point_cloud
    from .geometry import label_views
    from .regions import cluster_links, colour_names, overlay, reduce_features
    from .render import render_views
    from .scene import load_scene
    from .vlm import RegionRequest

    def stage(name):
        state["stage"] = name
        return _Timer(timings, name)

    provider = _plugin("vlm", config.vlm, config.vlm_options)
    with stage("load"):
        scene = load_scene(asset)
        labeller = None if scene.named_parts else part_labeller_for(asset.category, config)
        part_names = labeller.parts_for(asset.category) if labeller else scene.parts
        named_parts = part_names if labeller else scene.named_parts
        skip = getattr(provider, "skip_reason", lambda *a: None)(asset, named_parts)
        if skip:
            raise ProviderError(skip)
        model = load(config.bundle, num_threads=config.threads)
    with stage("render"):
        views = render_views(scene, config.views, config.size)
    part_labels = None
    if labeller:
        with stage("parts"):
            views, params = label_views(views, labeller, asset.category, config.seed)
            part_labels = {"name": labeller.name, "params": params}
    with stage("backbone"):
        pre = replace(model.preprocess, max_side=config.feature_side)
        grids = [model.features(rgb, preprocess=pre).features[0] for rgb in views.rgb]
    with stage("fusion"):
        cloud = point_cloud(views, config.voxels, config.max_points, config.seed)
        lo, hi = scene.bounds()
        radius = float(np.linalg.norm(hi - lo) / 2)
        fused, seen = fuse_features(views, cloud.xyz, grids, config.mu * radius)
        keep = seen > 0
        if keep.sum() < 10:
            raise UADError(f"fusion: only {int(keep.sum())} points agree with the depth of any view")
        # stored as float16; the maps are made from the stored values, so `annotate remap` reproduces them
        xyz, fused, seen = cloud.xyz[keep], fused[keep].astype(np.float16), seen[keep]
        point_part, point_link = cloud.part[keep], cloud.link[keep]
    with stage("clustering"):
        reduced = reduce_features(fused.astype(np.float32))
        clusterer = _plugin("clusterer", config.clusterer, config.clusterer_options)
        regions = cluster_links(reduced, point_link, clusterer)
        pixels = PixelIndex(views, xyz)
        region_images = [pixels.image(i, regions, background=-1) for i in range(len(views))]
        colours = colour_names(int(regions.max()) + 1)
        selector = _plugin("view-selector", config.view_selector, config.view_selector_options)
        best = int(selector.rank(views, region_images, asset.category)[0])
        shown = np.asarray(overlay(views.rgb[best], region_images[best], alpha=1.0))
    with stage("vlm"):
        failed_before = (out / ds.FAILED / f"{asset.slug}.json").is_file()   # retried: really ask again
        request = RegionRequest(asset, asset.category, views.rgb[best], shown, colours, named_parts,
                                point_part if named_parts else None, regions, fresh=failed_before)
        answer = provider.propose(request)
        by_colour = {c: r for r, c in enumerate(colours)}
        pairs = [(text, colour, by_colour[colour]) for text, colour in answer.items()
                 if colour in by_colour and isinstance(text, str)]
        dropped = max(0, len(pairs) - MAX_INSTRUCTIONS)     # any provider: a runaway answer costs no more
        pairs = pairs[:MAX_INSTRUCTIONS]
        if not pairs:
            raise ProviderError(f"{config.vlm}: the answer names no region of this object")
        usage = dict(getattr(provider, "last_usage", {}) or {})
    with stage("maps"):
        features = fused.astype(np.float32)
        instructions, maps = [], []
        for j, (text, colour, region) in enumerate(pairs):
            score = affordance_scores(features, regions == region, config.similarity)
            maps.append([pixels.image(i, score, background=0.0) for i in range(len(views))])
            target = getattr(provider, "target_part", None)
            part = target(text, request) if target else None
            in_region = regions == region
            shares = {part_names[p]: round(float((point_part[in_region] == p).mean()), 4)
                      for p in np.unique(point_part[in_region])} if named_parts else {}
            instructions.append({"index": j, "text": text, "colour": colour, "region": int(region),
                                 "part": part, "region_parts": shares})
    with stage("write"):
        record = ds.ObjectRecord(
            asset, views, region_images, shown, maps, nearest=pixels.nearest, similarity=config.similarity,
            points={"xyz": xyz.astype(np.float32), "part": point_part, "link": point_link,
                    "region": regions.astype(np.int16), "pca": reduced, "views_seen": seen.astype(np.int16)},
            features=fused,
            meta={"asset": {**asset.to_dict(), "mesh_files": scene.mesh_files, "link_meshes": scene.link_meshes},
                  "parts": part_names, "named_parts": named_parts, "links": scene.links,
                  "part_source": "asset" if scene.named_parts else (f"geometry:{labeller.name}" if labeller else None),
                  "part_labeller": part_labels,
                  "regions": {"count": len(colours), "colours": colours,
                              "link": [int(np.bincount(point_link[regions == r]).argmax())
                                       for r in range(len(colours))],
                              "points": np.bincount(regions, minlength=len(colours)).tolist()},
                  "vlm": {"provider": config.vlm, "view": best, "overlay": "overlay.png", "answer": answer,
                          "usage": usage, "dropped": dropped},
                  "instructions": instructions,
                  "settings": config.public(),
                  "backbone": {"bundle": str(model.bundle.path), "name": model.bundle.manifest["backbone"]["name"],
                               "grid": list(grids[0].shape[1:])},
                  "timings": {k: round(v, 3) for k, v in timings.items()},
                  "created": datetime.now(timezone.utc).isoformat(timespec="seconds")})
        state["writer"], meta = ds.write_object(out, record)
    return meta


class _Timer:
    def __init__(self, timings: dict, name: str):
        self.timings, self.name = timings, name

    def __enter__(self):
        self.t = time.perf_counter()

    def __exit__(self, *exc):
        self.timings[self.name] += time.perf_counter() - self.t
        return False


# -- many objects -------------------------------------------------------------------------------------

@dataclass
class Summary:
    done: int = 0
    failed: int = 0
    skipped: int = 0
    instructions: int = 0
    views: int = 0
    seconds: float = 0.0
    timings: dict = field(default_factory=lambda: {s: 0.0 for s in STAGES})
    failures: dict = field(default_factory=dict)   # id -> reason (this run)

    def add(self, r: ObjectResult) -> None:
        if r.status == "done":
            self.done += 1
            self.instructions += r.instructions
            self.views += r.views
        elif r.status == "failed":
            self.failed += 1
            self.failures[r.id] = r.reason
        for k, v in r.timings.items():
            self.timings[k] = self.timings.get(k, 0.0) + v

    @property
    def objects_per_hour(self) -> float:
        return 3600.0 * (self.done + self.failed) / self.seconds if self.seconds > 0 else 0.0

    def text(self) -> str:
        lines = [f"objects: {self.done} done, {self.failed} failed, {self.skipped} already finished; "
                 f"{self.instructions} instructions, {self.views} views; {self.seconds:.0f} s "
                 f"({self.objects_per_hour:.1f} objects/h)"]
        busy = sum(self.timings.values())
        if busy:
            lines.append("time: " + ", ".join(f"{k} {100 * v / busy:.0f}%" for k, v in self.timings.items() if v))
        reasons: dict[str, int] = {}
        for reason in self.failures.values():
            reasons[reason.split(":")[0][:60]] = reasons.get(reason.split(":")[0][:60], 0) + 1
        lines += [f"failed ({n}): {r}" for r, n in sorted(reasons.items(), key=lambda kv: -kv[1])]
        return "\n".join(lines)


def pending(assets: list[Asset], out: Path, retry_failed: bool = False) -> tuple[list[Asset], int]:
    """(assets still to do, number already finished or failed and not retried)."""
    todo, skipped = [], 0
    for a in assets:
        done = ds.read_meta(out / ds.OBJECTS / a.slug) is not None
        failed = (out / ds.FAILED / f"{a.slug}.json").is_file()
        if done or (failed and not retry_failed):
            skipped += 1
        else:
            todo.append(a)
    return todo, skipped


def run(assets: list[Asset], config: AnnotateConfig, out: str | os.PathLike, executor: str = "local",
        jobs: int | None = None, ray_address: str | None = None, retry_failed: bool = False,
        progress: bool = True) -> Summary:
    """Annotate `assets` into `out`, skipping what is finished; returns the run's summary."""
    from tqdm import tqdm

    out = Path(out)
    ids = [a.slug for a in assets]
    if len(set(ids)) != len(ids):
        raise ConfigError("two assets share an id")
    out.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(out / ds.PARTIAL, ignore_errors=True)       # leftovers of a killed run
    ds.rebuild_manifest(out)
    todo, skipped = pending(assets, out, retry_failed)
    summary = Summary(skipped=skipped)
    cpus = available_cpus()
    jobs = max(1, min(jobs or cpus, max(len(todo), 1)))
    if config.threads is None:
        config = replace(config, threads=max(1, cpus // jobs))
    start = time.perf_counter()
    bar = tqdm(total=len(todo), desc="annotate", unit="obj", disable=not progress, dynamic_ncols=True)
    try:
        for result in _execute(todo, config, out, executor, jobs, ray_address):
            summary.add(result)
            if result.status == "done":
                ds.append_manifest(out, ds.read_meta(out / ds.OBJECTS / result.slug))
            bar.set_postfix(done=summary.done, failed=summary.failed)
            bar.update(1)
    finally:
        bar.close()
        try:
            (out / ds.PARTIAL).rmdir()        # empty unless a worker is still writing
        except OSError:
            pass
        summary.seconds = time.perf_counter() - start
        write_json(out / "summary.json", {**asdict(summary), "objects_per_hour": summary.objects_per_hour,
                                             "executor": executor, "jobs": jobs, "config": config.public()})
    return summary


def _execute(todo, config, out, executor, jobs, ray_address):
    if not todo:
        return
    if executor == "local" and jobs == 1:
        for asset in todo:
            yield annotate_object(asset, config, out)
    elif executor == "local":
        yield from _execute_pool(todo, config, out, jobs)
    elif executor == "ray":
        yield from _execute_ray(todo, config, out, jobs, ray_address)
    else:
        raise ConfigError(f"executor must be local or ray, not {executor!r}")


def _execute_pool(todo, config, out, jobs):
    """`jobs` worker processes; none outlives this generator, nor this process (see `_worker_init`)."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    env = {"MUJOCO_GL": use_headless_gl(), "OMP_NUM_THREADS": str(config.threads)}
    others = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(env, os.getpid()))
    finished, workers = False, set()
    try:
        futures = [pool.submit(annotate_object, a, config, str(out)) for a in todo]
        workers = set(multiprocessing.active_children()) - others
        try:
            pending = set(futures)
            while pending:
                # Timed waits: Ctrl-C may be delivered to another thread of this process, and a main thread
                # blocked on a lock without a timeout would not see it until an object finishes.
                done, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        except BrokenProcessPool:
            raise UADError("a worker process died; rerun the same command to resume") from None
        finished = True
    finally:
        pool.shutdown(wait=finished, cancel_futures=True)
        if not finished:      # interrupted (Ctrl-C, an error): stop the objects under way now
            for worker in workers:
                worker.kill()


def _worker_init(env: dict, parent: int) -> None:
    """Set up a pool worker: its environment, and its end with the parent's. A parent killed outright runs
    no cleanup, so each worker sees to it: Linux kills it with the parent (PR_SET_PDEATHSIG); elsewhere a
    thread checks every second that the parent lives. Ctrl-C is the parent's to handle (it stops the pool)."""
    for k, v in env.items():
        os.environ.setdefault(k, v)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not _kill_me_with_my_parent():
        threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()
    if os.getppid() != parent:    # the parent died before the lines above
        os._exit(1)


def _kill_me_with_my_parent() -> bool:
    """Ask Linux to SIGKILL this process when its parent dies; False where that cannot be asked."""
    if sys.platform != "linux":
        return False
    import ctypes

    return ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL) == 0


def _exit_with(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


def _execute_ray(todo, config, out, jobs, ray_address):
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs ray: pip install 'uad-lite[ray]'") from None
    started = not ray.is_initialized()
    if started:
        env = {"MUJOCO_GL": use_headless_gl(), "OMP_NUM_THREADS": str(config.threads)}
        kwargs = {"address": ray_address} if ray_address else {"num_cpus": jobs, "include_dashboard": False}
        ray.init(**kwargs, runtime_env={"env_vars": env}, log_to_driver=False, configure_logging=False)
    try:
        task = ray.remote(num_cpus=1)(annotate_object)
        futures = [task.remote(a, config, str(out)) for a in todo]
        while futures:
            ready, futures = ray.wait(futures, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()
