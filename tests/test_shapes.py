"""The shape registry: each shape's size, geometry, inertia, extents, support function and
horizontal section agree with each other and with Drake's own geometry."""

import dataclasses as dc
import importlib.util
import math

import numpy as np
import pytest
from pydrake.multibody.tree import CalcSpatialInertia, UnitInertia

from drake_gait import PACKAGE_DIR
from drake_gait.scenario import ObjectConfig, ScenarioError, load_scenario
from drake_gait.sim.shapes import (
    SHAPES,
    Box,
    Ellipsoid,
    Mesh,
    MirrorSymmetric,
    Polytope,
    Prism,
    Shape,
    lathe,
    open_edges,
)

OBJECTS_DIR = PACKAGE_DIR / "objects"

# Each shape at an upright size and a lopsided one (a box's options after its size: its
# edge_radius; a prism's: its sides).
SIZED = [("cylinder", [0.03, 0.10]), ("cylinder", [0.045, 0.08]), ("capsule", [0.03, 0.06]),
         ("capsule", [0.025, 0.09]), ("ellipsoid", [0.04, 0.03, 0.05]),
         ("ellipsoid", [0.045, 0.025, 0.07]), ("sphere", [0.04]), ("box", [0.08, 0.06, 0.10]),
         ("box", [0.09, 0.05, 0.12]), ("box", [0.06, 0.06, 0.10, 0.005]),
         ("box", [0.09, 0.05, 0.12, 0.02]), ("prism", [0.035, 0.10, 6]),
         ("prism", [0.04, 0.09, 3]), ("prism", [0.03, 0.12, 5])]
IDS = [f"{name} {size}" for name, size in SIZED]


def _solid(name, size) -> Shape:
    kind = SHAPES[name]
    n = len(kind.size_names())
    return ObjectConfig(shape=name, size=size[:n],
                        **dict(zip(kind.option_names(), size[n:]))).solid()


def _bundled(name: str) -> Mesh:
    return Mesh(str(OBJECTS_DIR / f"{name}.obj"))


def _directions(n: int, seed: int) -> np.ndarray:
    u = np.random.default_rng(seed).normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _surface_points(solid: Shape, n: int = 3000) -> np.ndarray:
    """Points on the surface of the (star-shaped) solid: along rays from its centre, bisected on
    ``contains``; random rays, and rays to the corners of its bounding box and to the rims of
    the elliptic cylinder in that box (a box's corners, a cylinder's edges), and to a
    polytope's vertices."""
    hx, hy, hz = solid.half_extents()
    phi = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    rims = [np.column_stack([hx * np.cos(phi), hy * np.sin(phi), np.full(64, z)])
            for z in (-hz, 0.0, hz)]
    corners = [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    vertices = [solid.surface()[0]] if isinstance(solid, Polytope) else []
    rays = np.vstack([_directions(n, 1), *rims, corners, [[0, 0, 1], [0, 0, -1]], *vertices])
    points = []
    for d in rays / np.linalg.norm(rays, axis=1, keepdims=True):
        inside, outside = 0.0, 2 * np.linalg.norm([hx, hy, hz])
        for _ in range(45):
            t = (inside + outside) / 2
            inside, outside = (t, outside) if solid.contains(t * d) else (inside, t)
        points.append(inside * d)
    return np.array(points)


def test_the_registry_names_every_shape_with_its_size():
    assert set(SHAPES) == {"cylinder", "capsule", "ellipsoid", "sphere", "box", "prism", "mesh"}
    assert {name: SHAPES[name].size_names() for name in SHAPES} == {
        "cylinder": ("radius", "length"), "capsule": ("radius", "length"),
        "ellipsoid": ("a", "b", "c"), "sphere": ("radius",), "box": ("x", "y", "z"),
        "prism": ("circumradius", "height"), "mesh": ()}
    solid = _solid("box", [0.08, 0.06, 0.10])
    assert solid == Box(0.08, 0.06, 0.10) and (solid.x, solid.y, solid.z) == (0.08, 0.06, 0.10)


def test_a_shape_s_options_are_the_object_fields_of_the_same_name():
    assert {name: SHAPES[name].option_names() for name in SHAPES if SHAPES[name].option_names()
            } == {"box": ("edge_radius",), "prism": ("sides",), "mesh": ("mesh", "scale")}
    fields = {f.name: f.default for f in dc.fields(ObjectConfig)}
    for kind in SHAPES.values():
        for f in dc.fields(kind):
            if f.name in kind.option_names():
                assert fields[f.name] == f.default  # unset in a scenario: the shape's default
    obj = ObjectConfig(shape="prism", size=[0.035, 0.1], sides=6, edge_radius=0.0)
    assert obj.solid() == Prism(0.035, 0.1, 6)
    assert ObjectConfig(shape="box", size=[0.06, 0.06, 0.1], edge_radius=0.005,
                        sides=7).solid() == Box(0.06, 0.06, 0.1, 0.005)


def test_a_size_of_the_wrong_length_names_the_shape_s_parameters():
    with pytest.raises(ScenarioError, match=r"a capsule takes 2 numbers \[radius, length\]"):
        load_scenario(None, ["object.shape=capsule", "object.size=[0.03]"])


@pytest.mark.parametrize("name, size", SIZED, ids=IDS)
def test_the_unit_inertia_is_drake_s_of_the_geometry(name, size):
    solid = _solid(name, size)
    M = CalcSpatialInertia(solid.drake_shape(), 1.0)  # density 1: mass is the volume
    np.testing.assert_allclose(M.get_com(), 0.0, atol=1e-15)
    np.testing.assert_allclose(solid.unit_inertia().CopyToFullMatrix3(),
                               M.get_unit_inertia().CopyToFullMatrix3(), rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("name, size", SIZED, ids=IDS)
def test_the_bounding_box_is_the_support_along_each_axis(name, size):
    solid = _solid(name, size)
    lo, hi = solid.bounding_box()
    np.testing.assert_allclose(solid.support(np.eye(3)), hi, rtol=1e-12)
    np.testing.assert_allclose(solid.support(-np.eye(3)), -lo, rtol=1e-12)
    np.testing.assert_allclose(solid.half_extents(), np.maximum(-lo, hi), rtol=1e-12)


@pytest.mark.parametrize("name, size", [s for s in SIZED if issubclass(SHAPES[s[0]],
                                                                         MirrorSymmetric)],
                         ids=[i for s, i in zip(SIZED, IDS) if issubclass(SHAPES[s[0]],
                                                                          MirrorSymmetric)])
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
    lo, hi = solid.bounding_box()
    np.testing.assert_allclose(solid.support(np.eye(3)), hi, rtol=1e-12)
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
    # The rounded corner's axis at (0.025, 0.025): 4.2 mm from it, and 5.7 mm.
    ("box", [0.06, 0.06, 0.10, 0.005], [0.028, 0.028, 0.0], [0.029, 0.029, 0.0]),
    ("box", [0.06, 0.06, 0.10, 0.005], [0.0299, 0.0, 0.0449], [0.029, 0.0, 0.049]),
    # The hexagon's faces 30.31 mm from its axis (one square to x), its corners 35 mm (one on y).
    ("prism", [0.035, 0.10, 6], [0.0302, 0.0, 0.0], [0.0304, 0.0, 0.0]),
    ("prism", [0.035, 0.10, 6], [0.0, 0.0349, 0.049], [0.0, 0.0349, 0.051]),
    ("prism", [0.035, 0.10, 6], [0.022, 0.022, 0.0], [0.023, 0.023, 0.0]),
    # The triangle's face at x = R/2, its corner at x = -R.
    ("prism", [0.04, 0.09, 3], [-0.0399, 0.0, 0.0], [0.0201, 0.0, 0.0]),
])
def test_contains_is_the_object_s_solid(shape, size, inside, outside):
    o = _solid(shape, size)
    assert o.contains(inside) and o.contains([0.0, 0.0, 0.0])
    assert not o.contains(outside)


def test_a_prism_s_inertia_is_the_regular_polygon_s():
    # Hand-worked: a hexagon of circumradius R is six equilateral triangles of side R, each
    # (R² + R² + R²/2) / 6 = R²/4 per unit area about its corner at O: 2.5 R² / 6 in all.
    R, h = 0.035, 0.10
    G = Prism(R, h, 6).unit_inertia().CopyToFullMatrix3()
    np.testing.assert_allclose(np.diag(G), [1.25 * R**2 / 6 + h**2 / 12] * 2 + [2.5 * R**2 / 6],
                               rtol=1e-14)
    assert np.count_nonzero(G - np.diag(np.diag(G))) == 0
    # A triangle: (2 + cos 120°) / 6 = 1/4; many sides: the cylinder's R²/2.
    assert Prism(R, h, 3).unit_inertia().get_moments()[2] == pytest.approx(R**2 / 4, rel=1e-14)
    np.testing.assert_allclose(Prism(R, h, 2000).unit_inertia().CopyToFullMatrix3(),
                               UnitInertia.SolidCylinder(R, h, [0, 0, 1]).CopyToFullMatrix3(),
                               rtol=1e-5)
    assert CalcSpatialInertia(Prism(R, h, 6).drake_shape(), 1.0).get_mass() == pytest.approx(
        3 * math.sqrt(3) / 2 * R**2 * h, rel=1e-12)


def test_a_rounded_box_is_the_box_swept_by_its_edge_radius():
    # edge_radius 0 is the sharp box exactly, Drake's primitive and its inertia.
    sharp = Box(0.06, 0.06, 0.10, 0.0)
    assert type(sharp.drake_shape()).__name__ == "Box"
    assert (sharp.unit_inertia().CopyToFullMatrix3().tobytes()
            == UnitInertia.SolidBox(0.06, 0.06, 0.10).CopyToFullMatrix3().tobytes())
    # Its volume: the inner box, its faces pushed out by r, its edges quarter cylinders, its
    # corners eighth spheres (hand-worked), within the chords' 0.5 % of r.
    r = 0.005
    a, b, c = 0.06 - 2 * r, 0.06 - 2 * r, 0.10 - 2 * r
    volume = (a * b * c + 2 * r * (a * b + b * c + c * a) + math.pi * r**2 * (a + b + c)
              + 4 / 3 * math.pi * r**3)
    M = CalcSpatialInertia(Box(0.06, 0.06, 0.10, r).drake_shape(), 1.0)
    assert M.get_mass() == pytest.approx(volume, rel=5e-4)
    # Its inertia tends to the sharp box's as r does.
    np.testing.assert_allclose(Box(0.06, 0.06, 0.10, 1e-5).unit_inertia().CopyToFullMatrix3(),
                               sharp.unit_inertia().CopyToFullMatrix3(), rtol=1e-3, atol=1e-12)
    # Its section: the diagonal ray leaves through the rounded corner, r from its axis.
    u = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    p, n = Box(0.06, 0.06, 0.10, r).surface_point(u)
    np.testing.assert_allclose(p, (0.025 + r / math.sqrt(2)) * np.array([1, 1, 0]), rtol=1e-12)
    np.testing.assert_allclose(n, u, rtol=1e-12)
    # A ray through the flat part of a side leaves square to it, as the sharp box's does.
    u = np.array([1.0, 0.5, 0.0]) / math.hypot(1.0, 0.5)
    p, n = Box(0.06, 0.06, 0.10, r).surface_point(u)
    np.testing.assert_allclose(p, [0.03, 0.015, 0.0], rtol=1e-12)
    np.testing.assert_allclose(n, [1.0, 0.0, 0.0])
    assert Box(0.06, 0.06, 0.10, r).support(u[None])[0] == pytest.approx(
        0.025 * (u[0] + u[1]) + r, rel=1e-12)


def test_a_prism_s_section_leaves_through_a_face_or_a_corner():
    R = 0.035
    p, n = Prism(R, 0.1, 6).surface_point(np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(p, [R * math.cos(math.pi / 6), 0, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(n, [1, 0, 0], atol=1e-12)
    # On the corner at 90°: the normal halves those of the two faces that meet there.
    p, n = Prism(R, 0.1, 6).surface_point(np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(p, [0, R, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(n, [0, 1, 0], atol=1e-12)
    # The triangle: its face at R/2 on +x, its corner at R on -x.
    p, _ = Prism(0.04, 0.09, 3).surface_point(np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(p, [0.02, 0, 0], rtol=1e-12, atol=1e-15)
    p, n = Prism(0.04, 0.09, 3).surface_point(np.array([-1.0, 0.0, 0.0]))
    np.testing.assert_allclose(p, [-0.04, 0, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(n, [-1, 0, 0], atol=1e-12)


def test_a_lathe_closes_its_rings_with_poles_and_caps():
    # A square prism's two rings with flat caps; a double cone's ring between two poles.
    ring = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
    V, F = lathe(np.stack([ring + [0, 0, -1], ring + [0, 0, 1]]))
    assert (len(V), len(F), open_edges(F)) == (8, 12, 0)
    pole = np.zeros((4, 3))
    V, F = lathe(np.stack([pole + [0, 0, -1], ring, pole + [0, 0, 1]]))
    assert (len(V), len(F), open_edges(F)) == (6, 8, 0)
    # Outward: the signed volume (Σ a · (b × c) / 6) is the solid's, 8/3 · 2 / 3... of the
    # double cone of radius 1 (a square section of area 2) and half-height 1: 2 · 2 / 3.
    assert np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6 == (
        pytest.approx(4 / 3))
    assert open_edges(F[1:]) == 3  # a triangle gone: its three neighbours' edges are unmatched
    assert open_edges(F[:, ::-1]) == 0  # turned inside out it is still closed (see Mesh)


@pytest.mark.parametrize("name", ["bottle", "egg"])
def test_the_bundled_meshes_are_closed_solids_centred_on_their_centroid(name):
    solid = _bundled(name)
    solid.check()
    V, F = solid.surface()
    assert open_edges(F) == 0
    M = CalcSpatialInertia(solid.drake_shape(), 1.0)
    np.testing.assert_allclose(M.get_com(), 0.0, atol=1e-12)
    np.testing.assert_allclose(solid.unit_inertia().CopyToFullMatrix3(),
                               M.get_unit_inertia().CopyToFullMatrix3(), rtol=1e-9, atol=1e-15)
    lo, hi = solid.bounding_box()
    assert solid.contains([0.0, 0.0, 0.0]) and not solid.contains(1.01 * hi)
    # Turned about z: its section through O is a circle (to its 48 facets), normals horizontal
    # where the side is upright.
    radius = {"bottle": 0.032, "egg": None}[name]
    for angle in np.linspace(0.0, 2 * np.pi, 7):
        u = np.array([np.cos(angle), np.sin(angle), 0.0])
        p, n = solid.surface_point(u)
        assert solid.contains((1 - 1e-6) * p) and not solid.contains((1 + 1e-6) * p)
        assert n @ u > 0.99 and np.linalg.norm(n) == pytest.approx(1.0)
        # Convex there, to the folds of its quads split in two (0.3 µm on the egg).
        assert solid.support(n[None])[0] == pytest.approx(n @ p, rel=1e-5)
        if radius:
            assert np.linalg.norm(p) == pytest.approx(radius, rel=1 - math.cos(math.pi / 48))


def test_the_bundled_meshes_are_what_their_generator_writes(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location(
        "make_objects", PACKAGE_DIR.parent / "tools" / "make_objects.py")
    if spec is None or not (PACKAGE_DIR.parent / "tools" / "make_objects.py").is_file():
        pytest.skip("an installed package: its tools are not beside it")
    make_objects = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_objects)
    monkeypatch.setattr(make_objects, "OBJECTS", tmp_path)
    make_objects.main()
    for name in ("bottle", "egg"):
        assert (tmp_path / f"{name}.obj").read_text() == (OBJECTS_DIR / f"{name}.obj").read_text()


def test_a_mesh_is_moved_onto_its_centroid_and_scaled(tmp_path):
    # A 2 × 4 × 6 unit box whose corner is the file's origin, at 1 cm per unit.
    ring = np.array([[0.0, 0, 0], [2, 0, 0], [2, 4, 0], [0, 4, 0]])
    V, F = lathe(np.stack([ring, ring + [0, 0, 6]]))
    from drake_gait.sim.shapes import obj_text

    path = tmp_path / "box.obj"
    path.write_text(obj_text(V, F))
    solid = Mesh(str(path), 0.01)
    lo, hi = solid.bounding_box()
    np.testing.assert_allclose(lo, [-0.01, -0.02, -0.03], atol=1e-15)
    np.testing.assert_allclose(hi, [0.01, 0.02, 0.03], atol=1e-15)
    np.testing.assert_allclose(solid.unit_inertia().CopyToFullMatrix3(),
                               UnitInertia.SolidBox(0.02, 0.04, 0.06).CopyToFullMatrix3(),
                               rtol=1e-12, atol=1e-18)
    p, n = solid.surface_point(np.array([0.0, -1.0, 0.0]))
    np.testing.assert_allclose(p, [0, -0.02, 0], atol=1e-15)
    np.testing.assert_allclose(n, [0, -1, 0], atol=1e-12)
