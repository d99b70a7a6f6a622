"""Export rows that a velocity-controlled motor follows exactly: linear rates between samples.

A controller that interpolates the exported rates linearly between samples moves each joint
with a constant acceleration on every sample interval and a piecewise quadratic angle. Rows are
*consistent* under that controller when

    theta[k+1] = theta[k] + h (dtheta[k] + dtheta[k+1]) / 2,    ddtheta[k] = (dtheta[k+1] - dtheta[k]) / h,

so that the angles are the integral of the interpolated rates and each row's acceleration is the
one on the interval that follows it (the last row repeats the last interval's). This module
turns a method's joint motion (a callable ``theta(t)`` on ``[0, T]``) into such rows at a
controller rate, and replays the attitude of the rows with the independent simulator, so that
the attitude column is the one the rows produce.

The grid. Rows are every ``h = 1 / rate`` s, all intervals equal: the motion is slowed to the
next whole number of samples, ``T' = ceil(T rate) h`` (time scale ``T / T' > 1 - h / T``). At zero
momentum the attitude depends only on the joint path, not on the speed along it, so the turn is
unchanged; rates shrink by the time scale and accelerations by its square.

The rates. Matching the method's angles at every sample would fix the rates by the recursion
``dtheta[k+1] = 2 (theta[k+1] - theta[k]) / h - dtheta[k]``, which does not damp errors (it rings
at the Nyquist rate on a jumpy input). Instead each rate is the method's mean rate over the
sample's own window, from the midpoint before the sample to the midpoint after it (half windows
at both ends):

    dtheta[k] = (theta(m_k) - theta(m_{k-1})) / (m_k - m_{k-1}),   m_k = t_k + h / 2, m_{-1} = 0, m_N = T'.

The windows tile ``[0, T']`` with the trapezoid weights, so the rows start and end at the
method's own angles (to round-off) and in between differ from them by one window's smoothing
(``h^2 / 8`` times the angular acceleration, at most). Means of rates keep every speed limit the
method keeps; when the method's rate is Lipschitz with constant ``a`` (its acceleration bound),
neighbouring means of equal windows differ by at most ``a h``, so the rows keep that
acceleration limit too.

Stepped methods (a rate held constant per step, the thesis's gradient methods) have no such
bound: their rate jumps by up to ``a dt`` every ``dt``, and window means of the jumps reach
``a (1 + 3/32)`` at 200 Hz steps resampled at 125 Hz. :func:`stepped_angles` first turns the steps
into linear rates on the method's own grid the same way (means over each step's window, which
move by at most ``a dt`` per step), a motion that keeps ``a`` and the start and end angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ocp.model.robot import Robot
from ocp.model.rotations import attitude_error_deg
from ocp.plan.trajectory import Trajectory, TrajectoryView
from ocp.check.simulate import JointMotion, simulate

__all__ = ["LinearRateRows", "linear_rate_rows", "export_rows", "replay_attitude", "stepped_angles"]

AngleFunc = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LinearRateRows(TrajectoryView):
    """Rows consistent under linear rate interpolation, with their replayed attitude.

    Attributes
    ----------
    trajectory : Trajectory
        The rows: times ``k / rate`` (N,), k = 0 .. N - 1; ``theta, dtheta, ddtheta`` (N, j); the
        attitude of link 1 replayed under the rows, ``quaternion`` (N, 4); no torques. Each is
        also a property of the rows.
    time_scale : float
        ``T / T'``: method time per export time (<= 1).
    max_angle_deviation : float
        ``max |theta[k] - theta_ref(t_k T / T')|`` (rad): how far the rows are from the
        method's own angles at the sample times.
    """

    trajectory: Trajectory
    time_scale: float
    max_angle_deviation: float






    def report(self, method_final_quaternion: np.ndarray | None = None) -> dict[str, float | str | int]:
        """What the export changed, for ``Result.params["export"]``.

        With the method's own prediction of the final attitude, also the angle between it and
        the replay of the rows (``method_attitude_gap_deg``).
        """
        out: dict[str, float | str | int] = {
            "interpolation": "linear rates", "samples": int(len(self.t)), "time_scale": self.time_scale,
            "max_angle_deviation_rad": self.max_angle_deviation}
        if method_final_quaternion is not None:
            out["method_attitude_gap_deg"] = float(attitude_error_deg(self.quaternion[-1], method_final_quaternion))
        return out


def linear_rate_rows(angles: AngleFunc, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Consistent rows on the grid ``t`` from a method's angles (module docstring).

    Parameters
    ----------
    angles : callable
        ``angles(times (M,)) -> (M, j)``: the method's joint angles (rad) on ``[t[0], t[-1]]``.
    t : ndarray, shape (N,)
        Strictly increasing sample times, N >= 2.

    Returns
    -------
    theta, dtheta, ddtheta : ndarray, shape (N, j)
    """
    t = np.asarray(t, float)
    h = np.diff(t)
    edges = np.concatenate([[t[0]], t[:-1] + 0.5 * h, [t[-1]]])          # (N + 1,)
    at_edges = np.asarray(angles(edges), float).reshape(len(edges), -1)
    dtheta = np.diff(at_edges, axis=0) / np.diff(edges)[:, None]        # (N, j)
    steps = 0.5 * h[:, None] * (dtheta[:-1] + dtheta[1:])
    theta = np.vstack([at_edges[:1], at_edges[:1] + np.cumsum(steps, axis=0)])
    acc = np.diff(dtheta, axis=0) / h[:, None]
    return theta, dtheta, np.vstack([acc, acc[-1:]])


def replay_attitude(robot: Robot, t: np.ndarray, theta0: np.ndarray, dtheta: np.ndarray,
                    initial_quaternion: np.ndarray) -> np.ndarray:
    """Attitude of link 1 (N, 4) at ``t`` under linearly interpolated rates ``dtheta`` (N, j) from ``theta0``."""
    motion = JointMotion.from_linear_rates(t, dtheta, theta0)
    return simulate(robot, motion, initial_quaternion, t_eval=np.asarray(t, float)).quaternion


def export_rows(robot: Robot, angles: AngleFunc, duration: float, rate_hz: float,
                initial_quaternion: np.ndarray, reference: AngleFunc | None = None) -> LinearRateRows:
    """The rows of a method's motion at ``rate_hz`` (module docstring) and their replayed attitude.

    Parameters
    ----------
    robot : Robot
    angles : callable
        ``angles(times (M,)) -> (M, j)`` on ``[0, duration]``.
    duration : float
        The method's duration ``T`` (s).
    rate_hz : float
        Export rate; the rows last ``T' = ceil(T rate) / rate``.
    initial_quaternion : ndarray, shape (4,)
    reference : callable, optional
        The angles to measure ``max_angle_deviation`` against (default ``angles``).
    """
    n = max(1, math.ceil(duration * rate_hz - 1e-9))
    t = np.arange(n + 1) / rate_hz
    scale = duration / t[-1]
    theta, dtheta, ddtheta = linear_rate_rows(lambda s: angles(np.clip(s * scale, 0.0, duration)), t)
    ref = np.asarray((reference or angles)(np.clip(t * scale, 0.0, duration)), float).reshape(theta.shape)
    quat = replay_attitude(robot, t, theta[0], dtheta, initial_quaternion)
    return LinearRateRows(Trajectory(t, quat, theta, dtheta, ddtheta), float(scale),
                          float(np.max(np.abs(theta - ref), initial=0.0)))


def stepped_angles(t: np.ndarray, theta: np.ndarray) -> tuple[AngleFunc, AngleFunc]:
    """A stepped method's motion (constant rate per step between ``t`` (N,) and angles ``theta`` (N, j)).

    Returns
    -------
    linear : callable
        Its steps turned into linear rates on its own grid (module docstring): the motion to export.
    steps : callable
        The steps themselves (angles linear between the samples): the reference.
    """
    t = np.asarray(t, float)
    theta = np.asarray(theta, float)

    def steps(s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, float)
        return np.column_stack([np.interp(s, t, theta[:, k]) for k in range(theta.shape[1])])

    _, rates, _ = linear_rate_rows(steps, t)
    motion = JointMotion.from_linear_rates(t, rates, theta[0])

    def linear(s: np.ndarray) -> np.ndarray:
        return np.asarray(motion(np.asarray(s, float))[0], float).reshape(np.size(s), -1)

    return linear, steps
