"""An asset as a MuJoCo model ready to render: which geoms are the object, and each geom's part and link.

MJCF assets load through ``mujoco.MjSpec`` (with a cleaned copy of the XML for files MuJoCo rejects as
they are); mesh assets are read with trimesh and built into a spec in memory, textures included. Only
the object's visual geoms are rendered; everything else (floors, tables, collision hulls) is hidden.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import AssetError
from ..headless import import_mujoco
from .assets import DEFAULT_PART, Asset, part_of

VISIBLE_GROUP = 2      # the object's visual geoms are moved to this geom group; all others are hidden
HIDDEN_GROUP = 5
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off", ".dae", ".3mf")


@dataclass
class ObjectScene:
    """A compiled model of one object, with the object's geoms and their part and link labels."""

    model: object            # mujoco.MjModel
    data: object             # mujoco.MjData after mj_forward
    geoms: np.ndarray        # ids of the object's visual geoms
    geom_part: np.ndarray    # index into `parts` for each of `geoms`
    geom_link: np.ndarray    # index into `links` for each of `geoms`
    parts: list[str]         # part names ("body" for geoms without a named part)
    links: list[str]         # rigid links (body names of the moving subtrees)
    mesh_files: list[str]    # files the visual meshes were read from
    link_meshes: dict[str, list[str]]

    @property
    def named_parts(self) -> list[str]:
        """Parts that split the object: empty when every geom has the same part."""
        return self.parts if len(self.parts) > 1 else []

    def extent_points(self, limit: int = 4000) -> np.ndarray:
        """World-frame points that bound the visible geoms: mesh vertices (at most `limit`, evenly
        taken) and the corners of primitives' boxes."""
        model, data = self.model, self.data
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        chunks = []
        for g in self.geoms:
            mesh = model.geom_dataid[g] if model.geom_type[g] == 7 else -1   # mjGEOM_MESH
            if mesh >= 0:
                start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
                local = model.mesh_vert[start:start + count].astype(float)
            else:
                local = model.geom_aabb[g, :3] + signs * model.geom_aabb[g, 3:]
            chunks.append(local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
        pts = np.concatenate(chunks)
        return pts[:: max(1, len(pts) // limit)]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame axis-aligned bounds (min, max) of the visible geoms."""
        pts = self.extent_points()
        return pts.min(0), pts.max(0)


def load_scene(asset: Asset) -> ObjectScene:
    """Compile `asset` and label its visual geoms; raises :class:`AssetError` if it cannot."""
    mujoco = import_mujoco()

    try:
        loaders = {"mjcf": _mjcf_spec, "urdf": _urdf_spec, "meshes": _mesh_spec}
        if asset.kind not in loaders:
            raise AssetError(f"{asset.id}: unknown asset kind {asset.kind!r} (one of {', '.join(loaders)})")
        spec = loaders[asset.kind](asset)
        spec.compiler.boundmass = 1e-4      # we only render: tolerate massless moving bodies
        spec.compiler.boundinertia = 1e-8
        _add_lights(spec)
        model = spec.compile()
    except AssetError:
        raise
    except Exception as e:  # mujoco raises ValueError/RuntimeError with the parser's message
        raise AssetError(f"cannot load {asset.model}: {str(e).strip().splitlines()[0]}") from None
    model.vis.quality.shadowsize = 0            # shadows cost most of the render time and add nothing here
    model.vis.global_.fovy = 40.0
    model.vis.map.znear = 0.001
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return _label(asset, spec, model, data)


def _mjcf_spec(asset: Asset):
    mujoco = import_mujoco()

    path = Path(asset.model)
    if not path.is_file():
        raise AssetError(f"model file {path} does not exist")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as first:
        cleaned = _clean_xml(path)
        if cleaned is None:
            raise AssetError(f"cannot load {path}: {str(first).strip().splitlines()[0]}") from None
        spec = mujoco.MjSpec.from_string(cleaned)
        spec.modelfiledir = str(path.parent) + os.sep
        return spec


def _urdf_spec(asset: Asset):
    """A URDF through MuJoCo's importer, keeping visual geoms and the link tree as written."""
    mujoco = import_mujoco()

    path = Path(asset.model)
    if not path.is_file():
        raise AssetError(f"model file {path} does not exist")
    xml = path.read_text()
    tweak = '<mujoco><compiler strippath="false" discardvisual="false" fusestatic="false"/></mujoco>'
    xml = re.sub(r"(<robot[^>]*>)", lambda m: m.group(1) + tweak, xml, count=1)
    spec = mujoco.MjSpec.from_string(xml)
    spec.modelfiledir = str(path.parent) + os.sep
    return spec


def _clean_xml(path: Path) -> str | None:
    """The XML with what stock MuJoCo rejects in some packages' files removed: custom elements
    (LIBERO's ``<region>``) and textures declared twice under one name. None if it has includes
    (those resolve only from the file itself)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise AssetError(f"{path} is not valid XML: {e}") from None
    if root.find(".//include") is not None:
        return None
    for parent in root.iter():
        for child in list(parent):
            if child.tag == "region":
                parent.remove(child)
    for asset in root.iter("asset"):
        seen = set()
        for tex in list(asset.findall("texture")):
            name = tex.get("name")
            if name in seen:
                asset.remove(tex)
            seen.add(name)
    return ET.tostring(root, encoding="unicode")


def _mesh_spec(asset: Asset):
    """A spec holding the asset's mesh files (any format trimesh reads), textures kept where present."""
    mujoco = import_mujoco()

    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="object")
    files = asset.meshes or (asset.model,)
    names = asset.mesh_parts or ("",) * len(files)
    count = 0
    for file, part in zip(files, names):
        for node, geom_name, mesh in mesh_nodes(file):
            label = part or f"{node} {geom_name}"
            _add_trimesh(spec, body, mesh, f"g{count}", label, np.broadcast_to(np.asarray(asset.scale, float), 3))
            count += 1
    if count == 0:
        raise AssetError(f"no triangles in {', '.join(map(str, files))}")
    return spec


def mesh_nodes(file: str):
    """(node name, geometry name, triangle mesh in the file's frame) of every non-empty mesh node of a
    file trimesh reads (a GLB's named nodes, an OBJ's groups)."""
    import trimesh

    try:
        loaded = trimesh.load(file, force="scene", process=False)
    except Exception as e:
        raise AssetError(f"trimesh cannot read {file}: {e}") from None
    for node in loaded.graph.nodes_geometry:
        transform, geom_name = loaded.graph[node]
        mesh = loaded.geometry[geom_name]
        if isinstance(mesh, trimesh.Trimesh) and len(mesh.faces):
            mesh = mesh.copy()
            mesh.apply_transform(transform)
            yield str(node), str(geom_name), mesh


def _add_trimesh(spec, body, mesh, key: str, label: str, scale: np.ndarray) -> None:
    mujoco = import_mujoco()

    vertices = np.asarray(mesh.vertices, np.float64) * scale
    faces = np.asarray(mesh.faces, np.int32)
    m = spec.add_mesh(name=f"{key}_mesh")
    m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL   # open surfaces (a cup's inside) have no volume
    m.uservert = vertices.ravel().tolist()
    m.userface = faces.ravel().tolist()
    geom = body.add_geom(name=f"{key} {label}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{key}_mesh")
    geom.contype = geom.conaffinity = 0
    visual = mesh.visual
    image = None
    if getattr(visual, "kind", None) == "texture" and visual.uv is not None and len(visual.uv) == len(vertices):
        material = visual.material
        image = getattr(material, "image", None) or getattr(material, "baseColorTexture", None)
    if image is not None:
        rgb = np.asarray(image.convert("RGB"), np.uint8)[::-1]   # OBJ texture v runs bottom-up
        m.usertexcoord = np.asarray(visual.uv, np.float64).ravel().tolist()
        m.userfacetexcoord = faces.ravel().tolist()
        tex = spec.add_texture(name=f"{key}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=rgb.shape[1], height=rgb.shape[0], nchannel=3)
        tex.data = rgb.tobytes()
        mat = spec.add_material(name=f"{key}_mat")
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{key}_tex"
        geom.material = f"{key}_mat"
    else:
        geom.rgba = _mesh_colour(mesh)


def _mesh_colour(mesh) -> list[float]:
    try:
        colour = np.asarray(mesh.visual.main_color, np.float64) / 255.0
    except Exception:
        colour = np.array([0.7, 0.7, 0.7, 1.0])
    colour[3] = 1.0
    return colour.tolist()


def _add_lights(spec) -> None:
    mujoco = import_mujoco()

    for direction in ((0.3, 0.5, -1.0), (-0.6, -0.3, -0.6)):
        light = spec.worldbody.add_light()
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.dir = list(direction)
        light.diffuse = [0.45, 0.45, 0.45]
        light.specular = [0.1, 0.1, 0.1]
        light.castshadow = False


def _label(asset: Asset, spec, model, data) -> ObjectScene:
    mujoco = import_mujoco()

    def name(kind, i):
        return (mujoco.mj_id2name(model, kind, i) or "") if i >= 0 else ""

    bodies = _object_bodies(asset, model)
    selected = [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies
                and model.geom_rgba[g, 3] > 0 and model.geom_group[g] < 3
                and (model.geom_matid[g] < 0 or model.mat_rgba[model.geom_matid[g], 3] > 0)]
    visual_only = [g for g in selected if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0]
    geoms = np.array(visual_only or selected, dtype=np.int64)
    if geoms.size == 0:
        raise AssetError(f"{asset.id} has no visible geoms in {asset.model}")
    model.geom_group[:] = HIDDEN_GROUP
    model.geom_group[geoms] = VISIBLE_GROUP

    rename = dict(asset.rename)
    rules = [(re.compile(pattern), part) for pattern, part in asset.part_rules]
    raw, anonymous, ruled = [], [], []
    for g in geoms:
        mesh = name(mujoco.mjtObj.mjOBJ_MESH, model.geom_dataid[g]) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH else ""
        geom_name = name(mujoco.mjtObj.mjOBJ_GEOM, g)
        material = name(mujoco.mjtObj.mjOBJ_MATERIAL, model.geom_matid[g])
        body = name(mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g])
        kind = mujoco.mjtGeom(model.geom_type[g]).name.removeprefix("mjGEOM_").lower()
        descriptor = f"body={body} geom={geom_name} mesh={mesh} material={material} type={kind}"
        by_rule = next((part for pattern, part in rules if pattern.search(descriptor)), None)
        raw.append(by_rule or part_of(geom_name, mesh, material, body))
        anonymous.append(not geom_name and not mesh)
        ruled.append(by_rule is not None)
    # An unnamed primitive without a part word takes the part of a geom of the same body and material.
    for i, g in enumerate(geoms):
        if raw[i] is None and anonymous[i]:
            for j, h in enumerate(geoms):
                if raw[j] and model.geom_bodyid[h] == model.geom_bodyid[g] and model.geom_matid[h] == model.geom_matid[g] >= 0:
                    raw[i] = raw[j]
                    break
    labels = [p if r else rename.get(p or DEFAULT_PART, p or DEFAULT_PART) for p, r in zip(raw, ruled)]
    parts = list(dict.fromkeys(labels))
    geom_part = np.array([parts.index(p) for p in labels])

    link_of = [_link_root(model, model.geom_bodyid[g], bodies) for g in geoms]
    link_ids = list(dict.fromkeys(link_of))
    links = [name(mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in link_ids]
    geom_link = np.array([link_ids.index(b) for b in link_of])

    mesh_file = {}
    for m in spec.meshes:
        if m.file:
            folder = Path(spec.modelfiledir or ".") / (spec.meshdir or "")
            mesh_file[m.name] = str((folder / m.file).resolve()) if not Path(m.file).is_absolute() else m.file
    if asset.kind == "meshes":
        files = [str(Path(f).resolve()) for f in (asset.meshes or (asset.model,))]
        link_meshes = {links[0]: files}
    else:
        link_meshes = {}
        for g, link in zip(geoms, geom_link):
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                f = mesh_file.get(name(mujoco.mjtObj.mjOBJ_MESH, model.geom_dataid[g]))
                if f and f not in link_meshes.setdefault(links[link], []):
                    link_meshes[links[link]].append(f)
        files = list(dict.fromkeys(f for fs in link_meshes.values() for f in fs))
    return ObjectScene(model, data, geoms, geom_part, geom_link, parts, links, files, link_meshes)


def _object_bodies(asset: Asset, model) -> set[int]:
    mujoco = import_mujoco()

    def subtree(root: int) -> set[int]:
        out = set()
        for b in range(1, model.nbody):
            p = b
            while p != root and p != 0:
                p = model.body_parentid[p]
            if p == root:
                out.add(b)
        return out

    if asset.bodies:
        keep: set[int] = set()
        for body in asset.bodies:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
            if b < 0:
                raise AssetError(f"{asset.model} has no body named {body!r}")
            keep |= subtree(b)
    else:
        keep = set(range(1, model.nbody))
    for body in asset.exclude:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if b >= 0:
            keep -= subtree(b)
    return keep


def _link_root(model, body: int, bodies: set[int]) -> int:
    """The body that starts the rigid link `body` belongs to (nearest ancestor with a joint)."""
    b = body
    while model.body_jntnum[b] == 0 and model.body_parentid[b] in bodies and model.body_parentid[b] != 0:
        b = model.body_parentid[b]
    return b
