"""The object shapes the simulator can build (docs/design.md §5), one class each, keyed by name in
:data:`SHAPES`: adding a shape is adding a class here.

A shape is a uniform solid whose frame O is its centroid (so that a centre of mass offset of 0 is
the uniform solid's centre of mass), its axis (if it has one) along z_O. The smooth shapes and the
box are symmetric about O's three coordinate planes; a prism of odd N and a mesh are not, and
their support function, extents and sections are computed from their vertices and triangles.
Each knows its ``size`` parameters (its fields without a default, in the order ``object.size``
lists them) and its options (its fields with one, which ``object`` names alike: a box's
``edge_radius``, a prism's ``sides``, a mesh's ``mesh`` and ``scale``), its pydrake geometry, its
unit inertia, whether a point is inside it, its support function and the horizontal section
through O that the initial grasp is placed on.

Sim-side knowledge only (docs/design.md §2): the scenario's validation and the world read it,
never the controller.
"""

import abc
import dataclasses as dc
import functools
import math
from pathlib import Path
from typing import ClassVar

import numpy as np
from pydrake import geometry
from pydrake.common import MemoryFile
from pydrake.multibody.tree import CalcSpatialInertia, UnitInertia


class ShapeError(ValueError):
    """A shape that cannot be built: the message starts with the ``object`` field at fault
    (``mesh: ...``)."""


@dc.dataclass(frozen=True)
class Shape(abc.ABC):
    """A shape with its size (m)."""

    height_checked: ClassVar[bool] = True
    """Whether the hand's height range (``scenario.HEIGHT_RANGE``) applies to its height."""
    size_field: ClassVar[str] = "size"
    """The ``object`` field that sets its extents, which the hand's range check names."""

    @classmethod
    def size_names(cls) -> tuple[str, ...]:
        """The names of the ``size`` entries, in order."""
        return tuple(f.name for f in dc.fields(cls) if f.default is dc.MISSING)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """The ``object`` fields besides ``size`` that it takes."""
        return tuple(f.name for f in dc.fields(cls) if f.default is not dc.MISSING)

    def check(self) -> None:
        """Raises ShapeError if its options cannot make a solid (the size is checked > 0 before)."""
        return None

    @abc.abstractmethod
    def half_extents(self) -> tuple[float, float, float]:
        """Half-widths along O's x, y and z axes (m) of the smallest box centred on O that holds
        the solid."""

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The lowest and highest coordinates (m, in O) of the solid's points along each axis:
        ± the half-extents, unless it is lopsided about O."""
        h = np.array(self.half_extents())
        return -h, h

    @abc.abstractmethod
    def contains(self, p_OQ) -> bool:
        """Whether the point Q at p_OQ (m, in O) is inside the solid or on its surface."""

    @abc.abstractmethod
    def drake_shape(self) -> geometry.Shape:
        """The pydrake geometry, in O."""

    @abc.abstractmethod
    def unit_inertia(self) -> UnitInertia:
        """G_BBcm: the uniform solid's unit inertia about its centroid, expressed in O."""

    @abc.abstractmethod
    def support(self, u_O: np.ndarray) -> np.ndarray:
        """The support function h(u) = max over the solid's points p_O of u · p_O, at the unit
        directions u_O (N, 3) in O."""

    def surface_point(self, u_O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the ray from O along the horizontal unit ``u_O`` leaves the surface, and the
        outward unit normal there (both in O). This is an elliptical section at the centre, as
        the smooth shapes have."""
        hx, hy, _ = self.half_extents()
        t = 1.0 / np.sqrt((u_O[0] / hx) ** 2 + (u_O[1] / hy) ** 2)
        p = t * u_O
        n = np.array([p[0] / hx**2, p[1] / hy**2, 0.0])
        return p, n / np.linalg.norm(n)


@dc.dataclass(frozen=True)
class MirrorSymmetric(Shape):
    """A shape symmetric about O's three coordinate planes: its support function depends on the
    directions' absolute components alone."""

    def support(self, u_O: np.ndarray) -> np.ndarray:
        ux, uy, uz = np.abs(u_O).T
        return self._support(ux, uy, uz)

    @abc.abstractmethod
    def _support(self, ux: np.ndarray, uy: np.ndarray, uz: np.ndarray) -> np.ndarray:
        """h at the directions' absolute components (N,) each."""


def _inside_ellipsoid(p_OQ, hx: float, hy: float, hz: float) -> bool:
    x, y, z = p_OQ
    return (x / hx) ** 2 + (y / hy) ** 2 + (z / hz) ** 2 <= 1


@dc.dataclass(frozen=True)
class Cylinder(MirrorSymmetric):
    radius: float
    length: float

    def half_extents(self):
        return self.radius, self.radius, self.length / 2

    def contains(self, p_OQ):
        x, y, z = p_OQ
        hx, hy, hz = self.half_extents()
        return (x / hx) ** 2 + (y / hy) ** 2 <= 1 and abs(z) <= hz

    def drake_shape(self):
        return geometry.Cylinder(self.radius, self.length)

    def unit_inertia(self):
        return UnitInertia.SolidCylinder(self.radius, self.length, [0, 0, 1])

    def _support(self, ux, uy, uz):
        return self.length / 2 * uz + self.radius * np.hypot(ux, uy)


@dc.dataclass(frozen=True)
class Capsule(MirrorSymmetric):
    """A cylinder with a hemispherical cap on each end; its length excludes the caps, as in
    ``pydrake.geometry.Capsule``."""

    radius: float
    length: float

    def half_extents(self):
        return self.radius, self.radius, self.length / 2 + self.radius

    def contains(self, p_OQ):
        # Within the radius of the axis segment between the caps' centres.
        x, y, z = p_OQ
        dz = max(abs(z) - self.length / 2, 0.0)
        return x * x + y * y + dz * dz <= self.radius ** 2

    def drake_shape(self):
        return geometry.Capsule(self.radius, self.length)

    def unit_inertia(self):
        return UnitInertia.SolidCapsule(self.radius, self.length, [0, 0, 1])

    def _support(self, ux, uy, uz):
        return self.length / 2 * uz + self.radius


@dc.dataclass(frozen=True)
class Ellipsoid(MirrorSymmetric):
    """Semi-axes a, b, c along O's x, y, z."""

    a: float
    b: float
    c: float

    def half_extents(self):
        return self.a, self.b, self.c

    def contains(self, p_OQ):
        return _inside_ellipsoid(p_OQ, *self.half_extents())

    def drake_shape(self):
        return geometry.Ellipsoid(self.a, self.b, self.c)

    def unit_inertia(self):
        return UnitInertia.SolidEllipsoid(self.a, self.b, self.c)

    def _support(self, ux, uy, uz):
        return np.sqrt((self.a * ux) ** 2 + (self.b * uy) ** 2 + (self.c * uz) ** 2)


@dc.dataclass(frozen=True)
class Sphere(MirrorSymmetric):
    radius: float

    height_checked: ClassVar[bool] = False  # its height is its width, which is checked

    def half_extents(self):
        return self.radius, self.radius, self.radius

    def contains(self, p_OQ):
        return _inside_ellipsoid(p_OQ, *self.half_extents())

    def drake_shape(self):
        return geometry.Sphere(self.radius)

    def unit_inertia(self):
        return UnitInertia.SolidSphere(self.radius)

    def _support(self, ux, uy, uz):
        return np.full(len(ux), self.radius)


@dc.dataclass(frozen=True)
class Box(MirrorSymmetric):
    """Full edge lengths x, y, z along O's axes. With ``edge_radius`` r > 0 its edges and
    corners are rounded: the points within r of the inner box of edges x − 2r, y − 2r, z − 2r.
    Drake has no such primitive: its geometry is the convex hull of points on that surface,
    ROUNDING_SEGMENTS to a quarter turn of each rounded edge (within 0.5 % of r of the
    surface), and its inertia is that hull's; its section, support and ``contains`` are the
    exact rounded box's."""

    x: float
    y: float
    z: float
    edge_radius: float = 0.0

    def check(self):
        r, shortest = self.edge_radius, min(self.x, self.y, self.z)
        if r < 0:
            raise ShapeError(f"edge_radius: must be >= 0, got {r}")
        if 2 * r >= shortest:
            raise ShapeError(f"edge_radius: must be less than half the box's shortest edge "
                             f"({shortest / 2:g} m), got {r}")

    def half_extents(self):
        return self.x / 2, self.y / 2, self.z / 2

    def _inner(self) -> np.ndarray:
        """The half-extents of the inner box that the rounding sphere sweeps."""
        return np.array(self.half_extents()) - self.edge_radius

    def contains(self, p_OQ):
        outside = np.maximum(np.abs(np.asarray(p_OQ, dtype=float)) - self._inner(), 0.0)
        return bool(np.linalg.norm(outside) <= self.edge_radius)

    def drake_shape(self):
        if self.edge_radius == 0:
            return geometry.Box(self.x, self.y, self.z)
        return _in_memory(geometry.Convex, *_rounded_box_surface(self._inner(), self.edge_radius),
                          "rounded_box")

    def unit_inertia(self):
        if self.edge_radius == 0:
            return UnitInertia.SolidBox(self.x, self.y, self.z)
        return _central_unit_inertia(self.drake_shape())

    def _support(self, ux, uy, uz):
        if self.edge_radius == 0:
            return (self.x * ux + self.y * uy + self.z * uz) / 2
        ax, ay, az = self._inner()
        return ax * ux + ay * uy + az * uz + self.edge_radius

    def surface_point(self, u_O):
        """The box's horizontal section is a rectangle (its corners rounded by r): the ray
        leaves it through the first side face it reaches, whose normal is the face's, or
        through a rounded corner, whose normal points from the corner's axis."""
        hx, hy, _ = self.half_extents()
        t = min(hx / abs(u_O[0]) if abs(u_O[0]) > 1e-12 else np.inf,
                hy / abs(u_O[1]) if abs(u_O[1]) > 1e-12 else np.inf)
        p = t * u_O
        ax, ay, _ = self._inner()
        if self.edge_radius > 0 and abs(p[0]) > ax and abs(p[1]) > ay:
            c = np.array([math.copysign(ax, u_O[0]), math.copysign(ay, u_O[1]), 0.0])
            b = u_O @ c
            p = (b + math.sqrt(b * b - c @ c + self.edge_radius**2)) * u_O
            return p, (p - c) / self.edge_radius
        n = np.zeros(3)
        axis = 0 if abs(abs(p[0]) - hx) < 1e-12 else 1
        n[axis] = np.sign(p[axis])
        return p, n


ROUNDING_SEGMENTS = 8
"""Segments to a quarter turn of a rounded box's edge: the chords stay within
r (1 − cos(π/32)) ≈ 0.5 % of r of the exact surface."""


# Triangle meshes: (V, F), the vertices (n, 3) and the triangles (m, 3) as indices into V, each
# triangle counter-clockwise seen from outside.


def lathe(rings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closed surface through ``rings`` (rows, cols, 3): each row a closed loop of points,
    counter-clockwise seen from +z, the rows from the bottom up, joined row to row; a first or
    last row that is not a single point is closed by a flat cap. Coincident points are merged
    and the triangles they flatten dropped, so a row of one point repeated is a pole."""
    rows, cols, _ = rings.shape
    index = np.arange(rows * cols).reshape(rows, cols)
    a, b = index[:-1], np.roll(index[:-1], -1, axis=1)
    c, d = index[1:], np.roll(index[1:], -1, axis=1)
    faces = [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3),
             np.stack([np.zeros(cols - 2, int), np.arange(2, cols), np.arange(1, cols - 1)], 1),
             (rows - 1) * cols + np.stack([np.zeros(cols - 2, int), np.arange(1, cols - 1),
                                           np.arange(2, cols)], 1)]
    return merged(rings.reshape(-1, 3), np.vstack(faces))


def merged(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, F) with coincident vertices (to 1e-12 m; an exporter's per-face copies, a lathe's
    poles) made one, the triangles with a repeated vertex dropped, and the vertices no triangle
    uses removed."""
    _, first, inverse = np.unique(np.round(V, 12), axis=0, return_index=True,
                                  return_inverse=True)
    F = inverse.reshape(-1)[F]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    used, F = np.unique(F, return_inverse=True)
    return V[first[used]], F.reshape(-1, 3)


def open_edges(F: np.ndarray) -> int:
    """How many of the directed edges of the triangles ``F`` are not matched by exactly one
    edge the other way: 0 for a closed, consistently oriented surface."""
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = edges[:, 0] * (F.max() + 1) + edges[:, 1]
    back = edges[:, 1] * (F.max() + 1) + edges[:, 0]
    keys, counts = np.unique(key, return_counts=True)
    once = dict(zip(keys.tolist(), counts.tolist()))
    return int(sum(counts[counts > 1]) + sum(once.get(k, 0) != 1 for k in back.tolist()))


def obj_text(V: np.ndarray, F: np.ndarray, digits: int = 17) -> str:
    """The Wavefront OBJ of (V, F): vertices to ``digits`` significant digits, faces 1-based."""
    g = f".{digits}g"
    return ("".join(f"v {x:{g}} {y:{g}} {z:{g}}\n" for x, y, z in V.tolist())
            + "".join(f"f {a} {b} {c}\n" for a, b, c in (F + 1).tolist()))


def _in_memory(kind, V: np.ndarray, F: np.ndarray, name: str) -> geometry.Shape:
    """A Drake ``Convex`` or ``Mesh`` of (V, F), from an OBJ in memory (no file to clean up)."""
    return kind(geometry.InMemoryMesh(mesh_file=MemoryFile(obj_text(V, F), ".obj", name)))


def _central_unit_inertia(shape: geometry.Shape) -> UnitInertia:
    """Drake's unit inertia of the uniform solid ``shape`` about its centroid."""
    M = CalcSpatialInertia(shape, 1.0)
    return M.Shift(M.get_com()).get_unit_inertia()


def _rounded_box_surface(inner: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """Points of the rounded box in ROUNDING_SEGMENTS-step latitude and longitude: each octant
    of a sphere of radius r, moved out to the inner box's corner in that octant (its bounding
    rows and columns repeated, so that the flat faces and rounded edges join them)."""
    k = ROUNDING_SEGMENTS
    quarter = np.linspace(0.0, np.pi / 2, k + 1)
    theta = np.concatenate([np.pi - quarter, quarter[::-1]])  # bottom pole to top pole
    phi = np.concatenate([quarter + q * np.pi / 2 for q in range(4)])
    T, P = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    quadrant = np.repeat(np.arange(4), k + 1)
    sx = np.where((quadrant == 0) | (quadrant == 3), 1.0, -1.0)
    sy = np.where(quadrant < 2, 1.0, -1.0)
    sz = np.where(np.arange(2 * k + 2) > k, 1.0, -1.0)
    corner = np.stack(np.broadcast_arrays(sx[None] * inner[0], sy[None] * inner[1],
                                          sz[:, None] * inner[2]), -1)
    return lathe(corner + r * n)


@dc.dataclass(frozen=True)
class Polytope(Shape):
    """A solid bounded by a closed triangle mesh: its support function, extents, section and
    ``contains`` come from its vertices and triangles."""

    @abc.abstractmethod
    def surface(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, F) in O."""

    def half_extents(self):
        return tuple(np.abs(self.surface()[0]).max(axis=0).tolist())

    def bounding_box(self):
        V = self.surface()[0]
        return V.min(axis=0), V.max(axis=0)

    def support(self, u_O):
        return (np.asarray(u_O, dtype=float).reshape(-1, 3) @ self.surface()[0].T).max(
            axis=1, initial=-np.inf)

    def contains(self, p_OQ):
        """By the winding number of the surface about Q (Van Oosterom and Strackee's solid
        angle of each triangle): 1 inside, 0 outside, ½ on the surface."""
        V, F = self.surface()
        a, b, c = (V[F[:, i]] - np.asarray(p_OQ, dtype=float) for i in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
        denominator = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
                       + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la)
        winding = np.sum(np.arctan2(numerator, denominator)) / (2 * np.pi)
        return bool(winding >= 0.5 - 1e-9)

    def surface_point(self, u_O):
        """The farthest crossing of the ray with a triangle (Möller and Trumbore's test), where
        the fingertip coming in from outside meets the surface first; the normal is the
        triangle's, or the mean of the triangles' where the ray crosses an edge or a vertex."""
        V, F = self.surface()
        u = np.asarray(u_O, dtype=float)
        a, e1, e2 = V[F[:, 0]], V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
        pv = np.cross(u, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = -a
            bu = np.einsum("ij,ij->i", s, pv) * inv
            qv = np.cross(s, e1)
            bv = (qv @ u) * inv
            t = np.einsum("ij,ij->i", e2, qv) * inv
            tol = 1e-9  # a ray through an edge or a vertex crosses each triangle there
            hit = ((np.abs(det) > 1e-18) & (bu >= -tol) & (bv >= -tol) & (bu + bv <= 1 + tol)
                   & (t > 0))
        t_max = t[hit].max()
        normals = np.cross(e1, e2)[hit & (t >= t_max - 1e-9)]
        n = (normals / np.linalg.norm(normals, axis=1, keepdims=True)).sum(axis=0)
        return t_max * u, n / np.linalg.norm(n)


@dc.dataclass(frozen=True)
class Prism(Polytope):
    """A regular prism: a section of ``sides`` N edges whose corners lie on the
    ``circumradius`` R, along z_O for ``height``, one face square to +x_O (its corners at the
    angles (2k + 1)π/N): symmetric about O's xz plane, and its yz plane too for even N. Its
    geometry is Drake's ``Convex`` (exact)."""

    circumradius: float
    height: float
    sides: int = 0

    def check(self):
        if self.sides < 3:
            raise ShapeError(f"sides: a prism has at least 3 sides, got {self.sides}")

    def surface(self):
        return _prism_surface(self.circumradius, self.height, self.sides)

    def contains(self, p_OQ):
        """Within the height and behind every side face: the faces' normals at the angles
        2πk/N, the faces at the apothem R cos(π/N) from the axis."""
        x, y, z = p_OQ
        angle = 2 * np.pi * np.arange(self.sides) / self.sides
        reach = np.max(x * np.cos(angle) + y * np.sin(angle))
        return bool(abs(z) <= self.height / 2
                    and reach <= self.circumradius * math.cos(math.pi / self.sides))

    def drake_shape(self):
        return _in_memory(geometry.Convex, *self.surface(), "prism")

    def unit_inertia(self):
        """The section's polar moment per unit area is R² (2 + cos(2π/N)) / 6 (N triangles
        from O to a side, each Σ of its corners' products / 6), shared equally by the x and y
        axes for N ≥ 3."""
        polar = self.circumradius**2 * (2 + math.cos(2 * math.pi / self.sides)) / 6
        across = polar / 2 + self.height**2 / 12
        return UnitInertia(across, across, polar)


@functools.lru_cache(maxsize=8)
def _prism_surface(circumradius: float, height: float, sides: int):
    angle = (2 * np.arange(sides) + 1) * np.pi / sides
    ring = circumradius * np.column_stack([np.cos(angle), np.sin(angle)])
    return lathe(np.stack([np.column_stack([ring, np.full(sides, z)])
                           for z in (-height / 2, height / 2)]))


@dc.dataclass(frozen=True)
class Mesh(Polytope):
    """A closed triangle mesh from the Wavefront OBJ file ``mesh``, scaled by ``scale`` (m per
    unit of the file) and moved so that O is the uniform solid's centroid (the frame the
    tracker reports; the mesh's own origin and its bounding box's centre need not be either).
    Its geometry is Drake's ``Mesh``: rigid hydroelastic contact takes the surface itself,
    concave parts and all; Drake's point contact (the pedestal's) takes its convex hull."""

    mesh: str = ""
    scale: float = 1.0

    size_field: ClassVar[str] = "mesh"

    def check(self):
        if not self.scale > 0:
            raise ShapeError(f"scale: must be > 0, got {self.scale}")
        self.surface()

    def surface(self):
        return _read_mesh(self.mesh, self.scale)[:2]

    def drake_shape(self):
        return _in_memory(geometry.Mesh, *self.surface(), Path(self.mesh).name)

    def unit_inertia(self):
        return _read_mesh(self.mesh, self.scale)[2]


@functools.lru_cache(maxsize=8)
def _read_mesh(path: str, scale: float) -> tuple[np.ndarray, np.ndarray, UnitInertia]:
    """The mesh of an OBJ file, scaled, centred on its centroid, with its central unit inertia
    (Drake's of the solid it bounds); ShapeError for a file that is missing, does not parse
    (Drake's reader) or does not bound a solid."""
    if not path:
        raise ShapeError("mesh: a mesh shape needs the path of an OBJ file")
    if not Path(path).is_file():
        raise ShapeError(f"mesh: no such file {path}")
    try:
        surface = geometry.ReadObjToTriangleSurfaceMesh(path, scale)
    except RuntimeError as e:
        reason = " ".join(str(e).split()).removeprefix("error: ")
        raise ShapeError(f"mesh: {path} does not parse as an OBJ mesh ({reason})") from None
    V, F = merged(np.array(surface.vertices()),
                  np.array([[t.vertex(i) for i in range(3)] for t in surface.triangles()]))
    if not len(F) or (n_open := open_edges(F)):
        raise ShapeError(f"mesh: {path} is not a closed surface ({n_open if len(F) else 'no'} "
                         "edges without a matching neighbour): it must bound a solid")
    try:
        M = CalcSpatialInertia(_in_memory(geometry.Mesh, V, F, Path(path).name), 1.0)
    except ValueError:  # Drake's refusal of a volume that is not positive
        raise ShapeError(f"mesh: {path}'s triangles face inwards (its volume is negative): they "
                         "must wind counter-clockwise seen from outside") from None
    V = V - M.get_com()
    for array in (V, F):
        array.flags.writeable = False
    return V, F, M.Shift(M.get_com()).get_unit_inertia()


SHAPES: dict[str, type[Shape]] = {
    "cylinder": Cylinder,
    "capsule": Capsule,
    "ellipsoid": Ellipsoid,
    "sphere": Sphere,
    "box": Box,
    "prism": Prism,
    "mesh": Mesh,
}
"""Every shape ``object.shape`` may name; ``SHAPES[name](*size)`` is the sized shape."""
