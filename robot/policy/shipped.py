"""The policies that ship with uad-lite: a trained affordance policy per task, in ``uad_lite/robot/policies/<task>/``.

`uad-lite robot eval --obs affordance` uses the task's shipped policy when no ``--checkpoint`` is given and none
was trained at the default path (`policy_checkpoint`). A shipped policy is a `uad_lite.nn.statefile` (tensors in
safetensors, the rest JSON; loading runs no code) holding the weights and what evaluation checks (observation
version, cameras, the bundle's fingerprint), without the optimiser and random states that let a checkpoint resume;
``<kind>.json`` beside it says, readable without torch, how it was trained and what it scored. `ship_policy` writes
both from a finished checkpoint (``uad-lite robot ship``).

A policy reads the maps of the bundle it was trained on (its fingerprint), so the head behind every shipped
policy's bundle is kept too, in ``policies/heads/<fingerprint>/`` (a head folder, 1.5 MB): once the default head
moves on, `pinned_bundle` rebuilds that bundle from it (once, into the bundle home) and the shipped policies keep
seeing the maps they were trained on.
"""

from __future__ import annotations

import json
from pathlib import Path

from ... import errors
from ...atomic import write_json
from . import default_checkpoint
from .observations import observation_kind

SHIPPED_DIR = Path(__file__).resolve().parent.parent / "policies"
RESUME_ONLY = ("optimizer", "scheduler", "numpy_rng", "augment_rng", "torch_rng")  # not shipped
HEAD_FILES = ("config.json", "head.safetensors")   # a released head folder, as export/default_model holds it


def pinned_head(fingerprint: str, root: Path | None = None) -> Path:
    """Where the head behind bundle `fingerprint` is kept (it may not exist)."""
    return Path(root or SHIPPED_DIR) / "heads" / fingerprint


def _build_pinned(head: Path, fingerprint: str) -> Path:
    """The bundle of `head` in the bundle home (built unless one with `fingerprint` is there); raises unless
    the bundle has that fingerprint."""
    from ... import errors as uad_errors
    from ...bundle import Bundle, home
    from ...export import build_bundle
    from .observations import bundle_fingerprint

    out = home() / "bundles" / f"policy-{fingerprint}"
    try:
        if bundle_fingerprint(Bundle.open(out)) == fingerprint:
            return out
    except uad_errors.UADError:
        pass
    built = bundle_fingerprint(build_bundle(head, out, name=f"policy-{fingerprint}", force=True))
    if built != fingerprint:
        raise errors.ConfigError(f"the bundle built from {head} has fingerprint {built}, not {fingerprint} "
                                 "(another head, or other export versions)")
    return out


def pinned_bundle(fingerprint: str, root: Path | None = None) -> Path | None:
    """A bundle with `fingerprint`, rebuilt from its pinned head (on first use), or None if none is pinned."""
    head = pinned_head(fingerprint, root)
    return _build_pinned(head, fingerprint) if (head / HEAD_FILES[0]).is_file() else None


def pin_head(head: Path, fingerprint: str, root: Path | None = None) -> Path:
    """Keep the head folder `head` as the one behind bundle `fingerprint`, once a bundle built from it is found
    to have that fingerprint; returns the pinned folder (already pinned: left as it is)."""
    import shutil

    from ...atomic import atomic_path

    dest = pinned_head(fingerprint, root)
    if (dest / HEAD_FILES[0]).is_file():
        return dest
    _build_pinned(Path(head), fingerprint)
    dest.mkdir(parents=True, exist_ok=True)
    for name in reversed(HEAD_FILES):  # config.json, which marks the folder as pinned, last
        with atomic_path(dest / name) as tmp:
            shutil.copyfile(Path(head) / name, tmp)
    return dest


def shipped_policy(task: str, kind: str, root: Path | None = None) -> Path:
    """Where the shipped policy of observation kind `kind` for `task` lies (it may not exist)."""
    return Path(root or SHIPPED_DIR) / task / f"{kind}.safetensors"


def policy_checkpoint(task: str, kind: str, train_seed: int = 0, checkpoint: Path | None = None,
                      root: Path | None = None) -> Path:
    """The checkpoint evaluation reads: `checkpoint` if given; else the one trained at the default path of
    `train_seed`; else, for training seed 0, the shipped policy if there is one; else the default path (which
    then fails to load, saying how to train it)."""
    if checkpoint is not None:
        return Path(checkpoint)
    trained = default_checkpoint(task, kind, train_seed)
    shipped = shipped_policy(task, kind, root)
    return shipped if not trained.exists() and train_seed == 0 and shipped.is_file() else trained


def _success(records: list[Path]) -> dict:
    """``{setting: {"successes", "trials", "rate"}}`` from evaluation record files (`evaluate_policy`'s)."""
    out = {}
    for path in records:
        try:
            r = json.loads(Path(path).read_text())
            setting, outcomes = r["setting"], r["outcomes"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise errors.ConfigError(f"{path} is not an evaluation record ({type(e).__name__})") from None
        k = sum(bool(o["success"]) for o in outcomes)
        out[setting] = {"successes": k, "trials": len(outcomes), "rate": round(k / max(1, len(outcomes)), 3)}
    return out


def ship_policy(checkpoint: Path, note: str, records: list[Path] = (), root: Path | None = None,
                head: Path | None = None) -> dict:
    """Write the finished policy `checkpoint` as its task's shipped policy (under `root`, default the package's
    folder), with `note` (how it was trained, whether it is final) and the success rates of its evaluation
    `records`; a policy that reads maps also pins `head` (default: the package's default head), the head
    folder its bundle was built from (:func:`pin_head`). Returns the JSON description written beside it."""
    from ...nn.statefile import save_state
    from .train import load_checkpoint, recipe_of

    state = load_checkpoint(Path(checkpoint))
    if not state["complete"]:
        raise errors.ConfigError(f"{checkpoint} is unfinished (step {state['step']}): finish training it first")
    shipped = {k: v for k, v in state.items() if k not in RESUME_ONLY}
    # No machine paths in the package: the bundle by name and fingerprint, the demonstrations by digest.
    shipped["demos_dir"] = Path(state["demos_dir"]).name
    if state.get("bundle"):
        shipped["bundle"] = {**state["bundle"], "path": state["bundle"]["name"]}
    last = state["history"][-1] if state["history"] else {}
    about = {"task": state["task"], "obs": state["obs"], "obs_version": state.get("obs_version"),
             "note": note, "bundle": shipped["bundle"], "cameras": state["cameras"],
             "training": {"recipe": recipe_of(state["train_config"], state["model_config"]), "steps": state["step"],
                          "samples": state["samples"], "episodes": len(state["episodes"]),
                          "demos_digest": state.get("demos_digest"), "seed": state["train_config"]["seed"],
                          "train_wall_s": round(state["wall_s"], 1), "final_losses": last},
             "model_config": state["model_config"], "success": _success(list(records))}
    shipped["shipped"] = about
    if state.get("bundle") and not observation_kind(state["obs"]).backbone_only:
        from ...export import DEFAULT_CHECKPOINT

        pin_head(Path(head or DEFAULT_CHECKPOINT), state["bundle"]["fingerprint"], root)
    path = shipped_policy(state["task"], state["obs"], root)
    save_state(path, shipped)
    write_json(path.with_suffix(".json"), about)
    return {**about, "path": str(path), "bytes": path.stat().st_size}
