"""Exports for robot software (ROS JointTrajectory YAML, NPZ), read back with other readers (PyYAML,
numpy) and checked against the CSV they came from."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest
import yaml

from ocp.viz.export import UNITS, _yaml_float, export_plan, time_from_start
from ocp.plan.plan import Plan

from vizdata import write_plan


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    return write_plan(tmp_path_factory.mktemp("export") / "plan", "spatial4", 0.72)


def _csv(plan_dir):
    """The CSV read with numpy alone, by its documented column order."""
    with open(plan_dir / "trajectory.csv", encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(plan_dir / "trajectory.csv", delimiter=",", skiprows=1)
    j = sum(name.startswith("theta_") for name in header)
    return data[:, 0], data[:, 1:5], data[:, 5:5 + j], data[:, 5 + j:5 + 2 * j], data[:, 5 + 2 * j:5 + 3 * j]


def _csv_torque(plan_dir):
    """The CSV's ``tau_k`` columns (schema 2), by name."""
    with open(plan_dir / "trajectory.csv", encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(plan_dir / "trajectory.csv", delimiter=",", skiprows=1)
    return data[:, [k for k, name in enumerate(header) if name.startswith("tau_")]]


def _joint_names(plan_dir):
    robot = tomllib.loads((plan_dir / "robot.toml").read_text())
    return [joint["name"] for joint in robot["joint"]]


def test_ros_yaml_reads_back_as_the_csv(plan_dir):
    path = export_plan(Plan.read(plan_dir), "ros")
    assert path == plan_dir / "joint_trajectory.yaml"
    msg = yaml.safe_load(path.read_text())
    t, _, theta, dtheta, ddtheta = _csv(plan_dir)
    assert msg["joint_names"] == _joint_names(plan_dir)
    assert msg["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    points = msg["points"]
    assert len(points) == len(t)
    for key, column in (("positions", theta), ("velocities", dtheta), ("accelerations", ddtheta)):
        values = np.array([p[key] for p in points])
        assert values.dtype == float and np.array_equal(values, column), key  # to the last bit
    assert np.array_equal(np.array([p["effort"] for p in points]), _csv_torque(plan_dir))
    tfs = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    assert np.max(np.abs(tfs - t)) <= 0.5e-9 + 1e-15
    assert all(0 <= p["time_from_start"]["nanosec"] < 1_000_000_000 for p in points)
    # the export rate: the rows are the CSV's, 125 Hz
    assert np.allclose(np.diff(tfs), 1 / 125, atol=1e-9)


@pytest.mark.parametrize("value", [1e-05, 1e16, -0.0, 5e-324, 1.7976931348623157e308, 0.1, -2.5e-7, 3.0])
def test_yaml_floats_stay_floats_in_yaml_1_1(value):
    text = _yaml_float(value)
    back = yaml.safe_load(text)
    assert isinstance(back, float) and back == value and np.signbit(back) == np.signbit(value), text


def test_time_from_start_carries_into_seconds():
    assert time_from_start(0.0) == {"sec": 0, "nanosec": 0}
    assert time_from_start(2.9999999999) == {"sec": 3, "nanosec": 0}
    assert time_from_start(1.008) == {"sec": 1, "nanosec": 8_000_000}


def test_npz_reads_back_as_the_csv_with_units(plan_dir):
    path = export_plan(Plan.read(plan_dir), "npz")
    with np.load(path, allow_pickle=False) as data:
        t, q, theta, dtheta, ddtheta = _csv(plan_dir)
        for key, column in (("t", t), ("quaternion", q), ("theta", theta), ("dtheta", dtheta), ("ddtheta", ddtheta)):
            assert np.array_equal(data[key], column), key
        assert np.array_equal(data["torque"], _csv_torque(plan_dir))
        assert list(data["joint_names"]) == _joint_names(plan_dir)
        meta = json.loads(str(data["meta"]))
    assert meta["units"] == {k: UNITS[k] for k in ("t", "quaternion", "theta", "dtheta", "ddtheta", "torque")}
    assert meta["units"]["theta"] == "rad" and meta["units"]["ddtheta"] == "rad/s^2"
    assert meta["rate_hz"] == pytest.approx(125.0) and meta["robot"] == "spatial4"


def test_torques_become_efforts(plan_dir, tmp_path):
    plan = Plan.read(plan_dir)
    tr = plan.trajectory
    torque = np.random.default_rng(0).normal(size=tr.theta.shape)
    with_torque = Plan(plan.label, plan.summary, tr.with_torque(torque), plan.robot, None)
    msg = yaml.safe_load(export_plan(with_torque, "ros", tmp_path / "j.yaml").read_text())
    assert np.array_equal(np.array([p["effort"] for p in msg["points"]]), torque)
    with np.load(export_plan(with_torque, "npz", tmp_path / "a.npz"), allow_pickle=False) as data:
        assert np.array_equal(data["torque"], torque)
        assert json.loads(str(data["meta"]))["units"]["torque"] == "N m"


def test_the_yaml_header_says_what_effort_holds(plan_dir, tmp_path):
    plan = Plan.read(plan_dir)
    text = export_plan(plan, "ros", tmp_path / "with.yaml").read_text()
    efforts = [p["effort"] for p in yaml.safe_load(text)["points"]]
    assert all(len(e) == plan.robot.n_joints for e in efforts)   # every point carries torques ...
    units = text.splitlines()[1]
    assert "effort N m (the plan's joint torques" in units and "empty" not in units   # ... and the header says so
    without = Plan(plan.label, plan.summary, plan.trajectory.with_torque(None), plan.robot, None)
    text = export_plan(without, "ros", tmp_path / "without.yaml").read_text()
    assert all(p["effort"] == [] for p in yaml.safe_load(text)["points"])
    assert "effort empty (the plan has no joint torques" in text.splitlines()[1]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ocp.cli", *args], capture_output=True, text=True, timeout=300)


def test_solve_exports_match_reorient_export(tmp_path):
    out = tmp_path / "flip"
    proc = run_cli("solve", "planar3-flip", "--no-plots", "--export", "ros", "--export", "npz", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "exported:" in proc.stdout
    first = (out / "joint_trajectory.yaml").read_text()
    t = _csv(out)[0]
    assert len(yaml.safe_load(first)["points"]) == len(t)
    proc = run_cli("export", str(out), "--format", "ros", "--out", str(tmp_path / "again.yaml"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "again.yaml").read_text() == first
    with np.load(out / "trajectory.npz", allow_pickle=False) as data:
        assert np.array_equal(data["theta"], _csv(out)[2])


@pytest.mark.parametrize("args, needle", [
    (("--format", "ros", "--out", "x.npz"), "must end in .yaml or .yml or .json"),
    (("--format", "npz", "--out", "PLAN/summary.json"), "must end in .npz"),
    (("--format", "csv",), "invalid choice"),
])
def test_export_cli_errors(plan_dir, args, needle, capsys):
    from ocp.cli import main
    args = tuple(a.replace("PLAN", str(plan_dir)) for a in args)
    assert main(["export", str(plan_dir), *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines
    assert (plan_dir / "summary.json").read_text().startswith("{")
