"""The one trajectory record: sampled joint motion and attitude, shared by every reader and writer.

A :class:`Trajectory` is what a method exports (the samples of a :class:`~ocp.plan.result.Result`),
what ``trajectory.csv`` holds (:func:`ocp.plan.io.read_trajectory`), what a controller follows
(:class:`ocp.execute.replan.PlanRows`) and what a plant executed
(:class:`ocp.execute.track.TrackResult`). Time is the first axis of every array.

Symbols: ``N`` samples, ``j`` joints.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ocp.errors import InputError

__all__ = ["Trajectory", "TrajectoryView"]


@dataclass(frozen=True)
class Trajectory:
    """Samples of a reorientation at the times ``t``.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times (s), strictly increasing.
    quaternion : ndarray, shape (N, 4)
        Attitude of link 1 (scalar first) at each sample.
    theta, dtheta, ddtheta : ndarray, shape (N, j)
        Joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
    torque : ndarray, shape (N, j), or None
        Joint torques (N m) of each sample (the zero-momentum inverse dynamics of its
        ``theta, dtheta, ddtheta``), None when not known (a schema 1 file, a method that left it
        to verification).

    Raises
    ------
    InputError
        One line naming the field, when a shape does not match or a value is not finite.
    """

    t: np.ndarray
    quaternion: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    torque: np.ndarray | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalised once, here
        t = np.asarray(self.t, float)
        if t.ndim != 1 or t.size < 1:
            raise InputError(f"must be a 1-D array of sample times (got shape {t.shape})", field="t")
        n = t.size
        theta = np.asarray(self.theta, float)
        if theta.ndim != 2 or theta.shape[0] != n:
            raise InputError(f"must have shape ({n}, j), one row per sample time (got {theta.shape})", field="theta")
        j = theta.shape[1]
        arrays = {"t": t, "quaternion": np.asarray(self.quaternion, float), "theta": theta,
                  "dtheta": np.asarray(self.dtheta, float), "ddtheta": np.asarray(self.ddtheta, float)}
        if self.torque is not None:
            arrays["torque"] = np.asarray(self.torque, float)
        for name, value in arrays.items():
            want = (n,) if name == "t" else (n, 4) if name == "quaternion" else (n, j)
            if value.shape != want:
                raise InputError(f"must have shape {want} (got {value.shape})", field=name)
            if not np.all(np.isfinite(value)):
                raise InputError("must hold finite numbers only", field=name)
            set_(self, name, value)
        if np.any(np.diff(t) <= 0):
            raise InputError("sample times must be strictly increasing", field="t")

    @property
    def n_samples(self) -> int:
        """``N``."""
        return int(self.t.size)

    @property
    def n_joints(self) -> int:
        """``j``."""
        return int(self.theta.shape[1])

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` (s)."""
        return float(self.t[-1] - self.t[0])

    def window(self, start: int, stop: int | None = None) -> "Trajectory":
        """The samples ``start`` to ``stop`` (excluded; default: to the end), by sample index."""
        cut = slice(start, stop)
        if not 0 < len(range(*cut.indices(self.n_samples))):
            raise InputError(f"samples [{start}:{stop}] of {self.n_samples} hold none", field="window")
        return Trajectory(self.t[cut], self.quaternion[cut], self.theta[cut], self.dtheta[cut], self.ddtheta[cut],
                          None if self.torque is None else self.torque[cut])

    def spliced(self, at: int, later: "Trajectory") -> "Trajectory":
        """These samples before index ``at``, then all of ``later``'s (its times must come after them).

        The torque is kept only when both have one.
        """
        torque = None if self.torque is None or later.torque is None else np.vstack([self.torque[:at], later.torque])
        return Trajectory(np.concatenate([self.t[:at], later.t]), np.vstack([self.quaternion[:at], later.quaternion]),
                          np.vstack([self.theta[:at], later.theta]), np.vstack([self.dtheta[:at], later.dtheta]),
                          np.vstack([self.ddtheta[:at], later.ddtheta]), torque)

    def from_zero(self) -> "Trajectory":
        """The same samples with the time counted from the first one (``t[0] = 0``)."""
        return self if self.t[0] == 0.0 else dataclasses.replace(self, t=self.t - self.t[0])

    def with_torque(self, torque: np.ndarray | None) -> "Trajectory":
        """The same samples with ``torque`` (N, j) (None: without)."""
        return dataclasses.replace(self, torque=torque)

    def columns(self) -> np.ndarray:
        """``t, quaternion, theta, dtheta, ddtheta[, torque]`` side by side, (N, 5 + 3 j [+ j]): the CSV's rows."""
        parts = [self.t[:, None], self.quaternion, self.theta, self.dtheta, self.ddtheta]
        return np.hstack(parts + ([self.torque] if self.torque is not None else []))


class TrajectoryView:
    """The samples of an object that holds a :class:`Trajectory` as ``self.trajectory``, as read-only
    attributes: a result, a controller's rows, a baseline's export rows read like the record they hold."""

    trajectory: Trajectory

    @property
    def t(self) -> np.ndarray:
        """Sample times (N,), s."""
        return self.trajectory.t

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude of link 1 (N, 4), scalar first."""
        return self.trajectory.quaternion

    @property
    def theta(self) -> np.ndarray:
        """Joint angles (N, j), rad."""
        return self.trajectory.theta

    @property
    def dtheta(self) -> np.ndarray:
        """Joint rates (N, j), rad/s."""
        return self.trajectory.dtheta

    @property
    def ddtheta(self) -> np.ndarray:
        """Joint accelerations (N, j), rad/s^2."""
        return self.trajectory.ddtheta

    @property
    def torque(self) -> np.ndarray | None:
        """Joint torques (N, j), N m, or None."""
        return self.trajectory.torque
