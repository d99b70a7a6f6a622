"""The fastest gait: the periodic joint motion that turns the body fastest about an axis.

A closed joint loop, traversed once, turns the free-floating body by its *holonomy* ``H`` (a
geometric phase: the body-frame rotation accumulated over the loop, independent of where the
body started, since the zero-momentum attitude rate is left-invariant). Repeating the loop
repeats ``H``. If ``H`` is a rotation about the body axis ``u`` by ``phi``, repeating the loop
``m`` times turns the body by ``m phi`` about ``u``: a *gait*. Its mean turn rate ``phi / T_c``
is what a long reorientation about ``u`` can achieve per second.

:func:`fastest_gait` solves the periodic optimal control problem over one cycle (one phase of
:class:`ocp.transcription.phases.MultiPhaseNLP`): states ``[q, theta, dtheta]`` with ``q(0) = 1``, joint
angles and rates periodic, every speed, acceleration and position limit, free cycle time
``T_c``; maximise ``twist_u(q(T_c)) / T_c`` with the *off-axis* part of ``H`` held at zero (two
equations, ``q_v(T_c) . e_1 = q_v(T_c) . e_2 = 0`` for ``e_1, e_2`` across ``u``), so that the
repetitions turn about ``u``. Robots whose mass lies in the plane across parallel joint axes
along ``u`` only ever turn about ``u``; the two rows are then identically zero and dropped. The
cycle's phase (where on the loop it starts) is fixed by ``dtheta_1(0) = 0``.

The search is local: several seeded starts (ellipses of different size and centre, traversed
both ways), the best kept. ``angle / rate`` is therefore an *estimate* of the minimum time of a
long turn, not a bound (:mod:`ocp.solver.bound` has the certified one where it applies).

Every gait is re-simulated (one cycle, from the sampled motion, by :func:`ocp.simulate`) and
reports the re-simulated turn and off-axis angle.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import casadi as ca
import numpy as np

from ocp.errors import InputError, ReorientError
from ocp.model.dynamics import momentum_model
from ocp.solver.ipopt import phase_solver
from ocp.transcription.phases import IDENTITY, MultiPhaseNLP, Phase
from ocp.problem import ReorientationProblem
from ocp.check.reachability import planar_axis
from ocp.transcription import make_transcription

__all__ = ["GaitSettings", "Gait", "fastest_gait", "cached_gait", "check_gait_applies", "cycle_guess", "longest_cycle",
           "reverse_samples"]

Progress = Callable[[str], None]

MIN_COS_HALF_TURN = math.cos(math.pi / 4)  # the cycle's holonomy turns by at most 90 deg


@dataclass(frozen=True)
class GaitSettings:
    """How to search for the fastest gait.

    Attributes
    ----------
    intervals : int
        Mesh intervals over one cycle (Radau collocation of ``degree``).
    degree : int
    starts : int
        Seeded starts (ellipses); the best converged one is kept.
    seed : int
    max_iter : int
        IPOPT iterations per start.
    """

    intervals: int = 40
    degree: int = 3
    starts: int = 6
    seed: int = 0
    max_iter: int = 400

    def __post_init__(self) -> None:
        if not (isinstance(self.intervals, int) and self.intervals >= 8):
            raise InputError(f"must be an integer >= 8 (got {self.intervals!r})", field="intervals")
        if not (isinstance(self.starts, int) and self.starts >= 1):
            raise InputError(f"must be an integer >= 1 (got {self.starts!r})", field="starts")


@dataclass(frozen=True)
class Gait:
    """The fastest gait found about ``axis_body``.

    Attributes
    ----------
    axis_body : ndarray, shape (3,)
        Unit turn axis in the body frame (link 1) at the cycle's start.
    period : float
        Cycle time ``T_c`` (s).
    turn : float
        Turn per cycle about ``axis_body`` (rad, > 0).
    holonomy : ndarray, shape (4,)
        Body-frame rotation of one cycle (unit quaternion, scalar first), from the collocation.
    off_axis_deg : float
        Angle (deg) of the part of the holonomy not about ``axis_body``.
    axis_constrained : bool
        Whether the off-axis rows were imposed (False for planar robots, where they vanish).
    t : ndarray, shape (M,)
        One cycle sampled, ``t[0] = 0``, ``t[-1] = period``.
    theta, dtheta, ddtheta : ndarray, shape (M, j)
    quaternion : ndarray, shape (M, 4)
        Body-frame attitude along the cycle from the identity.
    resimulated : dict
        ``turn_rad`` and ``off_axis_deg`` of an independent re-simulation of the samples.
    starts : tuple of dict
        Per start: ``start``, ``status``, ``rate`` (rad/s), ``period`` (s), ``iterations``.
    elapsed_s : float
    """

    axis_body: np.ndarray
    period: float
    turn: float
    holonomy: np.ndarray
    off_axis_deg: float
    axis_constrained: bool
    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    quaternion: np.ndarray
    intervals: int = 0
    degree: int = 3
    resimulated: dict = field(default_factory=dict)
    starts: tuple = ()
    elapsed_s: float = 0.0

    @property
    def rate(self) -> float:
        """Mean turn rate about the axis (rad/s)."""
        return self.turn / self.period

    def time_estimate(self, angle: float) -> float:
        """``angle / rate`` (s): the gait estimate of the minimum time to turn ``angle`` rad."""
        return abs(angle) / self.rate

    def summary(self) -> dict:
        """JSON-ready description (no arrays but the axis and holonomy)."""
        return {"rate_rad_s": self.rate, "period_s": self.period, "turn_per_cycle_rad": self.turn,
                "turn_per_cycle_deg": math.degrees(self.turn), "axis_body": self.axis_body.tolist(),
                "holonomy": self.holonomy.tolist(), "off_axis_deg": self.off_axis_deg,
                "axis_constrained": self.axis_constrained, "intervals": self.intervals, "degree": self.degree,
                "resimulated": dict(self.resimulated), "starts": list(self.starts), "elapsed_s": self.elapsed_s}


def longest_cycle(problem: ReorientationProblem) -> float:
    """Upper bound of the cycle time searched (s): ``4 sum_k (width_k / v_k + v_k / a_k)``.

    The rate of a loop only grows when it is traversed faster, so a fast gait goes around its
    path as fast as the limits allow; a path inside the joint box (width ``2 pi`` for a free
    joint) is then done in a few box crossings at full speed. Longer cycles are not searched:
    they would be under-resolved by the cycle's mesh, whose collocation error could pass for a turn.
    """
    lim = problem.limits
    width = np.where(np.isfinite(lim.position).all(axis=1), lim.position[:, 1] - lim.position[:, 0], 2 * math.pi)
    v = np.where(np.isfinite(lim.velocity), lim.velocity, 10.0)
    a = np.where(np.isfinite(lim.acceleration), lim.acceleration, 100.0)
    return float(4.0 * np.sum(width / v + v / a))


def _perpendicular(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``u`` to an orthonormal basis."""
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def check_gait_applies(problem: ReorientationProblem, axis_body: np.ndarray) -> bool:
    """Raise :class:`InputError` when no gait can turn this robot about ``axis_body``.

    Returns whether the off-axis rows are needed (False: the robot turns about the axis only).
    """
    robot = problem.robot
    if problem.drifts:
        raise InputError("a gait is a closed joint loop that turns the body at zero angular momentum; with "
                         "initial_momentum the body drifts between cycles, so no gait applies", field="initial_momentum")
    if robot.n_joints < 2:
        raise InputError(f"{robot.name} has {robot.n_joints} joint: a closed loop of one joint angle returns "
                         "its attitude (no gait turns it); a gait needs at least 2 joints", field="robot")
    moving = [k for k in range(robot.n_joints)
              if not (np.isfinite(problem.limits.position[k]).all()
                      and problem.limits.position[k, 1] - problem.limits.position[k, 0] <= 0)]
    if len(moving) < 2:
        raise InputError("a gait needs at least 2 joints free to move", field="joint_limits")
    a = planar_axis(robot)
    if a is None:
        return True
    if np.linalg.norm(np.cross(a, axis_body)) > 1e-9:
        raise InputError(f"{robot.name} only turns about its joint axis {np.round(a, 6).tolist()} (body frame); "
                         f"no gait turns it about {np.round(axis_body, 6).tolist()}", field="target_attitude")
    return False


def _ellipse_start(problem: ReorientationProblem, rng: np.random.Generator, reverse: bool) -> tuple[np.ndarray, ...]:
    """A random ellipse ``c + a cos(w t) + b sin(w t)`` inside the limits with ``b_1 = 0`` (phase fix).

    Returns ``c, a, b`` (j,) and the period (s): the fastest the limits allow, plus 20 %.
    """
    lim = problem.limits
    j = problem.n_joints
    lo, hi = lim.position[:, 0], lim.position[:, 1]
    finite = np.isfinite(lo) & np.isfinite(hi)
    width = np.where(finite, hi - lo, 2 * math.pi)
    amp = rng.uniform(0.15, 0.45, j) * width
    centre = np.where(finite, lo + 0.5 * width, problem.joint_start) + \
        rng.uniform(-0.5, 0.5, j) * np.maximum(width - 2 * amp, 0.0)
    phase = rng.uniform(0.0, 2 * math.pi, j)
    phase[0] = 0.0
    if reverse:
        phase[1:] = -phase[1:]
    a, b = amp * np.cos(phase), amp * np.sin(phase)
    b[0] = 0.0
    r = np.hypot(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.minimum(np.where(r > 0, lim.velocity / r, np.inf), np.where(r > 0, np.sqrt(lim.acceleration / r), np.inf))
    w_max = float(np.min(w))
    period = 1.2 * 2 * math.pi / w_max if math.isfinite(w_max) else 1.0
    return centre, a, b, period


def _body_attitude(problem: ReorientationProblem, t: np.ndarray, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """Body-frame attitude (M, 4) from the identity along sampled joint motion (RK2 on the samples).

    Only a starting point for IPOPT: a midpoint rule on the given grid is plenty.
    """
    model = momentum_model(problem.robot)
    w = np.asarray(model.omega.map(len(t))(theta.T, dtheta.T)).T          # (M, 3)
    q = np.empty((len(t), 4))
    q[0] = IDENTITY
    for i in range(len(t) - 1):
        wm = 0.5 * (w[i] + w[i + 1])
        angle = np.linalg.norm(wm) * (t[i + 1] - t[i])
        axis = wm / np.linalg.norm(wm) if angle > 0 else np.array([0.0, 0.0, 1.0])
        dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
        qi = q[i]
        q[i + 1] = np.concatenate([[qi[0] * dq[0] - qi[1:] @ dq[1:]],
                                   qi[0] * dq[1:] + dq[0] * qi[1:] + np.cross(qi[1:], dq[1:])])
    return q


def cycle_guess(nlp: MultiPhaseNLP, phase: Phase, period: float, t: np.ndarray, theta: np.ndarray,
                dtheta: np.ndarray, ddtheta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """A phase's scaled block from samples ``t (M,)`` of one motion (interpolated onto its mesh)."""
    n, ns = phase.n, nlp.ns
    tau = nlp.transcription.tau
    mesh = np.linspace(0.0, period, n + 1)
    stage_t = (np.arange(n)[None, :] + tau[:, None]) * (period / n)           # (ns, n)
    mid = (np.arange(n) + 0.5) * (period / n)
    scale = t[-1] / period

    def at(times: np.ndarray) -> np.ndarray:
        s = np.clip(times * scale, 0.0, t[-1])
        cols = [np.interp(s, t, q[:, i]) for i in range(4)]
        cols += [np.interp(s, t, theta[:, i]) for i in range(theta.shape[1])]
        cols += [np.interp(s, t, dtheta[:, i]) * scale for i in range(theta.shape[1])]
        return np.array(cols)                                                 # (nx, len)

    states = at(mesh)
    stages = at(stage_t.ravel(order="F")).reshape(nlp.nx, ns, n, order="F")
    controls = np.array([np.interp(np.clip(mid * scale, 0, t[-1]), t, ddtheta[:, i]) * scale ** 2
                         for i in range(theta.shape[1])])
    return phase.pack(period, states, stages, controls, nlp.sx, nlp.su)


def _figure_eight_start(problem: ReorientationProblem, rng: np.random.Generator, reverse: bool) -> tuple[np.ndarray, ...]:
    """A random 2:1 Lissajous figure-eight ``c + a cos(w t) + b sin(2 w t)`` (one joint at the double
    frequency), with ``dtheta_1(0) = 0``; returns the samples' generator pieces like :func:`_ellipse_start`."""
    centre, a, b, period = _ellipse_start(problem, rng, reverse)
    return centre, a, b, 2.0 * period


def _start_samples(problem: ReorientationProblem, rng: np.random.Generator, k: int, samples: int):
    """Samples ``t, theta, dtheta, ddtheta`` of start ``k``: ellipses, then figure-eights, alternating
    the direction of traversal."""
    eight = k % 4 >= 2
    centre, a, b, period = (_figure_eight_start if eight else _ellipse_start)(problem, rng, reverse=bool(k % 2))
    t = np.linspace(0.0, period, samples)
    w = 2 * math.pi / period
    freq = np.ones(problem.n_joints)
    if eight:
        freq[1:] = 2.0
        a, b = np.where(freq > 1, 0.0, a), np.where(freq > 1, np.hypot(a, b), b)
    c, s = np.cos(w * t[:, None] * freq), np.sin(w * t[:, None] * freq)
    theta = centre + a * c + b * s
    dtheta = w * freq * (-a * s + b * c)
    ddtheta = -(w * freq) ** 2 * (a * c + b * s)
    return t, theta, dtheta, ddtheta


def reverse_samples(t: np.ndarray, theta: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray,
                    quaternion: np.ndarray) -> tuple[np.ndarray, ...]:
    """The same loop traversed backwards (its holonomy is the inverse): samples of the same grid."""
    from ocp.model.rotations import quat_conjugate, quat_multiply

    q = quat_multiply(np.broadcast_to(quat_conjugate(quaternion[-1]), quaternion.shape), quaternion[::-1])
    return t, theta[::-1].copy(), -dtheta[::-1], ddtheta[::-1].copy(), q


def fastest_gait(problem: ReorientationProblem, axis_body: np.ndarray | None = None,
                 settings: GaitSettings | None = None, constrain_axis: bool | None = None,
                 progress: Progress | None = None, free: "Gait | None" = None) -> Gait:
    """The fastest gait of ``problem.robot`` within ``problem.limits`` about ``axis_body``.

    Parameters
    ----------
    problem : ReorientationProblem
        Robot, limits and start shape (the starts are centred in the joint ranges, or at the
        start shape for unlimited joints); acceleration control only.
    axis_body : array_like, shape (3,), optional
        Turn axis in the body frame (default: the problem's target axis seen from its initial
        attitude).
    settings : GaitSettings, optional
    constrain_axis : bool, optional
        Hold the holonomy's off-axis part at zero. Default: whenever the robot can turn about
        other axes too. ``False`` gives the relaxation used by the gait *estimate* of
        :mod:`ocp.solver.bound`: the fastest turn-rate component about the axis, whatever else the
        cycle does. With the constraint, the unconstrained optimum is the first start.
    progress : callable, optional
        One line per start.
    free : Gait, optional
        The unconstrained optimum, when already known (the first start of a constrained search).

    Returns
    -------
    Gait
        With ``turn > 0`` (a loop found turning the other way is reversed).

    Raises
    ------
    InputError
        The robot cannot have a gait about this axis (:func:`check_gait_applies`).
    ReorientError
        No start converged to a cycle that turns the body.
    """
    from ocp.model.rotations import quat_to_matrix

    started = time.perf_counter()
    settings = settings or GaitSettings()
    say = progress or (lambda line: None)
    if problem.control != "acceleration":
        raise InputError("the gait search uses acceleration control", field="control")
    if axis_body is None:
        axis_body = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
    u = np.asarray(axis_body, float)
    u = u / np.linalg.norm(u)
    needed = check_gait_applies(problem, u)
    constrained = needed if constrain_axis is None else bool(constrain_axis and needed)
    starts: list[tuple] = []
    if constrained:  # the relaxation's optimum first: the constrained gait is often a deformation of it
        free = free or fastest_gait(problem, u, settings, constrain_axis=False, progress=progress)
        settings = replace(settings, max_iter=min(settings.max_iter, 200))  # a held axis rarely converges late
        starts.append((free.t, free.theta, free.dtheta, free.ddtheta))
    nlp, phase, solver, direction = _gait_solver(problem, u, settings, constrained)
    rng = np.random.default_rng(settings.seed)
    samples = 8 * settings.intervals + 1
    starts += [_start_samples(problem, rng, k, samples) for k in range(settings.starts)]
    best = None
    records = []
    for k, (t, theta, dtheta, ddtheta) in enumerate(starts):
        q = _body_attitude(problem, t, theta, dtheta)
        sign = 1.0 if 2.0 * math.atan2(float(q[-1, 1:] @ u), float(q[-1, 0])) >= 0 else -1.0
        w0 = nlp.pack([cycle_guess(nlp, phase, t[-1], t, theta, dtheta, ddtheta, q)])
        sol = solver(w0, parameter=sign)
        duration = nlp.phase_values(phase, sol.w)[0]
        rate = -sol.objective
        records.append({"start": k, "status": sol.status, "rate": rate, "period": duration,
                        "iterations": sol.iterations})
        say(f"gait{' (axis held)' if constrained else ''} start {k + 1}/{len(starts)}: {sol.status}, "
            f"rate {rate:.4g} rad/s, cycle {duration:.4g} s, {sol.iterations} iterations ({sol.solve_time_s:.2f} s)")
        if sol.success and rate > 1e-9 and (best is None or rate > best[0]):
            best = (rate, sol, sign)
    if best is None:
        raise ReorientError("no gait start converged to a cycle that turns the body about the axis; "
                            "try more starts (--starts) or another seed")
    return _package(problem, nlp, phase, best[1].w, best[2], u, constrained, settings, tuple(records),
                    time.perf_counter() - started)


def _gait_solver(problem: ReorientationProblem, u: np.ndarray, settings: GaitSettings, constrained: bool):
    """The periodic NLP of one cycle and its solver; the parameter is the turn direction (+-1)."""
    j = problem.n_joints
    nlp = MultiPhaseNLP(problem, make_transcription("radau", settings.degree))
    phase = nlp.add_phase("cycle", settings.intervals, (1e-3, longest_cycle(problem)))
    x0, xn = phase.states[:, 0], phase.states[:, -1]
    nlp.add_constraint((xn[4:4 + 2 * j] - x0[4:4 + 2 * j]) / ca.DM(nlp.sx[4:4 + 2 * j]))   # periodic joints
    nlp.fix_state(phase, 0, slice(4 + j, 5 + j), 0.0)                                       # phase: dtheta_1(0) = 0
    # a gait turns by less than a quarter turn per cycle (q_w >= cos 45 deg): the turn's twist angle
    # stays far from its +-180 deg wrap, and a single cycle that is itself the whole motion is not a gait
    nlp.fix_state(phase, -1, slice(0, 1), MIN_COS_HALF_TURN, 1.5)
    qn = xn[0:4]
    if constrained:
        e1, e2 = _perpendicular(u)
        nlp.add_constraint(ca.vertcat(ca.dot(qn[1:4], ca.DM(e1)), ca.dot(qn[1:4], ca.DM(e2))))
    direction = ca.MX.sym("direction")
    twist = 2.0 * ca.atan2(direction * ca.dot(qn[1:4], ca.DM(u)), qn[0])
    solver = phase_solver(nlp, -twist / phase.duration, {"ipopt.max_iter": settings.max_iter}, parameter=direction)
    return nlp, phase, solver, direction


def _package(problem, nlp: MultiPhaseNLP, phase: Phase, w: np.ndarray, sign: float, u: np.ndarray,
             constrained: bool, settings: GaitSettings, records: tuple, elapsed: float) -> Gait:
    from ocp.model.rotations import attitude_error_deg
    from ocp.check.simulate import JointMotion, simulate

    period = nlp.phase_values(phase, w)[0]
    samples = max(2, int(math.ceil(period * 1000)) + 1)
    t = np.linspace(0.0, period, samples)
    q, th, dth, ddth = nlp.sample(phase, w, t)
    if sign < 0:
        t, th, dth, ddth, q = reverse_samples(t, th, dth, ddth, q)
    hol = q[-1] / np.linalg.norm(q[-1])
    turn = 2.0 * math.atan2(float(hol[1:] @ u), float(hol[0]))

    def off_axis(h: np.ndarray, angle: float) -> float:
        return float(attitude_error_deg(h, np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * u])))

    sim = simulate(problem.robot, JointMotion.from_samples(t, th, dth), IDENTITY, t_eval=t[[0, -1]])
    qs = sim.final_quaternion
    turn_sim = 2.0 * math.atan2(float(qs[1:] @ u), float(qs[0]))
    return Gait(axis_body=u, period=period, turn=turn, holonomy=hol, off_axis_deg=off_axis(hol, turn),
                axis_constrained=constrained, t=t, theta=th, dtheta=dth, ddtheta=ddth, quaternion=q,
                intervals=phase.n, degree=settings.degree,
                resimulated={"turn_rad": turn_sim, "off_axis_deg": off_axis(qs, turn_sim)}, starts=records,
                elapsed_s=elapsed)


CACHE_VERSION = 2  # bump when the search or the Gait fields change: old cache entries are then ignored
# 2: searched with BLAS on one thread (ocp.cache); version 1 entries depend on the process that wrote them


def _cache_key(problem: ReorientationProblem, u: np.ndarray, settings: GaitSettings, constrain_axis) -> str:
    from ocp.cache import cache_key

    lim = problem.limits
    # the search ignores self-collision: a robot's gait does not depend on its capsules
    return cache_key(problem.robot.key(geometry=False), lim.position.ravel(), lim.velocity, lim.acceleration, problem.joint_start,
                     np.round(u, 12), repr((CACHE_VERSION, settings, constrain_axis)))


def _gait_bytes(gait: Gait) -> bytes:
    from ocp.cache import npz_bytes

    meta = {"period": gait.period, "turn": gait.turn, "off_axis_deg": gait.off_axis_deg,
            "axis_constrained": gait.axis_constrained, "intervals": gait.intervals, "degree": gait.degree,
            "resimulated": gait.resimulated, "starts": list(gait.starts), "elapsed_s": gait.elapsed_s}
    return npz_bytes(meta=json.dumps(meta), axis_body=gait.axis_body, holonomy=gait.holonomy, t=gait.t,
                     theta=gait.theta, dtheta=gait.dtheta, ddtheta=gait.ddtheta, quaternion=gait.quaternion)


def _gait_of(data: bytes, joints: int) -> Gait:
    """The gait of a cache entry (one of :data:`ocp.cache.DAMAGED` when it is not one for ``joints`` joints)."""
    from ocp.cache import npz_arrays

    arrays = npz_arrays(data)
    meta = json.loads(str(arrays["meta"]))
    t = arrays["t"]
    shapes = {"axis_body": (3,), "holonomy": (4,), "t": (len(t),), "quaternion": (len(t), 4),
              **{name: (len(t), joints) for name in ("theta", "dtheta", "ddtheta")}}
    if len(t) < 2 or any(arrays[name].shape != shape or arrays[name].dtype != float for name, shape in shapes.items()):
        raise ValueError("not a gait of this robot")
    return Gait(axis_body=arrays["axis_body"], period=float(meta["period"]), turn=float(meta["turn"]),
                holonomy=arrays["holonomy"], off_axis_deg=float(meta["off_axis_deg"]),
                axis_constrained=bool(meta["axis_constrained"]), t=t, theta=arrays["theta"],
                dtheta=arrays["dtheta"], ddtheta=arrays["ddtheta"], quaternion=arrays["quaternion"],
                intervals=int(meta["intervals"]), degree=int(meta["degree"]), resimulated=dict(meta["resimulated"]),
                starts=tuple(meta["starts"]), elapsed_s=float(meta["elapsed_s"]))


def cached_gait(problem: ReorientationProblem, axis_body: np.ndarray | None = None,
                settings: GaitSettings | None = None, constrain_axis: bool | None = None,
                progress: Progress | None = None, search: bool = True) -> Gait | None:
    """:func:`fastest_gait`, kept in the on-disk cache (:mod:`ocp.cache`, folder ``gaits``).

    The key is a hash of the robot's parameters, the limits, the start shape, the axis and the
    settings. A cached gait is only ever a warm start or an estimate: every plan built on it is
    verified by re-simulation as usual. Delete the ``gaits`` folder of the cache to search again.
    ``search=False``: None instead of a new search when the gait is not cached. A new search is
    used as read back from its entry; a gait read from the cache has ``elapsed_s = 0``.
    """
    from ocp.cache import cached
    from ocp.model.rotations import quat_to_matrix

    settings = settings or GaitSettings()
    if axis_body is None:
        axis_body = quat_to_matrix(problem.initial_quaternion).T @ problem.turn_axis_world
    u = np.asarray(axis_body, float) / np.linalg.norm(axis_body)
    gait, computed = cached("gaits", _cache_key(problem, u, settings, constrain_axis), ".npz",
                            lambda: fastest_gait(problem, u, settings, constrain_axis, progress), _gait_bytes,
                            lambda data: _gait_of(data, problem.n_joints), search)
    return gait if gait is None or computed else replace(gait, elapsed_s=0.0)
