"""The shape registry: each shape's size, geometry, inertia, extents, support function and
horizontal section agree with each other and with Drake's own geometry."""

import numpy as np
import pytest
from pydrake.multibody.tree import CalcSpatialInertia

from drake_gait.scenario import ObjectConfig, ScenarioError, load_scenario
from drake_gait.sim.shapes import SHAPES, Box, Ellipsoid, Shape

# Each shape at an upright size and a lopsided one.
SIZED = [("cylinder", [0.03, 0.10]), ("cylinder", [0.045, 0.08]), ("capsule", [0.03, 0.06]),
         ("capsule", [0.025, 0.09]), ("ellipsoid", [0.04, 0.03, 0.05]),
         ("ellipsoid", [0.045, 0.025, 0.07]), ("sphere", [0.04]), ("box", [0.08, 0.06, 0.10]),
         ("box", [0.09, 0.05, 0.12])]
IDS = [f"{name} {size}" for name, size in SIZED]


def _solid(name, size) -> Shape:
    return ObjectConfig(shape=name, size=size).solid()


def _directions(n: int, seed: int) -> np.ndarray:
    u = np.random.default_rng(seed).normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _surface_points(solid: Shape, n: int = 3000) -> np.ndarray:
    """Points on the surface of the (star-shaped) solid: along rays from its centre, bisected on
    ``contains``; random rays, and rays to the corners of its bounding box and to the rims of
    the elliptic cylinder in that box (a box's corners, a cylinder's edges)."""
    hx, hy, hz = solid.half_extents()
    phi = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    rims = [np.column_stack([hx * np.cos(phi), hy * np.sin(phi), np.full(64, z)])
            for z in (-hz, 0.0, hz)]
    corners = [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    rays = np.vstack([_directions(n, 1), *rims, corners, [[0, 0, 1], [0, 0, -1]]])
    points = []
    for d in rays / np.linalg.norm(rays, axis=1, keepdims=True):
        inside, outside = 0.0, 2 * np.linalg.norm([hx, hy, hz])
        for _ in range(45):
            t = (inside + outside) / 2
            inside, outside = (t, outside) if solid.contains(t * d) else (inside, t)
        points.append(inside * d)
    return np.array(points)


def test_the_registry_names_every_shape_with_its_size():
    assert set(SHAPES) == {"cylinder", "capsule", "ellipsoid", "sphere", "box"}
    assert {name: SHAPES[name].size_names() for name in SHAPES} == {
        "cylinder": ("radius", "length"), "capsule": ("radius", "length"),
        "ellipsoid": ("a", "b", "c"), "sphere": ("radius",), "box": ("x", "y", "z")}
    solid = _solid("box", [0.08, 0.06, 0.10])
    assert solid == Box(0.08, 0.06, 0.10) and (solid.x, solid.y, solid.z) == (0.08, 0.06, 0.10)


def test_a_size_of_the_wrong_length_names_the_shape_s_parameters():
    with pytest.raises(ScenarioError, match=r"a capsule takes 2 numbers \[radius, length\]"):
        load_scenario(None, ["object.shape=capsule", "object.size=[0.03]"])


@pytest.mark.parametrize("name, size", SIZED, ids=IDS)
def test_the_unit_inertia_is_drake_s_of_the_geometry(name, size):
    solid = _solid(name, size)
    M = CalcSpatialInertia(solid.drake_shape(), 1.0)  # density 1: mass is the volume
    np.testing.assert_allclose(M.get_com(), 0.0, atol=1e-15)
    np.testing.assert_allclose(solid.unit_inertia().CopyToFullMatrix3(),
                               M.get_unit_inertia().CopyToFullMatrix3(), rtol=1e-12, atol=0)


@pytest.mark.parametrize("name, size", SIZED, ids=IDS)
def test_the_half_extents_bound_the_solid_along_each_axis(name, size):
    solid = _solid(name, size)
    for axis, half in enumerate(solid.half_extents()):
        for sign in (-1, 1):
            e = sign * np.eye(3)[axis]
            assert solid.contains(0.999 * half * e) and not solid.contains(1.001 * half * e)
    assert solid.contains([0.0, 0.0, 0.0])


@pytest.mark.parametrize("name, size", SIZED, ids=IDS)
def test_the_support_function_is_the_farthest_point_of_the_solid(name, size):
    solid = _solid(name, size)
    p = _surface_points(solid)
    u = np.vstack([_directions(400, 2), np.eye(3), -np.eye(3)])
    h = solid.support(u)
    reach = (u @ p.T).max(axis=1)
    assert np.all(reach <= h + 1e-9)  # no point of the solid lies beyond it...
    assert np.all(reach >= h - 0.02 * max(solid.half_extents()))  # ...and the solid reaches it
    np.testing.assert_allclose(solid.support(np.eye(3)), solid.half_extents(), rtol=1e-12)
    assert solid.support(np.zeros((0, 3))).shape == (0,)


@pytest.mark.parametrize("name, size", SIZED, ids=IDS)
def test_the_horizontal_surface_point_is_on_the_surface_with_its_outward_normal(name, size):
    solid = _solid(name, size)
    for angle in np.linspace(0.0, 2 * np.pi, 13):
        u = np.array([np.cos(angle), np.sin(angle), 0.0])
        p, n = solid.surface_point(u)
        np.testing.assert_allclose(np.cross(p, u), 0.0, atol=1e-15)
        assert p @ u > 0 and solid.contains((1 - 1e-9) * p)
        assert not solid.contains((1 + 1e-6) * p)
        assert n[2] == 0 and np.linalg.norm(n) == pytest.approx(1.0)
        # A convex solid's outward normal at p is the direction whose support point is p.
        assert solid.support(n[None])[0] == pytest.approx(n @ p, rel=1e-12)


def test_surface_point_of_an_ellipse_and_a_box():
    e = Ellipsoid(0.04, 0.03, 0.05)
    p, n = e.surface_point(np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(p, [0, 0.03, 0])
    np.testing.assert_allclose(n, [0, 1, 0])
    u = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    p, n = e.surface_point(u)
    assert (p[0] / 0.04) ** 2 + (p[1] / 0.03) ** 2 == pytest.approx(1.0)
    np.testing.assert_allclose(n, np.array([p[0] / 0.04**2, p[1] / 0.03**2, 0])
                               / np.linalg.norm([p[0] / 0.04**2, p[1] / 0.03**2]))
    p, n = Box(0.08, 0.06, 0.1).surface_point(u)
    np.testing.assert_allclose(p, [0.03, 0.03, 0])
    np.testing.assert_allclose(n, [0, 1, 0])


@pytest.mark.parametrize("shape, size, inside, outside", [
    ("cylinder", [0.03, 0.10], [0.0, 0.029, 0.049], [0.0, 0.029, 0.051]),
    ("cylinder", [0.03, 0.10], [0.021, 0.021, 0.0], [0.0212, 0.0213, 0.0]),
    ("capsule", [0.03, 0.06], [0.0, 0.0, 0.059], [0.02, 0.0, 0.055]),
    ("sphere", [0.04], [0.0228, 0.0228, 0.0228], [0.0232, 0.0232, 0.0232]),
    ("ellipsoid", [0.04, 0.03, 0.05], [0.0, 0.0, 0.0499], [0.0, 0.0301, 0.0]),
    ("box", [0.08, 0.06, 0.10], [0.039, 0.029, 0.049], [0.039, 0.031, 0.0]),
])
def test_contains_is_the_object_s_solid(shape, size, inside, outside):
    o = _solid(shape, size)
    assert o.contains(inside) and o.contains([0.0, 0.0, 0.0])
    assert not o.contains(outside)
