"""``uad-lite annotate``: build an annotation dataset; ``annotate show``, ``list`` and ``assets``.

Imports only argparse-level things at module level: the pipeline loads when a command runs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import ConfigError
from .similarity import DEFAULT_SIMILARITY, SIMILARITIES

DEFAULT_SOURCES = ("metaworld", "kitchen", "adroit", "robosuite", "pybullet", "libero", "object_sim")


def add_parser(sub) -> None:
    p = sub.add_parser("annotate", help="annotate 3D objects into <image, instruction, affordance map> triples",
                       description="Render objects, cluster fused DINOv2 features into regions, ask a VLM (or the "
                                   "offline `parts` provider) for instructions, and write the maps.")
    p.add_argument("--source", action="append", metavar="NAME",
                   help="asset source (repeat for several; 'offline' = every built-in offline source available)")
    p.add_argument("--source-option", action="append", default=[], metavar="[SOURCE.]KEY=VALUE",
                   help="option of a source, e.g. object_sim.path=DIR or path=DIR")
    p.add_argument("--vlm", default="parts", help="VLM provider (default: parts)")
    p.add_argument("--vlm-option", action="append", default=[], metavar="KEY=VALUE",
                   help="provider option, e.g. model=gpt-4o, base_url=http://localhost:8000/v1, cache=off")
    p.add_argument("--clusterer", default="meanshift")
    p.add_argument("--clusterer-option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--view-selector", default="coverage")
    p.add_argument("--view-selector-option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--part-labeller", default="auto",
                   help="parts from geometric rules for unsplit assets: auto (the rule for the category), off, or a "
                        "labeller's name (default: auto)")
    p.add_argument("--part-labeller-option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--similarity", choices=SIMILARITIES, default=DEFAULT_SIMILARITY,
                   help="how maps score points against the region's mean feature: centred (cosine after "
                        "subtracting the object's mean feature) or cosine (raw, as the paper) (default: centred)")
    p.add_argument("--out", type=Path, help="dataset folder (created; rerunning resumes)")
    p.add_argument("--limit", type=int, help="at most this many assets (after --only)")
    p.add_argument("--only", action="append", default=[], metavar="TEXT",
                   help="keep assets whose id or category contains TEXT (repeatable)")
    p.add_argument("--views", type=int, default=14, help="views per object (default 14)")
    p.add_argument("--size", type=int, default=448, help="view size in pixels (default 448)")
    p.add_argument("--feature-side", type=int, default=448, help="longest side of the backbone input (default 448)")
    p.add_argument("--bundle", type=Path, help="bundle whose backbone gives the features (default: the default bundle)")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--jobs", type=int, help="parallel objects (default: one per CPU)")
    p.add_argument("--threads", type=int, help="onnxruntime threads per job (default: CPUs / jobs)")
    p.add_argument("--ray-address", help="Ray cluster address (default: start a local one)")
    p.add_argument("--retry-failed", action="store_true", help="retry objects that failed in an earlier run")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_annotate)
    asub = p.add_subparsers(dest="annotate_command", metavar="{rooms,show,list,assets,parts,remap,stats}")

    rooms = asub.add_parser("rooms", help="stage objects together in rooms and render views with exact part masks "
                                          "(the default model's training data; resumable)")
    rooms.add_argument("--source", action="append", metavar="NAME", help="asset source(s) of mesh objects "
                                                                         "(default: procedural)")
    rooms.add_argument("--source-option", action="append", default=[], metavar="[SOURCE.]KEY=VALUE",
                       help="e.g. count=30 (procedural: objects per category)")
    rooms.add_argument("--vlm", default="parts", help="provider that phrases each part's task (default: parts)")
    rooms.add_argument("--vlm-option", action="append", default=[], metavar="KEY=VALUE")
    rooms.add_argument("--out", type=Path, required=True, help="room dataset folder (created; rerunning resumes)")
    rooms.add_argument("--rooms", type=int, default=700, help="rooms to stage (default 700)")
    rooms.add_argument("--views", type=int, default=6, help="views per room (default 6)")
    rooms.add_argument("--seed", type=int, default=0)
    rooms.add_argument("--no-progress", action="store_true")
    rooms.set_defaults(func=_rooms)

    show = asub.add_parser("show", help="contact sheet PNG of one object: views, regions, each instruction's map")
    show.add_argument("dir", type=Path, help="dataset folder")
    show.add_argument("object", help="object id (source/name) or folder name")
    show.add_argument("--out", type=Path, help="PNG to write (default: DIR/sheets/OBJECT.png)")
    show.add_argument("--max-views", type=int, help="show at most this many views")
    show.set_defaults(func=_show)

    lst = asub.add_parser("list", help="installed plugins: sources, VLM providers, clusterers, view selectors")
    lst.set_defaults(func=_list)

    assets = asub.add_parser("assets", help="the assets of sources, with category, parts, links and licence")
    assets.add_argument("--source", action="append", metavar="NAME")
    assets.add_argument("--source-option", action="append", default=[], metavar="[SOURCE.]KEY=VALUE")
    assets.add_argument("--parts", action="store_true", help="load each model to list its parts and links (slower)")
    assets.add_argument("--json", action="store_true", help="one JSON object per asset")
    assets.set_defaults(func=_assets)

    parts = asub.add_parser("parts", help="render assets and write a PNG of their part labels per asset (the "
                                          "package's parts, or a geometric rule's), without the backbone")
    parts.add_argument("--source", action="append", metavar="NAME")
    parts.add_argument("--source-option", action="append", default=[], metavar="[SOURCE.]KEY=VALUE")
    parts.add_argument("--only", action="append", default=[], metavar="TEXT")
    parts.add_argument("--part-labeller", default="auto")
    parts.add_argument("--part-labeller-option", action="append", default=[], metavar="KEY=VALUE")
    parts.add_argument("--views", type=int, default=6)
    parts.add_argument("--size", type=int, default=320)
    parts.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    parts.set_defaults(func=_parts)

    remap = asub.add_parser("remap", help="recompute a dataset's maps with another similarity from its stored "
                                          "features (resumable, atomic per object; no backbone)")
    remap.add_argument("dir", type=Path, help="dataset folder")
    remap.add_argument("--similarity", choices=SIMILARITIES, required=True)
    remap.add_argument("--no-progress", action="store_true")
    remap.set_defaults(func=_remap)

    stats = asub.add_parser("stats", help="what a dataset holds, by source and category")
    stats.add_argument("dir", type=Path, help="dataset folder")
    stats.add_argument("--json", action="store_true")
    stats.set_defaults(func=_stats)


def parse_options(pairs: list[str], what: str) -> dict:
    """``["k=v", ...]`` -> dict, with numbers, true/false and none parsed."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"{what} must look like KEY=VALUE, got {pair!r}")
        out[key.strip()] = _value(value.strip())
    return out


def _value(text: str):
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if lowered in ("none", "null"):
        return None
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def source_assets(names: list[str] | None, option_pairs: list[str]):
    """(assets, notes) of the named sources. 'offline' (the default) expands to every built-in offline
    source and skips, with a note, those not installed here; a source named outright must be usable.
    Options: ``SOURCE.KEY=VALUE`` for one source, ``KEY=VALUE`` for every named source."""
    from .registry import registry

    reg = registry()
    names = list(names or ["offline"])
    expanded = list(dict.fromkeys(n2 for n in names for n2 in (DEFAULT_SOURCES if n == "offline" else (n,))))
    options: dict[str, dict] = {n: {} for n in expanded}
    for pair in option_pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--source-option must look like [SOURCE.]KEY=VALUE, got {pair!r}")
        src, dot, opt = key.rpartition(".")
        if dot and src not in options:
            raise ConfigError(f"--source-option {pair!r} names source {src!r}, which is not among {expanded}")
        for target in ([src] if dot else expanded):
            options[target][opt] = _value(value)
    assets, notes = [], []
    for name in expanded:
        source = reg.create("source", name, options[name])
        reason = getattr(source, "unavailable", lambda: None)()
        if reason:
            if name in names:
                raise ConfigError(f"source {name}: {reason}")
            notes.append(f"skipping source {name}: {reason}")
            continue
        assets += source.assets()
    return assets, notes


def _annotate(args) -> int:
    if args.annotate_command:
        return args.func(args)
    if args.out is None:
        raise ConfigError("--out DIR is required")
    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit must be at least 1, got {args.limit}")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {args.jobs}")
    from .pipeline import AnnotateConfig, run
    from .registry import registry

    reg = registry()
    for kind, name in (("vlm", args.vlm), ("clusterer", args.clusterer), ("view-selector", args.view_selector)):
        reg.get(kind, name)
    _check_part_labeller(args.part_labeller)
    config = AnnotateConfig(
        vlm=args.vlm, vlm_options=parse_options(args.vlm_option, "--vlm-option"),
        clusterer=args.clusterer, clusterer_options=parse_options(args.clusterer_option, "--clusterer-option"),
        view_selector=args.view_selector,
        view_selector_options=parse_options(args.view_selector_option, "--view-selector-option"),
        part_labeller=args.part_labeller,
        part_labeller_options=parse_options(args.part_labeller_option, "--part-labeller-option"),
        similarity=args.similarity, views=args.views, size=args.size, feature_side=args.feature_side,
        bundle=str(args.bundle) if args.bundle else None, threads=args.threads)
    # build each plugin once here, so that bad options fail before any work starts
    reg.create("vlm", config.vlm, config.vlm_options)
    reg.create("clusterer", config.clusterer, config.clusterer_options)
    reg.create("view-selector", config.view_selector, config.view_selector_options)
    if config.part_labeller not in ("auto", "off"):
        reg.create("part-labeller", config.part_labeller, config.part_labeller_options)
    assets, notes = source_assets(args.source, args.source_option)
    for note in notes:
        print(note, file=sys.stderr)
    if args.only:
        assets = [a for a in assets if any(t in a.id or t in a.category for t in args.only)]
    if args.limit:
        assets = assets[: args.limit]
    if not assets:
        raise ConfigError("no assets to annotate")
    from ..bundle import Bundle

    Bundle.open(config.bundle)
    summary = run(assets, config, args.out, executor=args.executor, jobs=args.jobs, ray_address=args.ray_address,
                  retry_failed=args.retry_failed, progress=not args.no_progress)
    from dataclasses import asdict

    from ..output import print_result

    print_result(args.json, {**asdict(summary), "objects_per_hour": summary.objects_per_hour},
                 f"{summary.text()}\ndataset: {args.out} (manifest {args.out / 'manifest.jsonl'})")
    return 0


def _rooms(args) -> int:
    from .registry import registry
    from .room_dataset import RoomConfig, build_rooms
    from .scene import MESH_SUFFIXES

    for name, value, low in (("rooms", args.rooms, 1), ("views", args.views, 1)):
        if value < low:
            raise ConfigError(f"--{name} must be at least {low}, got {value}")
    provider = registry().create("vlm", args.vlm, parse_options(args.vlm_option, "--vlm-option"))
    assets, notes = source_assets(args.source or ["procedural"], args.source_option)
    for note in notes:
        print(note, file=sys.stderr)
    assets = [a for a in assets if a.kind == "meshes" and Path(a.model).suffix.lower() in MESH_SUFFIXES]
    if not assets:
        raise ConfigError("no mesh assets to stage (rooms take sources of mesh files: procedural, folder)")
    from .rooms import surface_textures

    dataset = build_rooms(args.out, assets, provider, RoomConfig(rooms=args.rooms, views=args.views, seed=args.seed),
                          surfaces=list(surface_textures()), progress=not args.no_progress)
    print(f"{len(dataset)} views of {dataset.meta['rooms']} rooms ({len(dataset.objects)} objects) in {args.out}")
    return 0


def _show(args) -> int:
    from .sheet import contact_sheet, find_object

    folder = find_object(args.dir, args.object)
    out = args.out or args.dir / "sheets" / f"{folder.name}.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    contact_sheet(folder, args.max_views).save(out)
    print(f"contact sheet written to {out}")
    return 0


def _list(args) -> int:
    from .registry import registry

    reg = registry()
    for kind in ("source", "vlm", "clusterer", "view-selector", "part-labeller"):
        print(f"{kind}:")
        for name in reg.names(kind):
            cls = reg.get(kind, name)
            doc = (getattr(cls, "description", "") or (cls.__doc__ or "").strip().splitlines()[0:1] or [""])
            doc = doc if isinstance(doc, str) else doc[0]
            print(f"  {name:14s} {doc}  [{reg.origins[(kind, name)]}]")
    return 0


def _assets(args) -> int:
    assets, notes = source_assets(args.source, args.source_option)
    for note in notes:
        print(note, file=sys.stderr)
    for a in assets:
        row = {"id": a.id, "category": a.category, "licence": a.licence, "origin": a.origin}
        if args.parts:
            from ..errors import AssetError
            from .scene import load_scene

            try:
                scene = load_scene(a)
                row.update(parts=scene.named_parts, links=scene.links, meshes=scene.mesh_files,
                           link_meshes=scene.link_meshes)
            except AssetError as e:
                row.update(error=str(e))
        if args.json:
            print(json.dumps(row))
        else:
            extra = (f"  parts={','.join(row.get('parts', [])) or '-'} links={len(row.get('links', []))}"
                     if args.parts and "error" not in row else (f"  ERROR {row['error']}" if "error" in row else ""))
            print(f"{a.id:42s} {a.category:22s} {a.licence[:40]}{extra}")
    print(f"{len(assets)} assets, {len({a.category for a in assets})} categories", file=sys.stderr)
    return 0


def _check_part_labeller(name: str) -> None:
    if name not in ("auto", "off"):
        from .registry import registry

        registry().get("part-labeller", name)


def _parts(args) -> int:
    from tqdm import tqdm

    from ..errors import UADError
    from .geometry import label_views
    from .pipeline import AnnotateConfig, part_labeller_for
    from .render import render_views
    from .scene import load_scene
    from .sheet import parts_sheet

    _check_part_labeller(args.part_labeller)
    config = AnnotateConfig(part_labeller=args.part_labeller,
                            part_labeller_options=parse_options(args.part_labeller_option, "--part-labeller-option"))
    assets, notes = source_assets(args.source, args.source_option)
    for note in notes:
        print(note, file=sys.stderr)
    if args.only:
        assets = [a for a in assets if any(t in a.id or t in a.category for t in args.only)]
    if not assets:
        raise ConfigError("no assets")
    args.out.mkdir(parents=True, exist_ok=True)
    written = 0
    for asset in tqdm(assets, desc="parts", unit="obj"):
        try:
            scene = load_scene(asset)
            labeller = None if scene.named_parts else part_labeller_for(asset.category, config)
            if not scene.named_parts and labeller is None:
                tqdm.write(f"{asset.id}: not split, and no part rule for {asset.category!r}")
                continue
            views = render_views(scene, args.views, args.size)
            names, source = scene.parts, "asset"
            if labeller:
                views, _ = label_views(views, labeller, asset.category)
                names, source = labeller.parts_for(asset.category), f"geometry:{labeller.name}"
        except UADError as e:
            tqdm.write(f"{asset.id}: {e}")
            continue
        sheet = parts_sheet(f"{asset.id} ({asset.category}; parts from {source})", views.rgb, views.part, names)
        sheet.save(args.out / f"{asset.slug}.png")
        written += 1
    print(f"{written} part sheets written to {args.out}")
    return 0


def _remap(args) -> int:
    from .remap import remap

    summary = remap(args.dir, args.similarity, progress=not args.no_progress)
    print(summary.text())
    return 2 if summary.failed and not summary.done and not summary.skipped else 0


def _stats(args) -> int:
    from .dataset import folder_stats

    if not (args.dir / "objects").is_dir():
        raise ConfigError(f"{args.dir} is not an annotation folder (no objects/)")
    stats = folder_stats(args.dir)
    if args.json:
        print(json.dumps(stats, indent=1))
        return 0
    cols = ("objects", "categories", "instructions", "distinct_instructions", "views", "triples")
    head = "| group | " + " | ".join(c.replace("_", " ") for c in cols) + " |"
    print(head + "\n|" + "---|" * (len(cols) + 1))
    print("| **total** | " + " | ".join(str(stats["total"][c]) for c in cols) + " |")
    for title, key in (("source", "by_source"), ("parts from", "by_part_source"), ("category", "by_category")):
        for name, row in stats[key].items():
            print(f"| {title}: {name} | " + " | ".join(str(row[c]) for c in cols) + " |")
    print(f"maps: {', '.join(stats['similarities']) or '-'}; failed: {stats['failed']}")
    for reason, n in stats["failures"].items():
        print(f"  {n:4d}  {reason}")
    return 0
