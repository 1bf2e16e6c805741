"""Writes the bundled mesh objects: ``python tools/make_objects.py`` rewrites
drake_gait/objects/{bottle, egg}.obj, closed surfaces of revolution about z in metres (a mesh
scenario's ``scale: 1``), each a profile r(z) turned through SEGMENTS steps
(:func:`drake_gait.sim.shapes.lathe`). Vertices are written to the micrometre."""

from pathlib import Path

import numpy as np

from drake_gait.sim.shapes import lathe, obj_text

OBJECTS = Path(__file__).resolve().parent.parent / "drake_gait" / "objects"
SEGMENTS = 48
"""Steps round the axis: facets of 7.5°, 4 mm wide on the bottle's body."""


def revolved(r: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface of revolution of the profile (r, z), listed from the bottom up; an end at
    r = 0 is a pole, any other end a flat disc."""
    phi = 2 * np.pi * np.arange(SEGMENTS) / SEGMENTS
    rings = np.stack([r[:, None] * np.cos(phi), r[:, None] * np.sin(phi),
                      np.broadcast_to(z[:, None], (len(z), SEGMENTS))], -1)
    return lathe(np.round(rings, 6))


def bottle() -> tuple[np.ndarray, np.ndarray]:
    """A 12 cm bottle: a body of radius 3.2 cm with a 4 mm rounded foot, up to 7.5 cm; a
    shoulder (a half cosine) in to a neck of radius 1.3 cm at 10 cm; the neck, flat-topped."""
    foot = np.linspace(0.0, np.pi / 2, 7)
    r_foot, z_foot = 0.028 + 0.004 * np.sin(foot), 0.004 * (1 - np.cos(foot))
    s = np.linspace(0.0, 1.0, 16)[1:]
    r_shoulder = 0.013 + (0.032 - 0.013) * (1 + np.cos(np.pi * s)) / 2
    z_shoulder = 0.075 + 0.025 * s
    r = np.concatenate([[0.0], r_foot, [0.032], r_shoulder, [0.013]])
    z = np.concatenate([[0.0], z_foot, [0.075], z_shoulder, [0.12]])
    return revolved(r, z)


def egg() -> tuple[np.ndarray, np.ndarray]:
    """An egg 8.6 cm tall and 6 cm wide, blunt end down: the ellipse (a sin t, −c cos t)
    widened by 1 + k cos t towards the bottom, scaled to that width."""
    t = np.linspace(0.0, np.pi, 41)
    c, k = 0.043, 0.15
    r = np.sin(t) * (1 + k * np.cos(t))
    r = 0.030 * r / r.max()
    r[[0, -1]] = 0.0  # the poles
    return revolved(r, -c * np.cos(t))


def main() -> None:
    OBJECTS.mkdir(exist_ok=True)
    for name, make in (("bottle", bottle), ("egg", egg)):
        V, F = make()
        header = (f"# {name}: written by tools/make_objects.py ({len(V)} vertices, "
                  f"{len(F)} triangles, metres)\n")
        (OBJECTS / f"{name}.obj").write_text(header + obj_text(V, F, digits=7))


if __name__ == "__main__":
    main()
