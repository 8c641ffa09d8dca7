"""The procedural object factory: seeded, licence-free, part-labelled household objects.

``generate("mug", seed=3)`` builds one object of a category (:data:`CATEGORIES`), with its shape,
proportions, handle style, colours and textures drawn from the seed; :meth:`ProceduralObject.save`
writes it as a GLB whose nodes are named after its parts ("handle", "inside 1", ...), the layout the
annotation pipeline's mesh loader reads. The ``procedural`` asset source serves these objects.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import categories, household
from .categories import Category, Components
from .materials import Material
from .shapes import Shape

__all__ = ["CATEGORIES", "Category", "ProceduralObject", "generate"]

CATEGORIES: dict[str, Category] = {**categories.CATEGORIES, **household.CATEGORIES}


@dataclass
class ProceduralObject:
    """One generated object: components (shape with per-face part labels, material)."""

    category: str
    seed: int
    components: Components

    @property
    def id(self) -> str:
        return f"procedural/{self.category.replace(' ', '_')}_{self.seed:05d}"

    @property
    def parts(self) -> list[str]:
        """The part names, in order of first appearance."""
        return list(dict.fromkeys(str(label) for shape, _ in self.components for label in shape.labels))

    def pieces(self) -> list[tuple[str, Shape, Material]]:
        """(part, shape, material) with one label per shape: what a renderer draws as one geom each."""
        out = []
        for shape, mat in self.components:
            for label in dict.fromkeys(shape.labels):
                keep = shape.labels == label
                used = np.unique(shape.faces[keep])
                remap = np.full(len(shape.vertices), -1, np.int64)
                remap[used] = np.arange(len(used))
                out.append((str(label), Shape(shape.vertices[used], remap[shape.faces[keep]],
                                              shape.labels[keep], shape.uv[used]), mat))
        return out

    def part_mesh(self, part: str):
        """The trimesh of one part (all of its pieces, vertices merged)."""
        import trimesh

        meshes = [trimesh.Trimesh(s.vertices, s.faces, process=False) for p, s, _ in self.pieces() if p == part]
        merged = trimesh.util.concatenate(meshes)
        merged.merge_vertices()
        return merged

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        points = np.concatenate([s.vertices for s, _ in self.components])
        return points.min(0), points.max(0)

    def save(self, path: str | Path) -> Path:
        """Write the object as a GLB (one node per piece, named after its part) atomically."""
        import trimesh
        from PIL import Image

        scene = trimesh.Scene()
        counts: dict[str, int] = {}
        for part, shape, mat in self.pieces():
            k = counts[part] = counts.get(part, -1) + 1
            pbr = trimesh.visual.material.PBRMaterial(
                baseColorFactor=[int(round(c * 255)) for c in mat.rgba],
                metallicFactor=float(mat.reflectance > 0.05), roughnessFactor=float(1.0 - mat.shininess),
                baseColorTexture=Image.fromarray(mat.texture) if mat.texture is not None else None,
                alphaMode="BLEND" if mat.rgba[3] < 1 else None)
            uv = shape.uv * np.asarray(mat.repeat)
            visual = trimesh.visual.TextureVisuals(uv=uv, material=pbr)
            mesh = trimesh.Trimesh(shape.vertices, shape.faces, visual=visual, process=False)
            name = part if k == 0 else f"{part} {k}"
            scene.add_geometry(mesh, node_name=name, geom_name=name)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_bytes(scene.export(file_type="glb"))
        tmp.replace(path)
        return path


def generate(category: str, seed: int, textures: bool = True) -> ProceduralObject:
    """One object of `category`, fully determined by (`category`, `seed`) and the installed registry
    packages' texture images (`textures=False`: procedural patterns only)."""
    if category not in CATEGORIES:
        raise KeyError(f"unknown procedural category {category!r}; known: {', '.join(CATEGORIES)}")
    from uad_lite.annotate.rooms import surface_textures

    rng = np.random.default_rng([zlib.crc32(category.encode()), seed])
    return ProceduralObject(category, seed, CATEGORIES[category].build(rng, list(surface_textures()) if textures else []))
