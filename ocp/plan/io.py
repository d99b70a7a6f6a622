"""Files: ``trajectory.csv`` and ``summary.json`` (the formats every method writes and reads).

``trajectory.csv`` (schema 2) header:
``t,qw,qx,qy,qz,theta_1..theta_j,dtheta_1..dtheta_j,ddtheta_1..ddtheta_j,tau_1..tau_j``: time (s),
the unit quaternion of link 1 (scalar first), joint angles (rad), rates (rad/s), accelerations
(rad/s^2) and joint torques (N m); first row at t = 0, last at t = T exactly. ``tau_k`` is the
zero-momentum inverse dynamics (base free, no gravity, :mod:`ocp.model.inverse_dynamics`) of
the row's own angles, rates and accelerations. Schema 1 files (no ``tau`` columns) are still
read. ``summary.json`` carries ``schema_version``, and ``peak_torque_nm`` / ``peak_power_w``
(per joint: max |tau| and max |tau * dtheta| over the rows).

``summary.json``'s ``problem`` block is the :class:`~ocp.problem.ReorientationProblem` the plan
answers (:attr:`ocp.plan.result.Result.problem`), written when the result carries one (every
verified result does): ``name``; ``initial_quaternion`` and ``target_quaternion`` (the result's
own: the attitude its samples start from, the one they aim at); ``joint_start`` (rad);
``limits`` (the result's, as the top-level ``limits``: null is a free bound); ``duration`` (s, a
number when fixed, else ``[lo, hi]``); ``objective`` (weights by term); ``control``;
``jerk_limit`` (rad/s^3 per joint, or null); ``wrap`` (a bool per joint); ``collision_margin``
(m); ``pointing`` (``body`` and ``target``, one 3-vector per link, or null); ``initial_joints``
and ``initial_rates`` (null for a motion from rest in ``joint_start``); ``initial_momentum`` (N m s,
world frame); ``joint_end`` (rad, or null: the start shape) and ``end_at_rest``; ``deadline`` (null,
or ``seconds``, ``drop_height`` (m or null), ``gravity``, ``vertical_velocity``). At the top level, ``initial_momentum`` again (what was asked) and
``final_body_rate_rad_s`` (the base's world angular velocity at the end, rad/s: non-zero when the
robot has angular momentum, it keeps turning after the motion), and with a deadline ``deadline_s``,
``deadline_met`` and, when it was missed, ``best_effort``, ``min_deadline_s`` and ``min_drop_height_m``;
for a drifting robot ``touchdown_attitude_error_deg`` (deg, the error at the deadline: the body turns on
after a motion that ends before it).
:meth:`ocp.plan.plan.Plan.problem` reads it back; summaries written before it (no block) are read
with the fallbacks described there.

A plan directory is self-contained: :func:`write_result` also writes ``robot.toml``, a copy of the
robot the plan was made with (checked by reading it back), and names it in the summary's
``robot_file``, so that the plan can be re-simulated, animated or exported from the directory alone.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ocp.errors import InputError
from ocp.model.inverse_dynamics import joint_power, joint_torques
from ocp.model.robot import Robot, builtin_robots, load_robot, parse_robot, robot_to_toml
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory

__all__ = ["SCHEMA_VERSION", "trajectory_header", "write_trajectory", "read_trajectory", "problem_block", "summary_dict",
           "write_summary", "write_result", "result_torque", "ROBOT_COPY", "write_robot_copy", "load_plan_robot",
           "write_refusal"]

SCHEMA_VERSION = 2


def trajectory_header(n_joints: int, torque: bool = True) -> list[str]:
    """Column names of ``trajectory.csv`` for ``n_joints`` joints (schema 1 without ``torque``)."""
    cols = ["t", "qw", "qx", "qy", "qz"]
    for prefix in ("theta", "dtheta", "ddtheta") + (("tau",) if torque else ()):
        cols += [f"{prefix}_{i + 1}" for i in range(n_joints)]
    return cols


def result_torque(result: Result) -> np.ndarray:
    """``result.torque``, or the inverse dynamics of its samples when the method left it unset (N, j)."""
    if result.torque is not None:
        return np.asarray(result.torque, float)
    return joint_torques(result.robot, result.theta, result.dtheta, result.ddtheta, result.quaternion,
                         result.initial_momentum)


def write_trajectory(path: Path, result: Result) -> None:
    """Write ``result``'s samples as ``trajectory.csv`` (schema 2, with torques)."""
    data = result.trajectory.with_torque(result_torque(result)).columns()
    np.savetxt(path, data, delimiter=",", header=",".join(trajectory_header(result.n_joints)),
               comments="", fmt="%.17g")


def read_trajectory(path: str | Path, n_joints: int | None = None) -> Trajectory:
    """Read a ``trajectory.csv`` (schema 1 or 2) as a :class:`~ocp.plan.trajectory.Trajectory`, its time
    counted from the first row; ``torque`` is None for a schema 1 file (no ``tau`` columns).

    Raises :class:`InputError` naming the file and the problem; a bad row by its line (the header is
    line 1) and what it lacks, a bad value by its line and column.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such trajectory file", source=str(path))
    with path.open(encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    with_torque = len(header) >= 9 and (len(header) - 5) % 4 == 0 and header == trajectory_header((len(header) - 5) // 4)
    j = (len(header) - 5) // (4 if with_torque else 3)
    if not with_torque and (len(header) < 8 or header != trajectory_header(j, torque=False)):
        raise InputError("header must be t,qw,qx,qy,qz,theta_1..j,dtheta_1..j,ddtheta_1..j[,tau_1..j]",
                         source=str(path), field="header")
    if n_joints is not None and j != n_joints:
        raise InputError(f"has {j} joints but the robot has {n_joints}", source=str(path), field="header")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError:
        raise _bad_row(path, header) from None
    if data.shape[1] != len(header):
        raise _bad_row(path, header)
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        row, col = bad[0]
        raise InputError(f"line {_line_of_row(path, int(row))}, column {header[col]}: {data[row, col]:g} is not a "
                         "finite number; every value must be one", source=str(path))
    if data.shape[0] < 2:
        raise InputError(f"needs at least 2 rows of {len(header)} numbers after the header (has {data.shape[0]})",
                         source=str(path))
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        raise InputError("column t must be strictly increasing", source=str(path), field="t")
    return Trajectory(t=t - t[0], quaternion=data[:, 1:5], theta=data[:, 5:5 + j],
                      dtheta=data[:, 5 + j:5 + 2 * j], ddtheta=data[:, 5 + 2 * j:5 + 3 * j],
                      torque=data[:, 5 + 3 * j:5 + 4 * j] if with_torque else None)


def _data_lines(path: Path):
    """``(line number, text)`` of the rows after the header, blank lines skipped (as ``numpy.loadtxt`` does)."""
    with path.open(encoding="utf-8") as fh:
        for number, line in enumerate(fh, start=1):
            if number > 1 and line.strip():
                yield number, line.strip()


def _line_of_row(path: Path, row: int) -> int:
    """The file's line number of data row ``row`` (from 0)."""
    for k, (number, _) in enumerate(_data_lines(path)):
        if k == row:
            return number
    return row + 2


def _bad_row(path: Path, header: list[str]) -> InputError:
    """The first row that is not one number per header column, named by its line and what it lacks."""
    for number, line in _data_lines(path):
        values = line.split(",")
        if len(values) < len(header):
            missing = header[len(values):]
            return InputError(f"line {number} has {len(values)} of the {len(header)} values (no "
                              f"{', '.join(missing)}): a truncated row? complete or delete it", source=str(path))
        if len(values) > len(header):
            return InputError(f"line {number} has {len(values)} values but the header names {len(header)} columns; "
                              "remove the extra values", source=str(path))
        for name, value in zip(header, values):
            try:
                float(value)
            except ValueError:
                return InputError(f"line {number}, column {name}: {value.strip()!r} is not a number", source=str(path))
    return InputError(f"every row needs {len(header)} numbers, one per header column", source=str(path))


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


def problem_block(result: Result) -> dict[str, Any] | None:
    """The ``problem`` block of ``result``'s summary (module docstring), None when it carries no problem."""
    if result.problem is None:
        return None
    return problem_dict(result.problem, result.initial_quaternion, result.target_quaternion, result.limits)


def problem_dict(problem, initial_quaternion=None, target_quaternion=None, limits=None) -> dict[str, Any]:
    """A problem as the summary's ``problem`` block holds it (the attitudes and limits default to the problem's)."""
    return {"name": problem.name,
            "initial_quaternion": problem.initial_quaternion if initial_quaternion is None else initial_quaternion,
            "target_quaternion": problem.target_quaternion if target_quaternion is None else target_quaternion,
            "joint_start": problem.joint_start, "limits": (problem.limits if limits is None else limits).to_dict(),
            # the asked bounds, not duration_bounds (capped by a deadline that the block carries too)
            "duration": problem.duration if problem.is_fixed_duration else list(problem.duration),
            "objective": dict(problem.objective), "control": problem.control, "jerk_limit": problem.jerk_limit,
            "wrap": problem.wrap, "collision_margin": problem.collision_margin,
            "pointing": None if problem.pointing is None else problem.pointing.to_dict(),
            "initial_joints": problem.initial_joints, "initial_rates": problem.initial_rates,
            "initial_momentum": problem.initial_momentum, "joint_end": problem.joint_end,
            "end_at_rest": problem.end_at_rest,
            "deadline": None if problem.deadline is None else problem.deadline.to_dict()}


def summary_dict(result: Result, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``summary.json`` content of a result (with its ``problem`` block when it carries one)."""
    ver = result.verification
    torque = result_torque(result)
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
        "peak_torque_nm": np.max(np.abs(torque), axis=0, initial=0.0),
        "peak_power_w": np.max(np.abs(joint_power(torque, result.dtheta)), axis=0, initial=0.0),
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
    block = problem_block(result)
    if block is not None:
        out["problem"] = block
    out.update(_fall_block(result))
    bound = result.params.get("bound")
    if bound is not None:  # the planner's lower bound on the duration (ocp/solver/bound.py), at the top level
        out.update({key: bound.get(key) for key in ("lower_bound_s", "lower_bound_kind", "optimality_gap",
                                                     "lower_bound_note")})
    out.update(extra or {})
    return _clean(out)


def _fall_block(result: Result) -> dict[str, Any]:
    """What a falling robot asked and got, for the summary's top level: ``initial_momentum`` (N m s,
    world frame, always) and ``final_body_rate_rad_s`` (the base's world rate at the end, from the
    verification's replay: with angular momentum the body keeps turning); with a deadline,
    ``deadline_s`` (and ``drop_height_m`` when it is a fall), ``deadline_met``, and when it was missed
    ``best_effort``, ``min_deadline_s`` and ``min_drop_height_m`` (:mod:`ocp.solver.deadline`)."""
    ver = result.verification
    out = {"initial_momentum": result.initial_momentum,
           "final_body_rate_rad_s": None if ver is None else ver.extra.get("final_body_rate_rad_s")}
    problem = result.problem
    if problem is not None and problem.deadline is not None:
        out["deadline_s"] = problem.deadline.seconds
        if problem.deadline.drop_height is not None:
            out["drop_height_m"] = problem.deadline.drop_height
    report = result.params.get("deadline")
    if isinstance(report, dict) and report.get("touchdown_attitude_error_deg") is not None:
        out["touchdown_attitude_error_deg"] = report["touchdown_attitude_error_deg"]
    if isinstance(report, dict) and report.get("met") is False:
        out.update(deadline_met=False, best_effort=True, min_deadline_s=report.get("min_deadline_s"),
                   min_drop_height_m=report.get("min_drop_height_m"))
    elif isinstance(report, dict):
        out["deadline_met"] = True
    return out


def write_summary(path: Path, result: Result, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``summary.json``; returns what was written."""
    data = summary_dict(result, extra)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return data


def write_result(out_dir: str | Path, result: Result, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``trajectory.csv``, ``robot.toml`` and ``summary.json`` into ``out_dir`` (created if needed).

    The summary gets ``robot_file`` (the copy's name, or None when no faithful copy could be
    written, see :func:`write_robot_copy`) and ``robot_source`` (where the robot was loaded from).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory; choose another --out", source=str(out))
    out.mkdir(parents=True, exist_ok=True)
    write_trajectory(out / "trajectory.csv", result)
    copy = write_robot_copy(out, result.robot)
    return write_summary(out / "summary.json", result,
                         {"robot_file": copy, "robot_source": result.robot.source, **(extra or {})})


ROBOT_COPY = "robot.toml"
_COPY_MARK = "# The robot this plan was made with, copied next to it so that the plan directory is self-contained.\n"


def _source_text(robot: Robot) -> str | None:
    """The text of the TOML file the robot was loaded from, when there is one."""
    source = robot.source
    name = source.removesuffix(" (built-in)")
    if name != source and name in builtin_robots():
        from importlib import resources
        return resources.files("ocp.model.robots").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    path = Path(source)
    if path.suffix == ".toml" and path.is_file():
        try:
            return path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return None
    return None


def _same_robot(text: str, robot: Robot) -> bool:
    """``text`` parses to ``robot``'s physical parameters, to the last bits (the parser re-normalises axes)."""
    try:
        mine, theirs = parse_robot(text).key(), robot.key()
    except InputError:
        return False
    return len(mine) == len(theirs) and bool(np.allclose(mine, theirs, rtol=1e-14, atol=1e-300))


def write_robot_copy(out_dir: str | Path, robot: Robot) -> str | None:
    """Write ``out_dir/robot.toml``, a copy of ``robot`` that reads back as the same robot.

    The copy is the robot's own file (built-in or user file, so its comments and sources stay)
    when that file still describes ``robot`` exactly (a perturbed or edited robot does not),
    else :func:`ocp.model.robot.robot_to_toml`. Either text is parsed back and compared with ``robot``'s physical
    parameters (to 1e-14 relative) before it is written. A ``robot.toml`` already in ``out_dir`` that this function
    did not write is never overwritten.

    Returns
    -------
    str or None
        ``"robot.toml"``, or None when no copy was written (no faithful text, or a user's file
        of that name is in the way).
    """
    path = Path(out_dir) / ROBOT_COPY
    text = _source_text(robot)
    if text is None or not _same_robot(text, robot):
        text = robot_to_toml(robot)
        if not _same_robot(text, robot):
            return None
    text = _COPY_MARK + text
    if path.exists():
        try:
            existing = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return None
        if existing != text and not existing.startswith(_COPY_MARK):
            return None
    path.write_text(text, encoding="utf-8")
    return ROBOT_COPY


def load_plan_robot(plan_dir: str | Path, summary: dict[str, Any]) -> Robot:
    """The robot of a plan directory: its ``robot_file`` copy, else ``robot_source``, else ``robot`` (built-in name).

    Raises :class:`InputError` naming ``summary.json`` and the fix when none of them loads.
    """
    plan_dir = Path(plan_dir)
    copy = summary.get("robot_file")
    if copy:
        return load_robot(plan_dir / copy)
    source = str(summary.get("robot_source") or "")
    name = source.removesuffix(" (built-in)")
    if name != source and name in builtin_robots():
        return load_robot(name)
    if source.endswith(".toml") and Path(source).is_file():
        return load_robot(source)
    if summary.get("robot") in builtin_robots():
        return load_robot(summary["robot"])
    raise InputError("names no robot file that can be found (robot_file, robot_source, robot); "
                     "give the robot with --robot", source=str(plan_dir / "summary.json"), field="robot_file")


def write_refusal(out_dir: str | Path, problem, error: Exception, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``summary.json`` (and ``robot.toml``) of a request refused before solving, with the reason.

    ``success`` is false, ``status`` is ``refused``, ``message`` is the one-line reason (the one the
    command prints) and ``field`` the input it names; there is no trajectory. Returns what was written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory; choose another --out", source=str(out))
    out.mkdir(parents=True, exist_ok=True)
    copy = write_robot_copy(out, problem.robot)
    data = _clean({"schema_version": SCHEMA_VERSION, "method": "ocp", "robot": problem.robot.name,
                   "scenario": problem.name, "success": False, "converged": False, "status": "refused",
                   "message": str(error), "field": getattr(error, "field", None), "duration": None,
                   "initial_quaternion": problem.initial_quaternion, "target_quaternion": problem.target_quaternion,
                   "limits": problem.limits.to_dict(), "initial_momentum": problem.initial_momentum,
                   "problem": problem_dict(problem), "robot_file": copy,
                   "robot_source": problem.robot.source,
                   **(extra or {})})
    (out / "summary.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return data
