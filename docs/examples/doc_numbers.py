"""Regenerate every example number in the README and the docs from one bundle, in the spans marked
``<!-- numbers:NAME -->`` ... ``<!-- /numbers:NAME -->``.

    python docs/examples/doc_numbers.py [--bundle DIR]                  # the examples on the shipped photos
    python docs/examples/doc_numbers.py --photos DATA/eval --runs RUNS   # also the real-photo figures (uad-lite eval)
    python docs/examples/doc_numbers.py --screenshot                    # also redraw docs/serve.png (playwright)
    python docs/examples/doc_numbers.py --check [--bundle DIR]           # exit 1 if an example span has drifted

The real-photo figures need the two dev sets (DATA/eval/umd-i and DATA/eval/roboafford-dev, mask layout); their
span records the sha256 of the head it was measured with, so a test sees when the shipped head changes.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FILES = (ROOT / "README.md", ROOT / "docs" / "runtime.md")
SPAN = re.compile(r"(<!-- numbers:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /numbers:(?P=name) -->)", re.S)
NUMBER = re.compile(r"-?\d+\.\d+")
CUP = ["inside of the cup -- region to pour liquid into", "saucer -- region to put the cup down on"]
HANDLE = "handle of the mug -- region to grasp and lift"
PHOTO_SETS = {"umd-i": "UMD-i", "roboafford-dev": "RoboAfford dev"}
FIELDS = ("instruction", "question")
SIZE_BINS = ((0.0, 1.0), (1.0, 3.0), (3.0, 100.0))  # the part's share of the image, %


def head_sha256() -> str:
    from uad_lite.export.builder import DEFAULT_CHECKPOINT

    folder = Path(DEFAULT_CHECKPOINT)  # the weights and the config (its calibration changes the maps too)
    return hashlib.sha256(b"".join((folder / name).read_bytes() for name in ("head.safetensors", "config.json"))
                          ).hexdigest()[:16]


def curl_block(model) -> str:
    """docs/runtime.md: the JSON API on the coffee photo, answered by the server's own `Demo`."""
    from uad_lite.assets import COFFEE
    from uad_lite.demo.server import Demo

    demo = Demo(model)
    image = demo.set_image(COFFEE.read_bytes())
    answer = demo.query(image["image"], CUP)
    i = image["image"]
    return (f"```console\n$ curl -s -H 'Content-Type: image/png' --data-binary @coffee.png http://127.0.0.1:7860/api/images\n"
            f"{json.dumps(image)}\n"
            f"$ curl -s -H 'Content-Type: application/json' http://127.0.0.1:7860/api/images/{i}/query \\\n"
            f"       -d '{json.dumps({'instructions': CUP})}'\n{json.dumps(answer)}\n"
            f"$ curl -s -o saucer.npy -H 'Content-Type: application/json' http://127.0.0.1:7860/api/images/{i}/map.npy \\\n"
            f"       -d '{json.dumps({'instruction': CUP[1]})}'\n```\n")


def read_block(model) -> str:
    """README: how the values of maps on the coffee photo read."""
    import uad_lite
    from uad_lite.assets import COFFEE

    a = uad_lite.Affordance(COFFEE, model=model)
    handle, inside = a.query([HANDLE, CUP[0]])
    lines = ["```python", '>>> a = uad_lite.Affordance("src/uad_lite/assets/coffee.png")']
    for name, m in (("handle", handle), ("inside", inside)):
        lines += [f'>>> {name} = a.query("{m.instruction}")', f">>> {name}", repr(m)]
    lines += [">>> round(inside.score, 3), inside.points(3)", repr((round(inside.score, 3), inside.points(3))),
              ">>> int(inside.mask(0.5).sum()), int(handle.mask(0.5).sum())",
              repr((int(inside.mask(0.5).sum()), int(handle.mask(0.5).sum()))), "```"]
    return "\n".join(lines) + "\n"


PAGE = ["inside of the cup -- region to pour liquid into", "handle of the cup -- region to grasp and lift",
        "saucer -- region to put the cup down on"]


def page_block(model) -> str:
    """README: the maxima that the demo page's screenshot (docs/serve.png, `--screenshot`) shows."""
    from uad_lite.assets import COFFEE
    from uad_lite.demo.server import Demo

    demo = Demo(model)
    answer = demo.query(demo.set_image(COFFEE.read_bytes())["image"], PAGE)
    return ("The screenshot's maps, maximum and peak: " + "; ".join(
        f"\"{m['instruction']}\" {m['max']:.3f} at ({m['peak'][0]}, {m['peak'][1]})" for m in answer["maps"]) + ".\n")


def screenshot(model, path: Path) -> None:
    """The demo page on the coffee photo with the `PAGE` instructions, in Debian's headless Chromium (playwright)."""
    import shutil
    import threading

    from playwright import sync_api

    from uad_lite.assets import COFFEE
    from uad_lite.demo.server import Demo, DemoServer

    server = DemoServer(Demo(model), port=0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with sync_api.sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=shutil.which("chromium"), headless=True,
                                                 args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1240, "height": 660})
            page.goto(server.url)
            page.set_input_files("#file", str(COFFEE))
            page.wait_for_selector("#drop[data-image]", timeout=60_000)
            for i, text in enumerate(PAGE, 1):
                page.fill("#instruction", text)
                page.press("#instruction", "Enter")
                page.wait_for_selector(f".card:nth-child({i})[data-state=done]", timeout=60_000)
            page.screenshot(path=str(path), full_page=True)
            browser.close()
    finally:
        server.shutdown()
        server.server_close()


EXAMPLES = {"curl": curl_block, "read-a-map": read_block, "demo-page": page_block}


def photo_block(data: Path, runs: Path, bundle: str | None) -> str:
    """README: peak hit and AUC of the model (both wordings) and saliency on the two real-photo dev sets, and
    the model's peak hit by the part's size in the image, each from one `uad-lite eval` run."""
    scores, sizes = {}, {}
    for folder in PHOTO_SETS:
        for field in FIELDS:
            report = runs / f"{folder}-{field}"
            command = [sys.executable, "-m", "uad_lite", "eval", "--dataset", f"mask:{data / folder}", "--text-field",
                       field, "--baseline", "saliency", "--bootstrap", "1000", "--figures", "0", "--report", str(report),
                       "--json"] + (["--bundle", bundle] if bundle else [])
            summary = json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout)
            group = summary["groups"][-1]  # the whole set: "overall", or the one split of a set without splits
            scores[folder, field] = {m: {k: group["scores"][m][k]["mean"] for k in ("peak_hit", "auc")}
                                     for m in ("model", "saliency")}
            scores[folder, field]["n"] = group["n"]
            if field == "instruction":
                sizes[folder] = part_sizes(data / folder, report)
                splits = {g["split"]: g["scores"]["model"]["peak_hit"]["mean"] for g in summary["groups"][:-1]}
                if folder == "umd-i":
                    by_split = ", ".join(f"{name} {hit:.2f}" for name, hit in sorted(splits.items(), key=lambda s: -s[1]))
    rows = []
    for folder, title in PHOTO_SETS.items():
        inst, ques = scores[folder, "instruction"], scores[folder, "question"]
        rows.append(f"| {title}, {inst['n']} queries | {inst['model']['peak_hit']:.3f} / {ques['model']['peak_hit']:.3f} | "
                    f"{inst['model']['auc']:.3f} / {ques['model']['auc']:.3f} | {inst['saliency']['peak_hit']:.3f} | "
                    f"{inst['saliency']['auc']:.3f} |")
    share, hit = (np.concatenate([sizes[f][i] for f in PHOTO_SETS]) for i in (0, 1))
    by_size = ", ".join(f"{hit[(share >= lo) & (share < hi)].mean():.2f} for parts of {lo:g}-{hi:g} % "
                        f"({((share >= lo) & (share < hi)).sum()} queries)" for lo, hi in SIZE_BINS)
    by_size = by_size.replace("3-100 %", "over 3 %")
    return (f"<!-- head sha256 {head_sha256()} -->\n"
            "| real photos | peak hit, instruction / question | AUC, instruction / question | saliency peak hit | saliency AUC |\n"
            "|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
            f"Peak hit by the part's share of the image, instruction wording, both sets: {by_size}. "
            f"On UMD-i by affordance, instruction wording: {by_split}.\n")


def part_sizes(dataset: Path, report: Path) -> tuple[np.ndarray, np.ndarray]:
    """Each scored item's part as a percentage of its image, and the model's peak hit on it."""
    from uad_lite.evaluation.datasets import MaskDataset

    masks = MaskDataset(dataset)
    rows = list(csv.DictReader(open(report / "items.csv")))
    assert len(rows) == len(masks.items), f"{report} scored another dataset than {dataset}"
    share = np.array([masks.load_target(item).mean() * 100 for item in masks.items])
    return share, np.array([float(r["model:peak_hit"]) for r in rows])


def generate(model, photos: str | None = None) -> dict[str, str]:
    return {name: make(model) for name, make in EXAMPLES.items()} | ({"real-photos": photos} if photos else {})


def rewrite(text: str, blocks: dict[str, str]) -> str:
    return SPAN.sub(lambda m: m.group(1) + blocks.get(m["name"], m["body"]) + m.group(4), text)


def spans(text: str) -> dict[str, str]:
    return {m["name"]: m["body"] for m in SPAN.finditer(text)}


def drift(written: str, generated: str, tolerance: float = 2e-3) -> bool:
    """Whether two renderings of a span differ beyond float noise (and any time measured)."""
    written, generated = (re.sub(r'"seconds": [\d.]+', '"seconds": S', s) for s in (written, generated))
    if NUMBER.sub("#", written) != NUMBER.sub("#", generated):
        return True
    a, b = (np.array([float(x) for x in NUMBER.findall(s)]) for s in (written, generated))
    return bool(np.any(np.abs(a - b) > tolerance))


def main(argv=None) -> int:
    import uad_lite

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bundle", help="bundle folder (default: the default bundle)")
    p.add_argument("--photos", type=Path, help="folder holding umd-i/ and roboafford-dev/: also rerun the real-photo figures")
    p.add_argument("--runs", type=Path, default=Path("runs/doc-numbers"), help="where the eval reports go (default runs/doc-numbers)")
    p.add_argument("--screenshot", action="store_true", help="also redraw docs/serve.png (playwright, chromium)")
    p.add_argument("--check", action="store_true", help="compare instead of writing; exit 1 on drift")
    args = p.parse_args(argv)
    model = uad_lite.load(args.bundle)
    if args.screenshot and not args.check:
        screenshot(model, ROOT / "docs" / "serve.png")
    blocks = generate(model, photo_block(args.photos, args.runs, args.bundle) if args.photos else None)
    stale = []
    for path in FILES:
        text = path.read_text()
        if args.check:
            stale += [f"{path.relative_to(ROOT)}: {name}" for name, body in spans(text).items()
                      if name in blocks and drift(body, blocks[name])]
        elif rewrite(text, blocks) != text:
            path.write_text(rewrite(text, blocks))
            print(f"rewrote {path.relative_to(ROOT)}")
    if stale:
        print("stale example numbers (run python docs/examples/doc_numbers.py):\n  " + "\n  ".join(stale))
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
