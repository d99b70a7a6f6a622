"""Online estimate of the model error: link mass and inertia factors fitted to the measured turns.

Between two re-plans the controller knows the joint motion it commanded (the encoders confirm it)
and measures the attitude at both ends. The nominal model predicts the turn over that segment; the
plant turned a little differently. :class:`InertiaEstimate` explains the difference by the
model family of the ``perturbed`` plant and the user's own uncertainty about the robot: every
link's mass and inertia tensor scaled by its own factor ``1 + p_i``. It is an extended Kalman
filter on the ``2 n`` factors ``p`` (``n`` links):

* prior ``p ~ N(0, s^2 I)``, ``s = uncertainty / sqrt(3)`` (a uniform error in ``[-e, e]``);
* each segment from tick ``a`` to ``b`` is one measurement: the residual ``r`` (3,), the rotation
  vector (body frame) from the attitude the current estimate predicts at ``b`` (integrated from the
  attitude measured at ``a``) to the one measured at ``b``, and its Jacobian ``J`` (3, 2 n) by
  finite differences of the same integration at the estimate (:data:`STEP`);
* ``S = J P J' + R``, ``K = P J' S^-1``, ``p += K r``, ``P = (I - K J) P``, with ``R`` the
  attitude noise of two measurements plus :data:`FLOOR_DEG` for what the family leaves out (CM
  errors, the integration).

Scaling every link at once moves nothing (the zero-momentum map is homogeneous in the inertias):
that direction stays at its prior. What is identified is what the turns depend on.

How the controller uses it (:mod:`ocp.execute.track`): it predicts the switch state with the
estimated robot, and aims each re-plan so that the *estimated* robot lands on the target. The
attitude dynamics at zero momentum are left-invariant (``q(t) = q0 Phi(t)``, ``Phi`` a function of
the joint path only), so aiming is a change of frame, not a new NLP: with ``delta`` the end
rotation the estimate adds to the nominal model's along the plan being followed (body frame), the
re-plan starts from ``c q0`` with ``c = target delta target^-1``; the nominal model then lands the
re-plan on ``target delta^-1``, which the estimated robot turns onto the target
(:meth:`InertiaEstimate.aim`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ocp.check.simulate import JointMotion
from ocp.model.dynamics import momentum_model
from ocp.model.perturb import scaled_robot
from ocp.model.robot import Robot
from ocp.model.rotations import axis_angle, normalize_quat, quat_conjugate, quat_from_rotvec, quat_multiply

__all__ = ["InertiaEstimate", "magnus_turn", "STEP", "FLOOR_DEG"]

STEP = 1e-3
"""Finite-difference step of the factors (relative)."""

FLOOR_DEG = 2e-3
"""Standard deviation (deg, per component) of what a segment's residual holds besides the factors."""


def magnus_turn(robot: Robot, motion: JointMotion, t: np.ndarray) -> np.ndarray:
    """The body-frame turn ``Phi`` (4,) of ``robot``'s base over the steps ``t`` (M,) of ``motion`` at zero
    momentum (``q(t[-1]) = q(t[0]) Phi``): the fourth-order Magnus step of each interval, from the
    body rates at its two Gauss points (``W = h (w1 + w2) / 2 + sqrt(3) h^2 (w1 x w2) / 12``).

    The controller's own prediction, not a verification: on planar3-flip's 375 ticks of 8 ms it is
    1.3e-6 deg from the independent simulator at rtol 1e-12 (spatial4-flip: 2.3e-5 deg), in a fifth
    of CVODES's time.
    """
    return _turn(robot, *_gauss_points(motion, t))


def _gauss_points(motion: JointMotion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps ``h`` (M - 1,) of ``t`` (M,), and the joint angles and rates of ``motion`` at each step's two
    Gauss points, ``theta, dtheta`` (2 (M - 1), j): what :func:`_turn` needs of a joint path, whatever the robot."""
    h = np.diff(t)
    g = np.array([0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0])
    ts = (t[:-1, None] + g[None, :] * h[:, None]).ravel()
    if not len(ts):
        return h, np.zeros((0, 0)), np.zeros((0, 0))
    theta, dtheta = (np.asarray(v, float).reshape(len(ts), -1) for v in motion(ts))
    return h, theta, dtheta


def _turn(robot: Robot, h: np.ndarray, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """:func:`magnus_turn` of ``robot`` along the Gauss points of :func:`_gauss_points`."""
    if not len(h):
        return np.array([1.0, 0.0, 0.0, 0.0])
    w = np.asarray(momentum_model(robot).omega.map(len(theta))(theta.T, dtheta.T)).T.reshape(-1, 2, 3)
    steps = quat_from_rotvec(0.5 * h[:, None] * (w[:, 0] + w[:, 1])
                             + (math.sqrt(3.0) / 12.0) * h[:, None] ** 2 * np.cross(w[:, 0], w[:, 1]))
    while len(steps) > 1:   # the ordered product, pairwise: log2(M) vectorised products
        if len(steps) % 2:
            steps = np.vstack([steps, [1.0, 0.0, 0.0, 0.0]])
        steps = quat_multiply(steps[0::2], steps[1::2])
    return normalize_quat(steps[0])


@lru_cache(maxsize=8)
def _probes(robot: Robot) -> tuple[Robot, ...]:
    """``robot`` with one factor (link masses, then inertias) moved by :data:`STEP`, each."""
    n = robot.n_links
    out = []
    for i in range(2 * n):
        factors = np.ones((n, 2))
        factors[i % n, i // n] += STEP
        out.append(scaled_robot(robot, factors, suffix=f"-probe{i}"))
    return tuple(out)


class InertiaEstimate:
    """Mass and inertia factors of ``robot``'s links, fitted online (module docstring).

    Parameters
    ----------
    robot : Robot
        The nominal robot (the controller's model).
    uncertainty : float
        ``e``: the factors are believed uniform in ``[1 - e, 1 + e]`` before any measurement.
    noise_deg : float
        Standard deviation of each component of the attitude measurement error (deg).
    """

    def __init__(self, robot: Robot, uncertainty: float, noise_deg: float = 0.0) -> None:
        self.nominal = robot
        self.n = 2 * robot.n_links
        self.p = np.zeros(self.n)
        self.P = np.eye(self.n) * (uncertainty / math.sqrt(3.0)) ** 2
        sigma = math.radians(math.hypot(math.sqrt(2.0) * noise_deg, FLOOR_DEG))
        self.R = np.eye(3) * sigma ** 2
        self.updates = 0
        self._robot = robot

    @property
    def factors(self) -> np.ndarray:
        """Mass and inertia factors (n, 2) of the estimate."""
        return 1.0 + self.p.reshape(2, -1).T

    def robot(self) -> Robot:
        """The robot with the estimated factors."""
        return self._robot

    @staticmethod
    def end(robot: Robot, t: np.ndarray, rates: np.ndarray, theta0: np.ndarray, q0: np.ndarray) -> np.ndarray:
        """The attitude (4,) at ``t[-1]`` of ``robot`` from ``q0`` when its joints take the rates ``rates``
        (M, j) at ``t`` (M,), linear in between, from ``theta0`` (:func:`magnus_turn`)."""
        return InertiaEstimate._ends((robot,), t, rates, theta0, q0)[0]

    @staticmethod
    def _ends(robots: tuple[Robot, ...], t: np.ndarray, rates: np.ndarray, theta0: np.ndarray,
              q0: np.ndarray) -> list[np.ndarray]:
        """:meth:`end` of each of ``robots`` along one joint path, evaluated once."""
        path = _gauss_points(JointMotion.from_linear_rates(t, rates, theta0), t)
        return [normalize_quat(quat_multiply(q0, _turn(robot, *path))) for robot in robots]

    def update(self, t: np.ndarray, rates: np.ndarray, theta0: np.ndarray, q_start: np.ndarray,
               q_end: np.ndarray) -> float:
        """Take one segment: the joints' rates ``rates`` (M, j) at ``t`` (M,) from ``theta0``, the attitudes
        ``q_start`` and ``q_end`` measured at ``t[0]`` and ``t[-1]``. Returns the residual before the
        update (deg).

        The residual is the estimate's; its Jacobian is taken at the nominal robot, whose
        finite-difference robots (:func:`_probes`) are built once per robot: the factors are within
        a few percent of 1, and the filter converges on the residual.
        """
        if len(t) < 2:
            return 0.0
        fitted, base, *probed = self._ends((self._robot, self.nominal) + _probes(self.nominal), t, rates, theta0,
                                           q_start)
        r = self._rotvec(fitted, q_end)
        J = np.column_stack([self._rotvec(base, q) / STEP for q in probed])
        S = J @ self.P @ J.T + self.R
        K = self.P @ J.T @ np.linalg.inv(S)
        self.p = self.p + K @ r
        self.P = (np.eye(self.n) - K @ J) @ self.P
        self.P = 0.5 * (self.P + self.P.T)
        self.updates += 1
        self._robot = scaled_robot(self.nominal, self.factors)
        return float(np.degrees(np.linalg.norm(r)))

    def aim(self, t: np.ndarray, rates: np.ndarray, theta0: np.ndarray, q0: np.ndarray,
            target: np.ndarray) -> np.ndarray:
        """The left factor ``c`` (4,) of the start attitude a re-plan from ``q0`` takes so that the estimated
        robot lands on ``target`` (module docstring), ``delta`` from the plan being followed: rates
        ``rates`` (M, j) at ``t`` (M,) from ``theta0``."""
        if self.updates == 0 or len(t) < 2:
            return np.array([1.0, 0.0, 0.0, 0.0])
        nominal, estimated = self._ends((self.nominal, self._robot), t, rates, theta0, q0)
        delta = quat_multiply(quat_conjugate(nominal), estimated)
        return quat_multiply(quat_multiply(target, delta), quat_conjugate(target))

    @staticmethod
    def _rotvec(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """Rotation vector (3,), body frame, from ``q_from`` to ``q_to``."""
        return axis_angle(quat_multiply(quat_conjugate(q_from), q_to))[0]
