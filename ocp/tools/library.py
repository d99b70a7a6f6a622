"""Plan libraries: one scenario solved from many initial attitudes (and momenta), and new plans started
from them.

A *family* is the scenario's problem solved once per initial attitude, the target and everything
else kept (:func:`build_family`, ``reorient family``); with ``--initial-momenta`` once per initial
attitude and initial angular momentum, the product of both lists (a falling robot's reflex table,
over attitude and spin). A *library* is the directory it writes:

    DIR/library.json        schema_version, the scenario's problem block (ocp.plan.io.problem_dict),
                            the solver settings, how the attitudes were chosen
    DIR/index.npz           one row per attitude (below)
    DIR/attitude-000/ ...   one plan directory per attitude, as ``reorient solve --out`` writes it
                            (trajectory.csv, summary.json, robot.toml), plus warmstart.npz
    DIR/family.md           one row per member: offset, momentum, duration, error, where it started
    DIR/family.png          coverage, durations, failures (unless plots are skipped)

``index.npz`` holds, for M members: ``quaternion`` (M, 4) the initial attitudes (scalar first),
``momentum`` (M, 3) the initial angular momenta (N m s, world frame; the scenario's own when the
family has no momenta axis; members are momentum-major: attitude ``a`` of momentum ``p`` is member
``p A + a``),
``offset`` (M, 3) their rotation vectors from the scenario's own initial attitude (world frame, rad),
``duration`` (M,) T (s, NaN where no plan was made), ``success`` (M,) bool (converged and
verified), ``attitude_error_deg`` (M,) (NaN where no plan), ``directory`` (M,) the plan directories'
names, ``parent`` (M,) the member each one started from (-1: solved from the scenario's usual warm
start), ``wall_time_s`` (M,), ``rotation`` (M, 3) the rotation each plan's attitude path makes,
unwrapped (:func:`path_rotation`, rad; NaN where no plan) and ``schema_version``.

``warmstart.npz`` is what a neighbour starts from (:class:`ocp.solver.resolve.PlanStart`): the
free-duration mesh the plan was solved on last before its controller-exact step, ``n_intervals``,
its scaled solution ``w`` and IPOPT's multipliers ``lam_x`` and ``lam_g``, the capsule pairs with
planes (``pairs``) and the joints with torque rows (``torque_joints``); and the controller-exact
solution, ``exact_intervals``, ``exact_w``, ``exact_lam_x``, ``exact_lam_g`` (the multipliers the
neighbour's own controller-exact solve starts from).

**Which attitudes** (:func:`parse_attitudes`). Every attitude is the scenario's initial attitude
turned by a rotation vector ``r`` in the world frame, ``q = exp(r) (x) q0``, with each component of
``r`` along the family's axes (:func:`family_axes`) in ``[-span, +span]`` (default 30 deg):

* a robot whose joint axes are all parallel (planar3) can turn itself about that axis only, so the
  family's one axis is it, in the world frame at the initial attitude: ``grid:N`` is ``N`` angles
  evenly spaced over ``[-span, +span]`` (``grid:1`` is the scenario's own attitude);
* any other robot: the world x and y axes (roll and pitch offsets): ``grid:N`` is the ``N x N`` grid;
* ``random:N``: ``N`` offsets drawn uniformly from the same box (seeded);
* ``FILE.csv``: one attitude per line, ``phi,rho,psi`` (Euler XYZ, deg, as scenario files) or
  ``qw,qx,qy,qz``; a first line that is not numbers is a header.

**Warm starts between neighbours** (:func:`build_family`). The first wave solves *anchors* with
the whole pipeline (:meth:`ocp.solver.session.Session.run`): about one attitude in
:data:`ANCHOR_EVERY`, chosen by farthest-point sampling from the attitude nearest the scenario's
own, for each momentum (a member starts from an anchor of its own momentum). The second wave solves every other attitude from its nearest verified anchor
(:meth:`ocp.solver.session.Session.resume`: that plan's last free-duration mesh from its solution and
multipliers, its attitude path moved to the new start, then the controller-exact step from that
plan's controller-exact multipliers), among the anchors whose plans, continued there, still turn the
short way round (:func:`nearest_member`); with none, with the whole pipeline. Each task
depends on its inputs alone, so a family gives the same plans on one process, local processes or a
Dask cluster (:func:`ocp.solver.executor.run_tasks`); the wave order is fixed by the attitudes only.

:class:`Library` reads a library back; :meth:`Library.plan` answers a new initial attitude (and
momentum) from the nearest member the same way: among the members of the nearest momentum, the
nearest attitude.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ocp.errors import InputError, ReorientError
from ocp.model.rotations import (attitude_error_deg, axis_angle, normalize_quat, quat_conjugate, quat_from_euler_xyz,
                                 quat_from_rotvec, quat_multiply)
from ocp.plan.result import Result
from ocp.problem import ReorientationProblem
from ocp.solver.resolve import PlanStart, WarmStart, moved_attitudes
from ocp.solver.settings import SolverSettings

__all__ = ["Attitudes", "Member", "Library", "LibraryIndex", "build_family", "family_axes", "parse_attitudes",
           "parse_momenta", "read_momenta_csv",
           "read_attitudes_csv", "choose_anchors", "check_out", "path_rotation", "continued_turn", "nearest_member",
           "LONG_WAY_TOLERANCE_DEG", "solve_from", "plan_start", "SCHEMA_VERSION", "DEFAULT_SPAN_DEG", "ANCHOR_EVERY",
           "INDEX_FILE", "MANIFEST_FILE", "WARM_FILE", "FIGURE_FILE", "TABLE_FILE", "StoredSolution", "write_table"]

SCHEMA_VERSION = 1
INDEX_FILE = "index.npz"
MANIFEST_FILE = "library.json"
WARM_FILE = "warmstart.npz"
FIGURE_FILE = "family.png"
TABLE_FILE = "family.md"
DEFAULT_SPAN_DEG = 30.0
ANCHOR_EVERY = 3
"""About one attitude in this many is an anchor, solved with the whole pipeline; on a 1-D grid every
other attitude is then next to one."""
LONG_WAY_TOLERANCE_DEG = 1.0
"""A member is a start for another attitude only if its plan, continued there, turns at most this much
past 180 deg (:func:`nearest_member`)."""

Progress = Callable[[str], None]


# --------------------------------------------------------------------------------------------
# Which attitudes
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Attitudes:
    """The initial attitudes of a family.

    Attributes
    ----------
    quaternion : ndarray, shape (M, 4)
        Unit quaternions, scalar first.
    offset : ndarray, shape (M, 3)
        Rotation vectors (world frame, rad) from the scenario's initial attitude to each.
    spec : str
        How they were chosen (``grid:7``, ``random:20``, a file name).
    """

    quaternion: np.ndarray
    offset: np.ndarray
    spec: str

    def __len__(self) -> int:
        return len(self.quaternion)


def family_axes(problem: ReorientationProblem) -> np.ndarray:
    """The world axes (d, 3) a family's offsets are taken about (module docstring): the joint axis, in
    the world frame at the initial attitude, for a robot whose joint axes are all parallel; else the
    world x and y axes."""
    from ocp.model.rotations import quat_to_matrix

    axes = np.asarray(problem.robot.axes, float)
    if np.all(np.linalg.norm(np.cross(axes, axes[0]), axis=1) < 1e-9):
        axis = quat_to_matrix(problem.initial_quaternion) @ (axes[0] / np.linalg.norm(axes[0]))
        axis[np.abs(axis) < 1e-15] = 0.0
        return axis[None, :]
    return np.eye(3)[:2]


def _count(text: str, spec: str) -> int:
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        raise InputError(f"{spec}: N must be an integer >= 1 (e.g. grid:7)", field="--initial-attitudes")
    return count


def parse_attitudes(spec: str, problem: ReorientationProblem, span_deg: float = DEFAULT_SPAN_DEG,
                    seed: int = 0) -> Attitudes:
    """The attitudes of ``grid:N``, ``random:N`` or ``FILE.csv`` for ``problem`` (module docstring).

    Raises
    ------
    InputError
        One line naming ``--initial-attitudes`` (or the file and line) and the fix.
    """
    if not (math.isfinite(span_deg) and 0.0 < span_deg <= 180.0):
        raise InputError(f"must be in (0, 180] deg (got {span_deg:g})", field="--span")
    kind, sep, rest = spec.partition(":")
    if sep and kind in ("grid", "random"):
        count = _count(rest, spec)
        axes = family_axes(problem)
        span = math.radians(span_deg)
        if kind == "grid":
            values = np.linspace(-span, span, count) if count > 1 else np.zeros(1)
            grids = np.meshgrid(*([values] * len(axes)), indexing="ij")
            coefficients = np.column_stack([g.ravel() for g in grids])
        else:
            coefficients = np.random.default_rng(seed).uniform(-span, span, (count, len(axes)))
        offsets = coefficients @ axes
        offsets[np.abs(offsets) < 1e-15] = 0.0
        return Attitudes(_turned(problem.initial_quaternion, offsets), offsets, spec)
    path = Path(spec)
    if path.suffix.lower() != ".csv":
        raise InputError(f"must be grid:N, random:N or a FILE.csv (got {spec!r})", field="--initial-attitudes")
    return read_attitudes_csv(path, problem)


def _turned(q0: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """``exp(offset) (x) q0`` for each offset (M, 3): (M, 4), the scalar part made >= 0."""
    q = normalize_quat(quat_multiply(quat_from_rotvec(np.atleast_2d(offsets)), np.asarray(q0, float)[None, :]))
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def _offsets(q0: np.ndarray, quaternions: np.ndarray) -> np.ndarray:
    """Rotation vectors (M, 3), world frame, from ``q0`` to each of ``quaternions`` (M, 4)."""
    return axis_angle(quat_multiply(quaternions, quat_conjugate(np.asarray(q0, float))[None, :]))


def read_attitudes_csv(path: str | Path, problem: ReorientationProblem) -> Attitudes:
    """Attitudes from a CSV file: ``phi,rho,psi`` (Euler XYZ, deg) or ``qw,qx,qy,qz`` per line; a first
    line that is not numbers is a header.

    Raises
    ------
    InputError
        Naming the file and the line: not found, no rows, a row of another width, a value that is not
        a finite number, a zero quaternion.
    """
    path = Path(path)
    rows = _csv_rows(path, "no such attitude file; give grid:N, random:N or an existing FILE.csv",
                     "has no attitudes; write one per line: phi,rho,psi (deg) or qw,qx,qy,qz")
    width = len(rows[0][1])
    if width not in (3, 4):
        raise InputError(f"line {rows[0][0]} has {width} values; write phi,rho,psi (deg) or qw,qx,qy,qz",
                         source=str(path))
    values = []
    for number, row in rows:
        numbers = _numbers(row)
        if numbers is None or len(numbers) != width:
            raise InputError(f"line {number}: {','.join(row)!r} is not {width} finite numbers like line "
                             f"{rows[0][0]}; fix or delete it", source=str(path))
        if width == 4 and np.linalg.norm(numbers) < 1e-12:
            raise InputError(f"line {number}: a zero quaternion; give a unit quaternion qw,qx,qy,qz", source=str(path))
        values.append(numbers)
    data = np.asarray(values, float)
    quaternions = normalize_quat(data) if width == 4 else quat_from_euler_xyz(np.radians(data))
    quaternions = np.atleast_2d(quaternions)
    quaternions = quaternions * np.where(quaternions[:, :1] < 0, -1.0, 1.0)
    return Attitudes(quaternions, _offsets(problem.initial_quaternion, quaternions), path.name)


def parse_momenta(spec: str | None, problem: ReorientationProblem) -> np.ndarray:
    """The initial angular momenta (P, 3) of a family (N m s, world frame, about the CM): ``None`` gives the
    scenario's own (one row); ``"Lx,Ly,Lz;Lx,Ly,Lz;..."`` a list; ``FILE.csv`` one ``Lx,Ly,Lz`` a line (a
    first line that is not numbers is a header).

    Raises
    ------
    InputError
        One line naming ``--initial-momenta`` (or the file and line) and the fix.
    """
    if spec is None:
        return np.asarray(problem.initial_momentum, float)[None, :]
    if spec.strip().lower().endswith(".csv"):
        return read_momenta_csv(spec)
    rows = []
    for part in spec.split(";"):
        numbers = _numbers(part.split(","))
        if numbers is None or len(numbers) != 3:
            raise InputError(f"{part.strip()!r} is not three finite numbers Lx,Ly,Lz (N m s); give "
                             "Lx,Ly,Lz;Lx,Ly,Lz;... or a FILE.csv", field="--initial-momenta")
        rows.append(numbers)
    return _distinct(np.asarray(rows, float), "--initial-momenta")


def read_momenta_csv(path: str | Path) -> np.ndarray:
    """Initial angular momenta (P, 3) from a CSV file, ``Lx,Ly,Lz`` (N m s) a line."""
    path = Path(path)
    rows = _csv_rows(path, "no such momentum file; give Lx,Ly,Lz;... or an existing FILE.csv",
                     "has no momenta; write one per line: Lx,Ly,Lz (N m s)")
    values = []
    for number, row in rows:
        numbers = _numbers(row)
        if numbers is None or len(numbers) != 3:
            raise InputError(f"line {number}: {','.join(row)!r} is not three finite numbers Lx,Ly,Lz; fix or "
                             "delete it", source=str(path))
        values.append(numbers)
    return _distinct(np.asarray(values, float), path.name)


def _distinct(momenta: np.ndarray, where: str) -> np.ndarray:
    """``momenta`` when no two rows are equal; else one line naming them."""
    for i in range(len(momenta)):
        for k in range(i):
            if np.array_equal(momenta[i], momenta[k]):
                raise InputError(f"momenta {k + 1} and {i + 1} are the same ({', '.join(f'{v:g}' for v in momenta[i])}); "
                                 "give each once", field=where)
    return momenta


def _csv_rows(path: Path, missing: str, empty: str) -> list[tuple[int, list[str]]]:
    """The non-blank rows of a CSV file with their line numbers, a first line that is not numbers (a
    header) left out; :class:`InputError` naming the file with ``missing`` or ``empty`` as the fix."""
    if not path.is_file():
        raise InputError(missing, source=str(path))
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            rows = [(n, row) for n, row in enumerate(csv.reader(fh), start=1) if any(c.strip() for c in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot be read as CSV ({' '.join(str(exc).split())})", source=str(path)) from None
    if rows and not _numbers(rows[0][1]):
        rows = rows[1:]
    if not rows:
        raise InputError(empty, source=str(path))
    return rows


def _numbers(row: Sequence[str]) -> list[float] | None:
    try:
        numbers = [float(c) for c in row]
    except ValueError:
        return None
    return numbers if all(math.isfinite(v) for v in numbers) else None


def choose_anchors(quaternions: np.ndarray, q0: np.ndarray, count: int | None = None) -> list[int]:
    """The anchors of a family (module docstring): ``count`` attitudes (default ``ceil(M / ANCHOR_EVERY)``)
    by farthest-point sampling, from the one nearest ``q0``; ties go to the lower index."""
    m = len(quaternions)
    count = max(1, math.ceil(m / ANCHOR_EVERY)) if count is None else int(count)
    if not 1 <= count <= m:
        raise InputError(f"must be between 1 and the {m} attitudes (got {count})", field="--anchors")
    first = int(np.argmin(attitude_error_deg(quaternions, q0)))
    chosen = [first]
    nearest = attitude_error_deg(quaternions, quaternions[first])
    while len(chosen) < count:
        k = int(np.argmax(np.round(nearest, 9)))
        chosen.append(k)
        nearest = np.minimum(nearest, attitude_error_deg(quaternions, quaternions[k]))
    return chosen


def path_rotation(quaternion: np.ndarray) -> np.ndarray:
    """The rotation from the first to the last attitude of a path (N, 4), unwrapped along it: a rotation
    vector (3,), rad, world frame, whose norm passes 180 deg when the path goes the long way round
    (the relative quaternions' signs kept continuous along the path, so that their scalar part turns
    negative past 180 deg)."""
    q = normalize_quat(np.asarray(quaternion, float))
    rel = quat_multiply(q, quat_conjugate(q[0])[None, :])
    flips = np.concatenate([[1.0], np.where(np.sum(rel[1:] * rel[:-1], axis=1) < 0, -1.0, 1.0)])
    last = rel[-1] * np.prod(flips)
    norm = float(np.linalg.norm(last[1:]))
    if norm < 1e-15:
        return np.zeros(3)
    return last[1:] / norm * 2.0 * math.atan2(norm, float(last[0]))


def continued_turn(rotation: np.ndarray, q_member: np.ndarray, q_new: np.ndarray) -> float:
    """The angle (rad, in [0, 2 pi]) a plan that turns by ``rotation`` (3,) from ``q_member``
    (:func:`path_rotation`) turns when continued to start at ``q_new`` with the same target.

    The plan's rotation as a quaternion whose sign follows the path (scalar part negative past 180 deg),
    ``Q``, times the inverse of the short rotation ``D`` from ``q_member`` to ``q_new``: the target is
    ``Q q_member = (Q D^-1) q_new``, and ``Q D^-1`` keeps the sign ``Q`` has as ``D`` grows from the
    identity."""
    path = quat_from_rotvec(np.asarray(rotation, float))
    step = quat_multiply(normalize_quat(np.asarray(q_new, float)), quat_conjugate(normalize_quat(q_member)))
    step = step if step[0] >= 0 else -step
    continued = quat_multiply(path, quat_conjugate(step))
    return 2.0 * math.atan2(float(np.linalg.norm(continued[1:])), float(continued[0]))


def nearest_member(quaternions: np.ndarray, rotations: np.ndarray, candidates: Sequence[int],
                   q_new: np.ndarray, any_way: bool = False) -> int:
    """The candidate member nearest ``q_new`` whose plan, continued to start there, turns the short way
    (at most 180 deg + :data:`LONG_WAY_TOLERANCE_DEG`), or -1 when none does; with ``any_way``, the
    nearest whichever way it turns.

    Continuation keeps the way round: the plan of an anchor at exactly 180 deg, continued past it, turns
    the long way (planar3-flip at -6.5 deg from one at 0: T = 3.096 s, against 2.928 s the short way).
    That holds at zero momentum, where both ways round take as long; a drifting robot's plans turn the
    way its drift helps, the long way included (planar3-spin from -10 deg: 190 deg), so for them
    (``any_way``) the way round is not a reason to refuse a neighbour."""
    limit = math.inf if any_way else math.pi + math.radians(LONG_WAY_TOLERANCE_DEG)
    best, best_angle = -1, math.inf
    for k in candidates:
        angle = float(attitude_error_deg(quaternions[k], q_new))
        if angle < best_angle and continued_turn(rotations[k], quaternions[k], q_new) <= limit:
            best, best_angle = int(k), angle
    return best


# --------------------------------------------------------------------------------------------
# One member: a task of run_tasks
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StoredSolution:
    """``warmstart.npz``: the free-duration mesh a plan was solved on last (module docstring)."""

    n_intervals: int
    point: WarmStart
    pairs: np.ndarray
    torque_joints: np.ndarray
    exact: WarmStart | None = None
    exact_intervals: int = 0

    def write(self, path: Path) -> None:
        exact = {} if self.exact is None else {"exact_intervals": self.exact_intervals, "exact_w": self.exact.w,
                                               "exact_lam_x": self.exact.lam_x, "exact_lam_g": self.exact.lam_g}
        np.savez(path, schema_version=SCHEMA_VERSION, n_intervals=self.n_intervals, w=self.point.w,
                 lam_x=self.point.lam_x, lam_g=self.point.lam_g, pairs=self.pairs, torque_joints=self.torque_joints,
                 **exact)

    def start(self, guess) -> PlanStart:
        """The :class:`~ocp.solver.resolve.PlanStart` of this solution with ``guess``."""
        return PlanStart(guess, self.n_intervals, self.point, self.pairs, self.torque_joints, self.exact,
                         self.exact_intervals)

    @classmethod
    def read(cls, path: Path) -> "StoredSolution | None":
        """The stored solution, or None when the file is missing or not one."""
        if not path.is_file():
            return None
        try:
            with np.load(path) as data:
                exact = (WarmStart(data["exact_w"], data["exact_lam_x"], data["exact_lam_g"])
                         if "exact_w" in data.files else None)
                return cls(int(data["n_intervals"]), WarmStart(data["w"], data["lam_x"], data["lam_g"]),
                           np.asarray(data["pairs"], bool), np.asarray(data["torque_joints"], int), exact,
                           int(data["exact_intervals"]) if exact is not None else 0)
        except (OSError, KeyError, ValueError):
            return None


@dataclass(frozen=True)
class Member:
    """One attitude of a family, solved (what a task sends back).

    Attributes
    ----------
    index : int
    result : Result
        Verified, without its interpolant (closures do not cross process boundaries).
    stored : StoredSolution or None
    parent : int
        The member it started from (-1: the scenario's usual warm start).
    wall_time_s : float
    """

    index: int
    result: Result
    stored: StoredSolution | None
    parent: int
    wall_time_s: float


@dataclass(frozen=True)
class _Task:
    index: int
    problem: ReorientationProblem
    settings: SolverSettings
    start: PlanStart | None
    parent: int


def _stored(session) -> StoredSolution | None:
    """The solution the controller-exact step re-meshed (else the last converged one) and its working sets."""
    target, exact = session.before_exact, session.after_exact
    for _job, sets, sol in reversed(session.solutions):
        if sol.success and sol.lam_x is not None and (target is None or sol is target):
            return StoredSolution(sol.nlp.n_intervals, _point(sol), np.asarray(sets.pairs, bool),
                                  np.asarray(sets.torque_joints, int), None if exact is None else _point(exact),
                                  0 if exact is None else exact.nlp.n_intervals)
    return None


def _point(sol) -> WarmStart:
    return WarmStart(np.asarray(sol.w), np.asarray(sol.lam_x), np.asarray(sol.lam_g))


def solve_from(problem: ReorientationProblem, settings: SolverSettings, start: PlanStart | None = None,
               progress: Progress | None = None) -> tuple[Result, StoredSolution | None]:
    """Plan ``problem`` from ``start`` (:meth:`~ocp.solver.session.Session.resume`), or with the whole
    pipeline when None; with the plan's lower bound, as :func:`ocp.solver.solve.solve` gives it.

    Returns the verified result and the solution a neighbour can start from."""
    from ocp.solver.session import Session
    from ocp.solver.solve import add_bound

    session = Session(problem, settings, progress)
    result = session.run("auto") if start is None else session.resume(start)
    result = add_bound(replace(result, problem=problem), problem, progress)
    return result, _stored(session)


def _solve_member(task: _Task) -> Member:
    started = time.perf_counter()
    result, stored = solve_from(task.problem, task.settings, task.start)
    return Member(task.index, replace(result, interpolant=None), stored, task.parent, time.perf_counter() - started)


def plan_start(directory: Path, problem: ReorientationProblem) -> PlanStart:
    """The start a member's plan directory offers ``problem`` (another initial attitude): its samples with
    the attitude path moved to ``problem``'s start, and its stored solution when there is one."""
    from ocp.plan.plan import Plan
    from ocp.warmstart.guess import guess_from_arrays

    plan = Plan.read(directory)
    traj = plan.trajectory
    quaternion = moved_attitudes(traj.quaternion, traj.t / traj.t[-1], problem.initial_quaternion)
    guess = guess_from_arrays(traj.t, quaternion, traj.theta, traj.dtheta, traj.ddtheta,
                              f"library plan {directory.name}")
    stored = StoredSolution.read(directory / WARM_FILE)
    if stored is None:
        return PlanStart(guess, int(plan.params.get("nodes") or len(traj.t) - 1))
    return stored.start(guess)


def _start_in_memory(member: Member, problem: ReorientationProblem) -> PlanStart:
    """:func:`plan_start` of a member just solved (the same samples as its directory holds)."""
    from ocp.warmstart.guess import guess_from_arrays

    traj = member.result.trajectory.from_zero()
    quaternion = moved_attitudes(traj.quaternion, traj.t / traj.t[-1], problem.initial_quaternion)
    guess = guess_from_arrays(traj.t, quaternion, traj.theta, traj.dtheta, traj.ddtheta,
                              f"library plan {_name(member.index)}")
    stored = member.stored
    if stored is None:
        return PlanStart(guess, int(member.result.params.get("nodes") or len(traj.t) - 1))
    return stored.start(guess)


def _name(index: int) -> str:
    return f"attitude-{index:03d}"


# --------------------------------------------------------------------------------------------
# The family
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LibraryIndex:
    """``index.npz`` (module docstring), one row per attitude."""

    quaternion: np.ndarray
    offset: np.ndarray
    duration: np.ndarray
    success: np.ndarray
    attitude_error_deg: np.ndarray
    directory: np.ndarray
    parent: np.ndarray
    wall_time_s: np.ndarray
    rotation: np.ndarray
    momentum: np.ndarray | None = None

    def write(self, path: Path) -> None:
        np.savez(path, schema_version=SCHEMA_VERSION, **{k: np.asarray(v) for k, v in asdict(self).items()
                                                         if v is not None})

    @classmethod
    def read(cls, path: Path) -> "LibraryIndex":
        """The index; ``momentum`` is None in a library written before families had momenta."""
        if not path.is_file():
            raise InputError("no index.npz here; give a directory written by reorient family", source=str(path.parent))
        try:
            with np.load(path, allow_pickle=False) as data:
                return cls(**{name: np.asarray(data[name]) for name in cls.__dataclass_fields__
                              if name in data.files or name != "momentum"})
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"not a library index ({' '.join(str(exc).split())}); write it again with reorient "
                             "family", source=str(path)) from None


def check_out(out: Path) -> None:
    """Refuse an ``--out`` that is a file, or a directory that is neither empty nor a library."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST_FILE).is_file():
        raise InputError(f"--out {out} is a directory that is not empty and holds no library; choose another --out")


def build_family(problem: ReorientationProblem, settings: SolverSettings, attitudes: Attitudes, out: str | Path,
                 jobs: int = 1, scheduler: str | None = None, anchors: int | None = None,
                 progress: Progress | None = None, plots: bool = True,
                 momenta: np.ndarray | None = None) -> LibraryIndex:
    """Solve ``problem`` from every initial attitude of ``attitudes`` (and momentum of ``momenta``) and
    write the library ``out``.

    Parameters
    ----------
    problem : ReorientationProblem
        The scenario; its initial attitude is replaced by each of ``attitudes``.
    settings : SolverSettings
    attitudes : Attitudes
    out : path
        The library directory (created; an existing library there is overwritten).
    jobs, scheduler
        Where the tasks run (:func:`ocp.solver.executor.run_tasks`).
    anchors : int, optional
        Attitudes solved with the whole pipeline, per momentum (default :func:`choose_anchors`').
    progress : callable, optional
        One line per finished member (``family: 3/7 ...``).
    plots : bool
        Write ``family.png``.
    momenta : ndarray, shape (P, 3), optional
        Initial angular momenta (N m s, world frame; :func:`parse_momenta`): the family is every
        attitude at every momentum, momentum-major. Default: the scenario's own.

    Returns
    -------
    LibraryIndex
    """
    from ocp.plan.io import problem_dict
    from ocp.solver.executor import run_tasks

    out = Path(out)
    check_out(out)
    momenta = parse_momenta(None, problem) if momenta is None else np.atleast_2d(np.asarray(momenta, float))
    a_count, p_count = len(attitudes), len(momenta)
    m = a_count * p_count
    quaternions = np.tile(attitudes.quaternion, (p_count, 1))                 # (M, 4), momentum-major
    momentum = np.repeat(momenta, a_count, axis=0)                            # (M, 3)
    per_momentum = choose_anchors(attitudes.quaternion, problem.initial_quaternion, anchors)
    chosen = [p * a_count + k for p in range(p_count) for k in per_momentum]
    members: list[Member | ReorientError | None] = [None] * m
    problems = [problem.replace(initial_quaternion=q, initial_momentum=L) for q, L in zip(quaternions, momentum)]
    _remove_old_members(out)
    out.mkdir(parents=True, exist_ok=True)
    done = [0]

    def report(slot: int, value) -> None:
        done[0] += 1
        if progress is None:
            return
        deg = np.degrees(attitudes.offset[slot % a_count])
        where = f"{_name(slot)} (offset " + ", ".join(f"{v:+.3g}" for v in deg) + " deg" + (
            "" if p_count == 1 else ", momentum " + ", ".join(f"{v:g}" for v in momentum[slot]) + " N m s") + ")"
        if isinstance(value, ReorientError):
            progress(f"family: {done[0]}/{m} {where}: failed: {value}")
        else:
            res = value.result
            how = "whole pipeline" if value.parent < 0 else f"from {_name(value.parent)}"
            progress(f"family: {done[0]}/{m} {where}: {'verified' if res.success else 'FAILED'}, "
                     f"T = {res.duration:.4f} s, {res.iterations} iterations, {value.wall_time_s:.2f} s ({how})")

    tasks = [_Task(k, problems[k], settings, None, -1) for k in chosen]
    for k, value in zip(chosen, run_tasks(_solve_member, tasks, jobs=jobs, scheduler=scheduler,
                                          progress=lambda d: report(chosen[d.index], d.value)), strict=True):
        members[k] = value
    good = [k for k in chosen if isinstance(members[k], Member) and members[k].result.success]
    rotations = np.zeros((m, 3))
    for k in good:
        rotations[k] = path_rotation(members[k].result.trajectory.quaternion)
    rest = [k for k in range(m) if k not in chosen]
    tasks = []
    for k in rest:
        own = [g for g in good if g // a_count == k // a_count]   # a start of the same momentum
        parent = nearest_member(quaternions, rotations, own, quaternions[k], any_way=problems[k].drifts)
        start = _start_in_memory(members[parent], problems[k]) if parent >= 0 else None
        tasks.append(_Task(k, problems[k], settings, start, parent))
    for k, value in zip(rest, run_tasks(_solve_member, tasks, jobs=jobs, scheduler=scheduler,
                                        progress=lambda d: report(rest[d.index], d.value)), strict=True):
        members[k] = value
    index = _write_members(out, members, attitudes, problem, momentum)
    manifest = {"schema_version": SCHEMA_VERSION, "scenario": problem.name, "attitudes": attitudes.spec,
                "momenta": momenta, "anchors": [_name(k) for k in chosen], "axes": family_axes(problem),
                "settings": _settings_dict(settings), "problem": problem_dict(problem)}
    from ocp.plan.io import _clean
    (out / MANIFEST_FILE).write_text(json.dumps(_clean(manifest), indent=2) + "\n", encoding="utf-8")
    write_table(out / TABLE_FILE, index, family_axes(problem), f"Family of {problem.name}: {attitudes.spec}"
                + ("" if p_count == 1 else f" x {p_count} initial momenta"))
    if plots:
        from ocp.viz.family import plot_family
        plot_family(index, family_axes(problem), out / FIGURE_FILE, title=f"Family of {problem.name}: {attitudes.spec}")
    return index


def write_table(path: Path, index: LibraryIndex, axes: np.ndarray, title: str) -> Path:
    """``family.md``: one row per member, its offset (deg, about the family's axes), initial momentum
    (N m s), duration, attitude error, verification and the member it started from."""
    offsets = np.degrees(np.asarray(index.offset, float) @ np.asarray(axes, float).T)
    names = ["about the joint axis"] if len(axes) == 1 else ["about x", "about y"]
    lines = [f"# {title}", "", f"{int(np.sum(index.success))} of {len(index.success)} plans verified.", "",
             "| plan | " + " | ".join(f"offset {n} (deg)" for n in names)
             + " | initial momentum (N m s) | T (s) | attitude error (deg) | verification | started from |",
             "|---|" + "---:|" * len(names) + "---|---:|---:|---|---|"]
    for k, name in enumerate(index.directory):
        parent = int(index.parent[k])
        lines.append(f"| {name} | " + " | ".join(f"{v:+.2f}" for v in offsets[k])
                     + " | " + ", ".join(f"{v:g}" for v in index.momentum[k])
                     + f" | {index.duration[k]:.4f} | {index.attitude_error_deg[k]:.2g} | "
                     + ("verified" if index.success[k] else "FAILED") + " | "
                     + ("whole pipeline" if parent < 0 else str(index.directory[parent])) + " |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _remove_old_members(out: Path) -> None:
    """Delete the plan directories an earlier library in ``out`` listed (and only those)."""
    import shutil

    if not (out / INDEX_FILE).is_file():
        return
    try:
        names = [str(name) for name in LibraryIndex.read(out / INDEX_FILE).directory]
    except InputError:
        return
    for name in names:
        if name.startswith("attitude-") and (out / name).is_dir():
            shutil.rmtree(out / name)


def _write_members(out: Path, members: list, attitudes: Attitudes, problem: ReorientationProblem,
                   momentum: np.ndarray) -> LibraryIndex:
    """Each member's plan directory (a refusal's summary for a failed task) and ``index.npz``; ``momentum``
    (M, 3) is each member's initial momentum."""
    from ocp.plan.io import write_refusal, write_result

    m = len(members)
    repeats = m // len(attitudes)
    quaternions, offsets = np.tile(attitudes.quaternion, (repeats, 1)), np.tile(attitudes.offset, (repeats, 1))
    duration, error, wall = np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
    success, parent, rotation = np.zeros(m, bool), np.full(m, -1), np.full((m, 3), np.nan)
    for k, member in enumerate(members):
        directory = out / _name(k)
        if isinstance(member, Member):
            res = member.result
            write_result(directory, res, extra={"scenario": problem.name, "wall_time_s": member.wall_time_s,
                                                "library": {"index": k, "parent": None if member.parent < 0
                                                            else _name(member.parent)}})
            if member.stored is not None:
                member.stored.write(directory / WARM_FILE)
            duration[k], success[k], wall[k], parent[k] = res.duration, res.success, member.wall_time_s, member.parent
            rotation[k] = path_rotation(res.trajectory.quaternion)
            error[k] = np.nan if res.verification is None else res.verification.attitude_error_deg
        else:
            write_refusal(directory, problem.replace(initial_quaternion=quaternions[k], initial_momentum=momentum[k]),
                          member)
    index = LibraryIndex(quaternions, offsets, duration, success, error,
                         np.array([_name(k) for k in range(m)]), parent, wall, rotation, momentum)
    index.write(out / INDEX_FILE)
    return index


def _settings_dict(settings: SolverSettings) -> dict[str, Any]:
    data = asdict(settings)
    data["ipopt"] = dict(settings.ipopt)
    return data


# --------------------------------------------------------------------------------------------
# Reading a library back, and plans from it
# --------------------------------------------------------------------------------------------

class Library:
    """A library directory written by :func:`build_family` (``reorient family``).

    Parameters
    ----------
    directory : path

    Raises
    ------
    InputError
        Not a library directory (no ``library.json`` or ``index.npz``, or malformed).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        manifest = self.directory / MANIFEST_FILE
        if not manifest.is_file():
            raise InputError("no library.json here; give a directory written by reorient family",
                             source=str(self.directory))
        try:
            self.manifest = json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"not valid JSON ({' '.join(str(exc).split())})", source=str(manifest)) from None
        self.index = LibraryIndex.read(self.directory / INDEX_FILE)
        if self.index.momentum is None:   # written before families had momenta: the scenario's, every member
            own = np.asarray(self.manifest.get("problem", {}).get("initial_momentum") or np.zeros(3), float)
            self.index = replace(self.index, momentum=np.tile(own, (len(self.index.quaternion), 1)))
        try:
            self.settings = SolverSettings(**self.manifest["settings"])
        except (KeyError, TypeError) as exc:
            raise InputError(f"has no valid settings ({exc}); write the library again with reorient family",
                             source=str(manifest), field="settings") from None
        self._problem: ReorientationProblem | None = None

    def __len__(self) -> int:
        return len(self.index.quaternion)

    @property
    def problem(self) -> ReorientationProblem:
        """The scenario's problem (its own initial attitude and momentum), from the first member's plan
        directory."""
        if self._problem is None:
            from ocp.plan.plan import Plan
            first = Plan.read(self.directory / str(self.index.directory[0])).problem()
            own = self.manifest["problem"]
            q0 = np.asarray(own["initial_quaternion"], float)
            L0 = np.asarray(own.get("initial_momentum") or np.zeros(3), float)
            self._problem = first.replace(initial_quaternion=q0, initial_momentum=L0)
        return self._problem

    def nearest(self, quaternion: np.ndarray, momentum: np.ndarray | None = None) -> int:
        """The verified member nearest ``quaternion`` (4,) by the angle between attitudes, among those of the
        verified momentum nearest ``momentum`` (3,), N m s (default: the scenario's), and among those whose
        plans, continued there, turn the short way round (:func:`nearest_member`); -1 when none does.

        Raises
        ------
        ReorientError
            The library has no verified plan."""
        good = np.flatnonzero(self.index.success)
        if not good.size:
            raise ReorientError(f"the library {self.directory} holds no verified plan to start from")
        asked = self.problem.initial_momentum if momentum is None else np.asarray(momentum, float)
        gap = np.linalg.norm(self.index.momentum[good] - asked[None, :], axis=1)
        good = good[gap <= gap.min() * (1 + 1e-12) + 1e-15]
        return nearest_member(self.index.quaternion, self.index.rotation, good, np.asarray(quaternion, float),
                              any_way=bool(np.any(asked != 0)))

    def check(self, problem: ReorientationProblem) -> None:
        """Raise :class:`InputError` when ``problem`` is not the library's but for its initial attitude."""
        mine = self.problem
        checks = (("robot", lambda p: p.robot.key()), ("target attitude", lambda p: p.target_quaternion),
                  ("start shape", lambda p: p.joint_start), ("limits", lambda p: json.dumps(p.limits.to_dict())),
                  ("objective", lambda p: json.dumps(dict(p.objective), sort_keys=True)),
                  ("control", lambda p: p.control), ("duration bounds", lambda p: p.duration_bounds))
        for what, value in checks:
            a, b = value(mine), value(problem)
            same = a == b if isinstance(a, str) else np.array_equal(np.asarray(a), np.asarray(b))
            if not same:
                raise InputError(f"the library {self.directory} was made for {mine.name} with another {what}; give a "
                                 "library of this problem, or drop --library", field="--library")

    def plan(self, initial: np.ndarray | ReorientationProblem, settings: SolverSettings | None = None,
             progress: Progress | None = None, momentum: np.ndarray | None = None) -> Result:
        """A verified plan from initial attitude ``initial`` (a quaternion (4,), scalar first, or a
        problem that is the library's but for its initial attitude and momentum), started from the
        nearest member (:meth:`nearest`, :meth:`ocp.solver.session.Session.resume`; the whole pipeline
        if that does not converge).

        Parameters
        ----------
        initial : ndarray, shape (4,), or ReorientationProblem
        settings : SolverSettings, optional
            Default: the library's.
        progress : callable, optional
        momentum : ndarray, shape (3,), optional
            The initial angular momentum (N m s, world frame) with a quaternion ``initial`` (default:
            the scenario's); a problem brings its own.

        Returns
        -------
        Result
            ``result.params["library"]`` names the member it started from.
        """
        if isinstance(initial, ReorientationProblem):
            self.check(initial)
            problem = initial
        else:
            problem = self.problem.replace(initial_quaternion=normalize_quat(np.asarray(initial, float)))
            if momentum is not None:
                problem = problem.replace(initial_momentum=np.asarray(momentum, float))
        k = self.nearest(problem.initial_quaternion, problem.initial_momentum)
        if k < 0 and progress is not None:
            progress("library: every plan, continued to this attitude, would turn the long way round; "
                     "solving with the whole pipeline")
        start = None if k < 0 else plan_start(self.directory / str(self.index.directory[k]), problem)
        result, _ = solve_from(problem, settings or self.settings, start, progress)
        result.params["library"] = {"directory": str(self.directory),
                                    "member": None if k < 0 else str(self.index.directory[k]),
                                    "member_offset_deg": None if k < 0 else float(attitude_error_deg(
                                        self.index.quaternion[k], problem.initial_quaternion)),
                                    "member_momentum": None if k < 0 else self.index.momentum[k].tolist()}
        return result
