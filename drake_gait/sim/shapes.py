"""The object shapes the simulator can build (docs/design.md §5), one class each, keyed by name in
:data:`SHAPES`: adding a shape is adding a class here.

A shape is a uniform solid centred on its frame O and symmetric about O's three coordinate
planes, its axis (if it has one) along z_O. Each knows its ``size`` parameters (its fields, in
the order ``object.size`` lists them), its pydrake geometry, its unit inertia, whether a point
is inside it, its support function and the horizontal section through its centre that the
initial grasp is placed on.

Sim-side knowledge only (docs/design.md §2): the scenario's validation and the world read it,
never the controller.
"""

import abc
import dataclasses as dc
from typing import ClassVar

import numpy as np
from pydrake import geometry
from pydrake.multibody.tree import UnitInertia


@dc.dataclass(frozen=True)
class Shape(abc.ABC):
    """A shape with its size (m)."""

    height_checked: ClassVar[bool] = True
    """Whether the hand's height range (``scenario.HEIGHT_RANGE``) applies to its height."""

    @classmethod
    def size_names(cls) -> tuple[str, ...]:
        """The names of the ``size`` entries, in order."""
        return tuple(f.name for f in dc.fields(cls))

    @abc.abstractmethod
    def half_extents(self) -> tuple[float, float, float]:
        """Half-widths along O's x, y and z axes (m)."""

    @abc.abstractmethod
    def contains(self, p_OQ) -> bool:
        """Whether the point Q at p_OQ (m, in O) is inside the solid or on its surface."""

    @abc.abstractmethod
    def drake_shape(self) -> geometry.Shape:
        """The pydrake geometry, centred on O."""

    @abc.abstractmethod
    def unit_inertia(self) -> UnitInertia:
        """G_BBcm: the uniform solid's unit inertia about its centroid, expressed in O."""

    def support(self, u_O: np.ndarray) -> np.ndarray:
        """The support function h(u) = max over the solid's points p_O of u · p_O, at the
        directions u_O (N, 3) in O: the solid is symmetric about O's coordinate planes, so h
        depends on |u| alone."""
        ux, uy, uz = np.abs(u_O).T
        return self._support(ux, uy, uz)

    @abc.abstractmethod
    def _support(self, ux: np.ndarray, uy: np.ndarray, uz: np.ndarray) -> np.ndarray:
        """h at the directions' absolute components (N,) each."""

    def surface_point(self, u_O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the ray from O along the horizontal unit ``u_O`` leaves the surface, and the
        outward unit normal there (both in O). This is an elliptical section at the centre, as
        every shape but the box has."""
        hx, hy, _ = self.half_extents()
        t = 1.0 / np.sqrt((u_O[0] / hx) ** 2 + (u_O[1] / hy) ** 2)
        p = t * u_O
        n = np.array([p[0] / hx**2, p[1] / hy**2, 0.0])
        return p, n / np.linalg.norm(n)


def _inside_ellipsoid(p_OQ, hx: float, hy: float, hz: float) -> bool:
    x, y, z = p_OQ
    return (x / hx) ** 2 + (y / hy) ** 2 + (z / hz) ** 2 <= 1


@dc.dataclass(frozen=True)
class Cylinder(Shape):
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
class Capsule(Shape):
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
class Ellipsoid(Shape):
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
class Sphere(Shape):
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
class Box(Shape):
    """Full edge lengths x, y, z along O's axes."""

    x: float
    y: float
    z: float

    def half_extents(self):
        return self.x / 2, self.y / 2, self.z / 2

    def contains(self, p_OQ):
        x, y, z = p_OQ
        hx, hy, hz = self.half_extents()
        return abs(x) <= hx and abs(y) <= hy and abs(z) <= hz

    def drake_shape(self):
        return geometry.Box(self.x, self.y, self.z)

    def unit_inertia(self):
        return UnitInertia.SolidBox(self.x, self.y, self.z)

    def _support(self, ux, uy, uz):
        return (self.x * ux + self.y * uy + self.z * uz) / 2

    def surface_point(self, u_O):
        """The box's horizontal section is a rectangle: the ray leaves it through the first
        side face it reaches, whose normal is the face's."""
        hx, hy, _ = self.half_extents()
        t = min(hx / abs(u_O[0]) if abs(u_O[0]) > 1e-12 else np.inf,
                hy / abs(u_O[1]) if abs(u_O[1]) > 1e-12 else np.inf)
        p = t * u_O
        n = np.zeros(3)
        axis = 0 if abs(abs(p[0]) - hx) < 1e-12 else 1
        n[axis] = np.sign(p[axis])
        return p, n


SHAPES: dict[str, type[Shape]] = {
    "cylinder": Cylinder,
    "capsule": Capsule,
    "ellipsoid": Ellipsoid,
    "sphere": Sphere,
    "box": Box,
}
"""Every shape ``object.shape`` may name; ``SHAPES[name](*size)`` is the sized shape."""
