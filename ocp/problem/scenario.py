"""Scenario files: a :class:`~ocp.problem.ReorientationProblem` written down in TOML.

Format (every key but ``robot`` and one target attitude is optional)::

    robot = "planar3"               # built-in robot name, or a robot TOML or URDF path
                                    # relative to the directory of the scenario file
    description = "..."
    initial_attitude = [0, 0, 0]    # Euler XYZ in degrees, Q1 = Rx(phi) Ry(rho) Rz(psi);
                                    # or initial_quaternion = [w, x, y, z] (default identity)
    target_attitude = [0, 0, 180]   # or target_quaternion = [w, x, y, z]: exactly one
    joint_start = [0, 0]            # rad; the final shape too, unless joint_end (default zeros); or a table
                                    # by joint name, {FL_KFE = -1.6, ...} (joints not named: 0)
    locked = {left_knee_Z = 0.3}    # joints held at an angle (rad): their links merge
    joint_limits = "robot"          # "robot" | "none" | [[lo, hi], ...] in rad, one per joint
    max_velocity = 7.0              # override of the robot's: a number or one per joint, rad/s
    max_acceleration = 300.0        # override of the robot's, rad/s^2
    objective = "time"              # "time" | "energy" | "acceleration" | "jerk", or a table
                                    # of weights such as {time = 1.0, energy = 0.01}
    duration = [0.1, 200.0]         # bounds of a free duration, or one number (fixed), s
    control = "acceleration"        # or "jerk"
    jerk_limit = 5000.0             # a number or one per joint, rad/s^3 (control = "jerk")
    wrap = false                    # a bool or one per joint: continuous joints may end 2 pi off
    collision_margin = 0.005        # m kept between checked capsules (robots with capsules), >= 0
    initial_momentum = [0, 0, 0]    # angular momentum about the CM, N m s, world frame (the frame of
                                    # initial_attitude), conserved; the joints start at rest
    joint_end = [0.5, -0.5]         # rad: the shape at the end (default joint_start); or a table by
                                    # joint name (joints not named end as they start)
    end_at_rest = true              # false: the joints may arrive moving, within their speed limits
    deadline = 0.8                  # s: the motion ends by then (a touchdown); or instead
    drop_height = 3.0               # m: the deadline is the fall time sqrt(2 H / g), with
    gravity = 9.81                  # m/s^2 (> 0), and from
    initial_vertical_velocity = 0.0 # m/s, up positive: (v0 + sqrt(v0^2 + 2 g H)) / g

    [pointing]                      # the thesis's eta vectors (eq. 2.4), one 3-vector per link
    body = [[0, 1, 0], [0, 1, 0], [0, 1, 0]]       # s_ir, each in its link's frame
    target = [[0, -1, 0], [0, -1, 0], [0, -1, 0]]  # s_i0, world frame

``joint_limits = "none"`` drops the position limits only; speed and acceleration limits still
come from the robot unless overridden (``inf`` is accepted and means no limit). Without a
``[pointing]`` table every link's body vector is ``[0, 1, 0]`` and its target is where that
vector would point if the robot, in its end shape, were turned rigidly from the initial to
the target attitude: ``s_i0 = R_target R_i(joint_end) s_ir`` (``joint_end`` defaults to
``joint_start``).

Array indices in field names count from 0, as in TOML (``joint_limits[1]`` is joint 2's
pair); messages also name the joint or link by its number (from 1).

Every mistake raises :class:`~ocp.errors.InputError` with a one-line message naming the
scenario file and the dotted field. Errors inside a robot file are the robot loader's
:class:`~ocp.errors.RobotFileError`, which names the robot file.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ocp.errors import InputError, RobotFileError
from ocp.model.collision import DEFAULT_MARGIN
from ocp.problem import OBJECTIVE_TERMS, ReorientationProblem
from ocp.problem.deadline import GRAVITY, Deadline
from ocp.problem.limits import Limits
from ocp.model.robot import Robot, builtin_names, builtin_robots, load_robot, lock_joints, read_named_toml
from ocp.model.rotations import quat_from_euler_xyz, quat_to_matrix
from ocp.problem.limits import Pointing

__all__ = ["load_scenario", "parse_scenario", "builtin_scenarios", "scenario_catalogue", "scenario_directory",
           "default_pointing"]

_TOP_KEYS = {"robot", "description", "initial_attitude", "initial_quaternion", "target_attitude",
             "target_quaternion", "joint_start", "joint_limits", "max_velocity", "max_acceleration",
             "objective", "duration", "control", "jerk_limit", "wrap", "pointing", "locked", "collision_margin",
             "initial_momentum", "joint_end", "end_at_rest", "deadline", "drop_height", "gravity",
             "initial_vertical_velocity"}
_POINTING_KEYS = {"body", "target"}
_DEFAULT_BODY = (0.0, 1.0, 0.0)


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return builtin_names("ocp.scenarios")


def scenario_catalogue() -> list[tuple[str, str, str]]:
    """``(name, robot, description)`` of every built-in scenario, by name, from the files' own keys.

    Only the TOML text is read (no robot is loaded), so listing is instant; a file without a
    ``description`` gets ``""``.
    """
    package = resources.files("ocp.scenarios")
    rows = []
    for name in builtin_scenarios():
        data = tomllib.loads(package.joinpath(f"{name}.toml").read_text(encoding="utf-8"))
        rows.append((name, str(data.get("robot", "")), str(data.get("description", ""))))
    return rows


def scenario_directory() -> Path:
    """Where the built-in scenario files are (to copy one and edit it)."""
    return Path(str(resources.files("ocp.scenarios")))


def load_scenario(name_or_path: str | Path, max_acceleration: float | None = None) -> ReorientationProblem:
    """Load a built-in scenario by name (e.g. ``"planar3-flip"``) or a scenario TOML by path.

    A relative robot path in the file is resolved against the file's directory. The
    problem's ``name`` is the file stem (or the built-in name). ``max_acceleration`` (rad/s^2)
    is the limit a URDF robot's joints get when neither its overrides nor the scenario give one.

    Raises
    ------
    InputError
        When the file is missing, malformed or describes an impossible problem; the message
        names the file and the field. A bad robot file raises the robot loader's
        :class:`~ocp.errors.RobotFileError` unchanged.
    """
    text, source, path = read_named_toml(name_or_path, "ocp.scenarios", "scenario")
    if path is not None:
        return parse_scenario(text, source=source, base_dir=path.parent, name=path.stem,
                              max_acceleration=max_acceleration)
    package = resources.files("ocp.scenarios")
    base = Path(str(package)) if isinstance(package, Path) else None
    name = str(name_or_path)
    return parse_scenario(text, source=source, base_dir=base, name=name, max_acceleration=max_acceleration)


def parse_scenario(text: str, source: str = "<string>", base_dir: str | Path | None = None,
                   name: str | None = None, max_acceleration: float | None = None) -> ReorientationProblem:
    """Parse and validate the TOML text of a scenario (see the module docstring).

    Parameters
    ----------
    text : str
    source : str
        Where the text came from, for messages.
    base_dir : path, optional
        Directory that relative robot paths are resolved against (default: the current one).
    name : str, optional
        The problem's name (default: the stem of ``source`` if it is a ``.toml`` path, else
        ``"scenario"``).
    max_acceleration : float, optional
        For a URDF robot: the limit of joints without one (else the scenario's own number).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({_one_line(exc)})", source=source) from None

    def fail(fld: str | None, msg: str) -> InputError:
        return InputError(msg, source=source, field=fld)

    _reject_unknown(data, _TOP_KEYS, "", fail)
    if name is None:
        name = Path(source).stem if source.endswith(".toml") else "scenario"
    description = data.get("description", "")
    if not isinstance(description, str):
        raise fail("description", f"must be a string (got {description!r})")

    default_acc = data.get("max_acceleration") if isinstance(data.get("max_acceleration"), (int, float)) \
        and not isinstance(data.get("max_acceleration"), bool) else None
    robot = _load_robot(data, base_dir, fail, max_acceleration if max_acceleration is not None else default_acc)
    if "locked" in data:
        robot = _lock(data["locked"], robot, source, fail)
    n, j = robot.n_links, robot.n_joints

    q0 = _attitude(data, "initial", fail, required=False)
    q1 = _attitude(data, "target", fail, required=True)
    start = _joint_start(data["joint_start"], robot, fail) if "joint_start" in data else np.zeros(j)
    end = _joint_start(data["joint_end"], robot, fail, "joint_end", start) if "joint_end" in data else None
    deadline = _deadline(data, fail)
    end_at_rest = data.get("end_at_rest", True)
    if not isinstance(end_at_rest, bool):
        raise fail("end_at_rest", f"must be true or false (got {end_at_rest!r})")
    limits = _limits(data, robot, fail)
    objective = _objective(data.get("objective", "time"), fail)
    duration = _duration(data.get("duration", [0.1, 200.0]), fail)
    control = data.get("control", "acceleration")
    if not isinstance(control, str):
        raise fail("control", f"must be \"acceleration\" or \"jerk\" (got {control!r})")
    jerk_limit = None
    if "jerk_limit" in data:
        jerk_limit = _per_joint(data["jerk_limit"], j, "jerk_limit", fail, "rad/s^3")
    wrap = _wrap(data.get("wrap", False), j, fail)
    margin = _number(data["collision_margin"], "collision_margin", fail) if "collision_margin" in data \
        else DEFAULT_MARGIN
    momentum = None
    if "initial_momentum" in data:
        momentum = _vector(data["initial_momentum"], 3, "initial_momentum", fail,
                           what="3 numbers [Lx, Ly, Lz] (N m s, world frame)")

    if "pointing" in data:
        pointing = _pointing(data["pointing"], n, fail)
    else:
        pointing = default_pointing(robot, q0, q1, start if end is None else end)

    try:
        return ReorientationProblem(robot=robot, initial_quaternion=q0, target_quaternion=q1,
                                    joint_start=start, limits=limits, duration=duration,
                                    objective=objective, control=control, jerk_limit=jerk_limit,
                                    wrap=wrap, pointing=pointing, name=name, collision_margin=margin,
                                    initial_momentum=momentum, joint_end=end, end_at_rest=end_at_rest,
                                    deadline=deadline)
    except RobotFileError:
        raise
    except InputError as exc:
        raise InputError(exc.detail, source=source, field=exc.field) from None


def default_pointing(robot: Robot, initial_quaternion, target_quaternion, joint_start) -> Pointing:
    """Body vectors ``[0, 1, 0]`` on every link, targets where the start shape turned rigidly
    to the target attitude would point them: ``s_i0 = R_t R_0^T (R_0 R_i s_ir) = R_t R_i s_ir``.
    """
    from ocp.model.dynamics import momentum_model

    n = robot.n_links
    rel = np.asarray(momentum_model(robot).rotations(np.asarray(joint_start, float)))  # (3, 3n)
    r_target = quat_to_matrix(target_quaternion)
    r_initial = quat_to_matrix(initial_quaternion)
    body = np.tile(np.asarray(_DEFAULT_BODY), (n, 1))
    target = np.empty((n, 3))
    for i in range(n):
        world_start = r_initial @ rel[:, 3 * i:3 * i + 3] @ body[i]
        target[i] = r_target @ r_initial.T @ world_start
    target[np.abs(target) < 1e-15] = 0.0  # tidy -0.0 and round-off dust
    return Pointing(body, target)


# --------------------------------------------------------------------------------------------
# Field parsers. ``fail(field, message)`` builds the InputError that names the file.
# --------------------------------------------------------------------------------------------


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _reject_unknown(table: dict[str, Any], allowed: set[str], prefix: str, fail) -> None:
    for key in table:
        if key not in allowed:
            raise fail(f"{prefix}{key}", f"unknown key; allowed keys are {', '.join(sorted(allowed))}")


def _number(value: Any, fld: str, fail, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail(fld, f"must be a number (got {value!r})")
    try:
        number = float(value)
    except OverflowError:
        raise fail(fld, "must be finite (got an integer too large for a float)") from None
    if math.isnan(number) or (math.isinf(number) and not allow_inf):
        raise fail(fld, f"must be finite (got {value!r})")
    return number


def _vector(value: Any, length: int, fld: str, fail, what: str | None = None,
            allow_inf: bool = False) -> np.ndarray:
    if not isinstance(value, list) or len(value) != length:
        raise fail(fld, f"must be a list of {what or f'{length} numbers'} (got {value!r})")
    return np.array([_number(v, f"{fld}[{k}]", fail, allow_inf) for k, v in enumerate(value)], float)


def _lock(table: Any, robot: Robot, source: str, fail) -> Robot:
    if not isinstance(table, dict):
        raise fail("locked", "must be a table of joint = angle (rad), e.g. {left_knee = 0.3}")
    angles = {name: _number(value, f"locked.{name}", fail) for name, value in table.items()}
    try:
        return lock_joints(robot, angles, source=source)
    except RobotFileError:
        raise
    except InputError as exc:
        raise fail(exc.field, exc.detail) from None


def _joint_start(value: Any, robot: Robot, fail, key: str = "joint_start", default=None) -> np.ndarray:
    """A list of one angle per joint, or a table by joint name (joints not named take ``default``, (j,),
    else 0): the shape of ``key``."""
    j = robot.n_joints
    if not isinstance(value, dict):
        return _vector(value, j, key, fail, what=f"{j} angles (rad), one per joint, or a table by joint name")
    start = np.zeros(j) if default is None else np.array(default, float)
    names = robot.joint_names
    for name, angle in value.items():
        if name not in names:
            raise fail(f"{key}.{name}", f"unknown or locked joint; the robot's joints are {', '.join(names)}")
        start[names.index(name)] = _number(angle, f"{key}.{name}", fail)
    return start


def _deadline(data: dict[str, Any], fail) -> Deadline | None:
    """``deadline`` (s) or ``drop_height`` (m, with ``gravity`` and ``initial_vertical_velocity``), or None."""
    has_time, has_drop = "deadline" in data, "drop_height" in data
    if has_time and has_drop:
        raise fail("drop_height", "give deadline (s) or drop_height (m), not both")
    if not (has_time or has_drop):
        for key in ("gravity", "initial_vertical_velocity"):
            if key in data:
                raise fail(key, "needs drop_height (m) or deadline (s)")
        return None
    gravity = _number(data.get("gravity", GRAVITY), "gravity", fail)
    if not gravity > 0:
        raise fail("gravity", f"must be > 0 m/s^2 (got {gravity:g})")
    v0 = _number(data.get("initial_vertical_velocity", 0.0), "initial_vertical_velocity", fail)
    try:
        if has_time:
            seconds = _number(data["deadline"], "deadline", fail)
            if not seconds > 0:
                raise fail("deadline", f"must be a positive number of seconds (got {seconds:g})")
            return Deadline(seconds, None, gravity, v0)
        height = _number(data["drop_height"], "drop_height", fail)
        if height < 0:
            raise fail("drop_height", f"must be a height >= 0 m (got {height:g})")
        return Deadline.from_drop(height, gravity, v0)
    except InputError as exc:
        if exc.source is not None:
            raise
        raise fail(exc.field, exc.detail) from None


def _load_robot(data: dict[str, Any], base_dir, fail, max_acceleration: float | None = None) -> Robot:
    builtins = ", ".join(builtin_robots())
    if "robot" not in data:
        raise fail("robot", f"missing; give a built-in robot ({builtins}) or a path to a robot "
                            "TOML file relative to this scenario's directory")
    ref = data["robot"]
    if not isinstance(ref, str) or not ref.strip():
        raise fail("robot", f"must be a built-in robot name ({builtins}) or a path (got {ref!r})")
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    looks_like_path = ref.endswith((".toml", ".urdf")) or "/" in ref or "\\" in ref
    if not looks_like_path and ref in builtin_robots():
        return load_robot(ref)
    path = Path(ref) if Path(ref).is_absolute() else base / ref
    if not path.is_file():
        if looks_like_path:
            raise fail("robot", f"no robot file {str(path)!r}; paths are relative to the scenario's "
                                f"directory (built-ins: {builtins})")
        raise fail("robot", f"unknown robot {ref!r}; built-ins are {builtins}, or give a path to a "
                            ".toml or .urdf file relative to the scenario's directory")
    return load_robot(str(path), max_acceleration=max_acceleration)  # errors inside name that file: pass them on


def _attitude(data: dict[str, Any], which: str, fail, required: bool) -> np.ndarray:
    euler_key, quat_key = f"{which}_attitude", f"{which}_quaternion"
    has_euler, has_quat = euler_key in data, quat_key in data
    if has_euler and has_quat:
        raise fail(quat_key, f"give either {euler_key} (Euler XYZ, deg) or {quat_key} "
                             "([w, x, y, z]), not both")
    if has_euler:
        angles = _vector(data[euler_key], 3, euler_key, fail,
                         what="3 Euler XYZ angles [phi, rho, psi] in degrees")
        return quat_from_euler_xyz(np.radians(angles))
    if has_quat:
        q = _vector(data[quat_key], 4, quat_key, fail, what="4 numbers [w, x, y, z]")
        scale = float(np.max(np.abs(q)))
        if scale == 0.0:
            raise fail(quat_key, f"must not be all zero (got {q.tolist()})")
        q = q / scale  # scaled first: huge entries would overflow the norm
        return q / np.linalg.norm(q)
    if required:
        raise fail(euler_key, f"missing; give {euler_key} = [phi, rho, psi] (deg) or "
                              f"{quat_key} = [w, x, y, z]")
    return np.array([1.0, 0.0, 0.0, 0.0])


def _per_joint(value: Any, j: int, fld: str, fail, unit: str) -> np.ndarray:
    """A number for every joint or a list of one per joint; > 0 (``inf``: no limit)."""
    if isinstance(value, list):
        out = _vector(value, j, fld, fail, what=f"{j} numbers ({unit}), one per joint", allow_inf=True)
        for k, v in enumerate(out):
            if not v > 0:
                raise fail(f"{fld}[{k}]", f"joint {k + 1}: must be > 0 {unit} (got {v})")
        return out
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail(fld, f"must be a number ({unit}) or a list of {j}, one per joint (got {value!r})")
    number = _number(value, fld, fail, allow_inf=True)
    if not number > 0:
        raise fail(fld, f"must be > 0 {unit} (got {number})")
    return np.full(j, number)


def _limits(data: dict[str, Any], robot: Robot, fail) -> Limits:
    j = robot.n_joints
    spec = data.get("joint_limits", "robot")
    if isinstance(spec, str):
        if spec == "robot":
            position = robot.position_limits
        elif spec == "none":
            position = np.tile([-np.inf, np.inf], (j, 1))
        else:
            raise fail("joint_limits", f"must be \"robot\", \"none\" or a list of {j} [lo, hi] "
                                       f"pairs in rad (got {spec!r})")
    elif isinstance(spec, list):
        if len(spec) != j:
            raise fail("joint_limits", f"needs {j} [lo, hi] pairs (rad), one per joint (got {len(spec)})")
        position = np.empty((j, 2))
        for k, pair in enumerate(spec):
            fld = f"joint_limits[{k}]"
            position[k] = _vector(pair, 2, fld, fail, what=f"2 numbers [lo, hi] (rad) for joint {k + 1}",
                                  allow_inf=True)
            lo, hi = position[k]
            if not lo < hi:
                raise fail(fld, f"joint {k + 1}: needs lo < hi (got [{lo}, {hi}])")
    else:
        raise fail("joint_limits", f"must be \"robot\", \"none\" or a list of {j} [lo, hi] pairs "
                                   f"in rad (got {spec!r})")
    velocity = robot.velocity_limits
    if "max_velocity" in data:
        velocity = _per_joint(data["max_velocity"], j, "max_velocity", fail, "rad/s")
    acceleration = robot.acceleration_limits
    if "max_acceleration" in data:
        acceleration = _per_joint(data["max_acceleration"], j, "max_acceleration", fail, "rad/s^2")
    return Limits(np.asarray(position, float), np.asarray(velocity, float), np.asarray(acceleration, float),
                  robot.torque_limits)


def _objective(value: Any, fail) -> dict[str, float]:
    terms = ", ".join(OBJECTIVE_TERMS)
    if isinstance(value, str):
        if value not in OBJECTIVE_TERMS:
            raise fail("objective", f"unknown term {value!r}; use {terms}, or a table of weights")
        return {value: 1.0}
    if not isinstance(value, dict):
        raise fail("objective", f"must be one of {terms}, or a table of weights such as "
                                f"{{time = 1.0, energy = 0.01}} (got {value!r})")
    weights = {}
    for key, weight in value.items():
        fld = f"objective.{key}"
        if key not in OBJECTIVE_TERMS:
            raise fail(fld, f"unknown term; use {terms}")
        weights[key] = _number(weight, fld, fail)
        if weights[key] < 0:
            raise fail(fld, f"weight must be >= 0 (got {weights[key]})")
    return weights


def _duration(value: Any, fail) -> float | tuple[float, float]:
    if isinstance(value, list):
        lo, hi = _vector(value, 2, "duration", fail, what="2 numbers [lo, hi] (s)")
        return (float(lo), float(hi))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail("duration", f"must be a number of seconds (fixed) or bounds [lo, hi] (got {value!r})")
    return _number(value, "duration", fail)


def _wrap(value: Any, j: int, fail) -> np.ndarray:
    if isinstance(value, bool):
        return np.full(j, value)
    if not isinstance(value, list) or len(value) != j:
        raise fail("wrap", f"must be true, false or a list of {j} booleans, one per joint (got {value!r})")
    for k, v in enumerate(value):
        if not isinstance(v, bool):
            raise fail(f"wrap[{k}]", f"joint {k + 1}: must be true or false (got {v!r})")
    return np.array(value, bool)


def _pointing(table: Any, n: int, fail) -> Pointing:
    if not isinstance(table, dict):
        raise fail("pointing", "must be a table with body and target, one 3-vector per link")
    _reject_unknown(table, _POINTING_KEYS, "pointing.", fail)
    out = {}
    for key, frame in (("body", "its link's frame"), ("target", "the world frame")):
        fld = f"pointing.{key}"
        if key not in table:
            raise fail(fld, f"missing; give {n} 3-vectors, one per link, in {frame}")
        rows = table[key]
        if not isinstance(rows, list) or len(rows) != n:
            got = f"{len(rows)} vector{'' if len(rows) == 1 else 's'}" if isinstance(rows, list) else repr(rows)
            raise fail(fld, f"needs {n} 3-vectors, one per link, in {frame} (got {got})")
        vectors = np.empty((n, 3))
        for i, row in enumerate(rows):
            vectors[i] = _vector(row, 3, f"{fld}[{i}]", fail, what=f"3 numbers for link {i + 1}")
            if not np.any(vectors[i] != 0):
                raise fail(f"{fld}[{i}]", f"link {i + 1}: must be a non-zero vector")
        out[key] = vectors
    return Pointing(out["body"], out["target"])
