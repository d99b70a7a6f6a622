"""The nonlinear program of a reorientation: variables, constraints, bounds, pack/unpack.

Decision vector layout (written down once; :class:`Layout` is the only code computing indices)::

    w = [ T                      duration, only when it is free                (1,)
          vec(Zs)                mesh states, scaled                           (nx, N + 1)
          vec(Zc)                stage states per interval, scaled             (nx * ns, N)
          vec(Zu)                controls per interval, scaled                 (nu, N) ]

``vec`` is column-major (CasADi's). Column k of ``Zc`` stacks the ``ns`` stage states of interval
k (first stage first). Physical values are ``x = sx * z`` and ``u = su * zu`` with per-row scale
factors ``sx`` (nx,) and ``su`` (nu,).

State ``x = [q (4), theta (j), dtheta (j)]``, plus ``ddtheta (j)`` with jerk control. Control
``u = [joint control (j), planes (np)]``, constant per interval: the joint control is
``ddtheta`` (acceleration control) or the jerk (jerk control); the planes are the separating
planes of the checked capsule pairs at the interval's ``ns + 1`` collocation points,
``np = 4 P (ns + 1)`` for ``P`` pairs (order in :mod:`ocp.transcription.separation`; ``su = 1`` on them), and
``np = 0`` for robots without capsules. Only the joint control enters the dynamics and the
objective. Symbols: ``N`` intervals of length ``h = T / N``, ``ns`` stage states per interval
(the transcription's), ``j`` joints, ``nx = 4 + 2 j`` (``4 + 3 j`` with jerk control),
``nu = j + np``.

Constraints ``g``: equalities first: the transcription's defects (nx * ns, N), continuity
``x_{k+1} - x_end(k)`` (nx, N), both divided by ``sx``, and the terminal attitude as **3**
equations, the vector part of ``conj(q_target) (x) q(T)`` (with the ``attitude`` objective term they
stay in ``g``, free, and their squares weigh in the objective instead); then, per interval, rows >= 0: for
joints with a finite range, rows that keep each interval's position polynomial inside the range
between the points too (see ``_range_rows``), for joints with a torque limit, rows that keep the
torque within it at every collocation point (``_torque_rows``; in the controller-exact solve
also at the export samples inside each interval), and for robots with capsules,
the separating-plane rows of every checked pair at every collocation point
(:class:`ocp.transcription.separation.Separation`). Start and end states (attitude, shape, rest) and every
other limit are bounds on ``w`` at every mesh and stage point (rates are linear and
accelerations constant per interval with acceleration control, so their bounds hold
everywhere).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.model.collision import CapsulePairs
from ocp.model.dynamics import momentum_model, quat_to_matrix_sx
from ocp.model.inverse_dynamics import inverse_dynamics, joint_torques, momentum_torques
from ocp.problem import BIG_ROBOT_JOINTS, ReorientationProblem
from ocp.transcription.separation import Separation, checked_pairs, separation_of
from ocp.transcription import Transcription

__all__ = ["Layout", "NLP", "build_nlp", "dynamics_function", "interval_function", "state_box", "scales",
           "terminal_attitude", "sample_mesh", "variable_bounds", "separation", "point_angles", "WorkingTorques",
           "TORQUE_WORKING_FRACTION", "BIG_TORQUE_WORKING_FRACTION", "Q_BOUND", "RANGE_MARGIN"]

Q_BOUND = 1.5  # quaternion components stay unit; a loose box keeps IPOPT away from nonsense
# Joint ranges are tightened by this fraction of their width inside the NLP, so that IPOPT's
# feasibility tolerance cannot push exported positions past the true limit (checked at 1e-6).
RANGE_MARGIN = 1e-5


def _nlp_ranges(problem: ReorientationProblem) -> np.ndarray:
    """Position limits (j, 2) as the NLP enforces them: the true ones, tightened by RANGE_MARGIN."""
    pos = problem.limits.position.copy()
    width = pos[:, 1] - pos[:, 0]
    margin = np.where(np.isfinite(width), RANGE_MARGIN * width, 0.0)
    return np.column_stack([pos[:, 0] + margin, pos[:, 1] - margin])


@dataclass(frozen=True)
class Layout:
    """Sizes and scales of the decision vector, with the one pack/unpack pair.

    ``nu`` and ``su`` cover the whole control ``[joint control, planes]``; ``separation`` is
    the problem's :class:`~ocp.transcription.separation.Separation` (None without capsule pairs).
    """

    n_intervals: int
    n_stage: int
    nx: int
    nu: int
    free_time: bool
    sx: np.ndarray
    su: np.ndarray
    separation: Separation | None = None

    @property
    def n_planes(self) -> int:
        """Plane variables per interval (``np``)."""
        return 0 if self.separation is None else self.separation.size

    @property
    def n_joint_controls(self) -> int:
        """Joint controls per interval (``j``)."""
        return self.nu - self.n_planes

    @property
    def size(self) -> int:
        n, ns = self.n_intervals, self.n_stage
        return int(self.free_time) + self.nx * (n + 1) + self.nx * ns * n + self.nu * n

    def split(self, w):
        """Symbolic or numeric views ``(T or None, Zs, Zc, Zu)`` of a decision vector (``Zu`` whole, (nu, N))."""
        n, ns, nx, nu = self.n_intervals, self.n_stage, self.nx, self.nu
        i = int(self.free_time)
        t = w[0] if self.free_time else None
        zs = ca.reshape(w[i:i + nx * (n + 1)], nx, n + 1)
        i += nx * (n + 1)
        zc = ca.reshape(w[i:i + nx * ns * n], nx * ns, n)
        i += nx * ns * n
        zu = ca.reshape(w[i:i + nu * n], nu, n)
        return t, zs, zc, zu

    def pack(self, duration: float, states: np.ndarray, stages: np.ndarray, controls: np.ndarray,
             planes: np.ndarray | None = None) -> np.ndarray:
        """Physical values -> scaled ``w``.

        Parameters
        ----------
        duration : float
        states : (nx, N + 1)
        stages : (nx, ns, N)  stage states per interval
        controls : (j, N) joint controls, or (nu, N) the whole control (planes included)
        planes : (np, N), optional
            With joint controls only: the planes; by default those of the configurations at the
            collocation points (:meth:`ocp.transcription.separation.Separation.initial`).
        """
        controls = np.asarray(controls, float)
        if self.n_planes and controls.shape[0] != self.nu:
            if planes is None:
                planes = self.separation.initial(point_angles(states, stages, self.n_joint_controls))
            controls = np.vstack([controls, planes])
        zs = states / self.sx[:, None]
        zc = (stages / self.sx[:, None, None]).reshape(self.nx * self.n_stage, self.n_intervals, order="F")
        zu = controls / self.su[:, None]
        parts = ([np.array([duration])] if self.free_time else []) + \
            [zs.ravel(order="F"), zc.ravel(order="F"), zu.ravel(order="F")]
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray, fixed_duration: float | None = None):
        """Scaled ``w`` -> ``(T, states (nx, N+1), stages (nx, ns, N), controls (j, N))``: the joint
        controls only (:meth:`planes` has the rest)."""
        t, zs, zc, zu = self.split(ca.DM(w))
        duration = float(t) if self.free_time else float(fixed_duration)
        states = np.asarray(zs) * self.sx[:, None]
        stages = np.asarray(zc).reshape(self.nx, self.n_stage, self.n_intervals, order="F") * self.sx[:, None, None]
        controls = np.asarray(zu) * self.su[:, None]
        return duration, states, stages, controls[:self.n_joint_controls]

    def planes(self, w: np.ndarray) -> np.ndarray:
        """The plane variables (np, N) of scaled ``w`` (physical values; order in :mod:`ocp.transcription.separation`)."""
        zu = np.asarray(self.split(ca.DM(w))[3])
        return zu[self.n_joint_controls:] * self.su[self.n_joint_controls:, None]


def point_angles(states: np.ndarray, stages: np.ndarray, j: int) -> np.ndarray:
    """Joint angles (ns + 2, N, j) of every interval at its collocation points (mesh point, then
    stages) and at its end (the next mesh point)."""
    n = stages.shape[2]
    pts = np.concatenate([states[:, None, :n], stages, states[:, None, 1:n + 1]], axis=1)   # (nx, ns + 2, N)
    return pts[4:4 + j].transpose(1, 2, 0)


@dataclass
class NLP:
    """Everything IPOPT needs, plus the functions to read a solution back."""

    problem: ReorientationProblem
    transcription: Transcription
    layout: Layout
    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    terms: ca.Function          # w -> [T, energy, acceleration, jerk, attitude]
    dynamics: ca.Function       # (x, u) -> dx/dt
    wrap_turns: np.ndarray      # final shape = start + 2 pi * wrap_turns
    build_time_s: float
    interval: ca.Function       # (x0, vec(xc), u, h) -> (defects, x_end, energy, acc, jerk, range rows), SX

    @property
    def separation(self) -> Separation | None:
        return self.layout.separation

    @property
    def n_intervals(self) -> int:
        return self.layout.n_intervals

    def unpack(self, w: np.ndarray):
        """:meth:`Layout.unpack` of ``w``, with this problem's duration when it is fixed."""
        problem = self.problem
        return self.layout.unpack(w, problem.duration if problem.is_fixed_duration else None)


def dynamics_function(problem: ReorientationProblem) -> ca.Function:
    """``f(x, u)``: attitude rate and joint integrators (state layout above). The attitude rate is the
    zero-momentum one (:attr:`~ocp.model.dynamics.MomentumModel.qdot`), or with the problem's angular
    momentum, a constant of the function (:attr:`~ocp.model.dynamics.MomentumModel.qdot_momentum`)."""
    model = momentum_model(problem.robot)
    j = problem.n_joints
    jerk = problem.control == "jerk"
    nx = 4 + (3 if jerk else 2) * j
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", j)
    q, theta, dtheta = x[0:4], x[4:4 + j], x[4 + j:4 + 2 * j]
    if problem.drifts:
        attitude_rate = model.qdot_momentum(q, theta, dtheta, ca.DM(problem.initial_momentum))
    else:
        attitude_rate = model.qdot(q, theta, dtheta)
    rates = [attitude_rate, dtheta]
    rates += [x[4 + 2 * j:4 + 3 * j], u] if jerk else [u]
    return ca.Function("f", [x, u], [ca.vertcat(*rates)], ["x", "u"], ["dx"])


def scales(problem: ReorientationProblem) -> tuple[np.ndarray, np.ndarray]:
    j = problem.n_joints
    lim = problem.limits

    def finite_or(values: np.ndarray, default: float) -> np.ndarray:
        return np.where(np.isfinite(values), values, default)

    vel = finite_or(lim.velocity, 10.0)
    acc = finite_or(lim.acceleration, 100.0)
    sx = [np.ones(4), np.ones(j), vel]
    if problem.control == "jerk":
        sx.append(acc)
        jerk = finite_or(problem.jerk_limit, 10.0 * acc) if problem.jerk_limit is not None else 10.0 * acc
        su = jerk
    else:
        su = acc
    return np.concatenate(sx), np.asarray(su, float)


def terminal_attitude(q, q_target: np.ndarray):
    """Vector part of ``conj(q_target) (x) q``: 3 independent equations."""
    tw, tv = float(q_target[0]), ca.DM(q_target[1:])
    return tw * q[1:4] - q[0] * tv - ca.cross(tv, q[1:4])


def separation(problem: ReorientationProblem, transcription: Transcription,
               pairs: CapsulePairs | None = None) -> Separation | None:
    """The separating planes of ``problem`` on ``transcription``'s intervals for ``pairs`` (default:
    every pair its joint ranges can bring within the margin, :func:`ocp.transcription.separation.checked_pairs`);
    None without any."""
    if pairs is None:
        pairs = checked_pairs(problem.robot, problem.limits.position, problem.collision_margin)
    return separation_of(problem.robot, problem.collision_margin, transcription.n_stage + 1, pairs,
                         end_is_point=bool(transcription.tau[-1] == 1.0))


def interval_function(problem: ReorientationProblem, transcription: Transcription,
                      f: ca.Function | None = None, pairs: CapsulePairs | None = None,
                      torque_joints: np.ndarray | None = None, torque_fractions: tuple[float, ...] = ()) -> ca.Function:
    """One mesh interval as an SX function (mapped over the intervals by every NLP builder).

    ``(x0 (nx,), vec(xc) (nx ns,), u (nu,), h) -> (defects / sx (nx ns,), x_end (nx,), energy,
    acceleration, jerk, range rows (nr,))``: the transcription's defects scaled by the state
    scales, the interval's end state, its three quadrature terms, and the rows >= 0: those that
    keep range-limited joints inside their range between the points (:func:`_range_rows`), the
    torque rows (:func:`_torque_rows`) and the separating-plane rows (:mod:`ocp.transcription.separation`).
    ``u = [joint control (j), planes (np)]``; the dynamics and the objective use the joint
    control only. ``pairs``: the capsule pairs with planes (default: :func:`separation`'s).
    ``torque_joints``: the joints with torque rows (default: every joint with a torque limit).
    ``torque_fractions``: more points for them, as fractions of the interval in (0, 1)
    (acceleration control: the controller-exact export's samples inside the interval).
    """
    f = f or dynamics_function(problem)
    j = problem.n_joints
    nx, nj = f.size1_in(0), f.size1_in(1)
    ns = transcription.n_stage
    sx, _ = scales(problem)
    planes = separation(problem, transcription, pairs)
    n_planes = 0 if planes is None else planes.size
    x0 = ca.SX.sym("x0", nx)
    xc = ca.SX.sym("xc", nx, ns)
    u = ca.SX.sym("u", nj + n_planes)
    uj = u[:nj]
    h = ca.SX.sym("h")
    defects = transcription.defects(f, x0, xc, uj, h) / ca.DM(sx)
    x_end = transcription.end_state(x0, xc)
    pts = ca.horzcat(x0, xc)
    energy, acc_sq, jerk_sq = _quadrature_terms(problem, transcription, pts, uj, h)
    rows = [_range_rows(problem, x0, x_end, h), _torque_rows(problem, pts, uj, torque_joints, torque_fractions, h)]
    if planes is not None:
        rows.append(planes.rows([pts[4:4 + j, p] for p in range(ns + 1)] + [x_end[4:4 + j]], u[nj:]))
    return ca.Function("interval", [x0, ca.vec(xc), u, h],
                       [ca.vec(defects), x_end, energy, acc_sq, jerk_sq, ca.vertcat(*rows)])


def _quadrature_terms(problem: ReorientationProblem, transcription: Transcription, pts, uj, h) -> tuple:
    """``(energy, acceleration, jerk)`` of one interval: the quadratures of the squared rates and
    accelerations over its collocation points ``pts`` (nx, ns + 1), and of the squared jerk ``uj``."""
    j = problem.n_joints
    wq = ca.DM(transcription.quadrature)
    energy = h * ca.sum2(ca.sum1(pts[4 + j:4 + 2 * j, :] ** 2) * wq.T)
    if problem.control == "jerk":
        return energy, h * ca.sum2(ca.sum1(pts[4 + 2 * j:4 + 3 * j, :] ** 2) * wq.T), h * ca.sumsqr(uj)
    return energy, h * ca.sumsqr(uj), ca.SX(0)


def quadrature_function(problem: ReorientationProblem, transcription: Transcription, nu: int) -> ca.Function:
    """``(x0 (nx,), vec(xc) (nx ns,), u (nu,), h) -> (energy, acceleration, jerk)`` of one interval: the
    objective's part of :func:`interval_function`, alone. The NLP's objective is built from it, so that
    IPOPT's objective and gradient evaluations do not run the defects and rows too: measured on
    planar3-flip's controller-exact NLP (125 intervals), 1.58 -> 0.40 ms per objective and 3.06 ->
    0.47 ms per gradient."""
    nx = 4 + (3 if problem.control == "jerk" else 2) * problem.n_joints
    ns = transcription.n_stage
    x0, xc, u, h = ca.SX.sym("x0", nx), ca.SX.sym("xc", nx, ns), ca.SX.sym("u", nu), ca.SX.sym("h")
    terms = _quadrature_terms(problem, transcription, ca.horzcat(x0, xc), u[:problem.n_joints], h)
    return ca.Function("quadrature", [x0, ca.vec(xc), u, h], list(terms))


def build_nlp(problem: ReorientationProblem, transcription: Transcription, n_intervals: int,
              wrap_turns: np.ndarray | None = None, pairs: CapsulePairs | None = None,
              torque_joints: np.ndarray | None = None, torque_fractions: tuple[float, ...] = ()) -> NLP:
    """Transcribe ``problem`` on ``n_intervals`` equal intervals.

    Parameters
    ----------
    wrap_turns : ndarray of int, shape (j,), optional
        For ``wrap`` joints: the final angle is ``start + 2 pi * wrap_turns`` (chosen from the
        initial guess); zero elsewhere.
    pairs : CapsulePairs, optional
        The capsule pairs kept apart by separating planes (default: every pair the joint ranges
        can bring within the margin; the planner passes its working set,
        :class:`ocp.transcription.separation.WorkingPairs`).
    torque_joints : ndarray of int, optional
        The joints whose torque limits get rows (default: every joint with a limit; the planner
        passes those that come near their limit, :class:`WorkingTorques`).
    torque_fractions : tuple of float
        Points inside every interval (fractions in (0, 1)) where those rows hold too, besides the
        collocation points (acceleration control only; :func:`_torque_rows`).
    """
    started = time.perf_counter()
    j = problem.n_joints
    n = int(n_intervals)
    f = dynamics_function(problem)
    nx = f.size1_in(0)
    ns = transcription.n_stage
    sx, su = scales(problem)
    planes = separation(problem, transcription, pairs)
    if planes is not None:
        su = np.concatenate([su, np.ones(planes.size)])
    layout = Layout(n, ns, nx, su.size, not problem.is_fixed_duration, sx, su, planes)
    interval = interval_function(problem, transcription, f, pairs, torque_joints, tuple(torque_fractions))
    mapped = interval.map(n, "serial")

    w = ca.MX.sym("w", layout.size)
    t_sym, zs, zc, zu = layout.split(w)
    duration = t_sym if layout.free_time else problem.duration
    states = zs * ca.DM(np.tile(sx[:, None], (1, n + 1)))
    stages = zc * ca.DM(np.tile(np.tile(sx, ns)[:, None], (1, n)))
    controls = zu * ca.DM(np.tile(su[:, None], (1, n)))
    step = duration / n
    dfc, xend, _, _, _, ctrl_k = mapped(states[:, :n], stages, controls, step)
    continuity = (states[:, 1:] - xend) / ca.DM(np.tile(sx[:, None], (1, n)))
    terminal = terminal_attitude(states[0:4, n], problem.target_quaternion)
    g = ca.vertcat(ca.vec(dfc), ca.vec(continuity), terminal)
    n_eq = g.size1()
    lbg_range = np.zeros(ctrl_k.numel())  # range and torque rows: all >= 0
    if lbg_range.size:
        g = ca.vertcat(g, ca.vec(ctrl_k))
    # the objective from the quadratures alone (quadrature_function), with its nonzero terms only
    e_k, a_k, j_k = quadrature_function(problem, transcription, layout.nu).map(n, "serial")(
        states[:, :n], stages, controls, step)
    terms = ca.vertcat(duration, ca.sum2(e_k), ca.sum2(a_k), ca.sum2(j_k), ca.sumsqr(terminal))
    weights = problem.objective
    cost = sum((weights[name] * terms[i] for i, name in enumerate(("time", "energy", "acceleration", "jerk"))
                if weights.get(name, 0.0) != 0.0), ca.MX(0.0))
    lbg_terminal = ubg_terminal = np.zeros(3)
    if weights.get("attitude", 0.0) > 0:
        # the best effort: the terminal rows stay in g (the same layout) but free, their squares a penalty
        cost = cost + weights["attitude"] * terms[4]
        lbg_terminal, ubg_terminal = np.full(3, -np.inf), np.full(3, np.inf)

    lbx, ubx = _bounds(problem, layout, np.zeros(j) if wrap_turns is None else np.asarray(wrap_turns, float))
    built = NLP(problem=problem, transcription=transcription, layout=layout,
                nlp={"x": w, "f": cost, "g": g}, lbx=lbx, ubx=ubx,
                lbg=np.concatenate([np.zeros(n_eq - 3), lbg_terminal, lbg_range]),
                ubg=np.concatenate([np.zeros(n_eq - 3), ubg_terminal, np.full(lbg_range.size, np.inf)]),
                terms=ca.Function("terms", [w], [terms]), dynamics=f,
                wrap_turns=np.zeros(j, int) if wrap_turns is None else np.asarray(wrap_turns, int),
                build_time_s=0.0, interval=interval)
    built.build_time_s = time.perf_counter() - started
    return built


def _range_rows(problem: ReorientationProblem, x0, x_end, h) -> ca.SX:
    """Rows that keep each range-limited joint inside its range on the *whole* interval.

    With acceleration control the position is the quadratic with Bernstein coefficients
    ``p0 = hi - theta0``, ``pm = hi - (theta0 + dtheta0 h / 2)``, ``p1 = hi - theta1`` (and the
    same from ``lo``). With ``p0, p1 >= 0`` (bounds at the mesh points) it stays >= 0 on the
    interval exactly when ``p0 p1 - min(pm, 0)^2 >= 0``: a C1 row, exact, not conservative.
    With jerk control (a cubic) the two inner Bezier control points are kept inside the range:
    sufficient, slightly conservative; the rates (quadratics) get the same treatment against the
    speed limits.
    """
    j = problem.n_joints
    ranges = _nlp_ranges(problem)
    limited = [i for i in range(j) if np.isfinite(ranges[i]).any()]
    th0, th1 = x0[4:4 + j], x_end[4:4 + j]
    dth0, dth1 = x0[4 + j:4 + 2 * j], x_end[4 + j:4 + 2 * j]
    rows: list = []
    if problem.control == "jerk":
        # rates are quadratics too: keep their inner Bezier control point inside +-v_max
        ddth0 = x0[4 + 2 * j:4 + 3 * j]
        for i in np.flatnonzero(np.isfinite(problem.limits.velocity)):
            v = problem.limits.velocity[i]
            ctrl = dth0[i] + ddth0[i] * h / 2
            rows += [v - ctrl, ctrl + v]
    for i in limited:
        lo, hi = ranges[i]
        if problem.control == "jerk":
            for ctrl in (th0[i] + dth0[i] * h / 3, th1[i] - dth1[i] * h / 3):
                rows += ([hi - ctrl] if np.isfinite(hi) else []) + ([ctrl - lo] if np.isfinite(lo) else [])
            continue
        mid = th0[i] + dth0[i] * h / 2
        if np.isfinite(hi):
            rows.append((hi - th0[i]) * (hi - th1[i]) - ca.fmin(hi - mid, 0) ** 2)
        if np.isfinite(lo):
            rows.append((th0[i] - lo) * (th1[i] - lo) - ca.fmin(mid - lo, 0) ** 2)
    return ca.vertcat(*rows) if rows else ca.SX(0, 1)


def _torque_rows(problem: ReorientationProblem, pts, u, joints: np.ndarray | None = None,
                 fractions: tuple[float, ...] = (), h=None) -> ca.SX:
    """Rows ``1 -+ tau_i / tau_max_i >= 0`` at every point of the interval (mesh point and stages)
    for ``joints`` (default: the joints with a torque limit); ``tau`` is the zero-momentum inverse
    dynamics of the point's angles, rates and acceleration (:mod:`ocp.model.inverse_dynamics`).

    ``fractions`` (acceleration control) adds points at ``s h`` into the interval of length ``h``,
    where the joints' motion is exactly ``theta0 + s h dtheta0 + (s h)^2 u / 2`` at rate
    ``dtheta0 + s h u`` (constant acceleration ``u``)."""
    if fractions and problem.control == "jerk":
        raise ValueError("torque rows at interval fractions need acceleration control")
    limited = np.flatnonzero(np.isfinite(problem.limits.torque))
    if joints is not None:
        limited = np.intersect1d(limited, np.asarray(joints, int))
    if limited.size == 0:
        return ca.SX(0, 1)
    j = problem.n_joints
    if problem.drifts:
        # with angular momentum the torques depend on the attitude too (h = R1^T L, body frame);
        # between the collocation points the interval's first attitude stands in for it
        tau_h = momentum_torques(problem.robot)
        big_l = ca.DM(problem.initial_momentum)
        tau_fn = lambda th, dth, acc, q: tau_h(th, dth, acc, quat_to_matrix_sx(q).T @ big_l)  # noqa: E731
    else:
        tau_zero = inverse_dynamics(problem.robot).tau
        tau_fn = lambda th, dth, acc, q: tau_zero(th, dth, acc)  # noqa: E731
    points = []
    for p in range(pts.shape[1]):
        x = pts[:, p]
        points.append((x[4:4 + j], x[4 + j:4 + 2 * j], x[4 + 2 * j:4 + 3 * j] if problem.control == "jerk" else u,
                       x[0:4]))
    th0, dth0 = pts[4:4 + j, 0], pts[4 + j:4 + 2 * j, 0]
    for frac in fractions:
        dt = float(frac) * h
        points.append((th0 + dt * dth0 + 0.5 * dt ** 2 * u, dth0 + dt * u, u, pts[0:4, 0]))
    rows = []
    for th, dth, acc, q in points:
        tau = tau_fn(th, dth, acc, q)
        scaled = tau[limited.tolist()] / ca.DM(problem.limits.torque[limited])
        rows += [1 - scaled, 1 + scaled]
    return ca.vertcat(*rows)


TORQUE_WORKING_FRACTION = 0.5
"""A joint gets torque rows once its zero-momentum torque reaches this fraction of its limit along
a warm start or a solution (:class:`WorkingTorques`)."""

BIG_TORQUE_WORKING_FRACTION = 1.0
"""The same fraction on big robots (:data:`~ocp.problem.BIG_ROBOT_JOINTS` joints or more): rows
only for the joints whose limit a solution breaks. There torque rows on any joint need the whole
tree's inverse dynamics at every point and multiply the cost of an iteration: measured on
solo12-righting (30 intervals, no capsule planes, 20 IPOPT iterations), the interval Hessians
took 54 ms a call without torque rows and 370 ms with rows on 2 of 12 joints. Its loops warm
start reaches 0.61 of a limit and its plan 0.90."""


class WorkingTorques:
    """The joints whose torque limits the planner writes as rows: those that come near them.

    Torque rows are the most expensive part of an interval's derivatives on robots with many
    joints (the Newton-Euler inverse dynamics at every collocation point: on solo12 they make the
    interval Hessian 5.7 times longer, 2.6M instructions against 0.46M without them), and a row
    far from its limit changes nothing. The working set starts with the joints whose torque
    reaches :data:`TORQUE_WORKING_FRACTION` (:data:`BIG_TORQUE_WORKING_FRACTION` on big robots,
    attribute ``fraction``) of the limit along the warm starts, and grows with
    every solution that brings another joint there; the planner solves again with the larger
    set when the solution breaks a limit, and otherwise gives the rows to its next solves.
    Joints never leave it; verification checks every limit regardless.
    """

    def __init__(self, problem: ReorientationProblem) -> None:
        self.robot = problem.robot
        self.limit = np.asarray(problem.limits.torque, float)
        self.active = np.zeros(problem.n_joints, bool)
        self.fraction = BIG_TORQUE_WORKING_FRACTION if problem.n_joints >= BIG_ROBOT_JOINTS else TORQUE_WORKING_FRACTION
        self.momentum = problem.initial_momentum

    @property
    def limited(self) -> int:
        """How many joints have a torque limit."""
        return int(np.sum(np.isfinite(self.limit)))

    @property
    def joints(self) -> np.ndarray:
        """The working set (joint indices, possibly empty)."""
        return np.flatnonzero(self.active)

    def peak(self, theta: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray,
             quaternion: np.ndarray | None = None) -> np.ndarray:
        """Every joint's largest ``|tau| / limit`` (j,) at the samples (M, j) (0 without a limit); with
        the samples' attitudes (M, 4), the torques include the problem's angular momentum."""
        finite = np.isfinite(self.limit)
        if not finite.any():
            return np.zeros(len(self.limit))
        momentum = None if quaternion is None else self.momentum
        tau = joint_torques(self.robot, theta, dtheta, ddtheta, quaternion, momentum)
        return np.where(finite, np.max(np.abs(tau), axis=0) / np.where(finite, self.limit, 1.0), 0.0)

    def extend(self, theta: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray,
               peak: np.ndarray | None = None, quaternion: np.ndarray | None = None) -> int:
        """Add the joints whose torque reaches the fraction at the samples (M, j); returns how many.
        ``peak``: :meth:`peak` of the samples when the caller has it already."""
        if not self.limited:
            return 0
        peak = self.peak(theta, dtheta, ddtheta, quaternion) if peak is None else peak
        near = np.isfinite(self.limit) & (peak >= self.fraction)
        added = near & ~self.active
        self.active |= near
        return int(added.sum())


def state_box(problem: ReorientationProblem, planes: Separation | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Physical bounds of every state and control as the NLP enforces them.

    Returns ``lo, hi`` (nx,) for the state ``[q, theta, dtheta (, ddtheta)]`` (the quaternion
    in the loose box +-:data:`Q_BOUND`, joint ranges tightened by :data:`RANGE_MARGIN`) and
    ``ulim``, the control's symmetric bound: (j,), the acceleration or jerk limit (``inf`` when
    free); with ``planes`` the whole control's (nu,), the planes' bounds
    (:meth:`ocp.transcription.separation.Separation.bound`) appended.
    """
    lim = problem.limits
    jerk = problem.control == "jerk"
    ranges = _nlp_ranges(problem)
    lo = np.concatenate([np.full(4, -Q_BOUND), ranges[:, 0], -lim.velocity] + ([-lim.acceleration] if jerk else []))
    hi = np.concatenate([np.full(4, Q_BOUND), ranges[:, 1], lim.velocity] + ([lim.acceleration] if jerk else []))
    if jerk:
        ulim = problem.jerk_limit if problem.jerk_limit is not None else np.full(problem.n_joints, np.inf)
    else:
        ulim = lim.acceleration
    ulim = np.asarray(ulim, float)
    if planes is not None:
        ulim = np.concatenate([ulim, planes.bound()])
    return lo, hi, ulim


def variable_bounds(problem: ReorientationProblem, layout: Layout,
                    wrap_turns: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``lbx, ubx`` (layout.size,): the bounds :func:`build_nlp` gives a decision vector of ``layout``
    (start state, end shape (at rest), every limit), for NLPs built elsewhere on the same layout."""
    return _bounds(problem, layout, np.zeros(problem.n_joints) if wrap_turns is None else np.asarray(wrap_turns, float))


def _bounds(problem: ReorientationProblem, layout: Layout, wrap_turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Physical bounds on every state, stage and control, packed and scaled like ``w``: the start
    state is fixed (``problem.start_joints`` and ``start_rates``), the end shape is ``problem.end_joints``,
    at rest unless ``problem.end_at_rest`` is false (then the rates, and accelerations, are only limited)."""
    j, n, ns = problem.n_joints, layout.n_intervals, layout.n_stage
    jerk = problem.control == "jerk"
    lo, hi, ulim = state_box(problem, layout.separation)
    s_lo = np.tile(lo[:, None], (1, n + 1))
    s_hi = np.tile(hi[:, None], (1, n + 1))
    start = np.concatenate([problem.initial_quaternion, problem.start_joints, problem.start_rates]
                           + ([np.zeros(j)] if jerk else []))
    s_lo[:, 0] = s_hi[:, 0] = start
    end = problem.end_joints + 2 * math.pi * wrap_turns
    if problem.end_at_rest:
        s_lo[4:, n] = s_hi[4:, n] = np.concatenate([end, np.zeros(j)] + ([np.zeros(j)] if jerk else []))
    else:
        s_lo[4:4 + j, n] = s_hi[4:4 + j, n] = end
    c_lo = np.tile(lo[:, None, None], (1, ns, n))
    c_hi = np.tile(hi[:, None, None], (1, ns, n))
    u_lo = np.tile(-ulim[:, None], (1, n))
    u_hi = np.tile(ulim[:, None], (1, n))
    t_lo, t_hi = problem.duration_bounds
    lbx = layout.pack(t_lo, s_lo, c_lo, u_lo)
    ubx = layout.pack(t_hi, s_hi, c_hi, u_hi)
    return lbx, ubx


def sample_mesh(transcription: Transcription, dynamics: ca.Function, control: str, duration: float,
                states: np.ndarray, stages: np.ndarray, controls: np.ndarray,
                times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate the collocation polynomials of one equal-interval mesh at ``times`` (M,) in [0, duration].

    Parameters
    ----------
    transcription : Transcription
    dynamics : casadi.Function
        ``f(x, u)`` of :func:`dynamics_function`.
    control : {"acceleration", "jerk"}
    duration : float
    states : (nx, N + 1), stages : (nx, ns, N), controls : (nu, N)
        Physical values (:meth:`Layout.unpack`).

    Returns
    -------
    quaternion (M, 4) normalised, theta, dtheta, ddtheta (M, j)
    """
    nx, n = states.shape[0], controls.shape[1]
    nu = controls.shape[0]
    j = nu
    times = np.asarray(times, float)
    h = duration / n
    # a time on a mesh point belongs to the interval it starts (its acceleration is that one's),
    # also when round-off puts it a hair before the point (export grids aligned with the mesh)
    k = np.clip(np.floor(times / h + 1e-9).astype(int), 0, n - 1)
    tau = np.clip(times / h - k, 0.0, 1.0)
    out = np.empty((len(times), nx))
    used = np.unique(k)
    per = transcription.n_stage + 1
    # the dynamics at [x0, stages] of every interval used, in one mapped call: (nx, per * len(used))
    pts = np.concatenate([states[:, used][:, None, :], stages[:, :, used]], axis=1)       # (nx, per, m)
    u = np.repeat(controls[:, used][:, None, :], per, axis=1)                            # (nu, per, m)
    fx_all = np.asarray(dynamics.map(per * used.size)(pts.reshape(nx, -1, order="F"), u.reshape(nu, -1, order="F")))
    fx_all = fx_all.reshape(nx, per, used.size, order="F")
    for i, interval in enumerate(used):
        sel = k == interval
        out[sel] = transcription.interpolate(states[:, interval], stages[:, :, interval], fx_all[:, :, i], tau[sel], h)
    quat = out[:, 0:4] / np.linalg.norm(out[:, 0:4], axis=1, keepdims=True)
    theta, dtheta = out[:, 4:4 + j], out[:, 4 + j:4 + 2 * j]
    ddtheta = out[:, 4 + 2 * j:4 + 3 * j] if control == "jerk" else controls[:, k].T
    return quat, theta, dtheta, ddtheta
