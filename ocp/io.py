"""Files: ``trajectory.csv`` and ``summary.json`` (the formats every method writes and reads).

``trajectory.csv`` header: ``t,qw,qx,qy,qz,theta_1..theta_j,dtheta_1..dtheta_j,ddtheta_1..ddtheta_j``
(s, unit quaternion of link 1 scalar first, rad, rad/s, rad/s^2); first row at t = 0, last at
t = T exactly. ``summary.json`` carries ``schema_version``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ocp.errors import InputError
from ocp.result import Result

__all__ = ["SCHEMA_VERSION", "trajectory_header", "write_trajectory", "read_trajectory",
           "TrajectoryFile", "summary_dict", "write_summary", "write_result"]

SCHEMA_VERSION = 1


def trajectory_header(n_joints: int) -> list[str]:
    """Column names of ``trajectory.csv`` for ``n_joints`` joints."""
    cols = ["t", "qw", "qx", "qy", "qz"]
    for prefix in ("theta", "dtheta", "ddtheta"):
        cols += [f"{prefix}_{i + 1}" for i in range(n_joints)]
    return cols


def write_trajectory(path: Path, result: Result) -> None:
    """Write ``result``'s samples as ``trajectory.csv``."""
    data = np.column_stack([result.t, result.quaternion, result.theta, result.dtheta, result.ddtheta])
    np.savetxt(path, data, delimiter=",", header=",".join(trajectory_header(result.n_joints)),
               comments="", fmt="%.17g")


@dataclass(frozen=True)
class TrajectoryFile:
    """Contents of a ``trajectory.csv``: arrays with the time grid as first axis."""

    t: np.ndarray
    quaternion: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray

    @property
    def n_joints(self) -> int:
        return self.theta.shape[1]


def read_trajectory(path: str | Path, n_joints: int | None = None) -> TrajectoryFile:
    """Read a ``trajectory.csv``; raises :class:`InputError` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such trajectory file", source=str(path))
    with path.open(encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    j = (len(header) - 5) // 3
    if len(header) < 8 or header != trajectory_header(j):
        raise InputError("header must be t,qw,qx,qy,qz,theta_1..j,dtheta_1..j,ddtheta_1..j",
                         source=str(path), field="header")
    if n_joints is not None and j != n_joints:
        raise InputError(f"has {j} joints but the robot has {n_joints}", source=str(path), field="header")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise InputError(f"malformed row ({exc})", source=str(path)) from None
    if data.shape[0] < 2 or not np.all(np.isfinite(data)):
        raise InputError("needs at least 2 rows of finite numbers", source=str(path))
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        raise InputError("column t must be strictly increasing", source=str(path), field="t")
    return TrajectoryFile(t=t - t[0], quaternion=data[:, 1:5], theta=data[:, 5:5 + j],
                          dtheta=data[:, 5 + j:5 + 2 * j], ddtheta=data[:, 5 + 2 * j:5 + 3 * j])


def _clean(value: Any) -> Any:
    """JSON-safe copy: numpy to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def summary_dict(result: Result, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``summary.json`` content of a result."""
    ver = result.verification
    out: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "method": result.method,
        "robot": result.robot.name,
        "success": result.success,
        "converged": result.converged,
        "status": result.status,
        "message": result.message if result.success or ver is None or not ver.reasons
        else f"{result.message}; " + "; ".join(ver.reasons),
        "duration": result.duration,
        "attitude_error_deg": None if ver is None else ver.attitude_error_deg,
        "shape_error": None if ver is None else ver.shape_error,
        "max_limit_excess": None if ver is None else ver.max_limit_excess,
        "momentum_drift": None if ver is None else ver.momentum_drift,
        "eta_final": None if ver is None else ver.eta_final,
        "iterations": result.iterations,
        "build_time_s": result.build_time_s,
        "solve_time_s": result.solve_time_s,
        "n_samples": len(result.t),
        "initial_quaternion": result.initial_quaternion,
        "target_quaternion": result.target_quaternion,
        "limits": result.limits.to_dict(),
        "objective": result.objective,
        "params": result.params,
        "verification": None if ver is None else ver.to_dict(),
    }
    out.update(extra or {})
    return _clean(out)


def write_summary(path: Path, result: Result, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``summary.json``; returns what was written."""
    data = summary_dict(result, extra)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return data


def write_result(out_dir: str | Path, result: Result, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``trajectory.csv`` and ``summary.json`` into ``out_dir`` (created if needed)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory; choose another --out", source=str(out))
    out.mkdir(parents=True, exist_ok=True)
    write_trajectory(out / "trajectory.csv", result)
    return write_summary(out / "summary.json", result, extra)
