"""Hand-made plans for the visualisation and export tests (no IPOPT), and an independent chain FK."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import ocp
from ocp.plan.io import write_result
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.problem.limits import Limits
from ocp.check.simulate import JointMotion, simulate


def sinusoid_result(robot_name: str = "planar3", duration: float = 1.23, amplitude: float = 1.2) -> Result:
    """``theta_i = A sin(w_i t + phase_i)`` over ``duration``, sampled at 125 Hz, attitude from the simulator."""
    robot = ocp.load_robot(robot_name)
    j = robot.n_joints
    w = 2 * np.pi / duration * (1.0 + np.arange(j))
    phase = 0.3 * np.arange(j)
    t = np.linspace(0.0, duration, int(round(duration * 125)) + 1)

    def motion(s):
        s = np.asarray(s, float)[..., None]
        return (amplitude * np.sin(w * s + phase), amplitude * w * np.cos(w * s + phase),
                -amplitude * w ** 2 * np.sin(w * s + phase))

    theta, dtheta, ddtheta = motion(t)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    sim = simulate(robot, JointMotion.from_callable(lambda s: motion(s)[:2], (0.0, duration)), q0, t_eval=t)
    return Result(method="sinusoid-test", robot=robot, trajectory=Trajectory(t, sim.quaternion, theta, dtheta, ddtheta),
                  initial_quaternion=q0, target_quaternion=sim.final_quaternion,
                  converged=True, status="ok", message="hand-made test motion", limits=Limits.from_robot(robot))


def write_plan(directory: Path, robot_name: str = "planar3", duration: float = 1.23) -> Path:
    write_result(directory, sinusoid_result(robot_name, duration), extra={"scenario": "test"})
    return directory


def chain_points(robot: ocp.Robot, quaternion, theta) -> list[np.ndarray]:
    """Each link's ``[a, CM, b]`` in the world frame about the system CM, from the robot's fields alone.

    Forward kinematics written out from the file format's convention (``R_{i+1} = R_i Rot(axis_i,
    theta_i)``, joint i at ``c_i + R_i at_parent_i = c_{i+1} + R_{i+1} at_child_i``, the chain's
    ``to_next_joint`` / ``to_prev_joint``): it shares nothing with the momentum model or the drawing
    code it checks.
    """
    to_next = [jt.at_parent for jt in robot.joints] + [None]
    to_prev = [None] + [jt.at_child for jt in robot.joints]
    rot = [Rotation.from_quat(np.asarray(quaternion, float), scalar_first=True).as_matrix()]
    cms = [np.zeros(3)]
    for i, joint in enumerate(robot.joints):
        nxt = rot[i] @ Rotation.from_rotvec(joint.axis * theta[i]).as_matrix()
        joint_world = cms[i] + rot[i] @ to_next[i]
        cms.append(joint_world - nxt @ to_prev[i + 1])
        rot.append(nxt)
    masses = robot.masses
    centre = sum(m * c for m, c in zip(masses, cms)) / masses.sum()
    out = []
    n = robot.n_links
    for i in range(n):
        c = cms[i] - centre
        prev = None if i == 0 else c + rot[i] @ to_prev[i]
        nxt = None if i == n - 1 else c + rot[i] @ to_next[i]
        out.append(np.array([prev if prev is not None else c - rot[i] @ to_next[i], c,
                             nxt if nxt is not None else c - rot[i] @ to_prev[i]]))
    return out


def with_capsules(robot: ocp.Robot, radius: float = 0.012) -> ocp.Robot:
    """``robot`` (a copy) whose every link of a chain carries one capsule from joint to joint."""
    import dataclasses

    from ocp.model.tree import Capsule

    to_next = [jt.at_parent for jt in robot.joints] + [None]
    to_prev = [None] + [jt.at_child for jt in robot.joints]
    n = robot.n_links
    links = []
    for i, link in enumerate(robot.links):
        a = to_prev[i] if i > 0 else -to_next[i]
        b = to_next[i] if i < n - 1 else -to_prev[i]
        links.append(dataclasses.replace(link, capsules=(Capsule(np.array(a, float), np.array(b, float), radius),)))
    return dataclasses.replace(robot, links=tuple(links))
