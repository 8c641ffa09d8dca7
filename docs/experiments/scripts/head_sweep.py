"""Head sweeps on a room feature cache: train a head with JSON overrides, calibrate it on the cache's val views
(the fit, its ECE and the absent objects' share below 0.2), score its peak there and on the heldout views (patch
level), and its maps on real-photo mask datasets, by split.

    python docs/experiments/scripts/head_sweep.py CACHE NAME '{"epochs": 4, "kernels": [1, 1, 1]}' \
        --photos DATA/umd-i DATA/roboafford-dev --out RUNS/sweep

Override keys: any TrainConfig field, "preset", "kernels"/"filters"/"normalize" (the head), "upto" (the first N
scenes only), "train_views" (train only on scenes made from these view numbers of a room, e.g. [0, 2, 3, 5]:
no close-ups; validation keeps every view). The backbone and its input size (and so the photos' features) are the ones the cache was built with.
Results are appended to OUT/results.jsonl; OUT/NAME.pt is reused when it exists.
"""
import json, sys, time
from dataclasses import replace
from pathlib import Path
import numpy as np, torch
from uad_lite.train.cache import FeatureCache
from uad_lite.train.trainer import cache_batch, load_config, train, phrasing_table
from uad_lite import metrics
from uad_lite.preprocess import Preprocess
from uad_lite.runtime import load, upsample_bilinear, sigmoid

def dev_features(root: Path, cache_path: Path, features: dict):
    """The photos' features from the cache's `features` fingerprint (backbone and preprocessing: the default
    bundle's, or torch's for another config), kept in
    `cache_path`."""
    if cache_path.exists():
        d = np.load(cache_path, allow_pickle=False)
        return {k: d[k] for k in d.files}
    from uad_lite.train.recipe import feature_extractors
    cfg = load_config(None, "rooms")
    extract = feature_extractors(replace(cfg, model=model_of(cfg.model, features)))[0]
    rows = [json.loads(l) for l in (root / "annotations.jsonl").read_text().splitlines()]
    out = {}
    from PIL import Image
    for i, r in enumerate(rows):
        out[f"f{i}"] = extract(np.asarray(Image.open(root / r["image"]).convert("RGB")))[None]
        out[f"m{i}"] = np.asarray(Image.open(root / r["mask"]).convert("L")) > 127
    np.savez(cache_path, **out)
    return out

def model_of(model, features: dict):
    """`model` with the backbone and preprocessing of a cache's features fingerprint."""
    return replace(model, backbone=features["backbone"], preprocess=Preprocess.from_dict(features["preprocess"]))

def score_dev(head, text, root: Path, cache_path: Path, features: dict, fields=("instruction", "question")):
    d = dev_features(root, cache_path, features)
    rows = [json.loads(l) for l in (root / "annotations.jsonl").read_text().splitlines()]
    res = {}
    for field in fields:
        emb = torch.from_numpy(np.asarray(text.encode([r[field] for r in rows]), np.float32))
        ph, tp, au = [], [], []
        for i, r in enumerate(rows):
            with torch.no_grad():
                lg = head(torch.from_numpy(d[f"f{i}"]), emb[i:i+1])[0, 0].numpy()
            mask = d[f"m{i}"]
            pred = upsample_bilinear(sigmoid(lg), *mask.shape)
            ph.append(metrics.peak_hit(pred, mask)); tp.append(metrics.top_precision(pred, mask)); au.append(metrics.auc(pred, mask))
        split_of = [r.get("split", "all") for r in rows]
        by_split = {k: round(float(np.mean([h for h, s in zip(ph, split_of) if s == k])), 3) for k in sorted(set(split_of))}
        res[field] = {"peak": round(float(np.mean(ph)), 3), "top1": round(float(np.mean(tp)), 3), "auc": round(float(np.mean(au)), 3),
                      "by_split": by_split, "hits": [int(x > 0.5) for x in ph]}
    return res

def score_val(head, cache, groups=("val",)):
    idx = cache.split(*groups)
    ph = phrasing_table(cache)
    hits, n = 0, 0
    for i in range(0, len(idx), 16):
        feats, owner, lang, tg = cache_batch(cache, idx[i:i+16], ph, None)
        with torch.no_grad():
            lg = head.query(head.stem(feats)[owner], lang)[:, 0]
        pos = tg.flatten(1).sum(1) > 0
        am = lg.flatten(1).argmax(1)
        hits += int((tg.flatten(1)[torch.arange(len(am)), am] > 0)[pos].sum()); n += int(pos.sum())
    return round(hits / max(n, 1), 3)

if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser()
    ap.add_argument("cache"); ap.add_argument("name"); ap.add_argument("overrides", nargs="?", default="{}")
    ap.add_argument("--photos", type=Path, nargs="+", required=True); ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    cache_dir, name, overrides = args.cache, args.name, json.loads(args.overrides)
    args.out.mkdir(parents=True, exist_ok=True)
    upto = overrides.pop("upto", None)
    train_views = overrides.pop("train_views", None)
    cfg = load_config(None, overrides.pop("preset", "rooms"))
    head = {k: overrides.pop(k) for k in ("filters", "kernels", "normalize") if k in overrides}
    head = {k: tuple(v) if isinstance(v, list) else v for k, v in head.items()}
    cfg = replace(cfg, **{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    if head:
        from uad_lite.nn.head import HeadConfig
        cfg = replace(cfg, model=replace(cfg.model, head=replace(cfg.model.head, **head)))
    overrides.update(head)
    cache = FeatureCache(cache_dir)
    features = cache.meta["fingerprint"]["features"]
    backbone = features["backbone"]
    cfg = replace(cfg, model=model_of(cfg.model, features))
    if upto:
        cache.scenes = cache.scenes[:upto]
    if train_views is not None:
        for s in cache.scenes:
            if s["split"] != "val" and int(Path(s["view"]).stem.split("_")[1]) not in train_views:
                s["split"] = "unused"
    t = time.time()
    path = args.out / f"{name}.pt"
    if not path.exists():
        partial = path.with_suffix(".partial.pt")     # resumable: a killed sweep continues from its last epoch
        train(cache, cfg, partial, resume=True, progress=False, log=lambda *a: print(name, *a, file=sys.stderr, flush=True))
        partial.replace(path)
    train_s = round(time.time() - t)
    from uad_lite.train.calibrate import calibrate_checkpoint
    fit = calibrate_checkpoint(path, cache)
    from uad_lite.nn.head import FiLMHead
    from uad_lite.nn.text import load_text_encoder
    from uad_lite.nn.model import load_checkpoint
    ck = load_checkpoint(path)
    head = FiLMHead(cfg.model.head); head.load_state_dict(ck.head_state); head.eval()
    text = load_text_encoder(**cfg.model.text_encoder)
    out = {"name": name, "overrides": {**overrides, "upto": upto, "train_views": train_views}, "train_s": train_s, "val_peak": score_val(head, cache),
           "heldout_peak": score_val(head, cache, ("heldout",)) if not set(cfg.train_groups) >= {"heldout"} else None,
           "calibration": {**ck.meta["calibration"], "ece": fit["ece"], "absent_below_0.2": fit["absent_below"]["share"]},
           "dev": {photos.name: score_dev(head, text, photos, args.out / f"photo_features_{photos.name}{backbone.get('layer', '')}"
                                                                        f"_{cfg.model.preprocess.max_side}.npz", features)
                   for photos in args.photos},
           "loss": ck.meta["history"][-1]["train_loss"]}
    print(json.dumps(out))
    with open(args.out / "results.jsonl", "a") as f:
        f.write(json.dumps(out) + "\n")
