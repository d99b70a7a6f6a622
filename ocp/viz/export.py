"""Exports for robot software: a ``trajectory_msgs/JointTrajectory``-shaped YAML and NPZ arrays.

Both hold the plan's ``trajectory.csv`` rows as they are, i.e. at the export (controller) rate
the plan was written at, with the robot's joint names.

``joint_trajectory.yaml`` follows the ROS 2 message's fields::

    header: {stamp: {sec: 0, nanosec: 0}, frame_id: ""}
    joint_names: ["j1", "j2"]
    points:
      - positions: [...]          # rad
        velocities: [...]         # rad/s
        accelerations: [...]      # rad/s^2
        effort: [...]             # N m, the plan's joint torques; [] when the plan has none
        time_from_start: {sec: 0, nanosec: 8000000}

so that it can be published as is (``ros2 topic pub --once TOPIC trajectory_msgs/msg/JointTrajectory
"$(cat joint_trajectory.yaml)"``) or loaded by any YAML reader. Floats are written so that YAML
1.1 readers (PyYAML) and 1.2 readers both read them as floats, to the last bit.

``trajectory.npz`` holds ``t`` (N,), ``quaternion`` (N, 4), ``theta``, ``dtheta``, ``ddtheta``
(N, j), ``torque`` (N, j) when the plan has joint torques, ``joint_names`` (j,) and ``meta``, a
JSON string with the units of every array, the robot, the method and the rate. It loads with
``numpy.load(path, allow_pickle=False)``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ocp.errors import InputError
from ocp.plan.plan import Plan

__all__ = ["FORMATS", "DEFAULT_NAMES", "UNITS", "joint_trajectory", "time_from_start", "ros_yaml", "write_ros",
           "write_npz", "export_plan", "plan_torque", "export_rate_hz"]

FORMATS = ("ros", "npz")
DEFAULT_NAMES = {"ros": "joint_trajectory.yaml", "npz": "trajectory.npz"}
UNITS = {"t": "s", "quaternion": "1 (unit quaternion of the reference body, scalar first)", "theta": "rad",
         "dtheta": "rad/s", "ddtheta": "rad/s^2", "torque": "N m"}
NPZ_SCHEMA_VERSION = 1


def plan_torque(plan: Plan) -> np.ndarray | None:
    """The plan's joint torques (N, j) in N m, or None when its trajectory has none."""
    return plan.trajectory.torque


def export_rate_hz(plan: Plan) -> float:
    """The rate the rows were written at: the summary's ``rate_hz`` when it has one, else from the times."""
    rate = (plan.summary.get("params") or {}).get("rate_hz")
    if isinstance(rate, (int, float)) and rate > 0:
        return float(rate)
    return float(1.0 / np.median(np.diff(plan.trajectory.t)))


def time_from_start(t: float) -> dict[str, int]:
    """``builtin_interfaces/Duration`` of ``t`` s: whole seconds and nanoseconds (rounded), 0 <= nanosec < 1e9."""
    total = int(round(float(t) * 1e9))
    return {"sec": total // 1_000_000_000, "nanosec": total % 1_000_000_000}


def joint_trajectory(plan: Plan) -> dict[str, Any]:
    """The ``trajectory_msgs/JointTrajectory`` of ``plan`` as nested dicts and lists."""
    traj = plan.trajectory
    torque = plan_torque(plan)
    points = []
    for k, t in enumerate(traj.t):
        points.append({"positions": traj.theta[k].tolist(), "velocities": traj.dtheta[k].tolist(),
                       "accelerations": traj.ddtheta[k].tolist(),
                       "effort": [] if torque is None else torque[k].tolist(),
                       "time_from_start": time_from_start(t)})
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "joint_names": plan.joint_names,
            "points": points}


def _yaml_float(value: float) -> str:
    if not math.isfinite(value):
        raise InputError(f"cannot export a non-finite number ({value})")
    text = repr(float(value))
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:  # YAML 1.1 reads "1e-05" as a string, "1.0e-05" as a float
        text = f"{mantissa}.0e{exponent}"
    return text


def _yaml_list(values: list[float]) -> str:
    return "[" + ", ".join(_yaml_float(v) for v in values) + "]"


def ros_yaml(plan: Plan) -> str:
    """The YAML text of :func:`joint_trajectory` (block style, one point per entry)."""
    msg = joint_trajectory(plan)
    rate = export_rate_hz(plan)
    lines = [f"# trajectory_msgs/JointTrajectory: {plan.summary.get('method', plan.label)} on {plan.robot.name}, "
             f"{len(msg['points'])} points at {rate:g} Hz, {plan.duration:.6g} s",
             "# positions rad, velocities rad/s, accelerations rad/s^2, "
             + ("effort N m (the plan's joint torques: zero-momentum inverse dynamics, no gravity)"
                if plan_torque(plan) is not None else "effort empty (the plan has no joint torques: a schema 1 file)"),
             "header:", "  stamp: {sec: 0, nanosec: 0}", '  frame_id: ""',
             "joint_names: [" + ", ".join(json.dumps(name) for name in msg["joint_names"]) + "]", "points:"]
    for point in msg["points"]:
        tfs = point["time_from_start"]
        lines += [f"  - positions: {_yaml_list(point['positions'])}",
                  f"    velocities: {_yaml_list(point['velocities'])}",
                  f"    accelerations: {_yaml_list(point['accelerations'])}",
                  f"    effort: {_yaml_list(point['effort'])}",
                  f"    time_from_start: {{sec: {tfs['sec']}, nanosec: {tfs['nanosec']}}}"]
    return "\n".join(lines) + "\n"


def write_ros(plan: Plan, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(ros_yaml(plan), encoding="utf-8")
    return path


def write_npz(plan: Plan, path: str | Path) -> Path:
    """Write the arrays and their units (see the module docstring)."""
    path = Path(path)
    traj = plan.trajectory
    torque = plan_torque(plan)
    arrays = {"t": traj.t, "quaternion": traj.quaternion, "theta": traj.theta, "dtheta": traj.dtheta,
              "ddtheta": traj.ddtheta}
    if torque is not None:
        arrays["torque"] = torque
    meta = {"schema_version": NPZ_SCHEMA_VERSION, "units": {k: UNITS[k] for k in arrays},
            "robot": plan.robot.name, "method": plan.summary.get("method"), "scenario": plan.summary.get("scenario"),
            "rate_hz": export_rate_hz(plan), "duration_s": plan.duration, "n_joints": plan.robot.n_joints,
            "quaternion": "attitude of the reference body as the method predicted it; the verification "
                          "re-simulates it from the joint samples"}
    with path.open("wb") as fh:  # numpy.savez would append .npz to a name without it
        np.savez(fh, **arrays, joint_names=np.array(plan.joint_names, dtype=str), meta=np.array(json.dumps(meta)))
    return path


def export_plan(plan: Plan, fmt: str, out: str | Path | None = None) -> Path:
    """Write ``plan`` as ``fmt`` (``"ros"`` or ``"npz"``) to ``out`` (default: the plan directory's default name)."""
    if fmt not in FORMATS:
        raise InputError(f"must be one of {', '.join(FORMATS)} (got {fmt!r})", field="--format")
    if out is None:
        if plan.directory is None:
            raise InputError("give an output file for a plan that has no directory", field="out")
        out = plan.directory / DEFAULT_NAMES[fmt]
    return write_ros(plan, out) if fmt == "ros" else write_npz(plan, out)
