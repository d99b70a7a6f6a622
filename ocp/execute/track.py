"""Closed-loop execution of a plan: a simulated plant, a controller at the export rate, re-plans.

``reorient track PLAN_DIR`` plays a plan on a plant that is simulated finely, under a controller
that ticks at the plan's export rate (125 Hz by default) and re-plans now and then:

* **The controller** holds a plan as rows at its ticks (:class:`ocp.execute.replan.PlanRows`, consistent
  under linear rate interpolation: what the planner exports by default). Between two ticks it
  interpolates the rates linearly, as a velocity-controlled motor does.
* **Re-plans.** Every ``P = round(rate / replan_hz)`` ticks it measures the plant (the attitude
  with noise, the joint angles and rates exactly: encoders), predicts the state at the tick where
  the new plan can take over (``delay`` later, below), and re-plans from there over the remaining
  time: same end time and target, fixed duration, the start state that measured one
  (:class:`ocp.execute.replan.ShrinkingHorizon`, warm-started from the plan being followed).
  Re-planning stops when less than ``min_horizon_s`` would remain after the switch (a few ticks
  near rest cannot turn the body).
* **Keeping the plan.** A re-plan is taken only when it comes out and its end attitude, predicted
  from the state expected at the switch under the controller's model (its rows' rates integrated
  by the independent simulator), is no further from the target than the predicted end of simply
  continuing the plan being followed. Otherwise the controller keeps following the plan, and the
  run says why (``kept_plan`` in ``replans.csv``, counted in the summary). On the nominal plant the
  prediction is what happens, so the closed loop ends no further from the target than the open
  loop (to the simulator's tolerance): a best-effort re-plan that misses by more than the plan
  would, or a plan the re-plans cannot land (a baseline's, which does not end in its start
  shape), is followed as it is.
* **Collisions.** The re-plans carry no separating planes (on a tree they would be most of the
  re-plan's variables): a re-plan that would bring two capsules within the problem's margin is not
  taken (the plan is kept, and ``kept_plan`` says why), and the executed motion's clearance on the
  plant's robot is checked after the run (``TrackResult.clearance``; below the margin the run fails).
  Measured on planar3 turning 60 deg with capsules on links 1 and 3: without that check the
  re-plans of the plan that keeps 5 mm folded the links through each other (-19 mm) on the nominal
  plant itself.
* **Delay** ``d`` (s): the time from a measurement to the moment the new plan reaches the joints
  (sensing, solving, sending), rounded up to whole ticks and shorter than ``1 / replan_hz``. The
  controller keeps following the current plan meanwhile, and plans from the state it predicts at
  the switch tick: the measured joint state moved on by the current plan's commands, and the
  attitude integrated along that motion with the nominal model (the model error over ``d`` is
  what remains). The re-plan's own computing time is measured (``replan_s``), not simulated: it
  fits when it is below ``d`` and the re-plan period.
* **Noise** ``noise_deg``: each measured attitude is the true one turned by a rotation vector whose
  three components are Gaussian with that standard deviation (body frame); the joint encoders are
  exact.

Plants:

* ``nominal``: our model. The joints follow the commanded rates exactly (ideal velocity-controlled
  motors) and the base turns as the zero-momentum dynamics say, integrated by the independent
  simulator (:func:`ocp.check.simulate.simulate`, rtol 1e-11) at every tick.
* ``perturbed``: the same on a robot with seeded random errors (:func:`ocp.model.perturb.perturbed_robot`):
  every link's mass and inertia scaled by factors uniform in ``[1 - e, 1 + e]`` (``e = perturb``)
  and, with ``cm_error = c > 0``, its CM moved by up to ``c`` of the link's size along each axis.
  The controller and the re-planner keep the nominal model.
* ``mujoco`` (optional extra ``reorient[mujoco]``): the robot converted to MJCF
  (:mod:`ocp.model.mjcf`), gravity and contacts off, stepped by MuJoCo at ``timestep_s``; each
  joint is driven by a PD servo of natural frequency ``bandwidth_hz`` (critically damped; its
  gains are the joint's effective inertia, the diagonal of the base-free joint-space inertia at
  the start shape, times ``w^2`` and ``2 w``) around the rows' angles and rates, plus the rows'
  joint torques (the plan's zero-momentum inverse dynamics) as feed-forward, held over each tick.
  After the plan's end the servos hold the final shape for ``settle_s``, and the final attitude
  is taken then.

The same plant (same robot, same noise draws) is also run open loop, following the original plan
without re-plans, so that every run reports what the re-plans bought.

What re-plans can and cannot do. A re-plan lands the *model's* prediction on the target; the
plant then drifts from it by the model error times the body's turn until the next re-plan, and
after the last one the drift stays. A time-optimal flip turns most at its end (planar3-flip: 21 deg
in its last 0.1 s), where the joints run home at their limits and a re-plan has no room left
(measured: 0.01 deg cannot be corrected 0.4 s before the end), so the error at the plan's end
time stays a few tenths of a degree with 5 % model errors. ``corrections`` (off by default, the
end time is kept) then plans a correction manoeuvre from the measured attitude at rest
(:func:`ocp.solver.solve.solve`, a minimum-time plan, exported like any other) and plays it; again while
the error is above ``correct_above_deg``. A correction swings the body far more than it turns it,
and re-planning on those swings with the wrong model makes it worse (measured: a 0.6 deg correction
played open loop ends 0.025 deg off, re-planned 0.3 deg), so corrections are played open loop:
their error is the model error times their small net turn.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ocp.errors import InputError, ReorientError
from ocp.model.collision import ClearanceReport, capsule_pairs, min_clearance
from ocp.model.inverse_dynamics import joint_torques
from ocp.model.perturb import perturbed_robot
from ocp.model.robot import Robot
from ocp.model.rotations import attitude_error_deg, normalize_quat, quat_conjugate, quat_from_rotvec, quat_multiply
from ocp.problem import ReorientationProblem
from ocp.execute.estimate import InertiaEstimate
from ocp.execute.replan import PlanRows, Replan, ReplanSettings, ShrinkingHorizon, min_horizon_ticks
from ocp.plan.trajectory import Trajectory
from ocp.check.simulate import JointMotion, simulate

__all__ = ["PLANTS", "TrackSettings", "TrackResult", "track", "track_plan", "plan_rows", "read_plan",
           "write_track", "replan_schedule", "shared_horizon"]

PLANTS = ("nominal", "perturbed", "mujoco")
CORRECTION_MAX_ITER = 300
"""IPOPT iterations a correction plan may take: tiny turns about weakly controllable axes (a nearly
planar robot's tilt) can take thousands; the correction is then given up."""
Progress = Callable[[str], None]


@dataclass(frozen=True)
class TrackSettings:
    """How a plan is executed (module docstring).

    Attributes
    ----------
    plant : {"nominal", "perturbed", "mujoco"}
    perturb : float
        Relative model error ``e`` of the ``perturbed`` plant's masses and inertias (0.05: +-5 %).
    cm_error : float
        Its CM offsets, a fraction of each link's size (default 0: masses and inertias only; CM errors
        are an explicit extra, as ``reorient track --cm-error``).
    delay_s : float
        Measurement-to-actuation delay of a re-plan (s).
    noise_deg : float
        Standard deviation of each component of the attitude measurement error (deg).
    replan_hz : float
        Re-plans per second; 0 runs open loop.
    seed : int
        Seed of the plant's model errors and of the measurement noise.
    min_horizon_s : float
        No re-plan leaves less than this to the end (s).
    bandwidth_hz, timestep_s, settle_s : float
        The ``mujoco`` plant's servo bandwidth, MuJoCo step and settling time after the end.
    replan : ReplanSettings or None
        How re-plans are solved (default: at the plan's rate and mesh).
    corrections : int
        Correction manoeuvres allowed after the plan's end (default 0: the plan's end time is kept).
    correct_above_deg : float
        A correction is made while the measured error is above this (deg).
    sticky : bool
        Once a re-plan could not land on the target, later (shorter) ones go for the closest plan
        directly.
    estimate : bool
        Fit the links' mass and inertia factors to the measured turns between re-plans
        (:class:`ocp.execute.estimate.InertiaEstimate`), predict with the fitted robot and aim the
        re-plans so that it lands on the target (default); False: the nominal model throughout.
    model_uncertainty : float
        The estimate's prior: the factors are believed within ``1 +- model_uncertainty`` (default
        0.05, as the ``perturbed`` plant's default errors; the plant's own draw is not used).
    """

    plant: str = "nominal"
    perturb: float = 0.05
    cm_error: float = 0.0
    delay_s: float = 0.0
    noise_deg: float = 0.0
    replan_hz: float = 10.0
    seed: int = 0
    min_horizon_s: float = 0.05
    bandwidth_hz: float = 20.0
    timestep_s: float = 1e-3
    settle_s: float = 0.25
    replan: ReplanSettings | None = None
    corrections: int = 0
    correct_above_deg: float = 0.01
    sticky: bool = True
    estimate: bool = True
    model_uncertainty: float = 0.05

    def __post_init__(self) -> None:
        if self.plant not in PLANTS:
            raise InputError(f"must be one of {', '.join(PLANTS)} (got {self.plant!r})", field="plant")
        checks = (("perturb", self.perturb, 0.0, 1.0), ("cm_error", self.cm_error, 0.0, 1.0), ("delay", self.delay_s, 0.0, math.inf),
                  ("noise", self.noise_deg, 0.0, math.inf), ("replan_hz", self.replan_hz, 0.0, math.inf),
                  ("min_horizon_s", self.min_horizon_s, 0.0, math.inf), ("settle_s", self.settle_s, 0.0, math.inf),
                  ("model_uncertainty", self.model_uncertainty, 0.0, 1.0))
        for name, value, lo, hi in checks:
            if not (math.isfinite(value) and lo <= value < hi):
                raise InputError(f"must be a finite number >= {lo:g}" + (f" and < {hi:g}" if math.isfinite(hi) else "")
                                 + f" (got {value})", field=name)
        if self.replan_hz > 0 and self.delay_s >= 1.0 / self.replan_hz:
            raise InputError(f"a delay of {self.delay_s:g} s must be shorter than the re-plan period "
                             f"({1.0 / self.replan_hz:g} s at {self.replan_hz:g} Hz)", field="delay")
        if isinstance(self.corrections, bool) or not isinstance(self.corrections, int) or self.corrections < 0:
            raise InputError(f"must be an integer >= 0 (got {self.corrections!r})", field="corrections")
        for name, value in (("bandwidth", self.bandwidth_hz), ("timestep", self.timestep_s),
                            ("correct_above_deg", self.correct_above_deg)):
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"must be > 0 (got {value})", field=name)


@dataclass(frozen=True)
class TrackResult:
    """What a run did.

    Attributes
    ----------
    settings : TrackSettings
    robot : Robot
        The plant's robot (the perturbed one for ``perturbed``).
    factors : ndarray, shape (n, 5), or None
        The ``perturbed`` plant's errors per link: mass factor, inertia factor, CM offset (m).
    executed : Trajectory
        The executed motion at the K + 1 ticks (``t`` (K + 1,), s): the plant's attitude
        ``quaternion`` (K + 1, 4) and joint state ``theta, dtheta`` (K + 1, j), the commanded
        accelerations ``ddtheta`` (the rows' on each tick) and the joint torques ``torque`` the
        plant needed (``mujoco``: applied, averaged over the tick; else the plant robot's
        zero-momentum inverse dynamics). ``t, quaternion, theta, dtheta, ddtheta, torque`` are
        properties of the run too.
    open_loop_quaternion : ndarray, shape (K + 1, 4)
        The same plant following the original plan without re-plans.
    planned : PlanRows
        The original plan.
    executed_plan : PlanRows
        The rows the controller ended up following (the original, spliced with every re-plan).
    replans : list of dict
        Per re-plan: ``tick``, ``switch_tick``, ``time_s``, ``intervals``, ``iterations``,
        ``solve_s``, ``estimate_s`` (the model fit, the switch state's prediction and the aim),
        ``replan_s`` (the whole re-plan, the fit included), ``residual_deg`` (what the fit did not
        predict of the last segment's turn, before taking it; nan without a fit), ``status``, ``success``, ``landed`` (False
        for a best-effort plan that does not reach the target), ``drift_deg`` (how far the measured
        attitude is from the plan being followed: what the re-plan corrects), ``plan_end_deg`` and
        ``replan_end_deg`` (the predicted end errors of continuing the plan and of the re-plan, nan
        when it failed) and ``kept_plan`` (why the plan was kept, empty when the re-plan was taken).
    final_error_deg, open_loop_error_deg : float
        Final attitude error to the target, closed and open loop (after settling, ``mujoco``).
    end_error_deg : float
        Closed loop, at the plan's end time.
    final_shape_error : float
        Max ``|theta - joint_start|`` at the end (rad).
    target_quaternion : ndarray, shape (4,)
    prepare_s : float
        Building the re-plans' solvers before the run.
    elapsed_s : float
    corrections : list of dict
        The correction manoeuvres after the plan's end (:attr:`TrackSettings.corrections`): each one's
        start and duration (s), planning time, error before and after (deg).
    estimated_factors : ndarray, shape (n, 2), or None
        The online fit's mass and inertia factors per link at the last re-plan
        (:attr:`TrackSettings.estimate`; None without it).
    clearance : ClearanceReport or None
        The executed motion's smallest capsule clearance on the plant's robot
        (:func:`ocp.model.collision.min_clearance`; None for a robot without capsules). The re-plans
        carry no collision rows, so this is where a re-plan that brings two links too close shows.
    """

    settings: TrackSettings
    robot: Robot
    factors: np.ndarray | None
    executed: Trajectory
    open_loop_quaternion: np.ndarray
    planned: PlanRows
    executed_plan: PlanRows
    replans: list = field(default_factory=list)
    final_error_deg: float = math.nan
    open_loop_error_deg: float = math.nan
    end_error_deg: float = math.nan
    final_shape_error: float = math.nan
    target_quaternion: np.ndarray | None = None
    prepare_s: float = 0.0
    elapsed_s: float = 0.0
    corrections: list = field(default_factory=list)
    estimated_factors: np.ndarray | None = None
    clearance: ClearanceReport | None = None

    @property
    def t(self) -> np.ndarray:
        """Tick times (K + 1,), s."""
        return self.executed.t

    @property
    def quaternion(self) -> np.ndarray:
        """The plant's attitude (K + 1, 4)."""
        return self.executed.quaternion

    @property
    def theta(self) -> np.ndarray:
        """The plant's joint angles (K + 1, j), rad."""
        return self.executed.theta

    @property
    def dtheta(self) -> np.ndarray:
        """The plant's joint rates (K + 1, j), rad/s."""
        return self.executed.dtheta

    @property
    def ddtheta(self) -> np.ndarray:
        """The commanded accelerations (K + 1, j), rad/s^2."""
        return self.executed.ddtheta

    @property
    def torque(self) -> np.ndarray:
        """The joint torques the plant needed (K + 1, j), N m."""
        return self.executed.torque

    @property
    def overrun_s(self) -> float:
        """Time spent correcting after the plan's end (s)."""
        return float(sum(c.get("duration_s", 0.0) for c in self.corrections))

    def replan_stats(self) -> dict[str, Any]:
        """Counts, iterations and times (median, max) of the re-plans: ``failed`` (no plan came out),
        ``worse`` (one came out but would have ended further from the target than the plan followed),
        ``kept_plan`` (the two together: the plan was kept) and ``best_effort`` (best-effort re-plans taken)."""
        times = np.array([r["replan_s"] for r in self.replans], float)
        iters = np.array([r["iterations"] for r in self.replans], float)
        failed = sum(not r["success"] for r in self.replans)
        kept = sum(bool(r["kept_plan"]) for r in self.replans)
        return {"count": len(self.replans), "failed": failed, "worse": kept - failed, "kept_plan": kept,
                "best_effort": sum(not r["landed"] and not r["kept_plan"] for r in self.replans),
                "median_s": float(np.median(times)) if times.size else None,
                "max_s": float(np.max(times)) if times.size else None,
                "median_iterations": float(np.median(iters)) if iters.size else None,
                "max_iterations": int(np.max(iters)) if iters.size else None}


ROW_CONSISTENCY_RAD = 1e-6
"""How far (rad, relative to the largest angle when above 1) exported angles may be from the integral
of their linearly interpolated rates for :func:`plan_rows` to take them as a controller-exact export."""


def plan_rows(trajectory: Trajectory, source: str = "the plan") -> PlanRows:
    """A plan's exported samples as :class:`~ocp.execute.replan.PlanRows`, checked: whole ticks from 0,
    consistent under linear rates.

    Raises :class:`InputError` (field ``interpolation``) for rows that a velocity-controlled motor
    would not follow exactly (a plan exported for another interpolation): the controller could
    not re-plan from where the plan says it is.
    """
    t = trajectory.t
    h = np.diff(t)
    rate = 1.0 / float(np.median(h))
    if len(t) < 3 or np.max(np.abs(h * rate - 1.0)) > 1e-6 or abs(t[0]) > 1e-12:
        raise InputError("its rows are not on one grid of equal ticks from t = 0, as a controller-exact export is; "
                         "re-solve it with --interpolation linear (the default)", source=source, field="interpolation")
    theta, dtheta = trajectory.theta, trajectory.dtheta
    angle = np.max(np.abs(theta[1:] - theta[:-1] - 0.5 * h[:, None] * (dtheta[1:] + dtheta[:-1])))
    # an aligned plan's rows are its collocation polynomials, exact to IPOPT's tolerance (measured up
    # to 2.3e-8 rad on a spatial4 correction manoeuvre); an unaligned one is off by more (planar3-flip: 2.4e-3 rad)
    if angle > ROW_CONSISTENCY_RAD * max(1.0, float(np.max(np.abs(theta)))):
        raise InputError(f"its rows are not what a velocity-controlled motor makes of its rates (angles off by "
                         f"{angle:.2g} rad from the rates' integral); re-solve it with --interpolation linear",
                         source=source, field="interpolation")
    return PlanRows.at_ticks(0, rate, normalize_quat(trajectory.quaternion), theta, dtheta, trajectory.ddtheta,
                             trajectory.torque)


def replan_schedule(end_tick: int, period: int, delay: int, min_ticks: int) -> list[tuple[int, int]]:
    """``(measure tick, switch tick)`` of every re-plan, every ``period`` ticks, counted back from the
    end: the last switch leaves ``min_ticks`` (at least one) to the end, where the body still turns
    most and the last re-plan matters most; the first measurement is at least one period in."""
    last = end_tick - max(min_ticks, 1) - delay
    ticks = list(range(last, period - 1, -period))[::-1]
    return [(tick, tick + delay) for tick in ticks]


# --------------------------------------------------------------------------------------------
# Plants
# --------------------------------------------------------------------------------------------

class _KinematicPlant:
    """Ideal velocity-controlled joints on ``robot``; the base by the independent simulator."""

    def __init__(self, robot: Robot, q0: np.ndarray, theta0: np.ndarray, rate: float) -> None:
        self.robot, self.rate = robot, rate
        self.q, self.theta, self.dtheta = np.asarray(q0, float), np.asarray(theta0, float), np.zeros(len(theta0))
        self.trace: dict[int, tuple] = {0: (self.q, self.theta, self.dtheta)}
        self.acc: dict[int, np.ndarray] = {}      # tick k -> the commanded acceleration on [k, k + 1]

    def run(self, rows: PlanRows, a: int, b: int) -> None:
        """Follow ``rows`` from tick ``a`` to tick ``b``: their rates, linear between ticks."""
        if b <= a:
            return
        ticks = np.arange(a, b + 1)
        rates = rows.rates_at_ticks(ticks)
        t = ticks / self.rate
        sim = simulate(self.robot, JointMotion.from_linear_rates(t, rates, self.theta), self.q, t_eval=t)
        for i, k in enumerate(ticks[1:], start=1):
            self.trace[int(k)] = (sim.quaternion[i], sim.theta[i], sim.dtheta[i])
        for i, k in enumerate(ticks[:-1]):
            self.acc[int(k)] = (rates[i + 1] - rates[i]) * self.rate
        self.q, self.theta, self.dtheta = sim.quaternion[-1], sim.theta[-1], sim.dtheta[-1]

    def settle(self, seconds: float) -> None:
        """At rest after the plan: nothing moves."""

    def executed(self, end: int) -> tuple[np.ndarray, ...]:
        """Attitude (K + 1, 4), angles, rates, commanded accelerations and torques (K + 1, j) at the ticks."""
        q, th, dth = (np.array([self.trace[k][i] for k in range(end + 1)]) for i in range(3))
        zero = np.zeros(th.shape[1])
        ddth = np.array([self.acc.get(k, self.acc.get(k - 1, zero)) for k in range(end + 1)])
        return q, th, dth, ddth, joint_torques(self.robot, th, dth, ddth)


class _MujocoPlant:
    """MuJoCo with PD servos around the rows and their torques as feed-forward (module docstring)."""

    def __init__(self, robot: Robot, q0: np.ndarray, theta0: np.ndarray, rate: float,
                 settings: TrackSettings) -> None:
        from ocp.model.mjcf import MujocoPlant

        self.robot, self.rate = robot, rate
        self.steps = max(1, int(round(1.0 / (rate * settings.timestep_s))))
        self.plant = MujocoPlant(robot, timestep=1.0 / (rate * self.steps))
        state = self.plant.reset(q0, theta0)
        inertia = np.diag(self.plant.joint_inertia())
        w = 2 * math.pi * settings.bandwidth_hz
        self.kp, self.kd = inertia * w * w, inertia * 2 * w
        self.trace: dict[int, tuple] = {0: (state.quaternion, state.theta, state.dtheta, np.zeros(robot.n_joints))}
        self.state = state

    def _hold(self, references: tuple[np.ndarray, np.ndarray], tau_ff: np.ndarray) -> np.ndarray:
        """One tick: a PD step around each reference row (steps, j) plus ``tau_ff``; the mean torque."""
        th_ref, dth_ref = references
        applied = np.zeros_like(tau_ff)
        for i in range(self.steps):
            s = self.state
            tau = tau_ff + self.kp * (th_ref[i] - s.theta) + self.kd * (dth_ref[i] - s.dtheta)
            self.state = self.plant.step(tau)
            applied += tau / self.steps
        return applied

    def run(self, rows: PlanRows, a: int, b: int) -> None:
        for k in range(a, b):
            times = (k + np.arange(self.steps) / self.steps) / self.rate
            tau_ff = rows.torque[rows.row(k)] if rows.torque is not None else np.zeros(self.robot.n_joints)
            applied = self._hold(rows.joints_at(times), tau_ff)
            s = self.state
            self.trace[k + 1] = (s.quaternion, s.theta, s.dtheta, applied)
        self._last_rows = rows

    def settle(self, seconds: float) -> None:
        """Hold the final shape at rest for ``seconds`` (the servos, no feed-forward)."""
        rows = self._last_rows
        final = (np.tile(rows.theta[-1], (self.steps, 1)), np.zeros((self.steps, self.robot.n_joints)))
        for _ in range(int(math.ceil(seconds * self.rate))):
            self._hold(final, np.zeros(self.robot.n_joints))

    def executed(self, end: int) -> tuple[np.ndarray, ...]:
        """Attitude, angles and rates at the ticks; accelerations by differences; the mean torque of each tick."""
        q = np.array([self.trace[k][0] for k in range(end + 1)])
        th = np.array([self.trace[k][1] for k in range(end + 1)])
        dth = np.array([self.trace[k][2] for k in range(end + 1)])
        ddth = np.vstack([np.diff(dth, axis=0) * self.rate, np.zeros((1, th.shape[1]))])
        tau = np.array([self.trace[min(k + 1, end)][3] for k in range(end + 1)])
        return q, th, dth, ddth, tau

    @property
    def q(self) -> np.ndarray:
        return self.state.quaternion

    @property
    def theta(self) -> np.ndarray:
        return self.state.theta

    @property
    def dtheta(self) -> np.ndarray:
        return self.state.dtheta


def _make_plant(kind: str, robot: Robot, q0: np.ndarray, theta0: np.ndarray, rate: float, settings: TrackSettings):
    if kind == "mujoco":
        return _MujocoPlant(robot, q0, theta0, rate, settings)
    return _KinematicPlant(robot, q0, theta0, rate)


# --------------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------------

def _integrated(model: Robot, t: np.ndarray, rates: np.ndarray, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The attitude (4,) at ``t[-1]`` from ``q`` when the joints take the rates ``rates`` (M, j) at ``t`` (M,)
    from ``theta``, by the independent simulator on ``model``."""
    return simulate(model, JointMotion.from_linear_rates(t, rates, theta), q, t_eval=t[[0, -1]]).quaternion[-1]


def _predict(model: Robot, rows: PlanRows, measured: int, switch: int, q: np.ndarray, theta: np.ndarray,
             dtheta: np.ndarray, integrate=_integrated) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The state at ``switch`` predicted from the one measured at ``measured``: the joints moved on by
    the rows' commands (from the measured offset), the attitude integrated along that with ``model``
    (by ``integrate(model, t, rates, theta, q)``: the simulator, or the estimate's own predictor)."""
    if switch <= measured:
        return q, theta, dtheta
    ticks = np.arange(measured, switch + 1)
    commanded = rows.rates_at_ticks(ticks)
    rates = commanded + (dtheta - commanded[0])
    t = ticks / rows.rate_hz
    th, dth = JointMotion.from_linear_rates(t, rates, theta)(t[-1:])
    return integrate(model, t, rates, theta, q), np.asarray(th, float).ravel(), np.asarray(dth, float).ravel()


def _end_attitude(model: Robot, rows: PlanRows, tick: int, q: np.ndarray, theta: np.ndarray,
                  integrate=_integrated) -> np.ndarray:
    """The attitude (4,) at the rows' last tick when the joints follow their rates from ``tick`` on, starting
    from attitude ``q`` and angles ``theta`` there, integrated with ``model`` (by ``integrate``)."""
    end = rows.end
    if end <= tick:
        return np.asarray(q, float)
    ticks = np.arange(tick, end + 1)
    return integrate(model, ticks / rows.rate_hz, rows.rates_at_ticks(ticks), theta, q)


def _judge(problem: ReorientationProblem, current: PlanRows, rep: Replan, switch: int, q: np.ndarray,
           theta: np.ndarray, model: Robot, integrate=_integrated) -> tuple[str, float, float]:
    """Whether the controller keeps following ``current`` instead of the re-plan ``rep`` (module docstring).

    Both are predicted from the state ``(q, theta)`` expected at ``switch``, under the controller's
    model ``model`` (the nominal robot, or its online estimate), to the end. On a robot with capsules
    a re-plan that would bring two links within the problem's margin is not taken either (the
    re-plans carry no collision rows). Returns the reason the plan is kept (empty: the re-plan is taken), and the
    predicted end errors to the target (deg) of continuing the plan and of the re-plan (nan when it
    failed).
    """
    target = problem.target_quaternion
    plan_end = float(attitude_error_deg(_end_attitude(model, current, switch, q, theta, integrate), target))
    if not rep.success:
        return "the re-plan failed", plan_end, math.nan
    replan_end = float(attitude_error_deg(_end_attitude(model, rep.rows, switch, q, theta, integrate), target))
    if replan_end > plan_end:
        return (f"the re-plan would end {replan_end:.3g} deg from the target, the plan {plan_end:.3g} deg",
                plan_end, replan_end)
    # the re-plans carry no collision rows: one that brings two links within the margin is not taken
    # (a robot without capsule pairs has an infinite clearance)
    near = min_clearance(problem.robot, rep.rows.t, rep.rows.theta, rep.rows.dtheta)
    if near.min_clearance_m < problem.collision_margin:
        return (f"the re-plan would bring links {near.links[0]} and {near.links[1]} within "
                f"{1000 * near.min_clearance_m:.3g} mm (margin {1000 * problem.collision_margin:g} mm)",
                plan_end, replan_end)
    return "", plan_end, replan_end


_HORIZONS: dict[tuple, ShrinkingHorizon] = {}


def shared_horizon(problem: ReorientationProblem, end_tick: int, settings: ReplanSettings) -> ShrinkingHorizon:
    """The re-planner of ``problem`` (robot, target, end shape, limits, objective) ending at ``end_tick``,
    shared by every run in this process, so that its solvers are built once (a study's samples reuse them)."""
    lim = problem.limits
    key = (problem.robot, tuple(problem.target_quaternion), tuple(problem.joint_start), lim.position.tobytes(),
           lim.velocity.tobytes(), lim.acceleration.tobytes(), lim.torque.tobytes(),
           tuple(sorted(problem.objective.items())), int(end_tick), settings)
    if key not in _HORIZONS:
        if len(_HORIZONS) >= 8:
            _HORIZONS.pop(next(iter(_HORIZONS)))
        _HORIZONS[key] = ShrinkingHorizon(problem, end_tick, settings)
    return _HORIZONS[key]


def _with_torque(rows: PlanRows, robot: Robot) -> PlanRows:
    if rows.torque is not None:
        return rows
    return rows.with_torque(joint_torques(robot, rows.theta, rows.dtheta, rows.ddtheta))


def _stretched(problem: ReorientationProblem, plan: PlanRows, horizon: ShrinkingHorizon, say: Progress) -> PlanRows:
    """The plan re-solved at tick 0, before the motion, to end at the deadline (the horizon's end tick) with
    the re-plans' objective: the plan the re-plans then refine (else ``plan``, which waits at rest)."""
    rep = horizon.solve(0, problem.initial_quaternion, plan.theta[0], plan.dtheta[0], plan, fresh=True)
    if not rep.landed:
        say(f"track: the plan could not be stretched to its deadline ({rep.status}); it waits at rest there")
        return plan
    say(f"track: the plan stretched to its deadline, {rep.ticks / plan.rate_hz:.3f} s: {rep.iterations} iterations, "
        f"{1000 * rep.wall_time_s:.0f} ms")
    return rep.rows


def track(problem: ReorientationProblem, plan: PlanRows, settings: TrackSettings | None = None,
          samples_per_interval: int = 4, horizon: ShrinkingHorizon | None = None,
          plant_robot: Robot | None = None, progress: Progress | None = None) -> TrackResult:
    """Execute ``plan`` on the settings' plant, re-planning in closed loop (module docstring).

    Parameters
    ----------
    problem : ReorientationProblem
        The plan's problem: the nominal robot the controller believes, target, end shape, limits,
        objective (acceleration control).
    plan : PlanRows
        The plan's rows from tick 0 (:func:`plan_rows`).
    settings : TrackSettings, optional
    samples_per_interval : int
        Ticks per mesh interval of the re-plans (the plan's own, ``params.samples_per_interval``).
    horizon : ShrinkingHorizon, optional
        Re-use the re-plan solvers of an earlier run on the same problem and plan length.
    plant_robot : Robot, optional
        Play on this robot instead of drawing the ``perturbed`` plant's errors (a study draws them).
    progress : callable, optional
        One line per re-plan.

    Returns
    -------
    TrackResult
    """
    started = time.perf_counter()
    # its plants, predictions and re-plans start from rest at zero momentum (a plant reset with a
    # momentum exists, ocp.model.mjcf.MujocoPlant.reset; the closed loop around it does not yet)
    problem.check_zero_momentum_rest_to_rest("tracking (reorient track)", "its plants and re-plans start from rest "
                                             "at zero momentum", allow=("deadline",))
    settings = settings or TrackSettings()
    say = progress or (lambda line: None)
    if plan.start != 0:
        raise InputError("the plan's rows must start at tick 0", field="plan")
    rate = plan.rate_hz
    given_end = plan.end
    if problem.deadline is not None:
        if settings.corrections:
            raise InputError("a plan with a deadline has no time for correction manoeuvres after it (touchdown); "
                             "drop --corrections: its re-plans end at the deadline", field="corrections")
        # the re-plans may use the time the plan leaves before its deadline: the end tick is the deadline's
        plan = plan.held_to(int(math.floor(problem.deadline.seconds * rate + 1e-9)))
    end = plan.end
    rng = np.random.default_rng(settings.seed)
    factors = None
    robot = problem.robot
    if plant_robot is not None:
        robot = plant_robot
    elif settings.plant == "perturbed":
        robot, factors = perturbed_robot(problem.robot, rng, settings.perturb, cm_error=settings.cm_error)
    if settings.plant == "mujoco":
        plan = _with_torque(plan, problem.robot)
    period = int(round(rate / settings.replan_hz)) if settings.replan_hz > 0 else 0
    delay = int(math.ceil(settings.delay_s * rate - 1e-9))
    if period and delay >= period:
        raise InputError(f"a delay of {settings.delay_s:g} s ({delay} ticks) must be shorter than the re-plan period "
                         f"({period} ticks at {settings.replan_hz:g} Hz)", field="delay")
    replan_settings = settings.replan or ReplanSettings(rate_hz=rate, samples_per_interval=samples_per_interval)
    shortest = max(int(math.ceil(settings.min_horizon_s * rate - 1e-9)),
                   min_horizon_ticks(problem.n_joints, replan_settings))
    schedule = replan_schedule(end, period, delay, shortest) if period else []
    noise = np.radians(settings.noise_deg) * rng.standard_normal((len(schedule), 3))
    prepare_s = 0.0
    if schedule and horizon is None:
        horizon = shared_horizon(problem, end, replan_settings)
    if schedule:
        prepare_s = horizon.prepare([s for _, s in schedule])
    q0, theta0 = problem.initial_quaternion, plan.theta[0]

    # open loop: the same plant on the original plan
    open_plant = _make_plant(settings.plant, robot, q0, theta0, rate, settings)
    open_plant.run(plan, 0, end)
    open_plant.settle(settings.settle_s)
    open_q = open_plant.executed(end)[0]
    open_error = float(attitude_error_deg(open_plant.q, problem.target_quaternion))

    plant = open_plant if not schedule else _make_plant(settings.plant, robot, q0, theta0, rate, settings)
    current, tick, replans = plan, 0, []
    if schedule and end > given_end:
        current = _stretched(problem, plan, horizon, say)
    reachable = True    # once a re-plan could not land, later (shorter) ones go for the closest plan directly
    estimate = InertiaEstimate(problem.robot, settings.model_uncertainty, settings.noise_deg) \
        if schedule and settings.estimate else None
    last = (0, q0, theta0)   # the last measurement: tick, attitude, joint angles
    for i, (measured, switch) in enumerate(schedule):
        plant.run(current, tick, measured)
        q_meas = normalize_quat(quat_multiply(plant.q, quat_from_rotvec(noise[i])))
        drift = float(attitude_error_deg(q_meas, current.attitude_at(np.array([measured / rate]))[0]))
        model, aim, residual = problem.robot, np.array([1.0, 0.0, 0.0, 0.0]), math.nan
        fitting = time.perf_counter()
        if estimate is not None:
            ticks = np.arange(last[0], measured + 1)
            residual = estimate.update(ticks / rate, current.rates_at_ticks(ticks), last[2], last[1],
                                       q_meas)
            model = estimate.robot()
        last = (measured, q_meas, plant.theta.copy())
        integrate = _integrated if estimate is None else estimate.end
        q_pred, th_pred, dth_pred = _predict(model, current, measured, switch, q_meas, plant.theta, plant.dtheta,
                                             integrate)
        plant.run(current, measured, switch)
        tick = switch
        if estimate is not None:
            ticks = np.arange(switch, end + 1)
            aim = estimate.aim(ticks / rate, current.rates_at_ticks(ticks), th_pred, q_pred,
                               problem.target_quaternion)
        fitting = time.perf_counter() - fitting   # the fit, the switch state's prediction and the aim
        rep = horizon.solve(switch, normalize_quat(quat_multiply(aim, q_pred)), th_pred, dth_pred, current,
                            exact=reachable or not settings.sticky)
        if rep.rows is not None:
            rep = dataclasses.replace(rep, rows=rep.rows.rotated(quat_conjugate(aim)))
        reachable = reachable and rep.landed
        kept, plan_end, replan_end = _judge(problem, current, rep, switch, q_pred, th_pred, model, integrate)
        if not kept:
            current = current.joined(_with_torque(rep.rows, problem.robot) if settings.plant == "mujoco" else rep.rows)
        replans.append({"tick": measured, "switch_tick": switch, "time_s": measured / rate,
                        "intervals": rep.intervals, "iterations": rep.iterations, "solve_s": rep.solve_time_s,
                        "replan_s": rep.wall_time_s + fitting, "estimate_s": fitting, "status": rep.status, "success": rep.success,
                        "landed": rep.landed, "drift_deg": drift, "kept_plan": kept, "plan_end_deg": plan_end,
                        "replan_end_deg": replan_end, "residual_deg": residual})
        say(f"track: re-plan {i + 1}/{len(schedule)} at t = {measured / rate:.3f} s: {rep.status}, "
            f"{rep.iterations} iterations, {1000 * rep.wall_time_s:.0f} ms ({rep.intervals} intervals)"
            + (f"; kept the plan ({kept})" if kept else ""))
    if schedule:
        plant.run(current, tick, end)
    end_error = float(attitude_error_deg(plant.executed(end)[0][-1], problem.target_quaternion))
    if schedule:
        plant.settle(settings.settle_s)
    corrections, last = _corrections(problem, plant, current, end, settings, rng, say)
    q, th, dth, ddth, tau = plant.executed(last)
    shape = float(np.max(np.abs(th[-1] - problem.joint_start)))
    executed = Trajectory(np.arange(last + 1) / rate, q, th, dth, ddth, tau)
    clearance = min_clearance(robot, executed.t, th, dth) if capsule_pairs(robot) else None
    return TrackResult(settings=settings, robot=robot, factors=factors, executed=executed,
                       open_loop_quaternion=open_q, planned=plan,
                       executed_plan=current, replans=replans,
                       final_error_deg=float(attitude_error_deg(plant.q, problem.target_quaternion)),
                       open_loop_error_deg=open_error, end_error_deg=end_error, final_shape_error=shape,
                       target_quaternion=problem.target_quaternion, prepare_s=prepare_s,
                       elapsed_s=time.perf_counter() - started, corrections=corrections,
                       estimated_factors=None if estimate is None else estimate.factors, clearance=clearance)


def _failed_correction(start_s: float, error_before_deg: float, message: str, compute_s: float) -> dict:
    """The record of a correction manoeuvre that was not played (:func:`_corrections`)."""
    return {"start_s": start_s, "success": False, "message": message, "error_before_deg": error_before_deg,
            "compute_s": compute_s}


def _corrections(problem: ReorientationProblem, plant, rows: PlanRows, end: int, settings: TrackSettings,
                 rng: np.random.Generator, say: Progress) -> tuple[list[dict], int]:
    """Correction manoeuvres after the plan's end (:attr:`TrackSettings.corrections`); returns their
    records and the last tick."""
    from ocp.solver.solve import SolverSettings, solve

    out: list[dict] = []
    tick = end
    for k in range(settings.corrections):
        q_meas = normalize_quat(quat_multiply(plant.q, quat_from_rotvec(
            np.radians(settings.noise_deg) * rng.standard_normal(3))))
        before = float(attitude_error_deg(q_meas, problem.target_quaternion))
        if before <= settings.correct_above_deg:
            break
        started = time.perf_counter()
        try:
            plan = solve(problem.replace(initial_quaternion=q_meas),
                         SolverSettings(rate_hz=rows.rate_hz, tolerance_deg=settings.correct_above_deg,
                                        max_iter=CORRECTION_MAX_ITER))
        except ReorientError as exc:
            out.append(_failed_correction(tick / rows.rate_hz, before, str(exc), time.perf_counter() - started))
            break
        compute = time.perf_counter() - started
        if not plan.converged:
            out.append(_failed_correction(tick / rows.rate_hz, before, plan.message, compute))
            break
        try:
            new = plan_rows(plan.trajectory, source="a correction")
        except InputError as exc:   # its controller-exact alignment did not converge: the controller cannot follow it
            out.append(_failed_correction(tick / rows.rate_hz, before, str(exc), compute))
            break
        new = new.moved_to(tick)
        if settings.plant == "mujoco":
            new = _with_torque(new, problem.robot)
        plant.run(new, tick, new.end)
        plant.settle(settings.settle_s)
        after = float(attitude_error_deg(plant.q, problem.target_quaternion))
        out.append({"start_s": tick / rows.rate_hz, "success": True, "duration_s": plan.duration,
                    "compute_s": compute, "error_before_deg": before, "error_after_deg": after})
        say(f"track: correction {k + 1}: {before:.3g} deg -> {after:.3g} deg in {plan.duration:.3f} s "
            f"(planned in {compute:.1f} s)")
        tick = new.end
    return out, tick


# --------------------------------------------------------------------------------------------
# Plan directories: read a plan (ocp.plan.plan), write a run
# --------------------------------------------------------------------------------------------

def read_plan(plan_dir: str | Path) -> tuple[ReorientationProblem, PlanRows, int]:
    """The problem (:meth:`ocp.plan.plan.Plan.problem`), rows and re-plan mesh (ticks per interval) of a
    plan directory (:meth:`ocp.plan.plan.Plan.read`).

    Raises :class:`InputError` naming the file and the fix when the directory is not a plan a
    velocity-controlled motor follows exactly (acceleration control, rows consistent under linear
    rates on equal ticks).
    """
    from ocp.plan.plan import Plan

    plan = Plan.read(plan_dir)
    problem = plan.problem()
    if problem.control != "acceleration":
        raise InputError("a jerk-controlled plan: the controller follows linear rates; re-solve with "
                         "--control acceleration", source=plan.source, field="problem.control")
    rows = plan_rows(plan.trajectory, source=str(Path(plan_dir) / "trajectory.csv"))
    per = int(plan.params.get("samples_per_interval") or 4)
    return problem, rows, max(per, 4) if per == 1 else per


def track_plan(plan_dir: str | Path, settings: TrackSettings | None = None,
               progress: Progress | None = None) -> tuple[ReorientationProblem, TrackResult]:
    """:func:`track` on the plan in ``plan_dir`` (:func:`read_plan`)."""
    problem, rows, per = read_plan(plan_dir)
    return problem, track(problem, rows, settings, samples_per_interval=per, progress=progress)


def write_track(out: str | Path, problem: ReorientationProblem, run: TrackResult, plan_dir: str | Path | None = None,
                tolerance_deg: float = 0.01) -> tuple[dict, list[Path]]:
    """Write a run: ``trajectory.csv`` (the executed motion, schema 2), ``robot.toml`` (the plant's robot),
    ``replans.csv`` and ``summary.json`` (``track`` holds the run's numbers). The figure
    (:func:`ocp.viz.plots.plot_tracking`) is the command line's to draw: plots are a leaf.

    ``success``: the final attitude within ``tolerance_deg`` of the target and every joint within
    the same angle of the start shape (a PD servo settles to some 1e-5 rad, not to the last bit).

    Returns the summary and the files written.
    """
    import csv

    from ocp.plan.io import write_result
    from ocp.plan.result import Result

    out = Path(out)
    stats = run.replan_stats()
    settings = run.settings
    clear = run.clearance is None or run.clearance.min_clearance_m >= problem.collision_margin
    success = bool(run.final_error_deg <= tolerance_deg and run.final_shape_error <= math.radians(tolerance_deg)
                   and clear)
    at = "" if problem.deadline is None else f" at the deadline ({problem.deadline.seconds:.4g} s)"
    message = (f"closed loop ends {run.final_error_deg:.4g} deg from the target{at} (open loop {run.open_loop_error_deg:.4g} "
               f"deg)" + (f" after {len(run.corrections)} corrections ({run.overrun_s:.3f} s; {run.end_error_deg:.4g} deg "
                          "at the plan's end)" if run.corrections else "")
               + (f"; {stats['kept_plan']} re-plans kept the plan ({stats['failed']} failed, {stats['worse']} would "
                  "have ended further from the target)" if stats["kept_plan"] else "")
               + ("" if clear else f"; links {run.clearance.links[0]} and {run.clearance.links[1]} came within "
                  f"{1000 * run.clearance.min_clearance_m:.3g} mm at t = {run.clearance.time:.3f} s (margin "
                  f"{1000 * problem.collision_margin:g} mm): the re-plans carry no collision rows"))
    executed = Result(method="track", robot=run.robot, trajectory=run.executed,
                      initial_quaternion=problem.initial_quaternion,
                      target_quaternion=problem.target_quaternion, converged=success,
                      status="tracked" if success else "not within tolerance", message=message,
                      limits=problem.limits, iterations=int(sum(r["iterations"] for r in run.replans)),
                      params={"plan": None if plan_dir is None else str(plan_dir), "scenario": problem.name},
                      problem=problem)
    track_info = {
        "plant": settings.plant, "perturb": settings.perturb, "cm_error": settings.cm_error, "delay_s": settings.delay_s,
        "noise_deg": settings.noise_deg, "replan_hz": settings.replan_hz, "seed": settings.seed,
        "final_attitude_error_deg": run.final_error_deg, "open_loop_attitude_error_deg": run.open_loop_error_deg,
        "end_attitude_error_deg": run.end_error_deg, "final_shape_error_rad": run.final_shape_error,
        "replans": stats, "prepare_s": run.prepare_s, "elapsed_s": run.elapsed_s,
        "corrections": run.corrections, "overrun_s": run.overrun_s,
        "deadline_s": None if problem.deadline is None else problem.deadline.seconds,
        "min_clearance_m": None if run.clearance is None else run.clearance.min_clearance_m,
        "min_clearance_links": None if run.clearance is None else list(run.clearance.links),
        "clearance_margin_m": None if run.clearance is None else problem.collision_margin,
        "estimate": run.estimated_factors is not None, "model_uncertainty": settings.model_uncertainty,
        "estimated_factors": None if run.estimated_factors is None else {
            "mass_factor": run.estimated_factors[:, 0], "inertia_factor": run.estimated_factors[:, 1]},
        "model_errors": None if run.factors is None else {
            "mass_factor": run.factors[:, 0], "inertia_factor": run.factors[:, 1], "cm_offset_m": run.factors[:, 2:]},
        "tolerance_deg": tolerance_deg}
    if settings.plant == "mujoco":
        track_info.update(bandwidth_hz=settings.bandwidth_hz, timestep_s=settings.timestep_s, settle_s=settings.settle_s)
    summary = write_result(out, executed, extra={"success": success, "attitude_error_deg": run.final_error_deg,
                                                  "track": track_info})
    files = [out / "trajectory.csv", out / "summary.json"] + ([out / "robot.toml"] if summary.get("robot_file") else [])
    replans_path = out / "replans.csv"
    with replans_path.open("w", newline="", encoding="utf-8") as fh:
        keys = ["tick", "switch_tick", "time_s", "drift_deg", "residual_deg", "intervals", "iterations", "solve_s",
                "estimate_s", "replan_s", "status", "success", "landed", "plan_end_deg", "replan_end_deg", "kept_plan"]
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        for row in run.replans:
            writer.writerow({k: row[k] for k in keys})
    files.append(replans_path)
    return summary, files
