"""Lower bounds on the minimum reorientation time, and the curvature map behind them.

Two kinds, both reported as ``lower_bound_s`` with ``lower_bound_kind`` in every plan's summary.
Both are for zero angular momentum and a joint path that closes: with ``initial_momentum`` the
body drifts as well as turning by its joints (the summary says "no bound for drifting motion"),
and a motion that ends in another shape (``joint_end``) is no closed loop. The certified bound
uses the speed limits alone, so it still holds for a motion that ends moving (``end_at_rest =
false``); the gait estimate, a repeated rest-to-rest cycle, does not.

**Gait estimate** (any robot a gait applies to). A rest-to-rest motion that ends in its start
shape is itself one closed loop in ``(theta, dtheta)``: repeated, it is a gait whose mean turn
rate about the target axis is ``angle / T``. So ``T >= angle / r*`` where ``r*`` is the fastest
turn-rate component about the axis of any closed loop. :func:`ocp.warmstart.gait.fastest_gait` (without
the off-axis constraint, which only lowers ``r*``) finds it by a local search, so the number is
an estimate, exact only as far as that search is global. A plan faster than the estimate is
itself a faster loop: the estimate reported is then ``min(angle / r*, T)`` (gap zero: the plan is
the best gait known).

**Certified bound** (two-joint robots whose attitude is one angle: parallel joint axes along
the turn axis ``u`` with the mass in the plane across them, :func:`ocp.check.reachability.planar_axis`).
The body rate is then ``w = A_1(theta) dtheta_1 + A_2(theta) dtheta_2`` exactly, and by Green's
theorem a closed joint path turns the body by ``int w F`` where ``F = dA_2/dtheta_1 - dA_1/dtheta_2``
is the connection's curvature and ``w`` the path's winding number. A path traversed in time
``T`` within the speed limits ``v_1, v_2`` has ``TV(w) <= T``, where ``TV`` is the total variation
in the norm ``phi(g) = max(|g_2| / v_1, |g_1| / v_2)`` that the speed limits induce on the
gradient of ``w`` (a path element ``(d1, d2)`` takes at least ``max(|d1| / v_1, |d2| / v_2)``).
Dropping the acceleration limits and the start shape only relaxes the problem, so

    angle <= max { int w F : TV(w) <= T } = c* T,        T_min >= angle / c*.

The maximum is a linear program; we solve its dual with SciPy's HiGHS: for *any* field ``s``
with ``div s = F``, ``int w F = -int grad(w) . s <= TV(w) max phi*(s)`` with the dual norm
``phi*(s) = v_2 |s_1| + v_1 |s_2|``, so ``c* <= max phi*(s)``. The printed number is a true
lower bound for any such ``s`` the LP returns, however coarse the grid, because of how the grid
errs:

* ``s`` is a lowest-order Raviart-Thomas field on a rectangular grid of the joint box (or torus,
  for joints without a range): normal components on the cell faces, linear across each cell,
  so ``phi*(s)`` on a cell is at most ``v_2 max|s_1| + v_1 max|s_2|`` over its four faces (the LP
  bounds exactly that);
* its divergence is the cell average of ``F``, computed exactly by Green's theorem as the line
  integral of ``A`` around the cell (Gauss-Legendre, 8 points per edge: quadrature error far
  below 1e-10 for this smooth ``A``);
* the rest ``F - F_cell`` (zero mean on each cell) is the divergence of fields with zero normal
  flux on the cell's boundary, which the LP pays for cell by cell: its linear part
  ``g . (theta - c)`` (least squares over a 5 x 5 sub-grid of the cell) is the divergence of
  ``(g_1 ((theta_1 - c_1)^2 - h_1^2 / 4), g_2 ((theta_2 - c_2)^2 - h_2^2 / 4)) / 2``, at most
  ``|g_i| h_i^2 / 8``; the remainder, at most ``M`` in size, of a field with components at most
  ``M h_1`` and ``M h_2 / 2``. ``M`` is the largest remainder on the sub-grid plus the largest
  sampled ``|grad F - g|_1`` times half the sub-grid spacing (a Lipschitz margin with the sampled
  gradient: ``F`` is analytic and varies on the scale of the joint range, far coarser than the
  sub-grid). The LP adds ``v_2 |g_1| h_1^2 / 8 + v_1 |g_2| h_2^2 / 8 + M (v_2 h_1 + v_1 h_2 / 2)``.

For other robots the curvature map is the ``u`` component of ``dA_2/dtheta_1 - dA_1/dtheta_2 +
A_1 x A_2`` (the curvature of the attitude's connection; a tiny loop of area ``a`` around
``theta`` turns the body by about ``a F(theta)`` about ``u``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import casadi as ca
import numpy as np

from ocp.errors import InputError
from ocp.model.dynamics import momentum_model
from ocp.model.robot import Robot
from ocp.problem import ReorientationProblem
from ocp.check.reachability import planar_axis

__all__ = ["Bound", "curvature_function", "curvature_grid", "certified_bound", "gait_estimate", "lower_bound",
           "check_certified_applies", "check_gait_estimate_applies", "joint_box", "plan_bound", "CERTIFIED", "ESTIMATE", "SUMMARY_GAIT_MAX_JOINTS"]

Progress = Callable[[str], None]
CERTIFIED = "certified"
ESTIMATE = "gait estimate"


@dataclass(frozen=True)
class Bound:
    """A lower bound on the minimum time of one reorientation.

    Attributes
    ----------
    seconds : float
        ``T_min >=`` this (certified) or about this (estimate).
    kind : str
        :data:`CERTIFIED` or :data:`ESTIMATE`.
    rate : float
        The turn rate (rad/s) it comes from: ``c*`` or the gait's ``r*``.
    angle : float
        The turn (rad).
    detail : dict
        How it was obtained (grid, LP status, gait cycle, timings).
    """

    seconds: float
    kind: str
    rate: float
    angle: float
    detail: dict = field(default_factory=dict)

    def gap(self, duration: float) -> float:
        """``duration / seconds - 1``: how far a plan of ``duration`` s is above the bound."""
        return duration / self.seconds - 1.0

    def summary(self) -> dict:
        return {"lower_bound_s": self.seconds, "lower_bound_kind": self.kind, "lower_bound_rate_rad_s": self.rate,
                "lower_bound_detail": dict(self.detail)}


def _connection(robot: Robot, u: np.ndarray) -> tuple[ca.SX, ca.SX, ca.Function]:
    """Symbols ``theta (2,)``, the connection ``A (3, 2)`` and a function of both (body frame)."""
    model = momentum_model(robot)
    theta = ca.SX.sym("theta", robot.n_joints)
    conn = ca.solve(model.A(theta), model.B(theta))          # w1 = conn dtheta
    return theta, conn, ca.Function("connection", [theta], [conn])


def curvature_function(robot: Robot, axis_body, gradient: bool = True) -> ca.Function:
    """``F(theta) -> (u . F, grad(u . F) (2,))`` for a two-joint robot (module docstring), rad/rad^2;
    without ``gradient``, ``F(theta) -> u . F`` alone (a third of the instructions: the curvature maps of
    the figures evaluate it on 10^4 points)."""
    if robot.n_joints != 2:
        raise InputError(f"the curvature map needs exactly 2 joints ({robot.name} has {robot.n_joints})",
                         field="robot")
    u = np.asarray(axis_body, float) / np.linalg.norm(axis_body)
    theta, conn, _ = _connection(robot, u)
    a1, a2 = conn[:, 0], conn[:, 1]
    curv = ca.jacobian(a2, theta)[:, 0] - ca.jacobian(a1, theta)[:, 1] + ca.cross(a1, a2)
    f = ca.dot(ca.DM(u), curv)
    if not gradient:
        return ca.Function("curvature", [theta], [f])
    grad = ca.jacobian(f, theta).T
    return ca.Function("curvature", [theta], [f, grad])


def joint_box(problem: ReorientationProblem) -> tuple[np.ndarray, np.ndarray]:
    """Per joint ``(lo, hi)`` and whether it is periodic: a range narrower than a turn, else a full
    turn centred on the start shape (a free joint's configuration is 2 pi periodic)."""
    pos = problem.limits.position
    finite = np.isfinite(pos).all(axis=1) & (pos[:, 1] - pos[:, 0] < 2 * math.pi)
    lo = np.where(finite, pos[:, 0], problem.joint_start - math.pi)
    hi = np.where(finite, pos[:, 1], problem.joint_start + math.pi)
    return np.column_stack([lo, hi]), ~finite


def curvature_grid(robot: Robot, axis_body, box: np.ndarray, points: int = 121) -> tuple[np.ndarray, ...]:
    """``F`` on a ``points x points`` lattice of ``box`` (2, 2): returns ``theta1 (P,), theta2 (P,), F (P, P)``
    with ``F[i, k]`` at ``(theta1[i], theta2[k])``."""
    fun = curvature_function(robot, axis_body, gradient=False)
    t1 = np.linspace(box[0, 0], box[0, 1], points)
    t2 = np.linspace(box[1, 0], box[1, 1], points)
    g1, g2 = np.meshgrid(t1, t2, indexing="ij")
    values = np.asarray(fun.map(g1.size)(np.vstack([g1.ravel(), g2.ravel()]))).reshape(points, points)
    return t1, t2, values


def check_certified_applies(problem: ReorientationProblem) -> np.ndarray:
    """The turn axis (body frame) when the certified bound applies; :class:`InputError` saying why not."""
    from ocp.model.rotations import quat_to_matrix

    robot = problem.robot
    if problem.drifts:
        raise InputError("the certified bound is for motions at zero angular momentum (no bound for drifting "
                         "motion)", field="initial_momentum")
    if robot.n_joints != 2:
        raise InputError(f"the certified bound is for two-joint robots ({robot.name} has {robot.n_joints} joints); "
                         "use the gait estimate", field="robot")
    a = planar_axis(robot)
    if a is None:
        raise InputError(f"the certified bound needs an attitude that is one angle: parallel joint axes with the "
                         f"mass in the plane across them ({robot.name} has off-plane mass or tilted axes); "
                         "use the gait estimate", field="robot")
    u = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
    if np.linalg.norm(np.cross(a, u)) > 1e-9:
        raise InputError("the target turn is not about the robot's joint axis (it is unreachable)",
                         field="target_attitude")
    if not np.all(np.isfinite(problem.limits.velocity)):
        raise InputError("the certified bound needs a speed limit on every joint", field="max_velocity")
    return a if float(a @ u) > 0 else -a


def certified_bound(problem: ReorientationProblem, cells: int = 64, progress: Progress | None = None) -> Bound:
    """The certified lower bound of the minimum time (module docstring), on ``cells`` per joint.

    Raises
    ------
    InputError
        When the robot is not a two-joint robot whose attitude is one angle, or a joint has no
        speed limit (:func:`check_certified_applies`).
    ReorientError
        When HiGHS does not solve the LP.
    """
    from scipy.optimize import linprog

    from ocp.errors import ReorientError

    started = time.perf_counter()
    say = progress or (lambda line: None)
    u = check_certified_applies(problem)
    if not (isinstance(cells, int) and cells >= 4):
        raise InputError(f"needs an integer >= 4 (got {cells!r})", field="cells")
    lp = _BoundLP(problem, u, cells)
    flux = lp.cell_fluxes()
    penalty = lp.cell_penalty(flux)
    a_eq, b_eq = lp.equalities(flux)
    a_ub, b_ub = lp.inequalities(penalty)
    cost = np.zeros(lp.n_var)
    cost[lp.t_var] = 1.0
    bounds = [(None, None)] * (lp.f1 + lp.f2) + [(0, None)] * (2 * lp.nc + 1)
    say(f"certified bound: LP on {lp.n1} x {lp.n2} cells ({lp.n_var} variables, {a_ub.shape[0] + lp.nc} rows)")
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs-ipm")
    if res.status != 0:
        raise ReorientError(f"the bound's linear program was not solved by HiGHS ({res.message})")
    return lp.bound(res, penalty, time.perf_counter() - started)


class _BoundLP:
    """The certified bound's linear program on a ``cells x cells`` grid of the joint box (module docstring).

    Grid: face lines ``x (n1 + 1,)`` across theta1 and ``y (n2 + 1,)`` across theta2, spacing
    ``h1, h2``. Variables, in order: ``s1`` on the faces across theta1 (``(n1 + 1 - p1) n2``),
    ``s2`` across theta2 (``n1 (n2 + 1 - p2)``), the per-cell maxima ``m1, m2`` (``n1 n2`` each),
    and ``t`` (``p1, p2``: 1 for a periodic joint, whose first and last faces are one).
    """

    SUB = 4
    """Sub-grid intervals per cell edge of the remainder's estimate (a 5 x 5 sub-grid)."""

    def __init__(self, problem: ReorientationProblem, u: np.ndarray, cells: int) -> None:
        self.problem, self.u = problem, u
        self.v1, self.v2 = (float(v) for v in problem.limits.velocity)
        self.box, self.periodic = joint_box(problem)
        self.n1 = self.n2 = n1 = n2 = cells
        self.x = np.linspace(self.box[0, 0], self.box[0, 1], n1 + 1)
        self.y = np.linspace(self.box[1, 0], self.box[1, 1], n2 + 1)
        self.h1, self.h2 = self.x[1] - self.x[0], self.y[1] - self.y[0]
        self.p1, self.p2 = p1, p2 = int(self.periodic[0]), int(self.periodic[1])
        self.f1 = (n1 + 1 - p1) * n2
        self.f2 = n1 * (n2 + 1 - p2)
        self.nc = n1 * n2
        self.n_var = self.f1 + self.f2 + 2 * self.nc + 1
        self.t_var = self.n_var - 1

    def cell_fluxes(self) -> np.ndarray:
        """The integral of ``F`` over each cell (n1, n2): the counterclockwise circulation of ``A`` around it (Green)."""
        _, _, conn = _connection(self.problem.robot, self.u)
        theta_sym = ca.SX.sym("th", 2)
        a_u = ca.Function("a_u", [theta_sym], [ca.mtimes(ca.DM(self.u).T, conn(theta_sym))])     # (1, 2)
        bottom_top = _line_integrals(a_u, 0, self.x, self.y)      # (n1, n2 + 1): int A_1 dtheta_1 along theta2 = y[k]
        left_right = _line_integrals(a_u, 1, self.y, self.x).T    # (n1 + 1, n2): int A_2 dtheta_2 along theta1 = x[i]
        return bottom_top[:, :-1] + left_right[1:, :] - bottom_top[:, 1:] - left_right[:-1, :]   # (n1, n2)

    def _sub_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """``F`` (25, n1, n2) and its gradient (25, 2, n1, n2) on each cell's 5 x 5 sub-grid."""
        sub, n1, n2, box = self.SUB, self.n1, self.n2, self.box
        fx = np.linspace(box[0, 0], box[0, 1], sub * n1 + 1)
        fy = np.linspace(box[1, 0], box[1, 1], sub * n2 + 1)
        g1, g2 = np.meshgrid(fx, fy, indexing="ij")
        fun = curvature_function(self.problem.robot, self.u)
        f_all, grad_all = fun.map(g1.size)(np.vstack([g1.ravel(), g2.ravel()]))
        f_val = np.asarray(f_all).reshape(g1.shape)
        grad = np.asarray(grad_all).reshape(2, *g1.shape)
        samples = np.stack([f_val[a:a + sub * n1:sub, b:b + sub * n2:sub][:n1, :n2]
                            for a in range(sub + 1) for b in range(sub + 1)])        # (25, n1, n2)
        grads = np.stack([grad[:, a:a + sub * n1:sub, b:b + sub * n2:sub][:, :n1, :n2]
                          for a in range(sub + 1) for b in range(sub + 1)])          # (25, 2, n1, n2)
        return samples, grads

    def cell_penalty(self, flux: np.ndarray) -> np.ndarray:
        """What the LP pays per cell (n1, n2) for ``F - F_cell``: its linear part (least squares on the
        sub-grid, centred on the cell) and the remainder (its largest sampled value plus a Lipschitz margin)."""
        sub, n1, n2, h1, h2, v1, v2 = self.SUB, self.n1, self.n2, self.h1, self.h2, self.v1, self.v2
        samples, grads = self._sub_grid()
        mean = flux / (h1 * h2)
        offsets = np.arange(sub + 1) / sub - 0.5                       # sub-grid points about the centre, in cells
        d1, d2 = np.meshgrid(offsets * h1, offsets * h2, indexing="ij")
        basis = np.column_stack([d1.ravel(), d2.ravel()])                            # (25, 2), zero mean
        slope = np.linalg.lstsq(basis, (samples - mean).reshape(len(basis), -1), rcond=None)[0].reshape(2, n1, n2)
        linear = np.einsum("pc,cik->pik", basis, slope)
        rest = np.max(np.abs(samples - mean - linear), axis=0)
        rest_grad = np.max(np.abs(grads - slope[None]).sum(axis=1), axis=0)
        m_rest = rest + rest_grad * 0.5 * max(h1, h2) / sub
        # the linear part g . (theta - c) is the divergence of (g_1 ((theta_1 - c_1)^2 - h_1^2 / 4) / 2,
        # g_2 (...) / 2), zero on the cell's faces and at most |g| h^2 / 8; the rest as described above
        return (v2 * np.abs(slope[0]) * h1 ** 2 + v1 * np.abs(slope[1]) * h2 ** 2) / 8 + \
            m_rest * min(v2 * h1 + v1 * h2 / 2, v2 * h1 / 2 + v1 * h2)

    def _s1(self, i, k):
        """The variable of ``s1`` on the face across theta1 left of cell ``(i, k)`` (a periodic joint's
        last face is its first)."""
        n1, n2, p1 = self.n1, self.n2, self.p1
        return ((i % (n1 + 1 - p1)) * n2 + k).ravel() if p1 else (i * n2 + k).ravel()

    def _s2(self, i, k):
        """The variable of ``s2`` on the face across theta2 below cell ``(i, k)``."""
        n2, p2, f1 = self.n2, self.p2, self.f1
        return (f1 + i * (n2 + 1 - p2) + (k % (n2 + 1 - p2))).ravel() if p2 else (f1 + i * (n2 + 1) + k).ravel()

    def _cell_variables(self) -> tuple[np.ndarray, ...]:
        """Per cell (n1 n2,): its index, its faces ``left, right, down, up`` and its maxima ``m1, m2``."""
        ii, kk = np.meshgrid(np.arange(self.n1), np.arange(self.n2), indexing="ij")
        cell = (ii * self.n2 + kk).ravel()
        left, right = self._s1(ii, kk), self._s1(ii + 1, kk)
        down, up = self._s2(ii, kk), self._s2(ii, kk + 1)
        m1 = self.f1 + self.f2 + cell
        m2 = self.f1 + self.f2 + self.nc + cell
        return cell, left, right, down, up, m1, m2

    def equalities(self, flux: np.ndarray):
        """``h2 (s1_right - s1_left) + h1 (s2_up - s2_down) = flux``, one row per cell: ``(A_eq, b_eq)``."""
        from scipy import sparse

        h1, h2, nc = self.h1, self.h2, self.nc
        cell, left, right, down, up, _, _ = self._cell_variables()
        rows = np.repeat(cell, 4)
        cols = np.column_stack([right, left, up, down]).ravel()
        vals = np.tile([h2, -h2, h1, -h1], nc)
        a_eq = sparse.coo_matrix((vals, (rows, cols)), shape=(nc, self.n_var)).tocsr()
        return a_eq, flux.ravel()

    def inequalities(self, penalty: np.ndarray):
        """``+-s - m <= 0`` for the cell's two faces per direction; ``v2 m1 + v1 m2 - t <= -penalty``: ``(A_ub, b_ub)``."""
        from scipy import sparse

        nc = self.nc
        _, left, right, down, up, m1, m2 = self._cell_variables()
        r, c, v = [], [], []
        row = 0
        for face, m in ((left, m1), (right, m1), (down, m2), (up, m2)):
            for sign in (1.0, -1.0):
                idx = row + np.arange(nc)
                r += [idx, idx]
                c += [face, m]
                v += [np.full(nc, sign), np.full(nc, -1.0)]
                row += nc
        idx = row + np.arange(nc)
        r += [idx, idx, idx]
        c += [m1, m2, np.full(nc, self.t_var)]
        v += [np.full(nc, self.v2), np.full(nc, self.v1), np.full(nc, -1.0)]
        row += nc
        a_ub = sparse.coo_matrix((np.concatenate(v), (np.concatenate(r), np.concatenate(c))),
                                 shape=(row, self.n_var)).tocsr()
        return a_ub, np.concatenate([np.zeros(row - nc), -penalty.ravel()])

    def bound(self, res, penalty: np.ndarray, elapsed: float) -> Bound:
        """The :class:`Bound` of the LP's solution ``res``, with its dual (the winding numbers) as ``_winding``."""
        rate = float(res.x[self.t_var])
        angle = self.problem.turn_angle
        winding = None
        if getattr(res, "eqlin", None) is not None and res.eqlin.marginals is not None:
            winding = np.asarray(res.eqlin.marginals).reshape(self.n1, self.n2)
        detail = {"cells": [self.n1, self.n2], "box": self.box.tolist(), "periodic": self.periodic.tolist(),
                  "lp_status": res.message, "penalty_share": float(np.max(penalty) / rate) if rate > 0 else None,
                  "velocity": [self.v1, self.v2], "elapsed_s": elapsed}
        bound = Bound(seconds=angle / rate if rate > 0 else math.inf, kind=CERTIFIED, rate=rate, angle=angle,
                      detail=detail)
        object.__setattr__(bound, "_winding", winding)
        return bound


def _line_integrals(a_u: ca.Function, along: int, lines: np.ndarray, fixed: np.ndarray, nodes: int = 8) -> np.ndarray:
    """``int A_along dtheta_along`` (S, F) on the segments between ``lines`` (S + 1,), at each of the
    ``fixed`` values (F,) of the other joint (Gauss-Legendre, ``nodes`` points per segment)."""
    gx, gw = np.polynomial.legendre.leggauss(nodes)
    a, b = lines[:-1], lines[1:]
    pts = 0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * gx[None, :]            # (S, q)
    th = np.empty((2, pts.size * len(fixed)))
    th[along] = np.repeat(pts.ravel()[:, None], len(fixed), axis=1).ravel()
    th[1 - along] = np.tile(fixed, pts.size)
    # a_u maps to (1, 2 M): columns A_1(p), A_2(p) point after point
    comp = np.asarray(a_u.map(th.shape[1])(th)).reshape(2, -1, order="F")[along]
    comp = comp.reshape(pts.shape[0], pts.shape[1], len(fixed))
    return np.einsum("sqf,q->sf", comp, gw) * (0.5 * (b - a))[:, None]             # (S, F)


def check_gait_estimate_applies(problem: ReorientationProblem) -> None:
    """Raise :class:`InputError` saying why the gait estimate is no bound for ``problem``: a drifting robot
    (a drift turns the body by more than its joints' loops), a motion that ends in another shape (no closed
    loop) or one that ends moving (a gait cycle is rest to rest)."""
    if problem.drifts:
        raise InputError("no bound for drifting motion: the gait estimate assumes zero angular momentum (the body "
                         "turns only by its joints), and initial_momentum adds a drift", field="initial_momentum")
    if not problem.returns:
        raise InputError("no bound: the gait estimate is for joint paths that close (the motion ends in joint_end, "
                         "not in its start shape)", field="joint_end")
    if not problem.end_at_rest:
        raise InputError("no bound: the gait estimate is for motions that end at rest, as a repeated gait cycle "
                         "does (end_at_rest = false)", field="end_at_rest")


def gait_estimate(problem: ReorientationProblem, gait=None, progress: Progress | None = None) -> Bound:
    """The gait estimate ``angle / r*`` (module docstring), from ``gait`` or the (cached) unconstrained search;
    :class:`InputError` where it is no bound (:func:`check_gait_estimate_applies`)."""
    from ocp.warmstart.gait import cached_gait

    check_gait_estimate_applies(problem)
    if gait is None or gait.axis_constrained:
        gait = cached_gait(problem, constrain_axis=False, progress=progress)
    angle = problem.turn_angle
    detail = {"period_s": gait.period, "turn_per_cycle_rad": gait.turn, "off_axis_deg": gait.off_axis_deg,
              "elapsed_s": gait.elapsed_s}
    return Bound(seconds=angle / gait.rate, kind=ESTIMATE, rate=gait.rate, angle=angle, detail=detail)


def lower_bound(problem: ReorientationProblem, progress: Progress | None = None, cells: int = 32) -> Bound:
    """The certified bound where it applies, else the gait estimate (both from the on-disk cache when there)."""
    try:
        check_certified_applies(problem)
    except InputError:
        return gait_estimate(problem, progress=progress)
    return _cached_certified(problem, cells, progress)


def _bound_of(entry: dict) -> Bound:
    """The certified bound of a cache entry (KeyError, TypeError or ValueError when it is not one)."""
    seconds, rate, angle = (float(entry[name]) for name in ("seconds", "rate", "angle"))
    if not isinstance(entry["detail"], dict) or math.isnan(seconds) or math.isnan(rate) or not math.isfinite(angle):
        raise ValueError("not a bound")
    return Bound(seconds=seconds, kind=CERTIFIED, rate=rate, angle=angle, detail=dict(entry["detail"]))


def _cached_certified(problem: ReorientationProblem, cells: int, progress: Progress | None) -> Bound:
    from ocp.cache import cache_key, cached_json

    lim = problem.limits
    key = cache_key(problem.robot.key(), lim.position.ravel(), lim.velocity, problem.joint_start,
                    problem.initial_quaternion, problem.target_quaternion, repr(("certified", 2, cells)))
    bound, computed = cached_json(
        "bounds", key, lambda: certified_bound(problem, cells=cells, progress=progress),
        lambda b: {"seconds": b.seconds, "rate": b.rate, "angle": b.angle, "detail": b.detail}, _bound_of)
    return bound if computed else replace(bound, detail={**bound.detail, "cached": True})


SUMMARY_GAIT_MAX_JOINTS = 3
"""A plan's summary runs a new gait search for its estimate only on robots with at most this many
joints (a few seconds); larger robots use a cached gait (``reorient gait``, ``reorient bound`` or
the gait warm start leave one) or report no bound."""


def plan_bound(problem: ReorientationProblem, duration: float, progress: Progress | None = None) -> dict:
    """The summary's ``lower_bound_s``, ``lower_bound_kind``, ``optimality_gap`` (and a note) for a plan.

    The gap is ``duration / lower_bound - 1``. With the gait estimate the bound is
    ``min(angle / r*, duration)`` (module docstring), so the gap is never negative; with the
    certified bound a negative gap would be a bug (the test suite checks that it is not).
    """
    from ocp.errors import ReorientError
    from ocp.warmstart.gait import cached_gait

    empty = {"lower_bound_s": None, "lower_bound_kind": None, "optimality_gap": None}
    if problem.drifts:
        # both bounds turn the body by the joints alone (a closed loop's geometric phase); a drift
        # adds a turn that grows with T, which neither accounts for
        return {**empty, "lower_bound_note": "no bound for drifting motion: both bounds assume zero angular momentum "
                                             "(the body turns only by its joints), and initial_momentum adds a drift"}
    if not problem.returns:
        return {**empty, "lower_bound_note": "no bound: both bounds are for joint paths that close (the motion ends "
                                             "in joint_end, not in its start shape)"}
    try:
        check_certified_applies(problem)
        bound = _cached_certified(problem, 32, progress)
        seconds, note = bound.seconds, "certified: the speed-limit relaxation solved as a linear program (ocp/solver/bound.py)"
    except InputError:
        if not problem.end_at_rest:
            return {**empty, "lower_bound_note": "no bound: the gait estimate is for motions that end at rest, as a "
                                                 "repeated gait cycle does (end_at_rest = false)"}
        try:
            # the fastest gait under acceleration control bounds jerk-controlled plans too (their motions
            # are among its candidates), and one gait serves both: the bound does not depend on which
            # of the two was searched and cached first
            relaxed = problem if problem.control == "acceleration" else problem.replace(
                control="acceleration", jerk_limit=None, objective={"time": 1.0})
            gait = cached_gait(relaxed, constrain_axis=False, progress=progress,
                               search=problem.n_joints <= SUMMARY_GAIT_MAX_JOINTS)
        except (InputError, ReorientError) as exc:
            return {**empty, "lower_bound_note": f"no bound: {exc}"}
        if gait is None:
            return {**empty, "lower_bound_note": f"no bound: no cached gait for this {problem.n_joints}-joint robot "
                                                 "(run reorient bound to search one)"}
        estimate = problem.turn_angle / gait.rate
        seconds = min(estimate, duration)
        note = ("gait estimate: angle / fastest turn rate of a closed loop found by a local search"
                + ("; the loops ignore self-collision (still a bound, a looser one)" if _has_capsules(problem) else "")
                + ("" if estimate <= duration else "; this plan beats the gait found, so it is the estimate"))
        kind = ESTIMATE
    else:
        kind = CERTIFIED
    return {"lower_bound_s": seconds, "lower_bound_kind": kind, "optimality_gap": duration / seconds - 1.0,
            "lower_bound_note": note}


def _has_capsules(problem: ReorientationProblem) -> bool:
    return any(link.capsules for link in problem.robot.links)
