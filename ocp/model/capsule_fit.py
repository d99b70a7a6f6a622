"""Collision primitives and meshes -> a few capsules that enclose them tightly.

A capsule over a squat shape is fat: the one capsule along a motor rotor (a cylinder of radius
35 mm and length 20 mm) has 35 mm round caps where the rotor has flat faces 10 mm from its
centre. This module covers a convex solid ``P`` (a box, a cylinder, the convex hull of a mesh)
with 1 to 4 capsules chosen by how far they stick out of it.

Enclosing error
---------------
The *excess* of capsules ``C_1 .. C_k`` over ``P`` is the largest distance from a point of
their union to ``P`` (the one-sided Hausdorff distance, the same as the largest excess of their
support function over ``P``'s)::

    e = max_i max_{x in C_i} dist(x, P) = max_i max(0, r_i + sd(a_i), r_i + sd(b_i))

for capsule ``i`` with segment ``a_i``-``b_i`` and radius ``r_i``, where ``sd`` is the signed
distance to ``P`` (negative inside: minus the depth). It is exact: a capsule is the convex hull
of its two end balls, and a ball of radius ``r`` about ``c`` reaches ``r + sd(c)`` out of a
convex ``P`` (``dist(x, P)`` is convex in ``x``, so its maximum over the capsule is on an end
ball; ``min_{|u| = 1} h_P(u) - u . c`` is the depth of ``c``). ``tests/test_capsule_fit.py``
checks it against sampled points of the capsules' surfaces. The *target* is
``max(5 mm, 10 % of the largest extent of P)``.

Enclosure is exact by construction: ``P`` is cut into convex pieces (slabs, or a 2 x 2 grid of
bars, across its principal axes) and each capsule encloses one piece. A capsule is convex, so
it encloses a convex piece exactly when it encloses the piece's vertices, which are computed,
not sampled: the vertices of ``P`` inside the piece, where ``P``'s edges cross the cutting
planes, and where the lines on which two cutting planes meet leave ``P``. A cylinder is
replaced by the prism over its circumscribed 64-gon (0.12 % of its radius larger), so its
capsules enclose the cylinder; its excess is measured on the cylinder itself. A hull of more
than 300 vertices is fitted on the hull of its 300 outermost (in as many directions) first;
the capsules are then made to enclose the pieces of the whole hull (same lines, radii and
segments from all its vertices).

Choice
------
Each cut (none; 2, 3 or 4 slabs across either of the other two principal axes; 2 x 2 bars) of
each principal axis as the capsules' direction gives each piece a capsule along that axis
through the centre of the smallest circle about the piece's cross-section, with the thinnest
radius whose excess is within the target (the radius of least excess when none is). The best
cut of each capsule count is then refined: each capsule's line (and, for a mesh, its direction)
and radius move (Nelder-Mead, the segment always the shortest that encloses its piece) to the
thinnest within the target, or the least excess. The answer is the fewest capsules within the
target (the least total volume among those), else the cut of least excess; more capsules only
when they cut the excess by a tenth at least. Within the target the thinnest capsule wins over
the one that sticks out least: a 10 x 80 mm rod keeps a 10.3 mm capsule 8 mm out at its ends
rather than a 14.2 mm one 4.2 mm out all along.

Measured (``tests/test_capsule_fit.py``): a 35 x 20 mm rotor, 4 capsules 8.2 mm out (target
7 mm; one capsule: 35 mm; a free optimisation of 4 capsules from strips found 8.9 mm); a
267 x 194 x 114 mm trunk, 4 capsules 34.3 mm out (target 26.7; one: 112.5). About 0.3 s of CPU
for a squat primitive, 1 s for a mesh.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ocp.model.tree import Capsule

__all__ = ["Convex", "Fit", "box", "cylinder", "hull", "fit_capsules", "excess", "target_excess", "principal_axes",
           "MAX_CAPSULES", "MIN_TARGET", "RELATIVE_TARGET"]

MAX_CAPSULES = 4
MIN_TARGET = 0.005        # m
RELATIVE_TARGET = 0.10    # of the shape's largest extent
_SIDES = 64               # a cylinder's circumscribed polygon
_N_RADII = 40             # the first radius search along a line
_REFINED = 1              # cuts of each capsule count refined by Nelder-Mead
_MAX_VERTICES = 300       # a hull with more is fitted on a reduced one first


@dataclass(frozen=True, eq=False)
class Convex:
    """A convex polytope: ``normals @ x <= offsets`` for every point ``x`` of it.

    Attributes
    ----------
    vertices : ndarray, shape (V, 3)
        m.
    edges : ndarray of int, shape (E, 2)
        Vertex index pairs; may include diagonals of flat faces (harmless: they lie in it).
    normals : ndarray, shape (F, 3)
        Unit outward face normals.
    offsets : ndarray, shape (F,)
        m.
    triangles : ndarray of int, shape (T, 3)
        The boundary, as vertex index triples (for distances from outside); without ``exact``,
        triangle ``i`` lies in face plane ``i`` (as Qhull gives them).
    exact : callable, optional
        ``points (n, 3) -> signed distances (n,)`` of the solid the polytope stands for (a
        cylinder's, of which the polytope is the circumscribed prism); None: the polytope's.
    symmetric : bool
        Mirror-symmetric about the planes of its frame's axes (a box, a cylinder): capsules of
        pieces cut along those axes then stay parallel to them (only their lines shift).
    """

    vertices: np.ndarray
    edges: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    triangles: np.ndarray
    exact: Callable[[np.ndarray], np.ndarray] | None = None
    symmetric: bool = False

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of ``points`` (n, 3) to the solid, negative inside (minus the depth), m."""
        p = np.atleast_2d(np.asarray(points, float))
        if self.exact is not None:
            return self.exact(p)
        heights = p @ self.normals.T - self.offsets
        out = np.max(heights, axis=1)   # exact inside: minus the depth
        outside = out > 0
        if np.any(outside):
            # the nearest point of a convex solid lies on a face that the point sees
            seen = heights[outside] > 0
            faces = np.flatnonzero(np.any(seen, axis=0))
            out[outside] = _triangle_distance(p[outside], self.vertices[self.triangles[faces]], seen[:, faces])
        return out


@dataclass(frozen=True, eq=False)
class Fit:
    """Capsules that enclose a solid, with their excess (module docstring), in its frame.

    Attributes
    ----------
    capsules : tuple of Capsule
    excess : float
        m, the largest distance from a point of the capsules to the solid.
    target : float
        m, the excess aimed at.
    """

    capsules: tuple[Capsule, ...]
    excess: float
    target: float


def box(size) -> Convex:
    """The box of side lengths ``size`` (3,) (m), centred at the origin, sides along the axes."""
    half = 0.5 * np.asarray(size, float)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    edges = np.array([(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(signs[i] != signs[j]) == 1])
    normals = np.vstack([np.eye(3), -np.eye(3)])
    triangles = []
    for axis in range(3):
        for side in (-1, 1):
            face = [i for i in range(8) if signs[i, axis] == side]   # 4 corners; 0-1-3-2 goes round
            triangles += [(face[0], face[1], face[3]), (face[0], face[3], face[2])]

    def exact(p: np.ndarray) -> np.ndarray:
        q = np.abs(p) - half
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(np.max(q, axis=1), 0.0)

    return Convex(signs * half, edges, normals, np.concatenate([half, half]), np.array(triangles), exact, True)


def cylinder(radius: float, length: float) -> Convex:
    """The prism over the regular 128-gon circumscribed about a cylinder of ``radius`` and
    ``length`` along z, centred at the origin (it contains the cylinder); distances are the
    cylinder's."""
    radius, half = float(radius), 0.5 * float(length)
    k = np.arange(_SIDES)
    tangent = 2.0 * math.pi * k / _SIDES                           # where each side touches the circle
    corner = tangent + math.pi / _SIDES
    reach = radius / math.cos(math.pi / _SIDES)
    ring = np.column_stack([reach * np.cos(corner), reach * np.sin(corner)])
    vertices = np.vstack([np.column_stack([ring, np.full(_SIDES, -half)]), np.column_stack([ring, np.full(_SIDES, half)])])
    nxt = (k + 1) % _SIDES
    edges = np.vstack([np.column_stack([k, nxt]), np.column_stack([k + _SIDES, nxt + _SIDES]),
                       np.column_stack([k, k + _SIDES])])
    normals = np.vstack([np.column_stack([np.cos(tangent), np.sin(tangent), np.zeros(_SIDES)]), [[0, 0, 1], [0, 0, -1]]])
    offsets = np.concatenate([np.full(_SIDES, radius), [half, half]])
    fan = np.arange(1, _SIDES - 1)
    triangles = np.vstack([np.column_stack([k, nxt, nxt + _SIDES]), np.column_stack([k, nxt + _SIDES, k + _SIDES]),
                           np.column_stack([np.zeros_like(fan), fan + 1, fan]),
                           np.column_stack([np.full_like(fan, _SIDES), fan + _SIDES, fan + 1 + _SIDES])])

    def exact(p: np.ndarray) -> np.ndarray:
        q = np.column_stack([np.hypot(p[:, 0], p[:, 1]) - radius, np.abs(p[:, 2]) - half])
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(np.max(q, axis=1), 0.0)

    return Convex(vertices, edges, normals, offsets, triangles, exact, True)


def hull(points: np.ndarray) -> Convex:
    """The convex hull of ``points`` (N, 3) (m), e.g. a mesh's vertices."""
    from scipy.spatial import ConvexHull

    p = np.asarray(points, float).reshape(-1, 3)
    h = ConvexHull(p)
    used = np.unique(h.simplices)
    renumber = np.full(len(p), -1)
    renumber[used] = np.arange(len(used))
    tri = renumber[h.simplices]
    edges = np.unique(np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=1), axis=0)
    return Convex(p[used], edges, h.equations[:, :3], -h.equations[:, 3], tri)


def target_excess(extent: float) -> float:
    """The excess aimed at for a shape whose largest extent is ``extent`` (m)."""
    return max(MIN_TARGET, RELATIVE_TARGET * float(extent))


def excess(capsules, shape: Convex) -> float:
    """The largest distance from a point of ``capsules`` to ``shape``, m (module docstring)."""
    ends = np.array([end for c in capsules for end in (c.a, c.b)])
    radii = np.repeat([c.radius for c in capsules], 2)
    return max(float(np.max(radii + shape.signed_distance(ends))), 0.0)


def fit_capsules(shape: Convex, axes: np.ndarray | None = None, target: float | None = None,
                 max_capsules: int = MAX_CAPSULES) -> Fit:
    """1 to ``max_capsules`` capsules that enclose ``shape``, chosen as the module docstring says.

    Parameters
    ----------
    shape : Convex
    axes : ndarray, shape (3, 3), optional
        Rows: the shape's principal directions (orthonormal); default :func:`principal_axes`.
        A box or a cylinder passes its own axes.
    target : float, optional
        m; default :func:`target_excess` of the largest extent along ``axes``.
    max_capsules : int

    Returns
    -------
    Fit
    """
    axes = principal_axes(shape) if axes is None else np.asarray(axes, float)
    spans = shape.vertices @ axes.T
    lo, hi = spans.min(axis=0), spans.max(axis=0)
    target = target_excess(float(np.max(hi - lo))) if target is None else float(target)
    work = _reduced(shape, axes)
    chosen: tuple | None = None
    for count in range(1, max_capsules + 1):
        screened = []
        for along, cuts in _distinct(_cuts(count), hi - lo if shape.symmetric else None):
            pieces = _pieces(work, axes, lo, hi, cuts)
            if pieces is not None:
                lines = [_Line(q, axes[along], work, target) if len(q) else None for q in pieces]
                caps = [line.screen() for line in lines if line is not None]
                screened.append((_rank(caps, target), along, cuts, lines))
        screened.sort(key=lambda item: item[0])
        for _, along, cuts, lines in screened[:_REFINED]:
            moves = [line.refine() if line is not None else None for line in lines]
            caps = _enclose(shape, axes, lo, hi, along, cuts, lines, moves, target)
            rank = _rank(caps, target)
            if chosen is None or _better(rank, chosen[0]):
                chosen = (rank, tuple(c for c, _ in caps))
        if chosen[0][0] == 0:
            break  # the fewest capsules within the target
    return Fit(chosen[1], excess(chosen[1], shape), target)


# --------------------------------------------------------------------------------------------


def _reduced(shape: Convex, axes: np.ndarray) -> Convex:
    """The shape itself when it has at most 300 vertices, else the hull of its farthest vertices
    in 294 directions and along its six axis directions (inside it, with the same extents)."""
    if len(shape.vertices) <= _MAX_VERTICES:
        return shape
    directions = np.vstack([_sphere(_MAX_VERTICES - 6), axes, -axes])
    return hull(shape.vertices[np.unique(np.argmax(directions @ shape.vertices.T, axis=1))])


def _enclose(shape: Convex, axes: np.ndarray, lo: np.ndarray, hi: np.ndarray, along: int, cuts,
             lines: list, moves: list, target: float) -> list[tuple[Capsule, float]]:
    """The capsules of lines fitted on a reduced shape, made to enclose the cells of ``shape``
    itself: the same lines and extra radii, with radii and segments from every vertex (the
    same capsules when nothing was reduced)."""
    out = []
    for points, line, move in zip(_pieces(shape, axes, lo, hi, cuts), lines, moves):
        if not len(points):
            continue
        if line is None:  # a cell the reduced shape missed
            line = _Line(points, axes[along], shape, target)
            line.screen()
            move = (line.start, line.start_extra)
        out.append(line.moved(points, shape).capsule(*move))
    return out


def _sphere(n: int) -> np.ndarray:
    """``n`` nearly even unit directions (a Fibonacci sphere), shape (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    ring = np.sqrt(1.0 - z * z)
    return np.column_stack([ring * np.cos(phi), ring * np.sin(phi), z])


def _rank(caps: list[tuple[Capsule, float]], target: float) -> tuple[int, float, int, float]:
    """Within the target first, then (within) fewer capsules and less volume, or (not) less excess."""
    err = max(e for _, e in caps)
    volume = sum(math.pi * c.radius ** 2 * (4.0 / 3.0 * c.radius + float(np.linalg.norm(c.b - c.a))) for c, _ in caps)
    return (0, 0.0, len(caps), volume) if err <= target else (1, err, len(caps), volume)


def _better(rank: tuple, than: tuple) -> bool:
    if rank[0] != than[0]:
        return rank[0] < than[0]
    if rank[0] == 0:
        return rank[2:] < than[2:]
    if rank[2] > than[2]:  # more capsules: only for a tenth less excess
        return rank[1] < 0.9 * than[1]
    return rank[1:] < than[1:]


def _triangle_distance(points: np.ndarray, tri: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The distance of each of ``points`` (n, 3) to the nearest of the triangles ``tri`` (T, 3, 3)
    that ``mask`` (n, T) allows it."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac = b - a, c - a
    normal = np.cross(ab, ac)
    area2 = np.einsum("ij,ij->i", normal, normal)
    ok = area2 > 0
    best = np.full(mask.shape, np.inf)
    for s0, s1 in ((a, b), (b, c), (c, a)):  # the three edges
        d = s1 - s0
        w = points[:, None, :] - s0[None]                                   # (n, T, 3)
        t = np.clip(np.einsum("ntj,tj->nt", w, d) / np.maximum(np.einsum("tj,tj->t", d, d), 1e-300), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(w - t[..., None] * d[None], axis=2))
    ap = points[:, None, :] - a[None]                                       # the faces, where p projects inside
    scale = np.where(ok, 1.0 / np.where(ok, area2, 1.0), 0.0)
    w_b = np.einsum("ntj,tj->nt", np.cross(ap, ac[None]), normal) * scale
    w_c = np.einsum("ntj,tj->nt", np.cross(ab[None], ap), normal) * scale
    inside = (w_b >= 0) & (w_c >= 0) & (w_b + w_c <= 1) & ok
    plane = np.abs(np.einsum("ntj,tj->nt", ap, normal)) * np.sqrt(scale)
    best = np.minimum(best, np.where(inside, plane, np.inf))
    return np.min(np.where(mask, best, np.inf), axis=1)


def principal_axes(shape: Convex) -> np.ndarray:
    """Rows: the edges' directions of the smallest box about ``shape`` (trimesh's, on at most 300
    of its vertices) when trimesh is installed, else the principal axes of its vertices' spread;
    shape (3, 3)."""
    points = _reduced(shape, np.eye(3)).vertices
    try:
        import trimesh
    except ImportError:
        _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
        return vt
    return np.asarray(trimesh.bounds.oriented_bounds(points)[0], float)[:3, :3]


def _cuts(count: int) -> list[tuple[int, tuple[tuple[int, int], ...]]]:
    """``(capsule axis, ((cut axis, pieces), ...))`` for ``count`` capsules: slabs across one
    other axis, or (for 4) a 2 x 2 grid across both."""
    out = []
    for along in range(3):
        others = [a for a in range(3) if a != along]
        if count == 1:
            out.append((along, ()))
            continue
        for other in others:
            out.append((along, ((other, count),)))
        if count == 4:
            out.append((along, ((others[0], 2), (others[1], 2))))
    return out


def _distinct(cuts: list, extents: np.ndarray | None) -> list:
    """``cuts`` without those that a swap of two equally long axes of a symmetric shape maps to an
    earlier one (a cylinder's two diameters, a square box's sides)."""
    if extents is None:
        return cuts
    same = [perm for perm in itertools.permutations(range(3))
            if all(abs(extents[perm[i]] - extents[i]) <= 1e-9 * float(np.max(extents)) for i in range(3))]
    seen, out = set(), []
    for along, cut in cuts:
        image = min((perm[along], tuple(sorted((perm[a], n) for a, n in cut))) for perm in same)
        if image not in seen:
            seen.add(image)
            out.append((along, cut))
    return out


def _pieces(shape: Convex, axes: np.ndarray, lo: np.ndarray, hi: np.ndarray, cuts) -> list[np.ndarray] | None:
    """The vertices of ``shape`` cut into cells by ``cuts`` (module docstring), one (n, 3) array
    per cell (the cells in a fixed order; some may be empty); None when a cut axis is too thin
    to cut."""
    bounds = []
    for axis, count in cuts:
        if hi[axis] - lo[axis] <= 1e-9 * max(1.0, float(np.max(hi - lo))):
            return None
        bounds.append((axis, np.linspace(lo[axis], hi[axis], count + 1)))
    if not bounds:
        return [shape.vertices]
    v = shape.vertices
    coords = v @ axes.T
    extra = []  # points on the cutting planes: edges crossing them, lines where two meet leaving the solid
    for axis, planes in bounds:
        a, b = coords[shape.edges[:, 0], axis], coords[shape.edges[:, 1], axis]
        for level in planes[1:-1]:
            cross = (np.minimum(a, b) < level) & (np.maximum(a, b) > level)
            t = (level - a[cross]) / (b[cross] - a[cross])
            p0, p1 = v[shape.edges[cross, 0]], v[shape.edges[cross, 1]]
            extra.append(p0 + t[:, None] * (p1 - p0))
    if len(bounds) == 2:
        (ax1, planes1), (ax2, planes2) = bounds
        direction = np.cross(axes[ax1], axes[ax2])
        for l1 in planes1[1:-1]:
            for l2 in planes2[1:-1]:
                extra.append(_line_through(shape, axes[ax1] * l1 + axes[ax2] * l2, direction))
    points = np.vstack([v] + extra)
    coords = points @ axes.T
    cells = [np.ones(len(points), bool)]
    for axis, planes in bounds:
        tol = 1e-9 * max(1.0, float(np.max(np.abs(planes))))
        cells = [mask & (coords[:, axis] >= planes[i] - tol) & (coords[:, axis] <= planes[i + 1] + tol)
                 for mask in cells for i in range(len(planes) - 1)]
    return [points[mask] for mask in cells]


def _line_through(shape: Convex, point: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Where the line ``point + s direction`` enters and leaves ``shape``: 0 or 2 points (m, 3)."""
    rate = shape.normals @ direction
    room = shape.offsets - shape.normals @ point
    if np.any((np.abs(rate) < 1e-15) & (room < 0)):
        return np.zeros((0, 3))
    with np.errstate(divide="ignore"):
        bound = room / rate
    lo = float(np.max(bound[rate < -1e-15], initial=-np.inf))
    hi = float(np.min(bound[rate > 1e-15], initial=np.inf))
    if not lo <= hi:
        return np.zeros((0, 3))
    return np.array([point + lo * direction, point + hi * direction])


def _circle(points: np.ndarray) -> np.ndarray:
    """The centre (2,) of the smallest circle about 2-D ``points`` (N, 2) (Welzl's incremental
    algorithm; each step finds the next point outside the circle with one vectorised test)."""
    p = np.unique(np.round(points, 12), axis=0)
    if len(p) > 8:  # the circle about a set is the one about its hull's corners
        from scipy.spatial import ConvexHull, QhullError
        try:
            p = p[ConvexHull(p).vertices]
        except QhullError:  # all on a line: the circle about its two ends
            pass
    p = p[np.random.default_rng(0).permutation(len(p))]   # a fixed order: the same shape, the same capsules
    return _welzl(p, [])[0]


def _welzl(p: np.ndarray, fixed: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The smallest circle about ``p`` (n, 2) with the ``fixed`` points (0 to 2) on it."""
    if not fixed:
        centre, radius, i = p[0], 0.0, 1
    elif len(fixed) == 1:
        centre, radius, i = fixed[0], 0.0, 0
    else:
        centre, radius = _two(*fixed)
        i = 0
    while i < len(p):
        gap = np.hypot(p[i:, 0] - centre[0], p[i:, 1] - centre[1]) - radius * (1.0 + 1e-12) - 1e-15
        out = np.flatnonzero(gap > 0)
        if len(out) == 0:
            break
        i += int(out[0])
        centre, radius = _three(fixed[0], fixed[1], p[i]) if len(fixed) == 2 else _welzl(p[:i], fixed + [p[i]])
        i += 1
    return centre, radius


def _two(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    c = 0.5 * (a + b)
    return c, float(np.hypot(*(a - c)))


def _three(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-30:  # collinear: the widest pair
        return max((_two(a, b), _two(a, c), _two(b, c)), key=lambda cr: cr[1])
    sa, sb, sc = a @ a, b @ b, c @ c
    centre = np.array([(sa * (b[1] - c[1]) + sb * (c[1] - a[1]) + sc * (a[1] - b[1])) / d,
                       (sa * (c[0] - b[0]) + sb * (a[0] - c[0]) + sc * (b[0] - a[0])) / d])
    return centre, float(np.hypot(*(a - centre)))


def _perpendicular(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


class _Line:
    """The capsules of one piece (its vertices, (n, 3)) along a line near ``axis``.

    A line is given by ``p = (tilt1, tilt2, shift1, shift2)``: direction ``axis + tilt1 e1 +
    tilt2 e2`` (normalised), through ``origin + shift1 e1 + shift2 e2`` (``origin`` on the axis
    through the centre of the smallest circle about the piece's cross-section). Its capsule of
    radius ``extra`` beyond the largest distance of a vertex from the line has the shortest
    segment that keeps every vertex within the radius: it encloses the piece whatever ``p``.
    """

    def __init__(self, points: np.ndarray, axis: np.ndarray, shape: Convex, target: float):
        self.points, self.axis, self.shape, self.target = points, axis, shape, target
        self.e1, self.e2 = _perpendicular(axis)
        centre = _circle(np.column_stack([points @ self.e1, points @ self.e2]))
        self.origin = centre[0] * self.e1 + centre[1] * self.e2
        self.start, self.start_extra = np.zeros(4), 0.0   # the line through the centre, set by screen()
        self.screened = False

    def capsules(self, p: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End points (m, 3), (m, 3) and radii (m,) of the capsules on line ``p`` (4,) with the
        ``extra`` radii (m,)."""
        axis = self.axis + p[0] * self.e1 + p[1] * self.e2
        axis = axis / math.sqrt(float(axis @ axis))
        origin = self.origin + p[2] * self.e1 + p[3] * self.e2
        w = self.points - origin
        t = w @ axis
        radial2 = np.maximum(np.einsum("ij,ij->i", w, w) - t * t, 0.0)
        radii = math.sqrt(float(radial2.max())) + np.abs(extra)
        reach = np.sqrt(np.maximum(radii[:, None] ** 2 - radial2[None, :], 0.0))
        top = np.max(t - reach, axis=1)       # the segment must reach this far up ...
        bottom = np.min(t + reach, axis=1)    # ... and this far down
        sphere = bottom > top                          # compact: one point serves every vertex
        lo = np.where(sphere, 0.5 * (bottom + top), bottom)
        hi = np.where(sphere, 0.5 * (bottom + top), top)
        return origin + np.outer(lo, axis), origin + np.outer(hi, axis), radii

    def errors(self, p: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b, radii = self.capsules(p, extra)
        sd = self.shape.signed_distance(np.vstack([a, b]))
        return np.maximum(radii + np.maximum(sd[:len(a)], sd[len(a):]), 0.0), radii

    def best(self, p: np.ndarray) -> tuple[float, float, float]:
        """``(extra, excess, radius)`` along the line ``p``: the thinnest within the target, else
        the least excess (a scan of radii, then bisection or a finer scan)."""
        a, b, radii = self.capsules(p, np.zeros(1))
        sphere = float(np.max(np.linalg.norm(self.points - 0.5 * (a[0] + b[0]), axis=1)))  # encloses it all
        extras = np.linspace(0.0, max(sphere - radii[0], 0.0) + 1e-12, _N_RADII)
        errs, rads = self.errors(p, extras)
        within = np.flatnonzero(errs <= self.target)
        if len(within) == 0:
            k = int(np.argmin(errs))
            fine = np.linspace(extras[max(k - 1, 0)], extras[min(k + 1, len(extras) - 1)], _N_RADII)
            e, r = self.errors(p, fine)
            k = int(np.argmin(e))
            return float(fine[k]), float(e[k]), float(r[k])
        k = int(within[0])
        if k == 0:
            return 0.0, float(errs[0]), float(rads[0])
        bad, good = float(extras[k - 1]), float(extras[k])
        for _ in range(30):
            trial = 0.5 * (bad + good)
            if self.errors(p, np.array([trial]))[0][0] <= self.target:
                good = trial
            else:
                bad = trial
        e, r = self.errors(p, np.array([good]))
        return good, float(e[0]), float(r[0])

    def moved(self, points: np.ndarray, shape: Convex) -> "_Line":
        """The same lines (origin, directions) for other points and shape."""
        line = object.__new__(_Line)
        line.__dict__.update(self.__dict__)
        line.points, line.shape = points, shape
        return line

    def capsule(self, p: np.ndarray, extra: float) -> tuple[Capsule, float]:
        a, b, radii = self.capsules(p, np.array([extra]))
        err, _ = self.errors(p, np.array([extra]))
        return Capsule(a[0], b[0], float(radii[0])), float(err[0])

    def screen(self) -> tuple[Capsule, float]:
        """The capsule along the axis through the centre (module docstring)."""
        self.start_extra, _, _ = self.best(self.start)
        self.screened = True
        return self.capsule(self.start, self.start_extra)

    def refine(self) -> tuple[np.ndarray, float]:
        """``(p, extra)``: the line and radius moved by Nelder-Mead to the thinnest capsule within
        the target, or the least excess."""
        from scipy.optimize import minimize

        if not self.screened:
            self.screen()
        _, _, r0 = self.capsules(self.start, np.array([self.start_extra]))
        scale = max(float(r0[0]), 1e-6)

        free = np.array([2, 3, 4]) if self.shape.symmetric else np.arange(5)   # no tilt by symmetry

        def unpack(x: np.ndarray) -> np.ndarray:
            full = np.zeros(5)
            full[free] = x
            return full

        def cost(x: np.ndarray) -> float:
            full = unpack(x)
            err, radius = self.errors(full[:4], full[4:])
            return max(float(err[0]) - self.target, 0.0) + 1e-3 * float(radius[0])

        x0 = np.concatenate([self.start, [self.start_extra]])[free]
        steps = np.array([0.05, 0.05, 0.2 * scale, 0.2 * scale, 0.2 * scale])[free]
        simplex = np.vstack([x0] + [x0 + np.diag(steps)[i] for i in range(len(free))])
        res = minimize(cost, x0, method="Nelder-Mead", options={"initial_simplex": simplex, "maxfev": 80 * len(free),
                                                                "xatol": 1e-4 * scale, "fatol": 1e-7})
        full = unpack(res.x if res.fun <= cost(x0) else x0)
        return full[:4], float(full[4])
