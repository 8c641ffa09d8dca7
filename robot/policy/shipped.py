"""The policies that ship with uad-lite: a trained affordance policy per task, in ``uad_lite/robot/policies/<task>/``.

`uad-lite robot eval --obs affordance` uses the task's shipped policy when no ``--checkpoint`` is given and none
was trained at the default path (`policy_checkpoint`). A shipped policy is a `uad_lite.nn.statefile` (tensors in
safetensors, the rest JSON; loading runs no code) holding the weights and what evaluation checks (observation
version, cameras, the bundle's fingerprint), without the optimiser and random states that let a checkpoint resume;
``<kind>.json`` beside it says, readable without torch, how it was trained and what it scored. `ship_policy` writes
both from a finished checkpoint (``uad-lite robot ship``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ... import errors
from ...atomic import write_json
from . import default_checkpoint

SHIPPED_DIR = Path(__file__).resolve().parent.parent / "policies"
RESUME_ONLY = ("optimizer", "scheduler", "numpy_rng", "augment_rng", "torch_rng")  # not shipped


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


def ship_policy(checkpoint: Path, note: str, records: list[Path] = (), root: Path | None = None) -> dict:
    """Write the finished policy `checkpoint` as its task's shipped policy (under `root`, default the package's
    folder), with `note` (how it was trained, whether it is final) and the success rates of its evaluation
    `records`; returns the JSON description written beside it."""
    from ...nn.statefile import save_state
    from .train import load_checkpoint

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
             "training": {"steps": state["step"], "samples": state["samples"], "episodes": len(state["episodes"]),
                          "demos_digest": state.get("demos_digest"), "seed": state["train_config"]["seed"],
                          "train_wall_s": round(state["wall_s"], 1), "final_losses": last},
             "model_config": state["model_config"], "success": _success(list(records))}
    shipped["shipped"] = about
    path = shipped_policy(state["task"], state["obs"], root)
    save_state(path, shipped)
    write_json(path.with_suffix(".json"), about)
    return {**about, "path": str(path), "bytes": path.stat().st_size}
