"""The reorientation problem, declared once and handed to a transcription.

A :class:`ReorientationProblem` says *what* is wanted: turn link 1 from one attitude to another
with zero angular momentum (or a given one, conserved: a robot that falls or jumps), starting
and ending at rest in the same joint shape (or starting from a given joint state, as a re-plan
from a measured state does; or ending in a landing shape, at rest or moving), within joint
position, speed and acceleration (and optionally jerk) limits, minimising a weighted sum of
objective terms. It knows nothing of file formats (see :mod:`ocp.problem.scenario`) or of the
discretisation (see :mod:`ocp.transcription`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Mapping

import numpy as np

from ocp.errors import InputError
from ocp.model.collision import DEFAULT_MARGIN
from ocp.model.robot import Robot
from ocp.problem.deadline import Deadline
from ocp.problem.limits import Limits
from ocp.problem.limits import Pointing

__all__ = ["ReorientationProblem", "OBJECTIVE_TERMS", "ControlOrder", "BIG_ROBOT_JOINTS"]

OBJECTIVE_TERMS = ("time", "energy", "acceleration", "jerk", "attitude")
ControlOrder = Literal["acceleration", "jerk"]

BIG_ROBOT_JOINTS = 6
"""Robots with this many joints or more are *big*: an IPOPT iteration costs 0.2-2 s on them
(solo12, the astronaut), so the planner gives them fewer and cheaper solves than the small robots
its defaults were tuned on: one way round (:func:`ocp.warmstart.make_guesses`); IPOPT's adaptive
barrier, a coarser first mesh and no refinement before the controller-exact solve
(:data:`ocp.solver.mesh.BIG_COARSE_MIN`); torque rows only once a limit is broken
(:data:`ocp.transcription.nlp.BIG_TORQUE_WORKING_FRACTION`); a scaled fixed-duration regulariser."""


@dataclass(frozen=True, eq=False)
class ReorientationProblem:
    """A zero-momentum reorientation to plan.

    Attributes
    ----------
    robot : Robot
    initial_quaternion, target_quaternion : ndarray, shape (4,)
        Attitudes of link 1, unit, scalar first.
    joint_start : ndarray, shape (j,)
        Start shape (rad); the final shape equals it (modulo 2 pi on ``wrap`` joints) unless
        ``joint_end`` says otherwise.
    limits : Limits
        Position, speed, acceleration and torque limits (``inf`` where free).
    duration : float or (float, float)
        Fixed duration, or bounds ``(lo, hi)`` of a free duration (s).
    objective : mapping of str to float
        Weights of the terms ``time`` (T), ``energy`` (integral of |dtheta|^2),
        ``acceleration`` (integral of |ddtheta|^2), ``jerk`` (integral of |dddtheta|^2,
        jerk control only) and ``attitude`` (the final attitude error, ``|vec(conj(q_target) q(T))|^2
        = sin^2(error / 2)``, fixed duration only: the target becomes a wish, not a constraint; the
        best effort of a plan that cannot meet its deadline).
    control : {"acceleration", "jerk"}
        What the optimiser chooses piecewise constant: joint accelerations, or jerks (smoother
        motor commands; accelerations become states, zero at both ends).
    jerk_limit : ndarray, shape (j,), or None
        |jerk| bound with jerk control (rad/s^3).
    wrap : ndarray of bool, shape (j,)
        Continuous joints whose final angle may differ from the start by a multiple of 2 pi.
    pointing : Pointing or None
        The thesis's eta vectors, for reports and the thesis's methods.
    name : str
    initial_joints, initial_rates : ndarray, shape (j,), or None
        The joint angles (rad) and rates (rad/s) the motion starts from, when it does not start
        at rest in ``joint_start`` (a re-plan from a measured state, :mod:`ocp.execute.track`); it still
        ends at rest in ``joint_start``. None: ``joint_start`` and zero.
    collision_margin : float
        Smallest distance (m) kept between checked capsules (robots with capsules only), in the
        NLP and in verification; 0 allows touching.
    initial_momentum : ndarray, shape (3,)
        Angular momentum ``L`` about the system's CM (N m s), world frame (the frame of the
        attitudes), conserved along the motion: the joints start at rest (unless
        ``initial_rates``) and the base's initial rate follows, ``A w1 = B dtheta + R1^T L``.
        Default zero.
    joint_end : ndarray, shape (j,), or None
        The shape at the end (rad), a landing shape (modulo 2 pi on ``wrap`` joints); None:
        ``joint_start`` (:attr:`end_joints`).
    end_at_rest : bool
        Whether the joints end at rest (default); False lets them arrive moving, within their
        speed limits, as a landing leg might.
    deadline : Deadline or None
        The motion ends by ``deadline.seconds`` (a touchdown; :mod:`ocp.problem.deadline`): the
        free duration's upper bound becomes at most that (:attr:`duration_bounds`), a fixed one
        must be within it. :func:`ocp.solver.solve.solve` answers a deadline no motion can meet with
        a best-effort plan.
    """

    robot: Robot
    initial_quaternion: np.ndarray
    target_quaternion: np.ndarray
    joint_start: np.ndarray
    limits: Limits
    duration: float | tuple[float, float] = (0.1, 200.0)
    objective: Mapping[str, float] = field(default_factory=lambda: {"time": 1.0})
    control: ControlOrder = "acceleration"
    jerk_limit: np.ndarray | None = None
    wrap: np.ndarray | None = None
    pointing: Pointing | None = None
    name: str = "problem"
    initial_joints: np.ndarray | None = None
    initial_rates: np.ndarray | None = None
    collision_margin: float = DEFAULT_MARGIN
    initial_momentum: np.ndarray | None = None
    joint_end: np.ndarray | None = None
    end_at_rest: bool = True
    deadline: Deadline | None = None

    def __post_init__(self) -> None:
        """Each field group checked and normalised in turn (the order decides which error a request
        with several faults gets)."""
        j = self.robot.n_joints
        set_ = object.__setattr__  # frozen: normalise fields once, here
        set_(self, "initial_quaternion", _unit_quaternion(self.initial_quaternion, "initial_quaternion"))
        set_(self, "target_quaternion", _unit_quaternion(self.target_quaternion, "target_quaternion"))
        set_(self, "joint_start", _checked_shape(self.joint_start, j))
        _check_limits(self.limits, self.joint_start, j)
        set_(self, "duration", _checked_duration(self.duration))
        set_(self, "objective", _checked_objective(self.objective, self.control, self.is_fixed_duration))
        _check_control(self.control)
        if self.jerk_limit is not None:
            set_(self, "jerk_limit", _checked_jerk_limit(self.jerk_limit, self.control, j))
        set_(self, "wrap", _checked_wrap(self.wrap, self.limits, j))
        for name, bound in (("initial_joints", None), ("initial_rates", self.limits.velocity)):
            if getattr(self, name) is not None:
                set_(self, name, _checked_initial_state(getattr(self, name), name, bound, self.limits, j))
        set_(self, "collision_margin", _checked_margin(self.collision_margin))
        set_(self, "initial_momentum", _checked_momentum(self.initial_momentum))
        if self.joint_end is not None:
            set_(self, "joint_end", _checked_end_shape(self.joint_end, self.limits, j))
        if not isinstance(self.end_at_rest, (bool, np.bool_)):
            raise InputError(f"must be true or false (got {self.end_at_rest!r})", field="end_at_rest")
        set_(self, "end_at_rest", bool(self.end_at_rest))
        _check_deadline(self.deadline, self.duration)

    @property
    def end_joints(self) -> np.ndarray:
        """Joint angles (j,) at the end: ``joint_end``, else ``joint_start``."""
        return self.joint_start if self.joint_end is None else self.joint_end

    @property
    def returns(self) -> bool:
        """Whether the motion ends in its start shape (a closed joint path; 2 pi turns of ``wrap``
        joints aside)."""
        return self.joint_end is None or bool(np.array_equal(self.joint_end, self.joint_start))

    @property
    def drifts(self) -> bool:
        """Whether the robot has angular momentum (the base keeps turning with the joints still)."""
        return bool(np.any(self.initial_momentum != 0.0))

    def fall_fields(self) -> tuple[str, ...]:
        """The fields of a falling robot's request this problem sets away from a zero-momentum
        reorientation back to rest in its start shape: ``initial_momentum`` (non-zero), ``joint_end``
        (other than ``joint_start``), ``end_at_rest`` (false), ``deadline``."""
        return tuple(name for name, departs in (("initial_momentum", self.drifts), ("joint_end", not self.returns),
                                                ("end_at_rest", not self.end_at_rest),
                                                ("deadline", self.deadline is not None)) if departs)

    def check_zero_momentum_rest_to_rest(self, what: str, instead: str = "plan it with reorient solve",
                                         allow: tuple[str, ...] = ()) -> None:
        """Raise :class:`InputError` naming the first of :meth:`fall_fields` for a method or tool (``what``,
        e.g. ``"the sinusoid method"``) that only handles zero-momentum motions back to rest in the start
        shape, with what to do ``instead``. ``allow``: fall fields the tool handles (``("deadline",)``)."""
        departures = tuple(name for name in self.fall_fields() if name not in allow)
        if departures:
            extra = "" if "deadline" in allow else ", with no deadline"
            raise InputError(f"{what} is for zero-momentum motions back to rest in the start shape{extra}; "
                             f"this problem sets {', '.join(departures)} ({instead})", field=departures[0])

    @property
    def start_joints(self) -> np.ndarray:
        """Joint angles (j,) at the start: ``initial_joints``, else ``joint_start``."""
        return self.joint_start if self.initial_joints is None else self.initial_joints

    @property
    def start_rates(self) -> np.ndarray:
        """Joint rates (j,) at the start: ``initial_rates``, else zero."""
        return np.zeros(self.n_joints) if self.initial_rates is None else self.initial_rates

    @property
    def n_joints(self) -> int:
        return self.robot.n_joints

    @property
    def is_fixed_duration(self) -> bool:
        return isinstance(self.duration, float)

    @property
    def duration_bounds(self) -> tuple[float, float]:
        """``(lo, hi)`` of the duration (s): the fixed one twice, else the free one's bounds, ``hi`` at
        most the deadline."""
        if isinstance(self.duration, float):
            return (self.duration, self.duration)
        if self.deadline is None:
            return self.duration
        return (self.duration[0], min(self.duration[1], self.deadline.seconds))

    @property
    def turn_angle(self) -> float:
        """Angle (rad) of the rotation from the initial to the target attitude."""
        from ocp.model.rotations import attitude_error_deg
        return math.radians(float(attitude_error_deg(self.target_quaternion, self.initial_quaternion)))

    @property
    def turn_axis_world(self) -> np.ndarray:
        """Unit world axis of the rotation from the initial to the target attitude."""
        from ocp.model.rotations import turn_axis
        return turn_axis(self.initial_quaternion, self.target_quaternion)

    def replace(self, **changes) -> "ReorientationProblem":
        """A copy with some fields changed (validated again)."""
        values = {f: getattr(self, f) for f in self.__dataclass_fields__}
        values.update(changes)
        return ReorientationProblem(**values)


def _unit_quaternion(q, name: str) -> np.ndarray:
    q = np.asarray(q, float).ravel()
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-12:
        raise InputError(f"must be a quaternion [w, x, y, z] (got {q.tolist()})", field=name)
    return q / np.linalg.norm(q)


def _checked_shape(joint_start, j: int) -> np.ndarray:
    """The start shape as ``j`` finite angles (j,)."""
    start = np.asarray(joint_start, float).ravel()
    if start.shape != (j,) or not np.all(np.isfinite(start)):
        raise InputError(f"needs {j} finite angles (rad), one per joint (got {start.tolist()})",
                         field="joint_start")
    return start


def _check_limits(lim: Limits, start: np.ndarray, j: int) -> None:
    """One limit per joint, ranges with ``lo < hi`` holding the start shape, positive rate limits."""
    if (lim.position.shape != (j, 2) or lim.velocity.shape != (j,) or lim.acceleration.shape != (j,)
            or lim.torque.shape != (j,)):
        raise InputError(f"limits must have one entry per joint ({j})", field="joint_limits")
    if np.any(lim.position[:, 0] >= lim.position[:, 1]):
        raise InputError("each joint range needs lo < hi", field="joint_limits")
    outside = (start < lim.position[:, 0]) | (start > lim.position[:, 1])
    if np.any(outside):
        k = int(np.argmax(outside)) + 1
        raise InputError(f"joint {k} starts at {start[k - 1]:.4g} rad, outside its limits "
                         f"{lim.position[k - 1].tolist()}; move joint_start or widen the limits",
                         field="joint_start")
    if np.any(~(lim.velocity > 0)) or np.any(~(lim.acceleration > 0)) or np.any(~(lim.torque > 0)):
        raise InputError("speed, acceleration and torque limits must be > 0", field="joint_limits")


def _checked_duration(duration) -> float | tuple[float, float]:
    """A fixed duration as a float, or free-duration bounds as ``(lo, hi)`` floats."""
    if isinstance(duration, (int, float)):
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(f"a fixed duration must be a positive number of seconds (got {duration})",
                             field="duration")
        return float(duration)
    lo, hi = (float(v) for v in duration)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise InputError(f"duration bounds need 0 < lo < hi < inf (got [{lo}, {hi}])", field="duration")
    return (lo, hi)


def _checked_objective(objective: Mapping[str, float], control: str, fixed_duration: bool) -> dict[str, float]:
    """The objective's weights as a dict: known terms, weights >= 0, the terms the control and duration allow."""
    weights = dict(objective)
    if not weights:
        raise InputError(f"give at least one of {', '.join(OBJECTIVE_TERMS)}", field="objective")
    for key, value in weights.items():
        if key not in OBJECTIVE_TERMS:
            raise InputError(f"unknown term {key!r}; use {', '.join(OBJECTIVE_TERMS)}", field="objective")
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise InputError(f"weight of {key!r} must be a number >= 0 (got {value!r})", field="objective")
    if "jerk" in weights and control != "jerk":
        raise InputError("the jerk term needs control = \"jerk\"", field="objective")
    if fixed_duration and weights.get("time", 0.0) > 0 and len(weights) == 1:
        raise InputError("objective \"time\" needs a free duration: give duration = [lo, hi]",
                         field="objective")
    if weights.get("attitude", 0.0) > 0 and not fixed_duration:
        raise InputError("the attitude term is the error at a given time: it needs a fixed duration (duration = S)",
                         field="objective")
    return weights


def _check_control(control: str) -> None:
    if control not in ("acceleration", "jerk"):
        raise InputError(f"must be \"acceleration\" or \"jerk\" (got {control!r})", field="control")


def _checked_jerk_limit(jerk_limit, control: str, j: int) -> np.ndarray:
    """A given jerk limit as ``j`` positive values (j,), with jerk control only."""
    jl = np.broadcast_to(np.asarray(jerk_limit, float), (j,)).copy()
    if np.any(~(jl > 0)):
        raise InputError("jerk limits must be > 0 rad/s^3", field="jerk_limit")
    if control != "jerk":
        raise InputError("a jerk limit needs control = \"jerk\"", field="jerk_limit")
    return jl


def _checked_wrap(wrap, limits: Limits, j: int) -> np.ndarray:
    """The wrapping joints as ``j`` booleans (j,) (default none), none of them with position limits."""
    wrap = np.zeros(j, bool) if wrap is None else np.broadcast_to(np.asarray(wrap, bool), (j,)).copy()
    finite = np.isfinite(limits.position).any(axis=1)
    if np.any(wrap & finite):
        k = int(np.argmax(wrap & finite)) + 1
        raise InputError(f"joint {k} has position limits, so it cannot wrap by 2 pi", field="wrap")
    return wrap


def _checked_initial_state(value, name: str, bound: np.ndarray | None, lim: Limits, j: int) -> np.ndarray:
    """A measured start ``value`` of field ``name`` as ``j`` finite values (j,), within the position
    limits (``bound`` None, ``initial_joints``) or the speed limits ``bound`` (``initial_rates``)."""
    value = np.asarray(value, float).ravel()
    if value.shape != (j,) or not np.all(np.isfinite(value)):
        raise InputError(f"needs {j} finite values, one per joint (got {value.tolist()})", field=name)
    if bound is None:
        bad = (value < lim.position[:, 0]) | (value > lim.position[:, 1])
        what = "outside its position limits"
    else:
        bad = np.abs(value) > bound
        what = "above its speed limit"
    if np.any(bad):
        k = int(np.argmax(bad)) + 1
        raise InputError(f"joint {k} starts at {value[k - 1]:.6g}, {what}; clip the measured state into "
                         "the limits", field=name)
    return value


def _checked_momentum(momentum) -> np.ndarray:
    """The angular momentum as 3 finite numbers (3,) (N m s, world frame; default zero)."""
    if momentum is None:
        return np.zeros(3)
    value = np.asarray(momentum, float).ravel()
    if value.shape != (3,) or not np.all(np.isfinite(value)):
        raise InputError(f"must be 3 finite numbers [Lx, Ly, Lz] in N m s (got {value.tolist()})",
                         field="initial_momentum")
    return value + 0.0   # no -0.0


def _check_deadline(deadline, duration) -> None:
    """A deadline (a :class:`Deadline`) the duration can meet: a fixed duration within it, free bounds
    whose lower one is before it."""
    if deadline is None:
        return
    if not isinstance(deadline, Deadline):
        raise InputError(f"must be a Deadline (got {type(deadline).__name__})", field="deadline")
    if isinstance(duration, float) and duration > deadline.seconds * (1 + 1e-12):
        raise InputError(f"a fixed duration of {duration:g} s ends after the deadline ({deadline.seconds:.6g} s)",
                         field="duration")
    if not isinstance(duration, float) and duration[0] >= deadline.seconds:
        raise InputError(f"the duration's lower bound {duration[0]:g} s is not before the deadline "
                         f"({deadline.seconds:.6g} s); lower it (duration = [lo, hi])", field="duration")


def _checked_end_shape(joint_end, lim: Limits, j: int) -> np.ndarray:
    """The end shape as ``j`` finite angles (j,) within the position limits."""
    end = np.asarray(joint_end, float).ravel()
    if end.shape != (j,) or not np.all(np.isfinite(end)):
        raise InputError(f"needs {j} finite angles (rad), one per joint (got {end.tolist()})", field="joint_end")
    outside = (end < lim.position[:, 0]) | (end > lim.position[:, 1])
    if np.any(outside):
        k = int(np.argmax(outside)) + 1
        raise InputError(f"joint {k} ends at {end[k - 1]:.4g} rad, outside its limits {lim.position[k - 1].tolist()}; "
                         "move joint_end or widen the limits", field="joint_end")
    return end


def _checked_margin(margin) -> float:
    """The collision margin as a float distance >= 0 (m)."""
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"must be a distance >= 0 in m (got {margin!r}); the default is {DEFAULT_MARGIN} m",
                         field="collision_margin")
    return float(margin)
