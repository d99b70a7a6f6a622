"""Independent re-simulation of the base attitude under a prescribed joint motion.

This is the check every trajectory is verified with: it integrates
``dq/dt = 1/2 q (x) [0, w1(theta, dtheta)]`` (``w1(theta, dtheta, R1^T L)`` for a robot with angular
momentum ``L``) at tight tolerances (scipy's DOP853, or CasADi's
CVODES for sampled motions), where the joint motion is a callable or a piecewise polynomial
through samples, read the way a controller reads them (:class:`JointMotion`): rates linear between
samples (a velocity-controlled motor), a C1 cubic Hermite through angles and rates, or a C2
quintic Hermite through angles, rates and accelerations. It shares the momentum map with the
planner but nothing of its discretisation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import casadi as ca
import numpy as np

from ocp.model.dynamics import momentum_model
from ocp.errors import InputError
from ocp.model.robot import Robot
from ocp.problem.limits import Pointing
from ocp.model.rotations import euler_xyz_from_quat, normalize_quat, quat_to_matrix

__all__ = ["JointMotion", "Simulation", "simulate", "Pointing", "eta_series", "hermite_coefficients", "INTERPOLATIONS"]

INTERPOLATIONS = ("linear", "cubic", "quintic")
"""How a controller reads exported samples between them (:meth:`JointMotion.from_interpolation`)."""

MotionFunc = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class JointMotion:
    """A joint trajectory on ``[t0, t1]``: ``motion(t) -> (theta (j,), dtheta (j,))``.

    Build it with :meth:`from_samples` (C1 cubic Hermite through sampled angles and rates, or a
    C2 cubic spline when no rates are given), :meth:`from_linear_rates`, :meth:`from_quintic`,
    :meth:`from_interpolation` (one of :data:`INTERPOLATIONS` by name) or :meth:`from_callable`.
    ``knots`` lists the sample times, where the motion may be only C1: the integrator restarts
    there so that its error control is not fooled by a jump in a higher derivative.
    ``coefficients`` (K, N-1, j) holds the polynomial pieces (degree K - 1: 4 for cubics, 6 for
    quintics) in powers of ``t - knots[k]``, highest first (scipy's ``PPoly.c``), so that the
    simulator can evaluate them inside one compiled call.
    """

    t0: float
    t1: float
    func: MotionFunc = field(repr=False)
    knots: np.ndarray | None = field(default=None, repr=False)
    coefficients: np.ndarray | None = field(default=None, repr=False)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.func(t)

    @classmethod
    def from_callable(cls, func: MotionFunc, t_span: tuple[float, float]) -> "JointMotion":
        t0, t1 = (float(v) for v in t_span)
        if not t1 > t0:
            raise InputError(f"t_span must satisfy t0 < t1 (got {t_span})")
        return cls(t0, t1, func)

    @classmethod
    def from_samples(cls, t, theta, dtheta=None) -> "JointMotion":
        """Interpolate samples ``t (N,)``, ``theta (N, j)`` and optionally ``dtheta (N, j)``."""
        t = np.asarray(t, float)
        theta = np.asarray(theta, float).reshape(len(t), -1)
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise InputError("sample times must be strictly increasing, with at least 2 samples")
        if dtheta is None:
            from scipy.interpolate import CubicSpline  # here: the verified paths always give rates
            coef = np.asarray(CubicSpline(t, theta, axis=0).c)
        else:
            coef = hermite_coefficients(t, theta, np.asarray(dtheta, float).reshape(theta.shape))
        return cls(float(t[0]), float(t[-1]), _piecewise(t, coef), knots=t, coefficients=coef)

    @classmethod
    def from_linear_rates(cls, t, dtheta, theta0) -> "JointMotion":
        """What a velocity-controlled joint does with these samples: rates linear in between.

        ``dtheta (N, j)`` is interpolated linearly between the sample times ``t (N,)`` and the
        angles are its integral from ``theta0 (j,)`` (piecewise quadratic, C1).
        """
        t = np.asarray(t, float)
        rates = np.asarray(dtheta, float).reshape(len(t), -1)
        h = np.diff(t)[:, None]
        acc = np.diff(rates, axis=0) / h
        start = np.vstack([np.asarray(theta0, float), np.asarray(theta0, float) +
                           np.cumsum(rates[:-1] * h + 0.5 * acc * h ** 2, axis=0)])[:-1]
        coef = np.stack([np.zeros_like(acc), 0.5 * acc, rates[:-1], start])  # (4, N-1, j)
        return cls(float(t[0]), float(t[-1]), _piecewise(t, coef), knots=t, coefficients=coef)


    @classmethod
    def from_quintic(cls, t, theta, dtheta, ddtheta) -> "JointMotion":
        """C2 quintic Hermite through sampled angles, rates and accelerations, each (N, j).

        On ``[t_k, t_k + h]`` the piece matches ``theta, dtheta, ddtheta`` at both ends; with
        ``D = theta_1 - theta_0 - h dtheta_0 - h^2 ddtheta_0 / 2``, ``V = dtheta_1 - dtheta_0 - h ddtheta_0``
        and ``A = ddtheta_1 - ddtheta_0`` its top coefficients are ``(20 D - 8 h V + h^2 A) / (2 h^3)``,
        ``(-30 D + 14 h V - 2 h^2 A) / (2 h^4)`` and ``(12 D - 6 h V + h^2 A) / (2 h^5)``. It reproduces any
        polynomial of degree <= 5, so a jerk-controlled plan (cubic angles) sampled on a mesh aligned with
        the samples is replayed exactly.
        """
        t = np.asarray(t, float)
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise InputError("sample times must be strictly increasing, with at least 2 samples")
        th, dth, ddth = (np.asarray(v, float).reshape(len(t), -1) for v in (theta, dtheta, ddtheta))
        h = np.diff(t)[:, None]
        d = th[1:] - th[:-1] - h * dth[:-1] - 0.5 * h ** 2 * ddth[:-1]
        v = dth[1:] - dth[:-1] - h * ddth[:-1]
        a = ddth[1:] - ddth[:-1]
        c3 = (20 * d - 8 * h * v + h ** 2 * a) / (2 * h ** 3)
        c4 = (-30 * d + 14 * h * v - 2 * h ** 2 * a) / (2 * h ** 4)
        c5 = (12 * d - 6 * h * v + h ** 2 * a) / (2 * h ** 5)
        coef = np.stack([c5, c4, c3, 0.5 * ddth[:-1], dth[:-1], th[:-1]])  # (6, N-1, j)
        return cls(float(t[0]), float(t[-1]), _piecewise(t, coef), knots=t, coefficients=coef)

    @classmethod
    def from_interpolation(cls, interpolation: str, t, theta, dtheta, ddtheta=None) -> "JointMotion":
        """The motion a controller makes of exported samples (N,), (N, j) under ``interpolation``.

        ``linear``: rates linear between samples, angles their integral from ``theta[0]``
        (:meth:`from_linear_rates`); ``cubic``: C1 Hermite through angles and rates
        (:meth:`from_samples`); ``quintic``: C2 Hermite through angles, rates and accelerations
        (:meth:`from_quintic`, needs ``ddtheta``).
        """
        if interpolation == "linear":
            return cls.from_linear_rates(t, dtheta, np.asarray(theta, float).reshape(len(np.ravel(t)), -1)[0])
        if interpolation == "cubic":
            return cls.from_samples(t, theta, dtheta)
        if interpolation == "quintic":
            if ddtheta is None:
                raise InputError("quintic interpolation needs the accelerations", field="interpolation")
            return cls.from_quintic(t, theta, dtheta, ddtheta)
        raise InputError(f"must be one of {', '.join(INTERPOLATIONS)} (got {interpolation!r})", field="interpolation")


def hermite_coefficients(t: np.ndarray, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """Cubic Hermite pieces through ``theta, dtheta (N, j)`` at ``t (N,)``: (4, N-1, j), highest power
    first, in powers of ``t - t_k`` (scipy's ``CubicHermiteSpline(...).c``)."""
    h = np.diff(t)[:, None]
    slope = np.diff(theta, axis=0) / h
    d0, d1 = dtheta[:-1], dtheta[1:]
    c2 = (3.0 * slope - 2.0 * d0 - d1) / h
    c3 = (d0 + d1 - 2.0 * slope) / h ** 2
    return np.stack([c3, c2, d0, theta[:-1]])


def _piecewise(knots: np.ndarray, coef: np.ndarray) -> MotionFunc:
    """``s -> (p(s), p'(s))`` of the polynomial pieces ``coef (d+1, N-1, j)`` (highest power first) on
    ``knots (N,)``, for scalar or (M,) ``s``: Horner's rule for the value and the derivative together."""
    degree = coef.shape[0] - 1

    def evaluate(s):
        s_arr = np.asarray(s, float)
        k = np.clip(np.searchsorted(knots, s_arr, side="right") - 1, 0, len(knots) - 2)
        x = (s_arr - knots[k])[..., None]
        value = coef[0][k]
        slope = np.zeros_like(value)
        for i in range(1, degree + 1):
            slope = slope * x + value
            value = value * x + coef[i][k]
        return value, slope
    return evaluate


@dataclass(frozen=True)
class Simulation:
    """Output of :func:`simulate`; every array has the time grid as its first axis.

    Attributes
    ----------
    t : (N,)
    quaternion : (N, 4), attitude of link 1, scalar first
    euler_xyz : (N, 3), unwrapped ``[phi, rho, psi]`` (rad)
    theta, dtheta : (N, j)
    omega_world : (N, 3), base angular velocity in the world frame
    angular_momentum, linear_momentum : (N, 3), world frame, summed from the link velocities
    eta : (N,) or None, the thesis's potential when pointing vectors were given
    nfev : int, right-hand-side evaluations (-1 when CVODES did not report them)
    """

    t: np.ndarray
    quaternion: np.ndarray
    euler_xyz: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    omega_world: np.ndarray
    angular_momentum: np.ndarray
    linear_momentum: np.ndarray
    eta: np.ndarray | None
    nfev: int

    @property
    def final_quaternion(self) -> np.ndarray:
        return self.quaternion[-1]


@lru_cache(maxsize=32)
def _piece_rhs(robot: Robot, order: int = 4, momentum: bool = False) -> ca.Function:
    """``dq/dt`` with the joint motion one polynomial piece: (q[4], s, coef[order j]) -> (4,), and
    ``L[3]`` (the angular momentum, world frame) after ``coef`` with ``momentum``.

    ``coef`` is the (j, order) block of one piece, row per joint, highest power first (degree
    ``order - 1``).
    """
    model = momentum_model(robot)
    j = robot.n_joints
    q = ca.SX.sym("q", 4)
    s = ca.SX.sym("s")
    c = ca.reshape(ca.SX.sym("c", order * j), order, j)  # column per joint
    theta, dtheta = c[0, :], (order - 1) * c[0, :]
    for i in range(1, order):  # Horner
        theta = theta * s + c[i, :]
        if i < order - 1:
            dtheta = dtheta * s + (order - 1 - i) * c[i, :]
    if momentum:
        big_l = ca.SX.sym("L", 3)
        return ca.Function("piece_rhs", [q, s, ca.vec(c), big_l], [model.qdot_momentum(q, theta.T, dtheta.T, big_l)])
    return ca.Function("piece_rhs", [q, s, ca.vec(c)], [model.qdot(q, theta.T, dtheta.T)])


def _integrate_dop853(robot: Robot, motion: JointMotion, q0: np.ndarray, t0: float, t1: float,
                      t_eval: np.ndarray, rtol: float, atol: float,
                      momentum: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """scipy DOP853, restarted at the motion's knots. Returns (N, 4) attitudes and nfev."""
    model = momentum_model(robot)
    drifts = momentum is not None
    order = motion.coefficients.shape[0] if motion.coefficients is not None else None
    piece = _piece_rhs(robot, order, drifts) if order is not None else None
    piece_rhs = piece if piece is None or not drifts else (lambda q, s, c: piece(q, s, c, momentum))

    def rhs(t: float, q: np.ndarray) -> np.ndarray:
        theta, dtheta = motion(t)
        if drifts:
            return np.asarray(model.qdot_momentum(q, theta, dtheta, momentum)).ravel()
        return np.asarray(model.qdot(q, theta, dtheta)).ravel()

    from scipy.integrate import solve_ivp  # here: the sampled motions of verification use CVODES, not this

    edges = np.array([t0, t1]) if motion.knots is None else \
        np.unique(np.concatenate([[t0, t1], motion.knots[(motion.knots > t0) & (motion.knots < t1)]]))
    q_out = np.empty((len(t_eval), 4))
    q = q0
    nfev = 0
    for a, b in zip(edges[:-1], edges[1:]):
        last = b == edges[-1]
        inside = (t_eval >= a) & ((t_eval <= b) if last else (t_eval < b))
        fun = rhs
        if piece_rhs is not None:
            k = int(np.clip(np.searchsorted(motion.knots, a, side="right") - 1, 0, len(motion.knots) - 2))
            coef, origin = motion.coefficients[:, k, :].T.ravel(), motion.knots[k]
            fun = lambda t, q, c=coef, o=origin: np.asarray(piece_rhs(q, t - o, c)).ravel()  # noqa: E731
        sol = solve_ivp(fun, (a, b), q, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"attitude integration failed on [{a}, {b}]: {sol.message}")
        nfev += sol.nfev
        if np.any(inside):
            q_out[inside] = sol.sol(t_eval[inside]).T
        q = sol.y[:, -1]
    return q_out, nfev


@lru_cache(maxsize=32)
def _piece_integrator(robot: Robot, rtol: float, atol: float, order: int = 4, momentum: bool = False) -> ca.Function:
    """CVODES over one polynomial piece: (q0[4], [coef (order j); h]) -> q(h), time scaled to [0, 1]; with
    ``momentum``, the parameters end with ``L[3]`` (world frame)."""
    rhs = _piece_rhs(robot, order, momentum)
    j = robot.n_joints
    q = ca.SX.sym("q", 4)
    s = ca.SX.sym("s")
    c = ca.SX.sym("c", order * j)
    h = ca.SX.sym("h")
    if momentum:
        big_l = ca.SX.sym("L", 3)
        p, ode = ca.vertcat(c, h, big_l), h * rhs(q, h * s, c, big_l)
    else:
        p, ode = ca.vertcat(c, h), h * rhs(q, h * s, c)
    f = ca.integrator("piece", "cvodes", {"x": q, "t": s, "p": p, "ode": ode},
                      0.0, 1.0, {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams",
                                 "max_num_steps": 100000})
    return ca.Function("piece_step", [q, p], [f(x0=q, p=p)["xf"]])


def _integrate_pieces_cvodes(robot: Robot, motion: JointMotion, q0: np.ndarray, t0: float, t1: float,
                             t_eval: np.ndarray, rtol: float, atol: float,
                             momentum: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """CVODES chained over the polynomial pieces (one compiled call), then to each output time."""
    knots = motion.knots
    if t0 != knots[0] or t1 != knots[-1]:
        raise InputError("simulate: a sampled motion is integrated over its own span only")
    drifts = momentum is not None
    step = _piece_integrator(robot, rtol, atol, motion.coefficients.shape[0], drifts)
    n_pieces = len(knots) - 1
    coef = np.transpose(motion.coefficients, (1, 2, 0)).reshape(n_pieces, -1)  # (pieces, order j)

    def parameters(rows: np.ndarray, spans: np.ndarray) -> np.ndarray:
        """The pieces' integrator parameters (np, M): coefficients, span (and the momentum)."""
        columns = [rows, spans] + ([np.tile(momentum, (len(spans), 1))] if drifts else [])
        return np.column_stack(columns).T

    params = parameters(coef, np.diff(knots))
    at_knots = np.asarray(step.mapaccum(n_pieces)(ca.DM(q0), params)).T  # q at knots[1:]
    at_knots = np.vstack([q0, at_knots])
    piece = np.clip(np.searchsorted(knots, t_eval, side="right") - 1, 0, n_pieces - 1)
    offset = t_eval - knots[piece]
    q_out = at_knots[piece].copy()
    partial = offset > 1e-15 * max(1.0, abs(t1))
    if np.any(partial):
        idx = np.flatnonzero(partial)
        p = parameters(coef[piece[idx]], offset[idx])
        q_out[idx] = np.asarray(step.map(len(idx))(at_knots[piece[idx]].T, p)).T
    return q_out, -1


def eta_series(robot: Robot, quaternion: np.ndarray, theta: np.ndarray, pointing: Pointing) -> np.ndarray:
    """The thesis's potential eta (eq. 2.4) along a trajectory: (N, 4), (N, j) -> (N,)."""
    model = momentum_model(robot)
    beta = euler_xyz_from_quat(quaternion, unwrap=False)
    f = model.eta.map(len(beta))
    return np.asarray(f(beta.T, np.atleast_2d(theta).T, np.tile(pointing.body.T, len(beta)),
                        np.tile(pointing.target.T, len(beta)))).ravel()


def simulate(robot: Robot, motion: JointMotion | MotionFunc, initial_attitude,
             t_span: tuple[float, float] | None = None, t_eval=None,
             pointing: Pointing | None = None, rtol: float = 1e-11, atol: float = 1e-12,
             method: str = "auto", momentum=None) -> Simulation:
    """Integrate the base attitude of ``robot`` under a prescribed joint motion.

    Parameters
    ----------
    robot : Robot
    motion : JointMotion or callable
        ``motion(t) -> (theta (j,), dtheta (j,))``; a plain callable needs ``t_span``.
    initial_attitude : array_like, shape (4,)
        Unit quaternion ``[w, x, y, z]`` of link 1 at the start.
    t_span : (float, float), optional
        Defaults to the motion's own span.
    t_eval : array_like, shape (N,), optional
        Output times (default: 501 points over the span).
    pointing : Pointing, optional
        When given, eta (eq. 2.4) is reported along the trajectory.
    rtol, atol : float
        Integrator tolerances (defaults 1e-11 / 1e-12).
    method : {"auto", "dop853", "cvodes"}
        ``dop853``: scipy's ``solve_ivp`` (restarted at every sample of a sampled motion);
        ``cvodes``: CasADi's CVODES (Adams), all pieces of a sampled motion chained in one
        compiled call, about ten times faster; ``auto``: cvodes for sampled motions (dop853
        when CVODES gives up on a piece), dop853 for callables.
    momentum : array_like, shape (3,), optional
        Angular momentum ``L`` about the CM (N m s), world frame, conserved: the base turns at
        ``w1 = A^-1 (B dtheta + R1^T L)``. Default zero (``A w1 = B dtheta``).

    Returns
    -------
    Simulation
    """
    if not isinstance(motion, JointMotion):
        if t_span is None:
            raise InputError("simulate: a callable motion needs t_span=(t0, t1)")
        motion = JointMotion.from_callable(motion, t_span)
    t0, t1 = (motion.t0, motion.t1) if t_span is None else (float(t_span[0]), float(t_span[1]))
    q0 = np.asarray(initial_attitude, float).ravel()
    if q0.shape != (4,) or not np.all(np.isfinite(q0)) or abs(np.linalg.norm(q0) - 1.0) > 1e-6:
        raise InputError(f"initial_attitude must be a unit quaternion [w, x, y, z] (got {q0.tolist()})")
    t_eval = np.linspace(t0, t1, 501) if t_eval is None else np.asarray(t_eval, float)
    if method not in ("auto", "dop853", "cvodes"):
        raise InputError(f"simulate: method must be auto, dop853 or cvodes (got {method!r})")
    if method == "cvodes" and motion.coefficients is None:
        raise InputError("simulate: method 'cvodes' needs a sampled motion (JointMotion.from_samples)")
    if momentum is not None:
        momentum = np.asarray(momentum, float).ravel()
        if momentum.shape != (3,) or not np.all(np.isfinite(momentum)):
            raise InputError(f"simulate: momentum must be 3 finite numbers (got {momentum.tolist()})",
                             field="initial_momentum")
        if not np.any(momentum != 0.0):
            momentum = None   # zero momentum: the zero-momentum map, as computed before momentum existed
    use_cvodes = motion.coefficients is not None and method in ("auto", "cvodes")
    if use_cvodes:
        try:
            q_out, nfev = _integrate_pieces_cvodes(robot, motion, q0, t0, t1, t_eval, rtol, atol, momentum)
        except RuntimeError:
            # CVODES gives up on a piece (its step budget, e.g. on a wild multi-start candidate):
            # ``auto`` then takes the other integrator at the same tolerances
            if method == "cvodes":
                raise
            use_cvodes = False
    if not use_cvodes:
        q_out, nfev = _integrate_dop853(robot, motion, q0, t0, t1, t_eval, rtol, atol, momentum)
    q_out = normalize_quat(q_out)

    if motion.coefficients is not None:  # splines evaluate whole arrays at once
        theta, dtheta = (np.asarray(v).reshape(len(t_eval), -1) for v in motion(t_eval))
    else:
        samples = [motion(t) for t in t_eval]
        theta = np.array([s[0] for s in samples]).reshape(len(t_eval), -1)
        dtheta = np.array([s[1] for s in samples]).reshape(len(t_eval), -1)
    n = len(t_eval)
    model = momentum_model(robot)
    rot = quat_to_matrix(q_out)
    if momentum is None:
        w_body = np.asarray(model.omega.map(n)(theta.T, dtheta.T)).T
    else:
        w_body = np.asarray(model.omega_momentum.map(n)(theta.T, dtheta.T, np.einsum("nji,j->ni", rot, momentum).T)).T
    # the momenta summed from the link velocities: an independent route to the map's h
    h_body, p_body = (np.asarray(v).T for v in model.momentum.map(n)(theta.T, dtheta.T, w_body.T))
    world = lambda v: np.einsum("nij,nj->ni", rot, v)  # noqa: E731 - tiny local helper
    eta = eta_series(robot, q_out, theta, pointing) if pointing is not None else None
    return Simulation(t=t_eval, quaternion=q_out, euler_xyz=euler_xyz_from_quat(q_out), theta=theta,
                      dtheta=dtheta, omega_world=world(w_body), angular_momentum=world(h_body),
                      linear_momentum=world(p_body), eta=eta, nfev=nfev)
