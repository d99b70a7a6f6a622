"""A plan's re-simulated motion, and the world geometry of every drawn frame (numpy only).

The plan itself is :class:`ocp.plan.plan.Plan` (read with ``Plan.read(directory)``). Everything drawn (animation frames, the viewer page) comes from :func:`resimulate`, which
integrates the attitude again with :func:`ocp.check.simulate.simulate` from the exported joint samples
(C1 cubic Hermite through ``theta`` and ``dtheta``), starting at the summary's initial attitude.
The CSV's own quaternion columns are not used for drawing: they are what the method predicted,
the re-simulation is what the joint motion does.

Geometry per frame (:func:`frame_geometry`) is in the world frame about the system CM, in m:
the links as :func:`ocp.model.geometry.link_polylines` draws them and, for robots whose links
carry capsules (``link.capsules``, each with endpoints ``a``, ``b`` in the link frame about its
CM and a ``radius``), those capsules; plus the reference body's CM and axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ocp.errors import InputError
from ocp.model.dynamics import momentum_model
from ocp.model.geometry import link_polylines
from ocp.model.robot import Robot
from ocp.model.rotations import attitude_error_deg, quat_to_matrix, turn_axis
from ocp.plan.plan import Plan

__all__ = ["Motion", "FrameGeometry", "frame_times", "resimulate", "frame_geometry", "link_capsules", "turn_axis",
           "trail_axis"]


def frame_times(duration: float, fps: float) -> np.ndarray:
    """``round(duration * fps)`` (at least 2) evenly spaced times from 0 to ``duration`` inclusive, s.

    Each frame is shown for ``1 / fps`` s, so the movie lasts ``duration`` to within half a frame.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number (got {fps})", field="fps")
    n = max(2, int(round(duration * fps)))
    return np.linspace(0.0, duration, n)


@dataclass(frozen=True)
class Motion:
    """A plan re-simulated at drawing times; time is the first axis of every array.

    Attributes
    ----------
    t : ndarray, shape (F,)
    quaternion : ndarray, shape (F, 4)
        Re-simulated attitude of the reference body, scalar first.
    theta, dtheta : ndarray, shape (F, j)
        Joint angles (rad) and rates (rad/s) of the C1 interpolation the simulator integrated.
    attitude_error_deg : ndarray, shape (F,)
        Geodesic angle to the target attitude.
    euler_xyz_deg : ndarray, shape (F, 3)
        Unwrapped Euler XYZ angles (thesis convention), deg.
    """

    t: np.ndarray
    quaternion: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    attitude_error_deg: np.ndarray
    euler_xyz_deg: np.ndarray


def resimulate(plan: Plan, times: Iterable[float]) -> Motion:
    """Integrate the plan's joint samples again with the independent simulator, output at ``times``."""
    from ocp.check.simulate import JointMotion, simulate

    times = np.asarray(times, float)
    traj = plan.trajectory
    motion = JointMotion.from_samples(traj.t, traj.theta, traj.dtheta)
    sim = simulate(plan.robot, motion, plan.initial_quaternion, t_eval=times)
    error = np.atleast_1d(attitude_error_deg(sim.quaternion, plan.target_quaternion))
    return Motion(t=times, quaternion=sim.quaternion, theta=sim.theta, dtheta=sim.dtheta,
                  attitude_error_deg=error, euler_xyz_deg=np.degrees(sim.euler_xyz))


@dataclass(frozen=True)
class FrameGeometry:
    """World-frame drawing of one configuration, about the system CM, m.

    Attributes
    ----------
    polylines : tuple of ndarray, each of shape (k_i, 3)
        One per link, from :func:`ocp.model.geometry.link_polylines`.
    capsules : tuple of (ndarray (3,), ndarray (3,), float, int)
        World endpoints, radius and 0-based link index of every capsule (empty when the links
        carry none).
    body_origin : ndarray, shape (3,)
        CM of the reference body (link 1).
    body_axes : ndarray, shape (3, 3)
        Columns: the reference body's x, y, z axes in the world frame.
    """

    polylines: tuple[np.ndarray, ...]
    capsules: tuple[tuple[np.ndarray, np.ndarray, float, int], ...]
    body_origin: np.ndarray
    body_axes: np.ndarray


def link_capsules(robot: Robot) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """``(link index, a, b, radius)`` of every capsule in the link frames, about each link's CM.

    Links without a ``capsules`` attribute (robot files before collision geometry) give none.
    """
    out = []
    for i, link in enumerate(robot.links):
        for cap in getattr(link, "capsules", None) or ():
            out.append((i, np.asarray(cap.a, float), np.asarray(cap.b, float), float(cap.radius)))
    return out


def frame_geometry(robot: Robot, quaternion, theta) -> FrameGeometry:
    """Geometry of ``robot`` at attitude ``quaternion`` (4,) and joint angles ``theta`` (j,)."""
    quaternion = np.asarray(quaternion, float).ravel()
    theta = np.asarray(theta, float).ravel()
    polylines = tuple(np.asarray(p, float) for p in link_polylines(robot, quaternion, theta))
    r1 = quat_to_matrix(quaternion)
    model = momentum_model(robot)
    rho = np.asarray(model.positions(theta), float)  # (3, n): link CMs about the system CM, link-1 frame
    capsules = []
    caps = link_capsules(robot)
    if caps:
        rot = np.asarray(model.rotations(theta), float).reshape(3, -1, 3)  # (3, n, 3): R_i relative to link 1
        for i, a, b, radius in caps:
            r_world, cm = r1 @ rot[:, i, :], r1 @ rho[:, i]
            capsules.append((cm + r_world @ a, cm + r_world @ b, radius, i))
    return FrameGeometry(polylines=polylines, capsules=tuple(capsules), body_origin=r1 @ rho[:, 0], body_axes=r1)


def trail_axis(plan: Plan) -> int:
    """Index of the reference body's axis most across the turn axis: its tip's trail shows the turn."""
    r0 = quat_to_matrix(plan.initial_quaternion)
    axis = turn_axis(plan.initial_quaternion, plan.target_quaternion)
    return int(np.argmin(np.abs(r0.T @ axis)))

