"""The one reader of plan directories: a plan's summary, samples and robot, and the problem it answers.

A plan directory (:mod:`ocp.plan.io`) holds ``trajectory.csv``, ``summary.json`` and
``robot.toml``. :meth:`Plan.read` reads it (every command that takes a plan directory goes
through it: ``animate``, ``view``, ``export``, ``track``, ``compare --page-only``, the ``--export``
of a plan just written), :meth:`Plan.from_result` makes the same object from a result in memory,
and :meth:`Plan.problem` gives back the :class:`~ocp.problem.ReorientationProblem` the plan
answers, from the summary's ``problem`` block.

Summaries written before that block are read with fallbacks: the attitudes from
``initial_quaternion`` / ``target_quaternion`` (else the first and last rows), the start shape from
the first row, the limits from ``limits`` (else the robot's), the objective weights and control
from ``params.objective_weights`` / ``params.control`` (else ``time`` and ``acceleration``), the
name from ``params.scenario`` / ``scenario`` (else the directory's name), and the problem's
defaults for the rest (duration bounds, no wrap, no pointing, the default collision margin, zero
angular momentum, the end at rest in the start shape).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ocp.errors import InputError
from ocp.model.robot import Robot, load_robot
from ocp.plan.io import load_plan_robot, read_trajectory, summary_dict
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.problem.deadline import Deadline
from ocp.problem.declaration import ReorientationProblem
from ocp.problem.limits import Limits, Pointing

__all__ = ["Plan"]


@dataclass(frozen=True)
class Plan:
    """What a plan directory holds.

    Attributes
    ----------
    label : str
        Name shown with the plan (the method, or the directory name).
    summary : dict
        The ``summary.json`` content.
    trajectory : Trajectory
        The exported samples: times (N,) from 0, attitude (N, 4), joint arrays (N, j).
    robot : Robot
    directory : Path or None
        Where it was read from (None for a plan made from a result in memory).
    """

    label: str
    summary: dict[str, Any]
    trajectory: Trajectory
    robot: Robot
    directory: Path | None = None

    @classmethod
    def read(cls, directory: str | Path, robot: str | Path | Robot | None = None, label: str | None = None) -> "Plan":
        """Read a plan directory: ``summary.json``, ``trajectory.csv`` and the robot the summary names.

        Parameters
        ----------
        directory : path
        robot : str, path or Robot, optional
            Override the robot (for directories written before plans carried ``robot.toml``).
            Default: the directory's ``robot.toml``, else ``robot_source``, else the built-in
            robot of that name (:func:`ocp.plan.io.load_plan_robot`).
        label : str, optional
            Default: the summary's method.

        Raises
        ------
        InputError
            One line naming the file and the fix when something is missing or malformed.
        """
        directory = Path(directory)
        if not directory.is_dir():
            raise InputError("no such plan directory", source=str(directory))
        summary = _read_summary(directory / "summary.json")
        if robot is None:
            robot = load_plan_robot(directory, summary)
        elif not isinstance(robot, Robot):
            robot = load_robot(robot)
        trajectory = read_trajectory(directory / "trajectory.csv", n_joints=robot.n_joints)
        return cls(label or str(summary.get("method") or directory.name), summary, trajectory, robot, directory)

    @classmethod
    def from_result(cls, result: Result, label: str | None = None, extra: dict[str, Any] | None = None) -> "Plan":
        """The plan of an in-memory result: its summary as :func:`ocp.plan.io.summary_dict` writes it
        (with ``extra``), its samples with the time counted from 0."""
        return cls(label or result.method, summary_dict(result, extra), result.trajectory.from_zero(), result.robot)

    @property
    def duration(self) -> float:
        return float(self.trajectory.t[-1])

    @property
    def params(self) -> dict[str, Any]:
        """The summary's ``params`` (empty when it has none)."""
        params = self.summary.get("params")
        return params if isinstance(params, dict) else {}

    @property
    def source(self) -> str:
        """Where the summary came from, for error messages."""
        return str(self.directory / "summary.json") if self.directory is not None else f"plan {self.label}"

    @property
    def initial_quaternion(self) -> np.ndarray:
        """The attitude (4,) the plan starts from."""
        q = self.summary.get("initial_quaternion")
        return np.asarray(q if q is not None else self.trajectory.quaternion[0], float)

    @property
    def target_quaternion(self) -> np.ndarray:
        """The attitude (4,) the plan aims at."""
        q = self.summary.get("target_quaternion")
        return np.asarray(q if q is not None else self.trajectory.quaternion[-1], float)

    @property
    def limits(self) -> Limits:
        """The limits the plan was made and checked with: the summary's ``limits``, else the robot's."""
        data = self.summary.get("limits")
        if not data:
            return Limits.from_robot(self.robot)
        return Limits.from_dict(data, self.robot.n_joints, source=self.source)

    def limit(self, kind: str) -> np.ndarray:
        """Speed (``"velocity"``) or acceleration (``"acceleration"``) limits of :attr:`limits`, (j,), inf where none."""
        return np.asarray(getattr(self.limits, kind), float)

    @property
    def joint_names(self) -> list[str]:
        return [joint.name for joint in self.robot.joints]

    def problem(self) -> ReorientationProblem:
        """The problem the plan answers: the summary's ``problem`` block, with the module docstring's
        fallbacks for what it does not say (summaries written before it).

        Raises
        ------
        InputError
            One line naming ``summary.json`` and the field when the block does not make a valid
            problem for the plan's robot.
        """
        block = self.summary.get("problem")
        if block is not None and not isinstance(block, dict):
            raise InputError("must be an object (or absent)", source=self.source, field="problem")
        block = block or {}
        params = self.params

        def given(key: str, default: Any) -> Any:
            value = block.get(key)
            return default if value is None else value

        j, n = self.robot.n_joints, self.robot.n_links
        limits = (Limits.from_dict(block["limits"], j, source=self.source, field="problem.limits")
                  if block.get("limits") is not None else self.limits)
        pointing = block.get("pointing")
        duration = block.get("duration")
        fields = {
            "robot": self.robot,
            "initial_quaternion": given("initial_quaternion", self.initial_quaternion),
            "target_quaternion": given("target_quaternion", self.target_quaternion),
            "joint_start": given("joint_start", self.trajectory.theta[0]),
            "limits": limits,
            "objective": given("objective", params.get("objective_weights") or {"time": 1.0}),
            "control": given("control", params.get("control") or "acceleration"),
            "jerk_limit": block.get("jerk_limit"),
            "wrap": block.get("wrap"),
            "pointing": None if pointing is None else Pointing.from_dict(pointing, n, source=self.source,
                                                                         field="problem.pointing"),
            "name": str(given("name", params.get("scenario") or self.summary.get("scenario")
                              or (self.directory.name if self.directory is not None else self.label))),
            "initial_joints": block.get("initial_joints"),
            "initial_rates": block.get("initial_rates"),
            "initial_momentum": block.get("initial_momentum"),
            "joint_end": block.get("joint_end"),
            "end_at_rest": given("end_at_rest", True),
            "deadline": None if block.get("deadline") is None else _deadline(block["deadline"], self.source),
        }
        if duration is not None:   # else the problem's default bounds
            fields["duration"] = float(duration) if isinstance(duration, (int, float)) else tuple(duration)
        if block.get("collision_margin") is not None:
            fields["collision_margin"] = block["collision_margin"]
        try:
            return ReorientationProblem(**fields)
        except (InputError, TypeError, ValueError) as exc:
            where = f"problem.{exc.field}" if isinstance(exc, InputError) and exc.field else "problem"
            detail = exc.detail if isinstance(exc, InputError) else " ".join(str(exc).split())
            raise InputError(f"{detail}; fix the problem block or remove it (the plan is then read with its "
                             "fallbacks)", source=self.source, field=where) from None


def _deadline(data: Any, source: str) -> Deadline:
    """The problem block's ``deadline`` object as a :class:`~ocp.problem.deadline.Deadline`."""
    if not isinstance(data, dict) or not isinstance(data.get("seconds", data.get("drop_height")), (int, float)):
        raise InputError("must be an object with seconds (or drop_height), gravity and vertical_velocity",
                         source=source, field="problem.deadline")
    try:
        return Deadline.from_dict(data)
    except InputError as exc:
        raise InputError(exc.detail, source=source, field=f"problem.deadline.{exc.field}") from None


def _read_summary(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise InputError("no summary.json here; give a directory written by reorient solve, baseline, smooth or "
                         "compare", source=str(path.parent))
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"not valid JSON ({' '.join(str(exc).split())})", source=str(path)) from None
    if not isinstance(data, dict):
        raise InputError("must hold a JSON object", source=str(path))
    return data
