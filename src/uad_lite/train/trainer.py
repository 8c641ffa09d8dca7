"""Training the FiLM head on cached features: seeded, resumable per epoch, DDP under torchrun (gloo)."""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F

from ..atomic import atomic_path
from ..errors import ConfigError, WeightsError
from ..nn.head import FiLMHead, HeadConfig
from ..nn.model import CHECKPOINT_FORMAT, Checkpoint, ModelConfig
from ..nn.statefile import load_state, save_state
from .cache import CacheConfig, FeatureCache
from .data import SplitConfig


@dataclass
class TrainConfig:
    """Optimisation settings. `batch_size` counts scenes; each brings up to `cache.slots` instructions."""

    epochs: int = 12
    batch_size: int = 8
    lr: float = 2e-3
    lr_step: int | None = 10      # StepLR period in epochs (None: constant learning rate)
    lr_gamma: float = 0.75
    seed: int = 0
    train_groups: tuple[str, ...] = ("train",)   # scene splits trained on (room caches: add "heldout")
    targets: str = "mask"         # room caches: "mask" (the part's pixels) or "similarity" (the paper's maps)
    localization: float = 0.0     # weight of the spatial cross-entropy term of the loss (see _step_loss)
    presence: float = 0.0         # weight of the image-level term: each slot's maximum against its target's (see _step_loss)
    text_noise: float = 0.0       # length of a random offset added to each slot's unit text embedding (see noisy_text)
    hard_negatives: int = 0       # room caches: absent-object slots added per scene each batch (see same_part_negatives)
    model: ModelConfig = field(default_factory=ModelConfig)
    cache: CacheConfig = field(default_factory=CacheConfig)
    splits: SplitConfig = field(default_factory=SplitConfig)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        d = dict(d)
        model = ModelConfig.from_dict(d.pop("model")) if "model" in d else ModelConfig()
        cache = CacheConfig.from_dict(d.pop("cache")) if "cache" in d else CacheConfig()
        if "train_groups" in d:
            d["train_groups"] = tuple(d["train_groups"])
        try:
            splits = SplitConfig(**d.pop("splits")) if "splits" in d else SplitConfig()
            return cls(model=model, cache=cache, splits=splits, **d)
        except TypeError as e:
            raise ConfigError(f"bad training config: {e}") from None


ROOMS = dict(epochs=6, batch_size=8, lr=2e-3, lr_step=3, lr_gamma=0.5, localization=1.0, presence=4.0, hard_negatives=3,
             model=ModelConfig(head=HeadConfig(kernels=(1, 1, 1), normalize="patch")),
             cache=CacheConfig(slots=10, negatives=2))

# The released code's and the paper's hyper-parameters (see docs/training.md), and this project's default,
# sized for about two hours on two CPU cores.
PRESETS = {
    "default": TrainConfig(),
    "released": TrainConfig(epochs=50, batch_size=32, lr=2e-3, lr_step=10, lr_gamma=0.75,
                            splits=SplitConfig(val_objects=0.1)),
    "paper": TrainConfig(epochs=30, batch_size=8, lr=1e-3, lr_step=None),
    # Room datasets (`uad-lite annotate rooms`): the shipped model trains on every group (every category),
    # the held-out study on training rooms only, without its held-out phrasings. Both use a pointwise head
    # (1 x 1 kernels) on per-patch normalised features and the localization term at 1.0: better on the
    # rendered held-out views; the presence term at 4.0: better peaks on the dev photos and a maximum that
    # drops for absent objects (docs/experiments/2026-training.md).
    "rooms": TrainConfig(**ROOMS, train_groups=("train", "heldout"), splits=SplitConfig(novel_instruction=0.0)),
    "rooms-study": TrainConfig(**ROOMS, train_groups=("train",), splits=SplitConfig(novel_instruction=0.15)),
}


def load_config(path: str | os.PathLike | None = None, preset: str = "default") -> TrainConfig:
    """A preset, updated by a JSON or TOML file's keys (nested tables for ``model``, ``cache`` and ``splits``).

    A file may name its own base with a top-level ``preset`` key.
    """
    doc = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"no config file {path}")
        try:
            if path.suffix == ".toml":
                import tomllib

                doc = tomllib.loads(path.read_text())
            else:
                doc = json.loads(path.read_text())
        except Exception as e:  # json.JSONDecodeError, tomllib.TOMLDecodeError, UnicodeDecodeError
            raise ConfigError(f"cannot parse {path}: {e}") from None
    preset = doc.pop("preset", preset)
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    return _merge(PRESETS[preset], doc)


def _merge(config: TrainConfig, doc: dict) -> TrainConfig:
    merged = config.to_dict()
    for key, value in doc.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            for k, v in value.items():
                if isinstance(v, dict) and isinstance(merged[key].get(k), dict):
                    merged[key][k] = {**merged[key][k], **v}
                else:
                    merged[key][k] = v
        else:
            merged[key] = value
    return TrainConfig.from_dict(merged)


@dataclass
class Distributed:
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed() -> Distributed:
    """Join the process group torchrun describes (gloo, CPU); a plain run is rank 0 of 1."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("gloo")
    return Distributed(int(os.environ.get("RANK", "0")), world)


def phrasing_table(cache: FeatureCache, exclude: set[str] = frozenset()) -> list[np.ndarray]:
    """Per task, the indices of the phrasings training may use (all but `exclude`; a task whose every
    phrasing is excluded keeps none, and its slots are skipped)."""
    return [np.array([i for i in task if cache.instructions[i] not in exclude], np.int64) for task in cache.tasks]


TARGETS = ("mask", "similarity")


def _targets(cache: FeatureCache, kind: str) -> np.ndarray:
    if kind not in TARGETS:
        raise ConfigError(f"targets must be one of {', '.join(TARGETS)}, got {kind!r}")
    if kind == "similarity" and cache.similarity is None:
        raise ConfigError(f"{cache.folder} holds no similarity targets (only room caches do)")
    return cache.targets if kind == "mask" else cache.similarity


def same_part_negatives(cache: FeatureCache) -> list[np.ndarray]:
    """Per scene, the tasks to ask as absent objects: a part that an object in view has, on a category the view
    does not show (a drawer's knob is not the pot's knob, the spoon's handle is not the mug's), or, where no
    such task exists, any task of a category not in view. Needs a room cache (task keys, shown categories)."""
    if cache.task_keys is None or any("shown" not in s for s in cache.scenes):
        raise ConfigError(f"{cache.folder} keeps no task keys or shown categories (a room cache built before "
                          "version 3, or an annotation cache): rebuild it, or set hard_negatives to 0")
    categories = np.array([c for c, _ in cache.task_keys])
    parts = np.array([p for _, p in cache.task_keys])
    out = []
    for i, scene in enumerate(cache.scenes):
        absent = ~np.isin(categories, scene["shown"])
        in_view = [t for t in cache.slots[i] if t >= 0 and not absent[t]]
        same = absent & np.isin(parts, parts[in_view])
        out.append(np.flatnonzero(same if same.any() else absent))
    return out


def cache_batch(cache: FeatureCache, scenes: np.ndarray, phrasings: list[np.ndarray],
                rng: np.random.Generator | None, targets: np.ndarray | None = None,
                negatives: tuple[list[np.ndarray], int] | None = None):
    """Features, slot owners, one phrasing's embedding per slot (random with `rng`, else the first) and targets
    (from `targets`, the cache's mask targets by default). `negatives` (per-scene candidate tasks, how many)
    adds that many absent-object slots per scene, drawn with `rng`, with all-zero targets."""
    order = np.sort(scenes)
    feats = torch.from_numpy(np.asarray(cache.features[order], np.float32))
    slots = cache.slots[order]
    b, s = np.nonzero(slots >= 0)
    tasks = slots[b, s]
    usable = np.array([len(phrasings[t]) > 0 for t in tasks], bool)
    b, s, tasks = b[usable], s[usable], tasks[usable]
    source = cache.targets if targets is None else targets
    maps = np.asarray(source[order][b, s], np.float32)
    if negatives is not None and rng is not None:
        candidates, count = negatives
        extra = [(j, t) for j, i in enumerate(order)
                 for t in rng.permutation([t for t in candidates[i] if len(phrasings[t])])[:count]]
        if extra:
            b = np.concatenate([b, [j for j, _ in extra]])
            tasks = np.concatenate([tasks, [t for _, t in extra]]).astype(np.int64)
            maps = np.concatenate([maps, np.zeros((len(extra), *maps.shape[1:]), np.float32)])
    picks = [phrasings[t][rng.integers(len(phrasings[t]))] if rng is not None else phrasings[t][0] for t in tasks]
    lang = torch.from_numpy(cache.embeddings[np.asarray(picks, np.int64)])
    return feats, torch.from_numpy(np.asarray(b, np.int64)), lang, torch.from_numpy(maps)


def noisy_text(lang: torch.Tensor, length: float, rng: np.random.Generator) -> torch.Tensor:
    """Each unit text embedding moved by a random vector of `length` and scaled back to unit length, so that
    the head answers alike for wordings near the trained phrasings, not only for those phrasings."""
    offset = torch.from_numpy(rng.standard_normal(lang.shape).astype(np.float32))
    moved = lang + length * offset / offset.norm(dim=1, keepdim=True)
    return moved / moved.norm(dim=1, keepdim=True)


class _DDPHead(torch.nn.Module):
    """Routes the stem and query through one forward call, so DDP sees every parameter used."""

    def __init__(self, head: FiLMHead):
        super().__init__()
        self.head = head

    def forward(self, feats, owner, lang):
        return self.head.query(self.head.stem(feats)[owner], lang)


def _step_loss(model: torch.nn.Module, batch, localization: float = 0.0, presence: float = 0.0) -> torch.Tensor:
    """BCE with logits at patch level, plus `localization` times the cross-entropy of the map's spatial
    softmax against the target normalised to a distribution (slots with a target only): BCE alone lets a
    small part's map stay near zero everywhere, this term puts its peak on the part. `presence` weighs the
    BCE of each slot's largest logit against its target's largest value: in the patch mean, one bright patch
    on an absent object (the drawer's knob asked as the pot's) costs next to nothing; here it costs as much as
    a missed part, so the map's maximum learns to say whether the asked thing is in view."""
    feats, owner, lang, targets = batch
    logits = model(feats, owner, lang)[:, 0]
    loss = F.binary_cross_entropy_with_logits(logits, targets)
    if localization:
        mass = targets.flatten(1).sum(1)
        hit = mass > 0
        if hit.any():
            where = targets.flatten(1)[hit] / mass[hit, None]
            loss = loss - localization * (where * F.log_softmax(logits.flatten(1)[hit], 1)).sum(1).mean()
    if presence:
        loss = loss + presence * F.binary_cross_entropy_with_logits(logits.flatten(1).amax(1), targets.flatten(1).amax(1))
    return loss


def train(cache: FeatureCache, config: TrainConfig, out: str | os.PathLike, resume: bool = False,
          meta: dict | None = None, progress: bool = True, log=print, exclude: set[str] = frozenset()) -> Checkpoint:
    """Train a head on `cache`, writing a checkpoint to `out` after every epoch (atomically).

    Scenes of ``config.train_groups`` are trained on, ``val`` scenes validate; each slot is asked with
    one of its task's phrasings, drawn anew every epoch, never one in `exclude` (held-out instructions).
    With `resume`, an existing `out` is continued from its last finished epoch. Under torchrun, each rank
    takes its share of every epoch's batches and rank 0 writes the files.
    """
    from tqdm import tqdm

    out = Path(out)
    ddp = init_distributed()
    torch.manual_seed(config.seed)
    head = FiLMHead(config.model.head)
    if config.model.head.in_channels != cache.meta["dim"] or config.model.head.lang_dim != cache.embeddings.shape[1]:
        raise ConfigError(f"head expects {config.model.head.in_channels}-d features and "
                          f"{config.model.head.lang_dim}-d text, the cache holds {cache.meta['dim']} and "
                          f"{cache.embeddings.shape[1]}")
    optimizer = torch.optim.Adam(head.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.StepLR(optimizer, config.lr_step, config.lr_gamma) if config.lr_step else None
    history: list[dict] = []
    start = 0
    if resume and out.exists():
        state = load_state(out)
        if state.get("format") != CHECKPOINT_FORMAT or "train_state" not in state:
            raise WeightsError(f"{out} is not a resumable training checkpoint")
        head.load_state_dict(state["head"])
        optimizer.load_state_dict(state["train_state"]["optimizer"])
        if scheduler and state["train_state"].get("scheduler"):
            scheduler.load_state_dict(state["train_state"]["scheduler"])
        history, start = state["train_state"]["history"], state["train_state"]["epoch"]
        log(f"resuming after epoch {start} of {config.epochs}")
    model = _DDPHead(head)
    if ddp.world > 1:
        model = torch.nn.parallel.DistributedDataParallel(model)
    train_idx, val_idx = cache.split(*config.train_groups), cache.split("val")
    phrasings = phrasing_table(cache, exclude)
    targets = _targets(cache, config.targets)
    negatives = (same_part_negatives(cache), config.hard_negatives) if config.hard_negatives else None
    if len(train_idx) == 0:
        raise ConfigError("the feature cache has no training scenes")
    per_rank = math.ceil(len(train_idx) / config.batch_size / ddp.world)
    for epoch in range(start, config.epochs):
        t0 = time.time()
        perm = np.random.default_rng([config.seed, epoch]).permutation(train_idx)
        batches = [perm[i:i + config.batch_size] for i in range(0, len(perm), config.batch_size)]
        batches = batches[ddp.rank::ddp.world][:per_rank]
        model.train()
        total, count = 0.0, 0
        bar = tqdm(batches, desc=f"epoch {epoch + 1}/{config.epochs}", unit="batch",
                   disable=not (progress and ddp.main), leave=False)
        for k, scenes in enumerate(bar):
            rng = np.random.default_rng([config.seed, epoch, k, ddp.rank])
            batch = cache_batch(cache, scenes, phrasings, rng, targets, negatives)
            if config.text_noise:
                batch = (*batch[:2], noisy_text(batch[2], config.text_noise, rng), batch[3])
            loss = _step_loss(model, batch, config.localization, config.presence)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(batch[3])
            count += len(batch[3])
            bar.set_postfix(loss=f"{total / max(count, 1):.4f}")
        train_loss = _reduce_mean(total, count, ddp)
        val_loss = evaluate_loss(head, cache, val_idx, config.batch_size, phrasings, targets) if len(val_idx) else None
        if scheduler:
            scheduler.step()
        history.append({"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss,
                        "lr": optimizer.param_groups[0]["lr"], "seconds": round(time.time() - t0, 1)})
        if ddp.main:
            log(f"epoch {epoch + 1}/{config.epochs}: train loss {train_loss:.4f}"
                + (f", val loss {val_loss:.4f}" if val_loss is not None else "") + f" ({time.time() - t0:.0f} s)")
            _save(out, head, optimizer, scheduler, config, history, meta or {}, epoch + 1)
            plot_history(history, out.with_name(out.name + ".loss.png"))
    if ddp.world > 1:
        dist.barrier()
    return Checkpoint(config.model, head.state_dict(), _meta(meta or {}, config, history))


def _reduce_mean(total: float, count: int, ddp: Distributed) -> float:
    if ddp.world > 1:
        t = torch.tensor([total, float(count)], dtype=torch.float64)
        dist.all_reduce(t)
        total, count = float(t[0]), int(t[1])
    return total / max(count, 1)


@torch.no_grad()
def evaluate_loss(head: FiLMHead, cache: FeatureCache, scenes: np.ndarray, batch_size: int,
                  phrasings: list[np.ndarray] | None = None, source: np.ndarray | None = None) -> float:
    head.eval()
    phrasings = phrasings if phrasings is not None else phrasing_table(cache)
    total, count = 0.0, 0
    for i in range(0, len(scenes), batch_size):
        feats, owner, lang, targets = cache_batch(cache, scenes[i:i + batch_size], phrasings, None, source)
        logits = head.query(head.stem(feats)[owner], lang)[:, 0]
        total += float(F.binary_cross_entropy_with_logits(logits, targets)) * len(targets)
        count += len(targets)
    return total / max(count, 1)


def _meta(meta: dict, config: TrainConfig, history: list[dict]) -> dict:
    last = history[-1] if history else {}
    summary = (f"FiLM head trained {last.get('epoch', 0)} epochs"
               + (f", val loss {last['val_loss']:.4f}" if last.get("val_loss") is not None else ""))
    return {"summary": summary, "licence": "MIT", **meta, "train_config": config.to_dict(), "history": history}


def _save(out: Path, head, optimizer, scheduler, config: TrainConfig, history, meta, epoch: int) -> None:
    doc = {"format": CHECKPOINT_FORMAT, "config": config.model.to_dict(), "head": head.state_dict(),
           "meta": _meta(meta, config, history),
           "train_state": {"epoch": epoch, "optimizer": optimizer.state_dict(),
                           "scheduler": scheduler.state_dict() if scheduler else None, "history": history}}
    save_state(out, doc)


def plot_history(history: list[dict], path: Path) -> None:
    """Loss curves (train and validation) per epoch as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.plot(epochs, [h["train_loss"] for h in history], "o-", label="train")
    if any(h["val_loss"] is not None for h in history):
        ax.plot(epochs, [h["val_loss"] for h in history], "s-", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("BCE loss (patch level)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
