"""Geometry of the procedural factory: labelled solids of revolution, swept tubes and boxes.

Every builder returns a :class:`Shape`: one mesh whose faces carry a part label, with texture
coordinates, so that an object is a union of shapes and its parts are the faces of each label.
Solids of revolution and tubes with capped ends are closed (watertight) surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Shape:
    """Triangles with a part label per face and a (u, v) per vertex."""

    vertices: np.ndarray   # V x 3 float
    faces: np.ndarray      # F x 3 int
    labels: np.ndarray     # F part names (str objects)
    uv: np.ndarray         # V x 2 float

    def moved(self, rotation: np.ndarray | None = None, offset=(0.0, 0.0, 0.0)) -> "Shape":
        """A copy rotated (3 x 3) about the origin, then shifted."""
        v = self.vertices if rotation is None else self.vertices @ np.asarray(rotation, float).T
        return Shape(v + np.asarray(offset, float), self.faces.copy(), self.labels.copy(), self.uv.copy())

    def relabelled(self, label: str) -> "Shape":
        return Shape(self.vertices.copy(), self.faces.copy(), np.full(len(self.faces), label, object), self.uv.copy())


def rotation(axis: str, angle: float) -> np.ndarray:
    """3 x 3 rotation about the x, y or z axis by `angle` radians."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def lathe(profile, labels, sections: int = 40, squash: tuple[float, float] = (1.0, 1.0)) -> Shape:
    """Revolve a profile of (radius, height) points about the z axis.

    `labels[i]` names the band between points i and i + 1. A profile that starts and ends on the axis
    (radius 0) gives a closed surface. `squash` scales x and y (an oval pot).
    """
    profile = np.asarray(profile, float)
    if len(labels) != len(profile) - 1:
        raise ValueError("lathe needs one label per profile segment")
    angles = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring_start, vertices, uv = [], [], []
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(profile, axis=0), axis=1))])
    length = length / max(length[-1], 1e-9)
    for (r, z), t in zip(profile, length):
        ring_start.append(len(vertices))
        if r <= 1e-9:
            vertices.append((0.0, 0.0, z))
            uv.append((0.5, t))
        else:
            for k, a in enumerate(angles):
                vertices.append((r * np.cos(a) * squash[0], r * np.sin(a) * squash[1], z))
                uv.append((k / sections, t))
    faces, face_labels = [], []
    for i in range(len(profile) - 1):
        a0, b0 = ring_start[i], ring_start[i + 1]
        pole_a, pole_b = profile[i, 0] <= 1e-9, profile[i + 1, 0] <= 1e-9
        for k in range(sections):
            k1 = (k + 1) % sections
            if pole_a and pole_b:
                continue
            if pole_a:
                tris = [(a0, b0 + k1, b0 + k)]
            elif pole_b:
                tris = [(a0 + k, a0 + k1, b0)]
            else:
                tris = [(a0 + k, a0 + k1, b0 + k1), (a0 + k, b0 + k1, b0 + k)]
            faces += tris
            face_labels += [labels[i]] * len(tris)
    return Shape(np.asarray(vertices), np.asarray(faces, np.int64), np.asarray(face_labels, object), np.asarray(uv))


def tube(path, radius, label: str, sides: int = 16, closed: bool = False, aspect: float = 1.0) -> Shape:
    """A tube of circular (or, with `aspect`, elliptic) cross-section along a polyline.

    `radius` is one value, one per path point, or a (start, end) tuple that tapers linearly. Open tubes
    get flat end caps, so the surface is closed.
    """
    path = np.asarray(path, float)
    n = len(path)
    radii = np.linspace(*radius, n) if isinstance(radius, tuple) else np.broadcast_to(np.asarray(radius, float), (n,))
    tangents = np.gradient(path, axis=0)
    if closed:
        tangents = np.roll(path, -1, 0) - np.roll(path, 1, 0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True) + 1e-12
    seed = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(tangents[0], seed)
    normal /= np.linalg.norm(normal)
    angles = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    vertices, uv = [], []
    for i in range(n):
        if i:  # parallel transport of the frame along the path
            normal = normal - tangents[i] * (normal @ tangents[i])
            normal /= np.linalg.norm(normal) + 1e-12
        binormal = np.cross(tangents[i], normal)
        for k, a in enumerate(angles):
            vertices.append(path[i] + radii[i] * (np.cos(a) * normal + aspect * np.sin(a) * binormal))
            uv.append((i / max(n - 1, 1), k / sides))
    faces = []
    rings = n if closed else n - 1
    for i in range(rings):
        j = (i + 1) % n
        for k in range(sides):
            k1 = (k + 1) % sides
            faces += [(i * sides + k, j * sides + k, j * sides + k1), (i * sides + k, j * sides + k1, i * sides + k1)]
    if not closed:
        for end, ring in ((0, 0), (1, n - 1)):
            centre = len(vertices)
            vertices.append(path[ring])
            uv.append((float(end), 0.5))
            for k in range(sides):
                k1 = (k + 1) % sides
                a, b = ring * sides + k, ring * sides + k1
                faces.append((centre, b, a) if end == 0 else (centre, a, b))
    return _outward(Shape(np.asarray(vertices), np.asarray(faces, np.int64), np.full(len(faces), label, object),
                          np.asarray(uv)))


def _outward(shape: Shape) -> Shape:
    """The shape with consistent, outward-facing triangles (trimesh's repair)."""
    import trimesh

    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    trimesh.repair.fix_normals(mesh)
    shape.faces = np.asarray(mesh.faces, np.int64)
    return shape


def box(size, label: str, centre=(0.0, 0.0, 0.0)) -> Shape:
    """An axis-aligned box of full extents `size`, each face with its own vertices and (u, v) in metres."""
    size = np.asarray(size, float)
    vertices, faces, uv = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_axis, v_axis = [a for a in range(3) if a != axis]
            corners = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u_axis], p[v_axis] = sign * size[axis] / 2, du * size[u_axis] / 2, dv * size[v_axis] / 2
                corners.append(p)
            base = len(vertices)
            vertices += corners
            uv += [((c[u_axis] + size[u_axis] / 2), (c[v_axis] + size[v_axis] / 2)) for c in corners]
            quad = [(base, base + 1, base + 2), (base, base + 2, base + 3)]
            outward = np.cross(corners[1] - corners[0], corners[2] - corners[0])[axis] * sign > 0
            faces += quad if outward else [(a, c, b) for a, b, c in quad]
    return Shape(np.asarray(vertices) + np.asarray(centre, float), np.asarray(faces, np.int64),
                 np.full(12, label, object), np.asarray(uv))


def cylinder(radius: float, height: float, label: str, z0: float = 0.0, sections: int = 32,
             cap_label: str | None = None) -> Shape:
    """A closed cylinder on the z axis from `z0` to `z0 + height` (its top disc labelled `cap_label`)."""
    top = cap_label or label
    return lathe([(0, z0), (radius, z0), (radius, z0 + height), (0, z0 + height)], [label, label, top], sections)


def sphere(radius: float, label: str, rings: int = 12, sections: int = 24, scale=(1.0, 1.0, 1.0)) -> Shape:
    """A (scaled) sphere centred on the origin."""
    t = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)
    shape = lathe(np.stack([radius * np.cos(t), radius * np.sin(t)], 1), [label] * rings, sections)
    shape.vertices = shape.vertices * np.asarray(scale, float)
    return shape


def arc(centre, radius: float, start: float, stop: float, plane: str = "xz", points: int = 16) -> np.ndarray:
    """Points of a circular arc (angles in radians) in the xz (default) or xy plane."""
    a = np.linspace(start, stop, points)
    c = np.asarray(centre, float)
    if plane == "xz":
        return np.stack([c[0] + radius * np.cos(a), np.full(points, c[1]), c[2] + radius * np.sin(a)], 1)
    return np.stack([c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), np.full(points, c[2])], 1)


def merge(*shapes: Shape) -> Shape:
    """One shape holding the triangles of all."""
    offsets = np.cumsum([0] + [len(s.vertices) for s in shapes[:-1]])
    return Shape(np.concatenate([s.vertices for s in shapes]),
                 np.concatenate([s.faces + o for s, o in zip(shapes, offsets)]),
                 np.concatenate([s.labels for s in shapes]),
                 np.concatenate([s.uv for s in shapes]))


def slab(outline, thickness: float, label: str) -> Shape:
    """A convex outline of (x, z) points, extruded along y by `thickness` (centred): a closed prism."""
    outline = np.asarray(outline, float)
    n = len(outline)
    half = thickness / 2
    front = np.stack([outline[:, 0], np.full(n, -half), outline[:, 1]], 1)
    back = np.stack([outline[:, 0], np.full(n, half), outline[:, 1]], 1)
    vertices = np.concatenate([front, back])
    faces = [(0, i + 1, i) for i in range(1, n - 1)] + [(n, n + i, n + i + 1) for i in range(1, n - 1)]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    faces = np.asarray(faces, np.int64)
    centre = vertices.mean(0)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    inward = (normals * (vertices[faces].mean(1) - centre)).sum(1) < 0
    faces[inward] = faces[inward][:, ::-1]
    span = np.ptp(outline, axis=0) + 1e-9
    uv = (np.stack([vertices[:, 0], vertices[:, 2]], 1) - outline.min(0)) / span
    return Shape(vertices, faces, np.full(len(faces), label, object), uv)
