"""Capsules fitted to primitives and hulls enclose them, and stick out no more than we say.

Everything is checked by brute force with code of this file: the solid (a cylinder, a box, the
hull of a squashed point cloud) is sampled densely, on its faces, edges and corners and inside,
and every sample must lie within a capsule (to 1e-12 m: enclosure is exact by construction).
The *excess* (the largest distance from a point of the capsules to the solid, see
``ocp/model/capsule_fit.py``) is compared with the largest distance to the solid of points
sampled on spheres swept along each capsule's segment: the sampled value must never exceed the
reported one, and come within 0.3 mm of it.

Numbers measured when the fit was written (target = max(5 mm, 10 % of the largest extent); the
"before" is the one capsule along the primitive that URDF import used to make):

=============================  =========  ========  ===========  ==========
primitive (mm)                 target     before    after        capsules
=============================  =========  ========  ===========  ==========
rotor cylinder r 35, l 20      7.0        35.0      8.2          4
box 100 x 40 x 20              10.0       22.4      10.0         2
a1 thigh box 200 x 24.5 x 34   20.0       21.0      20.0         1
a1 trunk box 267 x 194 x 114   26.7       112.5     34.3         4
anymal shank r 15, l 321.2     32.1       15.0      15.0         1
=============================  =========  ========  ===========  ==========
"""

from __future__ import annotations

import numpy as np
import pytest

from ocp.model import capsule_fit as cf
from ocp.model.tree import Capsule

RNG_SEED = 7


# --- the brute force: this file's own geometry -----------------------------------------------


def _cylinder_distance(x: np.ndarray, radius: float, length: float) -> np.ndarray:
    """Distance to the solid cylinder along z (0 inside)."""
    out_r = np.maximum(np.hypot(x[:, 0], x[:, 1]) - radius, 0.0)
    out_z = np.maximum(np.abs(x[:, 2]) - 0.5 * length, 0.0)
    return np.hypot(out_r, out_z)


def _box_distance(x: np.ndarray, size) -> np.ndarray:
    return np.linalg.norm(np.maximum(np.abs(x) - 0.5 * np.asarray(size), 0.0), axis=1)


def _cylinder_samples(radius: float, length: float, rng, n: int = 40000) -> np.ndarray:
    """Points of the side, both faces, both rims and the inside."""
    h = 0.5 * length
    a = rng.uniform(0, 2 * np.pi, n)
    side = np.column_stack([radius * np.cos(a), radius * np.sin(a), rng.uniform(-h, h, n)])
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    faces = np.column_stack([r * np.cos(a), r * np.sin(a), rng.choice([-h, h], n)])
    a = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    rims = np.vstack([np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(len(a), z)]) for z in (-h, h)])
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    inside = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(-h, h, n)])
    return np.vstack([side, faces, rims, inside])


def _box_samples(size, rng, n: int = 40000) -> np.ndarray:
    """Points of the faces, edges (dense), corners and the inside."""
    half = 0.5 * np.asarray(size, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    faces = rng.uniform(-1, 1, (n, 3)) * half
    axis = rng.integers(0, 3, n)
    faces[np.arange(n), axis] = rng.choice([-1, 1], n) * half[axis]
    edges = rng.choice([-1.0, 1.0], (n, 3)) * half
    free = rng.integers(0, 3, n)
    edges[np.arange(n), free] = rng.uniform(-1, 1, n) * half[free]
    inside = rng.uniform(-1, 1, (n, 3)) * half
    return np.vstack([corners, faces, edges, inside])


def _segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    length2 = float(d @ d)
    t = np.zeros(len(x)) if length2 == 0 else np.clip((x - a) @ d / length2, 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * d), axis=1)


def _uncovered(points: np.ndarray, capsules) -> float:
    """How far the worst of ``points`` lies outside every capsule (<= 0: all covered)."""
    gaps = np.min([_segment_distance(points, c.a, c.b) - c.radius for c in capsules], axis=0)
    return float(gaps.max())


def _capsule_samples(capsule: Capsule, rng, n: int = 30000) -> np.ndarray:
    """Points on spheres of the capsule's radius swept along its segment (its surface among them),
    the two end spheres sampled as densely as the rest."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s = np.concatenate([rng.uniform(0, 1, n // 2), rng.choice([0.0, 1.0], n - n // 2)])
    return capsule.a + s[:, None] * (capsule.b - capsule.a) + capsule.radius * u


def _sampled_excess(capsules, distance, rng) -> float:
    return max(float(distance(_capsule_samples(c, rng)).max()) for c in capsules)


def _check(fit: cf.Fit, samples: np.ndarray, distance, rng) -> float:
    assert _uncovered(samples, fit.capsules) <= 1e-12
    sampled = _sampled_excess(fit.capsules, distance, rng)
    assert sampled <= fit.excess + 1e-12          # the reported excess is never an underestimate
    assert sampled >= fit.excess - 3e-4           # ... and is what sampling finds
    return sampled


# --- the formula for the excess ------------------------------------------------------------------


def test_excess_formula_against_sampling():
    """``excess`` (radius + signed distance of the end points) against sampled capsule points, for
    capsules inside, across and outside the solids."""
    rng = np.random.default_rng(RNG_SEED)
    shapes = [(cf.cylinder(0.035, 0.02), lambda x: _cylinder_distance(x, 0.035, 0.02)),
              (cf.box((0.1, 0.04, 0.02)), lambda x: _box_distance(x, (0.1, 0.04, 0.02)))]
    for shape, distance in shapes:
        for _ in range(20):
            a, b = rng.uniform(-0.06, 0.06, (2, 3))
            cap = Capsule(a, b, float(rng.uniform(0.002, 0.03)))
            exact = cf.excess([cap], shape)
            sampled = float(distance(_capsule_samples(cap, rng)).max())
            assert sampled <= exact + 1e-12 and sampled >= exact - 3e-4, (exact, sampled)


# --- primitives -----------------------------------------------------------------------------------


def test_squat_rotor_cylinder():
    """A motor rotor (r 35 mm, l 20 mm): 4 capsules, 8.2 mm out where one capsule stuck out 35 mm.
    The 7 mm target is out of reach of 4 capsules (a free optimisation of 4 found 8.9 mm)."""
    rng = np.random.default_rng(RNG_SEED)
    fit = cf.fit_capsules(cf.cylinder(0.035, 0.02), axes=np.eye(3))
    assert fit.target == pytest.approx(0.007)
    assert len(fit.capsules) == 4 and fit.excess <= 0.0085
    _check(fit, _cylinder_samples(0.035, 0.02, rng), lambda x: _cylinder_distance(x, 0.035, 0.02), rng)


@pytest.mark.parametrize("size, count, worst", [
    ((0.1, 0.04, 0.02), 2, 0.010),          # target 10 mm; one capsule: 22.4 mm
    ((0.2, 0.0245, 0.034), 1, 0.020),       # a1's thigh; target 20 mm; before 21.0 mm
    ((0.267, 0.194, 0.114), 4, 0.035),      # a1's trunk; target 26.7 mm; before 112.5 mm
])
def test_boxes(size, count, worst):
    rng = np.random.default_rng(RNG_SEED)
    fit = cf.fit_capsules(cf.box(size), axes=np.eye(3))
    assert len(fit.capsules) == count and fit.excess <= worst + 1e-9
    _check(fit, _box_samples(size, rng), lambda x: _box_distance(x, size), rng)


@pytest.mark.parametrize("radius, length", [(0.015, 0.3212), (0.01, 0.08)])
def test_long_cylinder_is_one_capsule(radius, length):
    """A shank (anymal's, r 15 mm, l 321 mm) keeps one capsule of its own radius (the prism about
    it is 0.12 % wider); a 10 mm x 80 mm rod gets one a little wider and shorter, within 8 mm."""
    rng = np.random.default_rng(RNG_SEED)
    fit = cf.fit_capsules(cf.cylinder(radius, length), axes=np.eye(3))
    assert len(fit.capsules) == 1 and fit.excess <= fit.target
    cap = fit.capsules[0]
    assert radius <= cap.radius <= 1.03 * radius
    np.testing.assert_allclose(cap.a[:2], 0.0, atol=1e-12)   # along the axis
    _check(fit, _cylinder_samples(radius, length, rng), lambda x: _cylinder_distance(x, radius, length), rng)


def test_small_cube_is_one_capsule_within_5_mm():
    """A 10 mm cube: the thinnest capsule within the 5 mm floor (its sphere would stick out 3.7)."""
    rng = np.random.default_rng(RNG_SEED)
    fit = cf.fit_capsules(cf.box((0.01, 0.01, 0.01)), axes=np.eye(3))
    assert len(fit.capsules) == 1 and fit.excess <= 0.005 + 1e-9
    assert fit.capsules[0].radius < 0.005 * np.sqrt(3)
    _check(fit, _box_samples((0.01, 0.01, 0.01), rng), lambda x: _box_distance(x, (0.01, 0.01, 0.01)), rng)


def test_fit_is_deterministic():
    one = cf.fit_capsules(cf.cylinder(0.046, 0.04), axes=np.eye(3))
    two = cf.fit_capsules(cf.cylinder(0.046, 0.04), axes=np.eye(3))
    assert [(c.a.tolist(), c.b.tolist(), c.radius) for c in one.capsules] == \
        [(c.a.tolist(), c.b.tolist(), c.radius) for c in two.capsules]


# --- hulls (mesh vertices) ------------------------------------------------------------------------


def test_hull_of_a_squashed_point_cloud():
    """The hull of 200 points of a tilted, squashed ellipsoid (a flat part, like a mesh): enclosed,
    with the excess over the hull checked on sampled capsule points by an independent projection
    (non-negative least squares onto the hull's vertices)."""
    from scipy.optimize import nnls

    rng = np.random.default_rng(RNG_SEED)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    turn = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    points = (u * [0.06, 0.04, 0.012]) @ turn.T + [0.01, -0.02, 0.03]
    shape = cf.hull(points)
    fit = cf.fit_capsules(shape)
    assert 1 <= len(fit.capsules) <= 4
    # enclosure: the vertices, points on the hull's triangles, and inside
    tri = shape.vertices[shape.triangles]
    w = rng.dirichlet(np.ones(3), size=(len(tri), 30))
    on_faces = np.einsum("tkj,tjc->tkc", w, tri).reshape(-1, 3)
    inside = rng.dirichlet(np.ones(len(shape.vertices)) * 0.05, size=4000) @ shape.vertices
    assert _uncovered(np.vstack([points, on_faces, inside]), fit.capsules) <= 1e-12
    # excess: the 200 sampled capsule points farthest out by the face planes, projected exactly
    samples = np.vstack([_capsule_samples(c, rng, 20000) for c in fit.capsules])
    planes = np.max(samples @ shape.normals.T - shape.offsets, axis=1)
    worst = samples[np.argsort(planes)[-200:]]
    weight = 1e3
    lhs = np.vstack([shape.vertices.T, weight * np.ones(len(shape.vertices))])
    distances = []
    for x in worst:
        lam, _ = nnls(lhs, np.concatenate([x, [weight]]))
        distances.append(float(np.linalg.norm(shape.vertices.T @ lam - x)))
    sampled = max(distances)
    assert sampled <= fit.excess + 1e-6 and sampled >= fit.excess - 5e-4, (sampled, fit.excess)
