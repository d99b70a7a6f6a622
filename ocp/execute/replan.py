"""Shrinking-horizon re-planning: the rest of a plan re-solved from a measured state, quickly.

A controller following a plan at the export rate (``rate_hz`` ticks per second) re-plans now and
then: from the state it measured (predicted forward to the tick where the new plan takes over),
to the same target attitude and end shape at rest, by the same end time. The remaining time is
fixed, so the re-plan minimises the problem's non-time objective terms (by default a small weight
on the squared accelerations, the objective of the controller-exact plan itself).

The mesh. The new plan must be exact under the controller's linear rate interpolation, so every
mesh interval is a whole number of ticks. The re-plans use the plan's own mesh: a boundary every
``samples_per_interval`` ticks from tick 0, cut where the re-plan starts (its first interval is
shorter). On an exact model the plan being followed is then a feasible start, and by Bellman's
principle its tail is the re-plan's optimum: a re-plan takes 1-2 IPOPT iterations. The interval
lengths are a parameter of the NLP, so one IPOPT solver per interval count ``N`` serves every
re-plan with that many intervals, whatever its first one's length, and every run in the process
on the same robot, target and end time (:meth:`ShrinkingHorizon.prepare` builds them ahead of a
run: about 20 ms each with the derivatives compiled).

The NLP is the rest-to-rest one of :mod:`ocp.transcription.nlp`: the same per-interval function, scaling,
limits and terminal rows, the same layout and :func:`ocp.transcription.nlp.variable_bounds` with the measured
start state, with its Jacobian and Hessian assembled from the per-interval blocks
(:func:`ocp.transcription.derivatives.assembled_options` with the interval lengths as the parameter; compiled
and cached like the planner's). IPOPT starts from the current plan shifted onto the new mesh (the
joint offset to the measured state blended out over the horizon, the attitude rotated onto the
measured one: the zero-momentum attitude rate is left-invariant) and from the last re-plan's
multipliers, with the barrier parameter and the warm-start pushes at 1e-9.

When the target cannot be reached any more (IPOPT fails: near the end, after a large model
error), a best-effort variant with the terminal attitude as a penalty gives the plan that comes
closest (:attr:`ReplanSettings.soft_weight`).

Symbols: ``j`` joints, ``N`` intervals, ``M`` ticks of ``1 / rate_hz`` s.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ocp.errors import InputError
from ocp.model.collision import capsule_pairs
from ocp.model.rotations import normalize_quat, quat_conjugate, quat_multiply
from ocp.plan.trajectory import Trajectory, TrajectoryView
from ocp.transcription.derivatives import assembled_options, cached_interval_derivatives
from ocp.transcription.nlp import NLP, Layout, dynamics_function, interval_function, scales, terminal_attitude, variable_bounds
from ocp.problem import ReorientationProblem
from ocp.solver.ipopt import Ipopt, ipopt_options
from ocp.transcription import make_transcription

__all__ = ["ReplanSettings", "PlanRows", "Replan", "ShrinkingHorizon", "horizon_mesh", "fixed_time_weights",
           "min_horizon_ticks"]

@dataclass(frozen=True)
class ReplanSettings:
    """How re-plans are solved.

    Attributes
    ----------
    rate_hz : float
        The controller's tick rate (the export rate of the plan).
    samples_per_interval : int
        Mesh interval, in ticks: the re-plans' meshes have a boundary every that many ticks from
        tick 0 (the first interval of a re-plan is cut short where it starts). Use the plan's own
        (``params.samples_per_interval``; 4 for the default planar3 plan at 125 Hz), so that the
        plan being followed is a feasible start of every re-plan.
    max_iter : int
        IPOPT iteration cap per re-plan.
    tol : float
        IPOPT ``tol``.
    mu_init : float
        IPOPT's initial barrier parameter: small, since the start is the current plan.
    degree : int
        Radau collocation degree.
    derivatives : {"assembled", "casadi"}
        ``assembled`` (default): Jacobian and Hessian summed from the per-interval blocks,
        compiled and cached like the planner's (:mod:`ocp.transcription.derivatives`); ``casadi``: CasADi's AD
        of the expanded NLP (the reference).
    compile : {"auto", "always", "never"}
        Whether the per-interval blocks are compiled (:func:`ocp.transcription.compiled.should_compile`).
    warm_duals : bool
        Start IPOPT from the last re-plan's multipliers too (moved onto the new mesh), with the
        warm-start pushes at 1e-9: on the plan's own mesh a re-plan then takes 1-5 iterations.
    soft_weight : float
        When the target cannot be reached any more (IPOPT fails: near the end, after a large
        model error), re-plan again with the terminal attitude a penalty of this weight on the
        squared terminal rows (next to the objective's ``1e-6`` on the squared accelerations): the
        plan that comes closest. 0: keep the current plan instead.
    soft_max_iter : int
        IPOPT iteration cap of that best-effort re-plan; its last iterate is used when it keeps the
        dynamics and limits (to :data:`FEASIBLE`), converged or not.
    """

    rate_hz: float = 125.0
    samples_per_interval: int = 4
    max_iter: int = 30
    tol: float = 1e-8
    mu_init: float = 1e-9
    degree: int = 3
    derivatives: str = "assembled"
    compile: str = "auto"
    warm_duals: bool = True
    soft_weight: float = 1e6
    soft_max_iter: int = 30

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError(f"must be > 0 Hz (got {self.rate_hz})", field="rate")
        if not (isinstance(self.samples_per_interval, int) and self.samples_per_interval >= 1):
            raise InputError(f"must be an integer >= 1 (got {self.samples_per_interval!r})",
                             field="samples_per_interval")
        if self.derivatives not in ("assembled", "casadi"):
            raise InputError(f"must be assembled or casadi (got {self.derivatives!r})", field="derivatives")


@dataclass(frozen=True)
class PlanRows(TrajectoryView):
    """A plan as the controller holds it: rows at its ticks, consistent under linear rates.

    Row ``k`` is at tick ``start + k``, time ``(start + k) / rate_hz``; between rows the rates
    are linear and the angles their integral, so :meth:`joints_at` is exact at any time.

    Attributes
    ----------
    start : int
        Tick of the first row.
    rate_hz : float
    trajectory : Trajectory
        The rows (K of them): times ``(start + k) / rate_hz`` (K,); the plan's attitude of link 1
        ``quaternion`` (K, 4, its own prediction); ``theta, dtheta, ddtheta`` (K, j); and
        ``torque`` (K, j) or None, the feed-forward joint torques (zero-momentum inverse dynamics
        of the plan). Each is also a property of the rows.
    """

    start: int
    rate_hz: float
    trajectory: Trajectory

    def __post_init__(self) -> None:
        ticks = (self.start + np.arange(self.trajectory.n_samples)) / self.rate_hz
        if not np.allclose(self.trajectory.t, ticks, rtol=0.0, atol=1e-9 / self.rate_hz):
            raise InputError(f"rows must be at the ticks {self.start}, {self.start + 1}, ... of {self.rate_hz:g} Hz",
                             field="trajectory.t")

    @classmethod
    def at_ticks(cls, start: int, rate_hz: float, quaternion: np.ndarray, theta: np.ndarray, dtheta: np.ndarray,
                 ddtheta: np.ndarray, torque: np.ndarray | None = None) -> "PlanRows":
        """Rows from tick ``start`` on: ``quaternion`` (K, 4), ``theta, dtheta, ddtheta`` and ``torque`` (K, j)."""
        t = (int(start) + np.arange(len(theta))) / rate_hz
        return cls(int(start), float(rate_hz), Trajectory(t, quaternion, theta, dtheta, ddtheta, torque))

    @property
    def end(self) -> int:
        """Tick of the last row."""
        return self.start + self.trajectory.n_samples - 1

    def row(self, tick: int) -> int:
        """Index of the row at ``tick`` (clipped to the rows)."""
        return int(np.clip(tick - self.start, 0, len(self.theta) - 1))

    def rates_at_ticks(self, ticks: np.ndarray) -> np.ndarray:
        """The rows' rates (M, j) at the ticks ``ticks`` (M,) (clipped to the rows)."""
        return self.dtheta[np.clip(np.asarray(ticks, int) - self.start, 0, len(self.theta) - 1)]

    def joints_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Angles and rates (M, j) at ``times`` (M,), exact under linear rate interpolation."""
        times = np.atleast_1d(np.asarray(times, float))
        s = times * self.rate_hz - self.start
        k = np.clip(np.floor(s + 1e-9).astype(int), 0, max(len(self.theta) - 2, 0))
        h = 1.0 / self.rate_hz
        dt = np.clip(s - k, 0.0, None)[:, None] * h
        if len(self.theta) == 1:
            return np.repeat(self.theta, len(times), axis=0), np.repeat(self.dtheta, len(times), axis=0)
        acc = (self.dtheta[k + 1] - self.dtheta[k]) / h
        beyond = s > len(self.theta) - 1   # after the last row: at rest where it ended
        theta = self.theta[k] + self.dtheta[k] * dt + 0.5 * acc * dt ** 2
        dtheta = self.dtheta[k] + acc * dt
        theta[beyond], dtheta[beyond] = self.theta[-1], self.dtheta[-1]
        return theta, dtheta

    def attitude_at(self, times: np.ndarray) -> np.ndarray:
        """The plan's attitude (M, 4) at ``times`` (normalised linear interpolation between rows)."""
        times = np.atleast_1d(np.asarray(times, float))
        s = np.clip(times * self.rate_hz - self.start, 0.0, len(self.theta) - 1)
        k = np.clip(np.floor(s).astype(int), 0, max(len(self.theta) - 2, 0))
        f = (s - k)[:, None]
        q0, q1 = self.quaternion[k], self.quaternion[np.minimum(k + 1, len(self.theta) - 1)]
        q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
        return normalize_quat((1 - f) * q0 + f * q1)

    def tail(self, tick: int) -> "PlanRows":
        """The rows from ``tick`` on."""
        i = self.row(tick)
        return PlanRows(self.start + i, self.rate_hz, self.trajectory.window(i))

    def joined(self, later: "PlanRows") -> "PlanRows":
        """These rows up to ``later.start`` (excluded), then ``later``'s."""
        return PlanRows(self.start, self.rate_hz, self.trajectory.spliced(self.row(later.start), later.trajectory))

    def moved_to(self, tick: int) -> "PlanRows":
        """The same rows from tick ``tick`` on (a manoeuvre played later)."""
        return PlanRows.at_ticks(tick, self.rate_hz, self.quaternion, self.theta, self.dtheta, self.ddtheta,
                                 self.torque)

    def with_torque(self, torque: np.ndarray | None) -> "PlanRows":
        """The same rows with feed-forward torques ``torque`` (K, j)."""
        return PlanRows(self.start, self.rate_hz, self.trajectory.with_torque(torque))

    def rotated(self, c: np.ndarray) -> "PlanRows":
        """The same rows with every attitude turned by ``c`` (4,) on the left (a change of world frame:
        at zero momentum a motion from ``c q0`` turns as the one from ``q0``, turned by ``c``)."""
        q = normalize_quat(quat_multiply(np.broadcast_to(np.asarray(c, float), self.quaternion.shape),
                                         self.quaternion))
        return PlanRows(self.start, self.rate_hz, dataclasses.replace(self.trajectory, quaternion=q))

    def held_to(self, tick: int) -> "PlanRows":
        """These rows, then their last shape held at rest up to ``tick`` (the same rows when they reach it):
        a plan that ends before its deadline waits there."""
        extra = int(tick) - self.end
        if extra <= 0:
            return self
        hold = Trajectory((self.end + 1 + np.arange(extra)) / self.rate_hz, np.repeat(self.quaternion[-1:], extra, 0),
                          np.repeat(self.theta[-1:], extra, 0), np.zeros((extra, self.theta.shape[1])),
                          np.zeros((extra, self.theta.shape[1])),
                          None if self.torque is None else np.zeros((extra, self.theta.shape[1])))
        return PlanRows(self.start, self.rate_hz, self.trajectory.spliced(self.trajectory.n_samples, hold))


@dataclass(frozen=True)
class Replan:
    """One re-plan.

    Attributes
    ----------
    rows : PlanRows or None
        The new plan from the switch tick to the end (None when IPOPT failed).
    success : bool
    status : str
        IPOPT's return status.
    iterations : int
    intervals : int
        Mesh intervals.
    ticks : int
        Remaining ticks ``M``.
    solve_time_s : float
        The IPOPT call.
    wall_time_s : float
        The whole re-plan: bounds, warm start, IPOPT, sampling the rows (and building the
        solver, when this re-plan was the first with its interval count).
    build_time_s : float
        Building that solver (0 when it was built before).
    landed : bool
        Whether the new plan reaches the target exactly (the terminal equations hold); a
        best-effort plan (:attr:`ReplanSettings.soft_weight`) only comes as close as it can.
    """

    rows: PlanRows | None
    success: bool
    status: str
    iterations: int
    intervals: int
    ticks: int
    solve_time_s: float
    wall_time_s: float
    build_time_s: float
    landed: bool = True


def horizon_mesh(tick: int, end_tick: int, settings: ReplanSettings) -> np.ndarray:
    """Ticks per interval (N,) of the re-plan from ``tick`` to ``end_tick``: the mesh anchored at tick 0
    (a boundary every ``samples_per_interval`` ticks), cut at ``tick``; sums to ``end_tick - tick``."""
    p = settings.samples_per_interval
    if end_tick - tick < 1:
        raise InputError(f"nothing left to plan ({end_tick - tick} ticks)", field="horizon")
    inner = np.arange((tick // p + 1) * p, end_tick, p)
    return np.diff(np.concatenate([[tick], inner, [end_tick]])).astype(int)


FRESH_MAX_ITER = 300
"""IPOPT iterations of a re-plan from a start that is not near its optimum (``fresh``)."""

FEASIBLE = 1e-7
"""Largest constraint violation (scaled rows and bounds) of a best-effort plan that is still used."""


def min_horizon_ticks(n_joints: int, settings: ReplanSettings) -> int:
    """The shortest horizon (ticks) a re-plan can have: enough intervals that the controls (``N j``)
    outnumber the end conditions (``2 j`` joint values at rest and 3 attitude rows)."""
    return settings.samples_per_interval * math.ceil(2 + 3 / n_joints)


def fixed_time_weights(problem: ReorientationProblem) -> dict[str, float]:
    """Objective of a fixed-duration re-plan: the problem's non-time weights, else ``acceleration: 1e-6``
    (as :func:`ocp.solver.solve.solve` re-solves a time-optimal plan on the export grid)."""
    weights = {k: v for k, v in problem.objective.items() if k != "time" and v > 0}
    return weights or {"acceleration": 1e-6}


@lru_cache(maxsize=4)
def _lagrange(points: tuple[float, ...], ticks: int) -> np.ndarray:
    """Lagrange basis of the collocation points at the tick fractions ``k / ticks``, k < ticks: (ticks, d + 1)."""
    p = np.asarray(points, float)
    tau = np.arange(ticks) / ticks
    basis = np.ones((ticks, len(p)))
    for i in range(len(p)):
        for k in range(len(p)):
            if k != i:
                basis[:, i] *= (tau - p[k]) / (p[i] - p[k])
    return basis


class _ClassSolver:
    """The IPOPT solver of re-plans on ``N`` intervals, their lengths a parameter.

    ``soft``: the best-effort variant, for when the target cannot be reached any more: the three
    terminal attitude rows are kept but left free, and their squares weighted by
    :attr:`ReplanSettings.soft_weight` join the objective. The rows are linear in the final
    quaternion, so that penalty's Hessian is a constant block, added to the assembled one.
    ``fresh``: the exact variant for a start that is not near the optimum (a plan stretched to its
    deadline): IPOPT's default barrier start and :data:`FRESH_MAX_ITER` iterations.
    """

    def __init__(self, problem: ReorientationProblem, n: int, settings: ReplanSettings, soft: bool = False,
                 fresh: bool = False) -> None:
        started = time.perf_counter()
        self.transcription = make_transcription("radau", settings.degree)
        f = dynamics_function(problem)
        nx, nu = f.size1_in(0), f.size1_in(1)
        ns = self.transcription.n_stage
        sx, su = scales(problem)
        self.layout = Layout(n, ns, nx, nu, False, sx, su)
        # no separating planes: a re-plan keeps the joints' limits, not the capsules' clearance (the
        # executed motion's clearance is checked after the run, ocp.execute.track)
        pairs = capsule_pairs(problem.robot)
        interval = interval_function(problem, self.transcription, f, pairs=pairs.select(np.zeros(len(pairs), bool)))
        w = ca.MX.sym("w", self.layout.size)
        h = ca.MX.sym("h", n)
        _, zs, zc, zu = self.layout.split(w)
        states = zs * ca.DM(np.tile(sx[:, None], (1, n + 1)))
        stages = zc * ca.DM(np.tile(np.tile(sx, ns)[:, None], (1, n)))
        controls = zu * ca.DM(np.tile(su[:, None], (1, n)))
        dfc, xend, e_k, a_k, j_k, rows = interval.map(n, "serial")(states[:, :n], stages, controls, h.T)
        continuity = (states[:, 1:] - xend) / ca.DM(np.tile(sx[:, None], (1, n)))
        terminal = terminal_attitude(states[0:4, n], problem.target_quaternion)
        g = ca.vertcat(ca.vec(dfc), ca.vec(continuity), terminal, ca.vec(rows))
        n_eq = dfc.numel() + continuity.numel()
        weights = fixed_time_weights(problem)
        terms = {"energy": ca.sum2(e_k), "acceleration": ca.sum2(a_k), "jerk": ca.sum2(j_k)}
        cost = sum(weights.get(name, 0.0) * expr for name, expr in terms.items())
        self.lbg = np.zeros(g.numel())
        self.ubg = np.concatenate([np.zeros(n_eq), np.zeros(3), np.full(g.numel() - n_eq - 3, np.inf)])
        if soft:
            cost = cost + settings.soft_weight * ca.sumsqr(terminal)
            self.lbg[n_eq:n_eq + 3], self.ubg[n_eq:n_eq + 3] = -np.inf, np.inf
        extra: dict[str, Any] = {"mu_init": 1e-2 if soft else 1e-1 if fresh else settings.mu_init}
        if settings.warm_duals and not (soft or fresh):
            extra.update({key: 1e-9 for key in (
                "warm_start_bound_push", "warm_start_bound_frac", "warm_start_slack_bound_push",
                "warm_start_slack_bound_frac", "warm_start_mult_bound_push")})
            extra["warm_start_init_point"] = "yes"
        # MUMPS with its default ordering: the horizon's durations are fixed, no dense column
        iterations = settings.soft_max_iter if soft else FRESH_MAX_ITER if fresh else settings.max_iter
        opts = ipopt_options(iterations, settings.tol, False, "mumps",
                             {"mumps_pivot_order": 7, **extra})
        nlp = {"x": w, "p": h, "f": cost, "g": g}
        if settings.derivatives == "assembled":
            fixed = problem.replace(duration=1.0, objective=weights)   # the weights the assembly uses
            view = NLP(problem=fixed, transcription=self.transcription, layout=self.layout, nlp=nlp,
                       lbx=np.zeros(0), ubx=np.zeros(0), lbg=self.lbg, ubg=self.ubg, terms=ca.Function(),
                       dynamics=f, wrap_turns=np.zeros(problem.n_joints, int), build_time_s=0.0, interval=interval)
            derivs = cached_interval_derivatives(interval, settings.compile)
            assembled = assembled_options(view, interval, derivs, step_parameter=h)
            if soft:
                assembled["hess_lag"] = _with_penalty(assembled["hess_lag"], self.layout, problem.target_quaternion,
                                                      settings.soft_weight)
            opts.update(assembled)
            self.derivatives = derivs.note
        else:
            opts["expand"] = True
            self.derivatives = "CasADi AD of the expanded NLP"
        self.solver = Ipopt(f"replan{n}{'soft' if soft else 'fresh' if fresh else ''}", nlp, opts,
                            {"derivatives": self.derivatives})
        self.n_rows = (dfc.numel() // n, continuity.numel() // n, rows.numel() // n)
        self.dynamics = f
        self.build_time_s = time.perf_counter() - started


def _with_penalty(hess_lag: ca.Function, layout: Layout, target: np.ndarray, weight: float) -> ca.Function:
    """``hess_lag`` plus ``lam_f`` times the Hessian of ``weight |T q_N|^2`` (``T`` the terminal rows,
    linear in the final quaternion ``q_N``, scale 1): the constant block ``2 weight T' T``."""
    tw, tv = float(target[0]), np.asarray(target[1:], float)
    cross = np.array([[0.0, -tv[2], tv[1]], [tv[2], 0.0, -tv[0]], [-tv[1], tv[0], 0.0]])
    rows = np.column_stack([-tv, tw * np.eye(3) - cross])                      # (3, 4)
    block = 2.0 * weight * rows.T @ rows
    at = layout.n_intervals * layout.nx + np.arange(4)   # q_N in w (fixed time: no T first)
    r, c = np.triu_indices(4)
    constant = ca.DM.triplet(at[r].tolist(), at[c].tolist(), ca.DM(block[r, c]), layout.size, layout.size)
    w, p = ca.MX.sym("x", layout.size), ca.MX.sym("p", hess_lag.size1_in(1), hess_lag.size2_in(1))
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", hess_lag.size1_in(3))
    out = hess_lag(w, p, lam_f, lam_g) + lam_f * constant
    return ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(out)], ["x", "p", "lam_f", "lam_g"],
                       ["triu_hess_gamma_x_x"])


class ShrinkingHorizon:
    """Re-plans of ``problem`` to its target by the fixed end tick ``end_tick`` (module docstring).

    Parameters
    ----------
    problem : ReorientationProblem
        Robot (the model the controller believes), target, end shape, limits and objective of the
        plan being followed; acceleration control.
    end_tick : int
        Tick of the plan's end (its duration times ``settings.rate_hz``).
    settings : ReplanSettings, optional
    """

    def __init__(self, problem: ReorientationProblem, end_tick: int, settings: ReplanSettings | None = None) -> None:
        if problem.control != "acceleration":
            raise InputError("re-planning follows acceleration-controlled plans (linear rates between ticks)",
                             field="control")
        self.problem = problem
        self.end_tick = int(end_tick)
        self.settings = settings or ReplanSettings()
        self._solvers: dict[tuple[int, str], _ClassSolver] = {}
        self._last: tuple | None = None   # (interval centres (N,), w, lam_g, lam_x, class solver) of the last re-plan

    def solver(self, n: int, soft: bool = False, fresh: bool = False) -> tuple[_ClassSolver, float]:
        """The solver of ``n`` intervals (``soft``: its best-effort variant; ``fresh``: its variant for a
        start far from the optimum) and the time spent building it now (0 when it was built before)."""
        key = (n, "soft" if soft else "fresh" if fresh else "warm")
        if key in self._solvers:
            return self._solvers[key], 0.0
        built = _ClassSolver(self.problem, n, self.settings, soft, fresh)
        self._solvers[key] = built
        return built, built.build_time_s

    def prepare(self, ticks: list[int]) -> float:
        """Build the solvers of re-plans starting at ``ticks`` ahead of time; returns the seconds spent."""
        spent = 0.0
        for tick in ticks:
            if tick < self.end_tick:
                spent += self.solver(len(horizon_mesh(tick, self.end_tick, self.settings)))[1]
        return spent

    def solve(self, tick: int, quaternion: np.ndarray, theta: np.ndarray, dtheta: np.ndarray,
              current: PlanRows, exact: bool = True, fresh: bool = False) -> Replan:
        """Re-plan from the state ``(quaternion, theta, dtheta)`` at ``tick`` to the end tick.

        Parameters
        ----------
        tick : int
            Where the new plan starts (the switch tick).
        quaternion : ndarray, shape (4,)
        theta, dtheta : ndarray, shape (j,)
            The start state (measured, predicted to ``tick``). Rates beyond the speed limits and
            angles outside the ranges are clipped into them.
        current : PlanRows
            The plan being followed: the warm start.
        exact : bool
            Try to land on the target first (default); False goes to the best-effort re-plan
            directly (once the target has been out of reach, it stays so as the horizon shrinks).
        fresh : bool
            ``current`` is not near this re-plan's optimum (a plan stretched to its deadline): solve
            from it with IPOPT's default barrier start, without the last multipliers.
        """
        started = time.perf_counter()
        ticks = self.end_tick - int(tick)
        per = horizon_mesh(int(tick), self.end_tick, self.settings)
        n = len(per)
        cls, build = self.solver(n, fresh=fresh)
        rate = self.settings.rate_hz
        h = per / rate
        lim = self.problem.limits
        theta = np.clip(np.asarray(theta, float), lim.position[:, 0], lim.position[:, 1])
        dtheta = np.clip(np.asarray(dtheta, float), -lim.velocity, lim.velocity)
        q0 = normalize_quat(np.asarray(quaternion, float))
        start = self.problem.replace(initial_quaternion=q0, initial_joints=theta, initial_rates=dtheta)
        lbx, ubx = variable_bounds(start, cls.layout)
        w0 = np.clip(self._warm_start(cls, tick, h, q0, theta, dtheta, current), lbx, ubx)
        centres = tick / rate + np.concatenate([[0.0], np.cumsum(h)[:-1]]) + 0.5 * h
        args = dict(x0=w0, p=h, lbx=lbx, ubx=ubx, lbg=cls.lbg, ubg=cls.ubg)
        if self.settings.warm_duals and self._last is not None and not fresh:
            args["lam_g0"], args["lam_x0"] = self._duals(cls, centres)
        solve_started = time.perf_counter()
        status, iterations, ok = "not tried", 0, False
        if exact:
            run = cls.solver(**args)
            status, iterations, ok = run.status, run.iterations, run.success
        landed = ok
        if ok:
            self._last = (centres, run.lam_g, run.lam_x, cls)
        elif self.settings.soft_weight > 0:
            soft, more = self.solver(n, soft=True)
            build += more
            run = soft.solver(w0, lbx, ubx, soft.lbg, soft.ubg, p=h)
            status = f"best effort ({status}): {run.status}"
            iterations += run.iterations
            # any motion that keeps the dynamics and limits will do: it only needs to come closer
            violation = max(float(np.max(np.maximum(soft.lbg - run.g, run.g - soft.ubg), initial=0.0)),
                            float(np.max(np.maximum(lbx - run.x, run.x - ubx), initial=0.0)))
            ok = run.success or violation <= FEASIBLE
        solve_time = time.perf_counter() - solve_started
        rows = self._rows(cls, run.x, tick, per) if ok else None
        return Replan(rows, ok, status, iterations, n, ticks, solve_time, time.perf_counter() - started, build,
                      landed)

    def _duals(self, cls: _ClassSolver, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The last re-plan's multipliers moved onto this mesh: each interval takes the values of the old
        interval at the same time (interpolated between interval centres)."""
        old_centres, lam_g, lam_x, old = self._last
        n_old, n = old.layout.n_intervals, cls.layout.n_intervals

        def move(block: np.ndarray) -> np.ndarray:   # (rows, n_old) -> (rows, n)
            return np.array([np.interp(centres, old_centres, r) for r in block]).reshape(-1, n)

        nd, nc, nr = old.n_rows
        i = 0
        parts = []
        for height in (nd, nc):
            parts.append(move(lam_g[i:i + height * n_old].reshape(n_old, height).T).T.ravel())
            i += height * n_old
        parts.append(lam_g[i:i + 3])
        i += 3
        parts.append(move(lam_g[i:i + nr * n_old].reshape(n_old, nr).T).T.ravel())
        nx, nu, ns = cls.layout.nx, cls.layout.nu, cls.layout.n_stage
        j0 = 0
        mesh = lam_x[j0:j0 + nx * (n_old + 1)].reshape(n_old + 1, nx)
        j0 += nx * (n_old + 1)
        stages = lam_x[j0:j0 + nx * ns * n_old].reshape(n_old, nx * ns)
        j0 += nx * ns * n_old
        controls = lam_x[j0:j0 + nu * n_old].reshape(n_old, nu)
        # mesh points: the start of each new interval takes the old start's; the end the old end's
        mesh_new = np.vstack([move(mesh[:-1].T).T, mesh[-1:]])
        x_parts = [mesh_new.ravel(), move(stages.T).T.ravel(), move(controls.T).T.ravel()]
        return np.concatenate(parts), np.concatenate(x_parts)

    def _warm_start(self, cls: _ClassSolver, tick: int, h: np.ndarray, q0: np.ndarray, theta: np.ndarray,
                    dtheta: np.ndarray, current: PlanRows) -> np.ndarray:
        """The current plan on the new mesh, its joint offset to the start state blended out, its
        attitude rotated onto the start attitude."""
        layout, tau = cls.layout, cls.transcription.tau
        n, ns = layout.n_intervals, layout.n_stage
        t0 = tick / self.settings.rate_hz
        mesh = t0 + np.concatenate([[0.0], np.cumsum(h)])                          # (N + 1,)
        stage_t = (mesh[:-1, None] + tau[None, :] * h[:, None]).ravel()           # (N ns,) interval-major
        times = np.concatenate([mesh, stage_t])
        span = mesh[-1] - t0
        fade = np.clip(1.0 - (times - t0) / span, 0.0, 1.0)[:, None]
        th_ref, dth_ref = current.joints_at(np.array([t0]))
        th, dth = current.joints_at(times)
        th = th + fade * (theta - th_ref[0])
        dth = dth + fade * (dtheta - dth_ref[0])
        q_ref = current.attitude_at(np.array([t0]))[0]
        shift = quat_multiply(q0, quat_conjugate(q_ref))
        q = quat_multiply(np.broadcast_to(shift, (len(times), 4)), current.attitude_at(times))
        x = np.column_stack([q, th, dth]).T                                         # (nx, N + 1 + N ns)
        states = x[:, :n + 1]
        stages = x[:, n + 1:].reshape(layout.nx, n, ns).transpose(0, 2, 1)         # (nx, ns, N)
        rates = states[4 + self.problem.n_joints:, :]
        controls = np.diff(rates, axis=1) / h[None, :]
        return layout.pack(0.0, states, stages, controls)

    def _rows(self, cls: _ClassSolver, w: np.ndarray, tick: int, per: np.ndarray) -> PlanRows:
        """The solution at the ticks from ``tick`` to the end tick: rows exact under linear rates."""
        layout = cls.layout
        _, states, stages, controls = layout.unpack(w, 0.0)
        j = self.problem.n_joints
        rate = self.settings.rate_hz
        points = tuple(float(p) for p in cls.transcription.points)
        quats, thetas, dthetas, accs = [], [], [], []
        for i, m in enumerate(per):
            pts = np.column_stack([states[:, i], stages[:, :, i]])                  # (nx, d + 1)
            quats.append(_lagrange(points, int(m)) @ pts[0:4].T)
            s = (np.arange(m) / rate)[:, None]
            u = controls[:, i]
            thetas.append(states[4:4 + j, i] + states[4 + j:4 + 2 * j, i] * s + 0.5 * u * s ** 2)
            dthetas.append(states[4 + j:4 + 2 * j, i] + u * s)
            accs.append(np.broadcast_to(u, (int(m), j)))
        quats.append(states[0:4, -1][None, :])
        thetas.append(states[4:4 + j, -1][None, :])
        dthetas.append(states[4 + j:4 + 2 * j, -1][None, :])
        accs.append(controls[:, -1][None, :])
        return PlanRows.at_ticks(int(tick), rate, normalize_quat(np.vstack(quats)), np.vstack(thetas),
                                 np.vstack(dthetas), np.vstack(accs))
