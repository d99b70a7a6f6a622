"""Self-collision avoidance in the NLP: separating planes per capsule pair between collocation points.

Formulation. Two capsules (segments ``a0-a1`` and ``b0-b1``, radii ``ra``, ``rb``) are at least
``m`` apart if and only if there are a vector ``n`` with ``|n| <= 1`` and an offset ``d`` with::

    n.a0 - d >= ra + m/2,   n.a1 - d >= ra + m/2,   d - n.b0 >= rb + m/2,   d - n.b1 >= rb + m/2

* *If*: a linear function on a segment is extreme at its end points, so the rows hold on the
  whole of both segments: ``n.(a - b) >= ra + rb + m`` for every ``a`` on the first and ``b`` on
  the second, and ``|a - b| >= n.(a - b)`` because ``|n| <= 1``.
* *Only if*: with the closest points ``pa``, ``pb`` at distance ``D >= ra + rb + m``, the unit
  normal ``n = (pa - pb) / D`` separates the segments (``n.a >= n.pa`` on the first and
  ``n.b <= n.pb`` on the second, the optimality conditions of the closest points of two convex
  sets), and ``d = (n.pa - ra + n.pb + rb) / 2`` meets all four rows.

So the rows are exact for convex bodies, not conservative, and smooth: bilinear in ``(n, d)`` and
the end points, which are smooth functions of the joint angles. Unlike closest-point parameters
``(s, t)`` as free variables with ``distance(s, t) >= m`` (which the optimiser satisfies by
picking far-apart points, not the closest ones), nothing here needs the inner minimisation's
optimality conditions: any feasible plane certifies the distance. ``|n|^2 <= 1`` is one more row
``1 - |n|^2 >= 0``; ``n`` is boxed in [-1, 1]^3 and ``d`` in +-:attr:`Separation.offset_bound`, the
robot's reach, which every useful plane lies within.

Where and when. The plane variables are extra per-interval controls of the NLP (:mod:`ocp.transcription.nlp`),
and their rows join the range rows (all >= 0). The dynamics never see them, so the per-interval
structure (and the assembled derivatives) stay as they are. ``P`` is the number of checked
capsule pairs (:func:`checked_pairs`).

An interval's configurations are its collocation points (its mesh point and its stage points)
and its end (the next mesh point), counted once when it is the last stage point (Radau,
trapezoidal). Each pair has one plane for every gap between two consecutive configurations
(``G = ns`` planes for Radau, ``ns + 1`` for Legendre), and the plane must separate the capsules
at *both* ends of its gap. With planes at single points only, the optimiser passes one link
through another between two points: measured on spatial4 with 1.5 cm capsules, every
collocation point cleared 5 mm while the motion between them went 10 mm deep (and on planar3
the same on every mesh up to 100 intervals), because at two consecutive points the two links
can be separated by planes facing opposite ways. With one plane for both ends of each gap,
every gap starts and ends with the two capsules on the same sides of one plane: a link may
still bulge a little across it between the points, but passing through the other link would
take a detour out and back within one gap. Consecutive gaps have planes of their own, so a link
can still turn about another.

Order of one interval's plane variables (length ``4 P G``)::

    [n_x, n_y, n_z, d] of pair 0 for gap 0, pair 1 for gap 0, ..., pair P-1 for gap G-1

and of its rows (length ``9 P G``), per gap and pair in the same order: the four rows at the
gap's first configuration, the four at its second, then ``1 - |n|^2``.

The rows hold at the collocation points; between them the exported motion may come a little
closer. The NLP keeps a slightly larger margin than the problem's (:func:`nlp_margin`), as the
joint ranges are tightened by :data:`ocp.transcription.nlp.RANGE_MARGIN`, so that verification,
which re-checks the exact distances at the export rate and between samples, finds the plan at
least ``collision_margin`` clear. Measured: a planar3 with capsules on links 1 and 3, a 75 deg turn
and a 20 mm margin planned at exactly 20 mm ended 19.989 mm apart between two collocation points.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.model.collision import CapsulePairs, capsule_pairs, capsule_points, segment_distance
from ocp.model.dynamics import momentum_model
from ocp.model.reach import reachable_pairs
from ocp.model.tree import Robot

__all__ = ["Separation", "WorkingPairs", "separation_of", "checked_pairs", "plane_rows", "NLP_EXTRA_MARGIN", "NLP_EXTRA_FRACTION", "nlp_margin",
           "ROWS_PER_PAIR", "WORKING_DISTANCE", "GROWING_DISTANCE"]

WORKING_DISTANCE = 0.20  # m beyond the margin: pairs closer than this along a warm start get planes (WorkingPairs)
GROWING_DISTANCE = 0.05  # m beyond the margin: pairs closer than this along a solution join them (WorkingPairs)
ROWS_PER_PAIR = 9   # per pair and plane: four at each end of its gap, |n| <= 1
NLP_EXTRA_MARGIN = 1e-4   # m: the least extra clearance the NLP keeps (nlp_margin)
NLP_EXTRA_FRACTION = 0.01  # of the margin: the extra clearance the NLP keeps beyond it, if more (nlp_margin)


def nlp_margin(margin: float) -> float:
    """The clearance (m) the NLP keeps for a problem margin ``margin``: ``margin`` plus the larger of
    :data:`NLP_EXTRA_MARGIN` and :data:`NLP_EXTRA_FRACTION` of it (module docstring); 0 stays 0 plus
    the least extra."""
    return float(margin) + max(NLP_EXTRA_MARGIN, NLP_EXTRA_FRACTION * float(margin))


def plane_rows(a0, a1, b0, b1, n, d, radius_a, radius_b, margin):
    """The five rows >= 0 of one capsule pair (module docstring), any CasADi type.

    Parameters
    ----------
    a0, a1, b0, b1 : (3,)
        Segment end points in one frame.
    n : (3,), d : scalar
        The plane.
    radius_a, radius_b, margin : scalar
    """
    ha = radius_a + 0.5 * margin
    hb = radius_b + 0.5 * margin
    return ca.vertcat(ca.dot(n, a0) - d - ha, ca.dot(n, a1) - d - ha,
                      d - ca.dot(n, b0) - hb, d - ca.dot(n, b1) - hb, 1 - ca.dot(n, n))


def _reach(robot: Robot) -> float:
    """A bound (m) on the distance of any capsule point from the system CM in any shape.

    Every link CM is within the sum of the joint offsets of the root's CM, and so is the system
    CM (a weighted mean of them); add the farthest capsule end point and radius.
    """
    chain = sum(float(np.linalg.norm(jt.at_parent) + np.linalg.norm(jt.at_child)) for jt in robot.joints)
    ext = max((float(max(np.linalg.norm(c.a), np.linalg.norm(c.b)) + c.radius)
               for link in robot.links for c in link.capsules), default=0.0)
    return 2.0 * chain + ext


@dataclass(frozen=True, eq=False)
class Separation:
    """The separating planes of one NLP: which pairs, where, how many variables and rows.

    Attributes
    ----------
    robot : Robot
    pairs : CapsulePairs
        The checked capsule pairs (``P``).
    margin : float
        Distance (m) the rows keep between capsules (the problem's margin plus
        :func:`nlp_margin`).
    n_points : int
        Collocation points per interval (``ns + 1``).
    offset_bound : float
        ``|d|`` bound (m).
    end_is_point : bool
        The interval's end is its last collocation point (Radau, trapezoidal).
    """

    robot: Robot
    pairs: CapsulePairs
    margin: float
    n_points: int
    offset_bound: float
    end_is_point: bool = True

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    @property
    def n_planes(self) -> int:
        """Planes per pair and interval: one per gap between its configurations (module docstring)."""
        return self.n_points - (1 if self.end_is_point else 0)

    @property
    def size(self) -> int:
        """Plane variables per interval, ``4 P G``."""
        return 4 * self.n_pairs * self.n_planes

    @property
    def n_rows(self) -> int:
        """Rows per interval, ``9 P G``."""
        return ROWS_PER_PAIR * self.n_pairs * self.n_planes

    def bound(self) -> np.ndarray:
        """Symmetric bounds (size,) of one interval's plane variables: 1 on ``n``, the reach on ``d``."""
        per = np.array([1.0, 1.0, 1.0, self.offset_bound])
        return np.tile(per, self.n_pairs * self.n_planes)

    def _configurations(self, items):
        """The interval's distinct configurations from its points and its end (the end dropped when
        it is the last point)."""
        return items[:self.n_points] if self.end_is_point else items[:self.n_points + 1]

    def rows(self, thetas, planes) -> ca.SX:
        """One interval's rows (n_rows,).

        Parameters
        ----------
        thetas : sequence of casadi SX (j,), length ns + 2
            Joint angles at the interval's collocation points and at its end.
        planes : casadi SX (size,)
        """
        model = momentum_model(self.robot)
        p = self.pairs
        links = sorted({int(v) for v in p.links.ravel()})
        ends = []                      # per configuration: the pairs' world end points
        for theta in self._configurations(list(thetas)):
            rot, pos = model.rotations(theta), model.positions(theta)
            frame = {link: (rot[:, 3 * link:3 * link + 3], pos[:, link]) for link in links}
            per_pair = []
            for k in range(self.n_pairs):
                (ra, oa), (rb, ob) = frame[int(p.links[k, 0])], frame[int(p.links[k, 1])]
                per_pair.append((oa + ra @ ca.DM(p.a0[k]), oa + ra @ ca.DM(p.a1[k]),
                                 ob + rb @ ca.DM(p.b0[k]), ob + rb @ ca.DM(p.b1[k])))
            ends.append(per_pair)
        rows = []
        for point in range(self.n_planes):
            for k in range(self.n_pairs):
                i = 4 * (point * self.n_pairs + k)
                n, d = planes[i:i + 3], planes[i + 3]
                here = plane_rows(*ends[point][k], n, d, float(p.radius_a[k]), float(p.radius_b[k]), self.margin)
                after = plane_rows(*ends[point + 1][k], n, d, float(p.radius_a[k]), float(p.radius_b[k]), self.margin)
                rows += [here[:4], after[:4], here[4]]
        return ca.vertcat(*rows) if rows else ca.SX(0, 1)

    def initial(self, theta: np.ndarray) -> np.ndarray:
        """Planes for the configurations ``theta`` (ns + 2, N, j) at every interval's points and end
        (:func:`ocp.transcription.nlp.point_angles`): physical values (size, N).

        The plane of gap ``g`` has ``n`` along the closest points' direction (the normalised sum
        of those at the gap's two configurations) and ``d`` half way between the capsules' surfaces
        over both, which meets its rows wherever the two configurations clear the margin (and
        the motion between them is small); where one does not, ``n`` is along the direction
        between the segments' midpoints (the rows then start violated and IPOPT repairs them).
        """
        theta = self._configurations(np.asarray(theta, float))
        n_cfg, n_int, j = theta.shape
        if self.n_pairs == 0:
            return np.zeros((0, n_int))
        flat = theta.reshape(n_cfg * n_int, j)
        model = momentum_model(self.robot)
        m = len(flat)
        n_links = self.robot.n_links
        rot = np.asarray(model.rotations.map(m)(flat.T), float).reshape(3, m, n_links, 3).transpose(1, 2, 0, 3)
        pos = np.asarray(model.positions.map(m)(flat.T), float).reshape(3, m, n_links).transpose(1, 2, 0)
        a0, a1, b0, b1 = capsule_points(self.pairs, rot, pos)                     # (M, P, 3)
        dist, s, t = segment_distance(a0, a1, b0, b1)
        pa = a0 + s[..., None] * (a1 - a0)
        pb = b0 + t[..., None] * (b1 - b0)
        clear = (dist - self.pairs.radii >= self.margin)[..., None]
        normal = np.where(clear, pa - pb, 0.5 * (a0 + a1) - 0.5 * (b0 + b1))
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
        shape = (n_cfg, n_int, self.n_pairs, 3)
        normal, a0, a1, b0, b1 = (x.reshape(shape) for x in (normal, a0, a1, b0, b1))
        plane_n = normal[:-1] + normal[1:]                                       # (G, N, P, 3)
        length = np.linalg.norm(plane_n, axis=-1, keepdims=True)
        plane_n = np.where(length > 1e-9, plane_n / np.where(length > 1e-9, length, 1.0), normal[:-1])

        def side(points, pick):
            return pick([np.einsum("cnpi,cnpi->cnp", plane_n, x) for x in points], axis=0)

        ra, rb = self.pairs.radius_a, self.pairs.radius_b
        low_a = np.minimum(side((a0[:-1], a1[:-1]), np.min), side((a0[1:], a1[1:]), np.min)) - ra
        high_b = np.maximum(side((b0[:-1], b1[:-1]), np.max), side((b0[1:], b1[1:]), np.max)) + rb
        offset = np.clip(0.5 * (low_a + high_b), -self.offset_bound, self.offset_bound)
        planes = np.concatenate([plane_n, offset[..., None]], axis=-1)          # (G, N, P, 4)
        # per interval: [gap][pair][n_x, n_y, n_z, d]
        return planes.transpose(0, 2, 3, 1).reshape(-1, n_int)


def checked_pairs(robot: Robot, position_limits: np.ndarray, margin: float) -> CapsulePairs:
    """The capsule pairs that need planes: those of :func:`~ocp.model.collision.capsule_pairs` that
    the joint ranges can bring within ``margin`` (as the NLP keeps it, :func:`nlp_margin`), or that
    :func:`ocp.model.reach.reachable_pairs` cannot prove never do. The others hold the margin in
    every shape the NLP allows, so their rows could never be active (verification still checks
    every pair)."""
    pairs = capsule_pairs(robot)
    if len(pairs) == 0:
        return pairs
    return pairs.select(reachable_pairs(robot, position_limits, nlp_margin(margin)).keep)


def separation_of(robot: Robot, margin: float, n_points: int, pairs: CapsulePairs | None = None,
                  end_is_point: bool = True) -> Separation | None:
    """The :class:`Separation` of ``robot`` with ``n_points`` collocation points per interval
    (``end_is_point``: the last one is the interval's end, as with Radau collocation; default
    pairs: every capsule pair), or None when there is no pair to check."""
    pairs = capsule_pairs(robot) if pairs is None else pairs
    if len(pairs) == 0:
        return None
    return Separation(robot, pairs, nlp_margin(margin), int(n_points), _reach(robot), bool(end_is_point))


class WorkingPairs:
    """The capsule pairs the planner gives planes: those that come near each other.

    A pair whose capsules stay far apart along the motion has inactive rows: they change neither
    the optimum nor the iterates, but each costs ``4 G`` variables and ``9 G`` rows per interval
    (solo12 has 72 checked pairs; its warm start brings 20 within 10 cm and 49 within 20 cm).
    The working set starts with the pairs that come within the margin plus
    :data:`WORKING_DISTANCE` anywhere along the warm starts (:meth:`extend`), and grows with
    every solution that brings another pair within the margin plus the shorter
    :data:`GROWING_DISTANCE` (:meth:`update`). The larger set serves the next solves; when the
    solution passed a link through a pair it did not see, the planner also adds every pair
    within the wider net of that solution and solves again on the same mesh, from the solution
    and its multipliers (:mod:`ocp.solver.resolve`), until no pair is added. Without the multipliers
    IPOPT left the optimum (on solo12, such a re-solve climbed from T = 1.2 s to 3.4 s in 140
    iterations), so that the planner used to start over from the warm start, a whole solve each
    time; hence the wide first net: on solo12-righting 10 cm brought 21-32 more pairs with the
    first solution. Pairs never leave the set. Verification checks every pair regardless.

    Parameters
    ----------
    problem : ReorientationProblem
        Its robot, joint ranges and margin define the checked pairs (:func:`checked_pairs`).
    """

    def __init__(self, problem) -> None:
        self.robot = problem.robot
        self.threshold = problem.collision_margin + GROWING_DISTANCE
        self.start_threshold = problem.collision_margin + WORKING_DISTANCE
        self.checked = checked_pairs(problem.robot, problem.limits.position, problem.collision_margin)
        self.active = np.zeros(len(self.checked), bool)

    @property
    def pairs(self) -> CapsulePairs:
        """The working set (possibly empty: then the NLP has no planes)."""
        return self.checked.select(self.active)

    def __len__(self) -> int:
        return int(self.active.sum())

    def update(self, theta: np.ndarray, threshold: float | None = None,
               nearest: np.ndarray | None = None) -> tuple[int, float]:
        """Add the pairs that come within ``threshold`` (m; default the margin plus
        :data:`GROWING_DISTANCE`) at the configurations ``theta`` (M, j), a solution's.

        Returns how many were added and the smallest clearance (m) of the (grown) working set along
        ``theta`` (``inf`` when it is empty): one distance evaluation serves both. ``nearest``:
        :meth:`nearest` of ``theta`` when the caller has it already.
        """
        threshold = self.threshold if threshold is None else threshold
        if len(self.checked) == 0:
            return 0, float("inf")
        nearest = self.nearest(theta) if nearest is None else nearest
        near = nearest < threshold
        added = near & ~self.active
        self.active |= near
        return int(added.sum()), float(nearest[self.active].min()) if self.active.any() else float("inf")

    def nearest(self, theta: np.ndarray) -> np.ndarray:
        """The smallest clearance (m) of every checked pair (P,) along the configurations ``theta`` (M, j)."""
        from ocp.model.collision import clearances
        theta = np.atleast_2d(np.asarray(theta, float))
        nearest = np.full(len(self.checked), np.inf)
        for lo in range(0, len(theta), 2000):   # bounded memory on long motions
            nearest = np.minimum(nearest, clearances(self.robot, theta[lo:lo + 2000], self.checked).min(axis=0))
        return nearest

    def near(self, theta: np.ndarray) -> np.ndarray:
        """Mask (P,) of the working pairs within the margin plus :data:`GROWING_DISTANCE` along
        ``theta``: those a solve that re-meshes the motion ``theta`` carries (the controller-exact
        solve)."""
        return self.active & (self.nearest(theta) < self.threshold) if len(self.checked) else self.active.copy()

    def extend(self, theta: np.ndarray) -> int:
        """Add the pairs that come within the margin plus :data:`WORKING_DISTANCE` along a warm
        start's configurations ``theta`` (M, j); returns how many."""
        return self.update(theta, self.start_threshold)[0]
