"""Torques in the exported files: trajectory.csv's tau columns (schema 2), the summary's peaks,
schema 1 files still read, and torque limits checked by verification."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ocp
from ocp.plan.io import SCHEMA_VERSION, read_trajectory, trajectory_header, write_result
from ocp.model.inverse_dynamics import joint_torques
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.problem.limits import Limits
from ocp.check.simulate import JointMotion, simulate
from ocp.check.verify import verify


def _result(robot=None) -> Result:
    """planar3 under theta = [sin 2t, 0.5 sin t]: 61 samples, attitude from the simulator."""
    robot = robot or ocp.load_robot("planar3")
    t = np.linspace(0.0, np.pi, 61)
    theta = np.column_stack([np.sin(2 * t), 0.5 * np.sin(t)])
    dtheta = np.column_stack([2 * np.cos(2 * t), 0.5 * np.cos(t)])
    ddtheta = np.column_stack([-4 * np.sin(2 * t), -0.5 * np.sin(t)])
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    sim = simulate(robot, JointMotion.from_samples(t, theta, dtheta), q0, t_eval=t)
    return Result(method="test", robot=robot, trajectory=Trajectory(t, sim.quaternion, theta, dtheta, ddtheta),
                  initial_quaternion=q0, target_quaternion=sim.final_quaternion,
                  converged=True, status="ok", message="hand-made", limits=Limits.from_robot(robot))


def test_trajectory_has_torque_columns_and_summary_peaks(tmp_path):
    res = verify(_result())
    assert res.torque is not None and res.torque.shape == (61, 2)
    summary = write_result(tmp_path, res)
    assert summary["schema_version"] == SCHEMA_VERSION == 2
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == trajectory_header(2) and header[-2:] == ["tau_1", "tau_2"]
    traj = read_trajectory(tmp_path / "trajectory.csv", n_joints=2)
    expected = joint_torques(res.robot, res.theta, res.dtheta, res.ddtheta)
    np.testing.assert_allclose(traj.torque, expected, rtol=0, atol=1e-15 * np.max(np.abs(expected)))
    assert np.max(np.abs(expected)) > 1e-3     # a real motion needs real torques
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    np.testing.assert_allclose(on_disk["peak_torque_nm"], np.max(np.abs(expected), axis=0), rtol=1e-15)
    np.testing.assert_allclose(on_disk["peak_power_w"], np.max(np.abs(expected * res.dtheta), axis=0), rtol=1e-15)
    assert on_disk["limits"]["torque"] == [None, None]
    assert on_disk["verification"]["limit_excess"]["torque"] == 0.0


def test_schema_1_file_is_read_without_torques(tmp_path):
    res = _result()
    path = tmp_path / "old.csv"
    data = np.column_stack([res.t, res.quaternion, res.theta, res.dtheta, res.ddtheta])
    np.savetxt(path, data, delimiter=",", header=",".join(trajectory_header(2, torque=False)), comments="")
    traj = read_trajectory(path, n_joints=2)
    assert traj.torque is None
    np.testing.assert_allclose(traj.ddtheta, res.ddtheta, rtol=1e-15)
    path.write_text("t,qw,qx,qy,qz,theta_1,theta_2,dtheta_1,dtheta_2,ddtheta_1,ddtheta_2,tau_1\n0,1,0,0,0,0,0,0,0,0,0,0\n")
    with pytest.raises(ocp.InputError, match="header"):
        read_trajectory(path)


def test_torque_limit_is_checked_by_verification():
    free = verify(_result())
    peak = np.max(np.abs(free.torque), axis=0)
    robot = ocp.load_robot("planar3")
    tight = robot.with_limits(torque=0.5 * peak)
    res = _result(robot)
    res = verify(Result(**{**res.__dict__, "limits": Limits.from_robot(tight)}))
    ver = res.verification
    assert ver.limit_excess["torque"] == pytest.approx(1.0, rel=1e-12)   # twice the limit
    assert not ver.success and any("torque limit" in r for r in ver.reasons)
    loose = verify(Result(**{**res.__dict__, "limits": Limits.from_robot(robot.with_limits(torque=1.01 * peak)),
                             "verification": None}))
    assert loose.verification.limit_excess["torque"] == 0.0
