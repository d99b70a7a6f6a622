"""Drop-height sweeps: how close to its target a falling robot is at touchdown, height by height.

This module owns the computation behind ``reorient fall`` and the files it writes. A scenario's
request is planned for each drop height ``H`` of a grid, the deadline being the ballistic fall time
of ``H`` (:class:`~ocp.problem.deadline.Deadline`, with the scenario's ``gravity`` and
``initial_vertical_velocity`` when it has a deadline, else 9.81 m/s^2 from rest):

* the plain time-optimal plan (no deadline) is solved once, here: its duration ``T_min`` gives the
  least height that makes it, ``min_drop_height_m`` (:meth:`Deadline.height_for`);
* a height whose fall lasts at least ``T_min`` is made by that plan when the scenario minimises time
  alone (the deadline bound is inactive at its optimum, :mod:`ocp.solver.deadline`); with another
  objective the problem is solved again within the deadline;
* a lower height gets the best effort (:func:`ocp.solver.deadline.best_effort_problem`): the
  smallest final attitude error at the deadline;
* a plan that ends by a shorter deadline ends by a longer one too: each best effort is compared with
  the lower heights' plans, carried on to its own touchdown (the joints held; at zero momentum the
  body then rests), and the closest is the height's answer (``FallPoint.from_height_m`` says
  whose). IPOPT's best effort is a local optimum: on planar3-drop 42 m ended 4.000 deg off from its
  own solve where the 41.5 m plan, then rest, ends 3.597 deg off.

The solves of the grid are independent tasks of :func:`ocp.solver.executor.run_tasks` (``jobs``
local processes or a Dask ``scheduler``, the same numbers either way). The attitude error at
touchdown is the verification's replay at the plan's end; with angular momentum the body keeps
turning after the motion, so a plan that ends before touchdown is replayed further, the joints held
in their end shape, to the touchdown. :func:`write_fall` is the I/O leaf (``fall.csv``,
``fall.md``, and ``fall.png`` through :mod:`ocp.viz.plots`, imported lazily).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ocp.errors import InputError, ReorientError
from ocp.plan.result import Result
from ocp.problem import Deadline, ReorientationProblem
from ocp.problem.deadline import GRAVITY
from ocp.solver.deadline import touchdown_error_deg
from ocp.solver.settings import SolverSettings

__all__ = ["FallPoint", "FallSweep", "fall_sweep", "height_grid", "write_fall"]

Progress = Callable[[str], None]


@dataclass(frozen=True)
class FallPoint:
    """One drop height of a sweep.

    Attributes
    ----------
    height_m, deadline_s : float
        The drop height and its fall time (s).
    duration_s : float or None
        The plan's duration (s), None when its solve failed.
    attitude_error_deg : float
        The attitude error at touchdown (deg; ``inf`` when the solve failed).
    made : bool
        A verified plan within the deadline whose error at touchdown is within the tolerance.
    best_effort : bool
        The deadline is shorter than the plain time-optimal plan: the smallest final error instead.
    iterations : int or None
        IPOPT iterations of this height's own solve (0 when the plain plan answers it).
    message : str
        The solve's one line.
    from_height_m : float or None
        The lower height whose plan, carried on to this touchdown, answers this one (closer than this
        height's own best effort; module docstring), None for its own.
    """

    height_m: float
    deadline_s: float
    duration_s: float | None
    attitude_error_deg: float
    made: bool
    best_effort: bool
    iterations: int | None
    message: str
    from_height_m: float | None = None


@dataclass(frozen=True)
class FallSweep:
    """A drop-height sweep (:func:`fall_sweep`).

    Attributes
    ----------
    scenario : str
    points : tuple of FallPoint, one per height, in the grid's order
    min_deadline_s : float or None
        ``T_min``: the plain time-optimal plan's duration (s), None when it failed.
    min_drop_height_m : float or None
        The least height whose fall lasts ``T_min`` (m).
    gravity, vertical_velocity : float
        m/s^2 and the CM's vertical velocity at the start (m/s, up positive).
    tolerance_deg : float
        The verification's attitude tolerance (deg).
    """

    scenario: str
    points: tuple[FallPoint, ...]
    min_deadline_s: float | None
    min_drop_height_m: float | None
    gravity: float
    vertical_velocity: float
    tolerance_deg: float

    @property
    def least_height_made(self) -> float | None:
        """The lowest swept height that made it (m), None when none did."""
        made = [p.height_m for p in self.points if p.made]
        return min(made) if made else None


def height_grid(text: str) -> np.ndarray:
    """``"LO:HI:STEP"`` (m) as the heights ``LO, LO + STEP, ...`` up to ``HI`` included, (M,).

    Raises
    ------
    InputError
        Not three numbers; ``LO <= 0``, ``HI < LO`` or ``STEP <= 0``.
    """
    parts = text.split(":")
    try:
        lo, hi, step = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"must be LO:HI:STEP in m, e.g. 40:48:1 (got {text!r})", field="heights") from None
    if not all(math.isfinite(v) for v in (lo, hi, step)) or lo <= 0 or hi < lo or step <= 0:
        raise InputError(f"needs 0 < LO <= HI and STEP > 0 (got {text!r})", field="heights")
    count = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return np.round(lo + step * np.arange(count), 12)


def fall_sweep(problem: ReorientationProblem, heights: Sequence[float], settings: SolverSettings | None = None,
               jobs: int = 1, scheduler: str | None = None, progress: Progress | None = None) -> FallSweep:
    """Plan ``problem`` for every drop height in ``heights`` (m) by the steps of the module docstring.

    Parameters
    ----------
    problem : ReorientationProblem
        With a free duration; its deadline, if any, gives only ``gravity`` and the start velocity.
    heights : sequence of float, length M
        Drop heights (m), each > 0.
    settings : SolverSettings, optional
    jobs, scheduler :
        Where the heights' solves run (:func:`ocp.solver.executor.run_tasks`).
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    FallSweep

    Raises
    ------
    InputError
        A fixed duration; a height <= 0.
    """
    from ocp.solver.executor import run_tasks
    from ocp.solver.solve import solve

    if problem.is_fixed_duration:
        raise InputError("a drop-height sweep needs a free duration (duration = [lo, hi]): the deadline sets "
                         "its end", field="duration")
    settings = settings or SolverSettings()
    say = progress or (lambda line: None)
    gravity = GRAVITY if problem.deadline is None else problem.deadline.gravity
    v0 = 0.0 if problem.deadline is None else problem.deadline.vertical_velocity
    deadlines = [Deadline.from_drop(float(h), gravity, v0) for h in heights]
    base = problem.replace(deadline=None)
    say("the time-optimal plan without a deadline, for the least height that makes it")
    plain = solve(base.replace(objective={"time": 1.0}), settings, progress=progress)
    t_min = plain.duration if plain.success else None
    time_only = set(problem.objective) == {"time"}
    points: list[FallPoint | None] = [None] * len(deadlines)
    tasks, slots = [], []
    for k, deadline in enumerate(deadlines):
        made_by_plain = t_min is not None and t_min <= deadline.seconds * (1 + 1e-12)
        if made_by_plain and time_only:
            points[k] = _point(base, deadline, plain, False, 0)
        else:
            tasks.append((base, deadline, made_by_plain, settings))
            slots.append(k)
    say(f"{len(deadlines)} heights: {len(deadlines) - len(tasks)} made by the time-optimal plan "
        f"({'failed' if t_min is None else f'{t_min:.4g} s'}), {len(tasks)} to solve")

    def report(done) -> None:
        value = done.value
        what = f"failed ({value})" if done.failed else f"{value[0].attitude_error_deg:.4g} deg at touchdown"
        say(f"[{done.done}/{done.total}] drop {tasks[done.index][1].drop_height:g} m: {what}")

    plans: list[Result | None] = [plain if p is not None else None for p in points]
    for k, (task, value) in zip(slots, zip(tasks, run_tasks(_height_task, tasks, jobs, scheduler, report))):
        deadline = task[1]
        if isinstance(value, tuple):
            points[k], plans[k] = value
        else:
            points[k] = FallPoint(deadline.drop_height, deadline.seconds, None, math.inf, False, not task[2], None,
                                  str(value))
    points = _carried_on(base, deadlines, points, plans, say)
    return FallSweep(scenario=problem.name, points=tuple(points), min_deadline_s=t_min,
                     min_drop_height_m=None if t_min is None else Deadline(1.0, None, gravity, v0).height_for(t_min),
                     gravity=gravity, vertical_velocity=v0, tolerance_deg=settings.tolerance_deg)


def _carried_on(base: ReorientationProblem, deadlines: list[Deadline], points: list[FallPoint],
                plans: list[Result | None], say: Progress) -> list[FallPoint]:
    """Each best effort replaced by a lower height's verified plan when that plan, carried on to this
    height's touchdown, ends closer (module docstring)."""
    from dataclasses import replace

    from ocp.solver.deadline import touchdown_error_deg

    out = list(points)
    order = np.argsort([d.seconds for d in deadlines], kind="stable")
    for rank, k in enumerate(order):
        if not points[k].best_effort or points[k].duration_s is None:
            continue
        best, source = points[k].attitude_error_deg, None
        for j in order[:rank]:
            plan = plans[j]
            if plan is None or plan.verification is None or deadlines[j].seconds >= deadlines[k].seconds:
                continue
            error = float(touchdown_error_deg(base, plan, deadlines[k].seconds))
            if error < best:
                best, source = error, j
        if source is not None:
            say(f"drop {deadlines[k].drop_height:g} m: the {deadlines[source].drop_height:g} m plan, then rest, ends "
                f"{best:.4g} deg off, its own best effort {points[k].attitude_error_deg:.4g} deg")
            out[k] = replace(points[k], duration_s=plans[source].duration, attitude_error_deg=best,
                             from_height_m=deadlines[source].drop_height,
                             message=f"the {deadlines[source].drop_height:g} m plan, then rest (its own best effort "
                                     f"{points[k].attitude_error_deg:.4g} deg)")
    return out


def _height_task(task: tuple[ReorientationProblem, Deadline, bool, SolverSettings]) -> tuple[FallPoint, Result]:
    """One height's solve (a module-level task of :func:`run_tasks`): within the deadline when the plain plan
    makes it (``in_time``), else the best effort at the deadline."""
    from ocp.solver.deadline import best_effort_problem
    from ocp.solver.solve import solve

    base, deadline, in_time, settings = task
    if in_time:   # another objective than time, solved within the deadline (its bound, not a new deadline)
        asked = base.replace(duration=(base.duration_bounds[0], min(base.duration_bounds[1], deadline.seconds)))
    else:
        asked = best_effort_problem(base.replace(deadline=deadline), settings.rate_hz).replace(deadline=None)
    from dataclasses import replace

    result = solve(asked, settings)
    return _point(base, deadline, result, not in_time, result.iterations), replace(result, interpolant=None)


def _point(problem: ReorientationProblem, deadline: Deadline, result: Result, best_effort: bool,
           iterations: int | None) -> FallPoint:
    """A height's point from its plan: the error at touchdown (the drift after the plan's end included)."""
    ver = result.verification
    if ver is None:
        raise ReorientError(f"the plan for a drop of {deadline.drop_height:g} m has no verification")
    error = touchdown_error_deg(problem, result, deadline.seconds)
    made = bool(result.success and not best_effort and error <= ver.tolerance_deg)
    return FallPoint(deadline.drop_height, deadline.seconds, result.duration, float(error), made, best_effort,
                     iterations, result.message)


def _fmt(value: float | None) -> str:
    return "" if value is None else f"{value:.10g}"


def write_fall(sweep: FallSweep, out: str | Path, command: str | None = None) -> tuple[Path, Path, Path]:
    """Write ``OUT/fall.csv`` (one row per height), ``OUT/fall.md`` (the table, with the least height) and
    ``OUT/fall.png`` (:func:`ocp.viz.plots.plot_fall`); return the three paths."""
    from ocp.viz.plots import plot_fall  # local: the sweep never needs matplotlib

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, png_path = out / "fall.csv", out / "fall.md", out / "fall.png"
    columns = ["height_m", "deadline_s", "duration_s", "attitude_error_deg", "made", "best_effort", "iterations",
               "from_height_m"]
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for p in sweep.points:
            writer.writerow([_fmt(p.height_m), _fmt(p.deadline_s), _fmt(p.duration_s), _fmt(p.attitude_error_deg),
                             p.made, p.best_effort, "" if p.iterations is None else p.iterations,
                             _fmt(p.from_height_m)])
    least = sweep.least_height_made
    lines = [f"# {sweep.scenario}: attitude error at touchdown against drop height", "",
             f"Gravity {sweep.gravity:g} m/s^2, vertical velocity at the start {sweep.vertical_velocity:g} m/s; "
             f"tolerance {sweep.tolerance_deg:g} deg."]
    if sweep.min_deadline_s is not None:
        lines.append(f"The time-optimal plan takes {sweep.min_deadline_s:.4f} s: the least height that makes it is "
                     f"{sweep.min_drop_height_m:.4g} m.")
    else:
        lines.append("The time-optimal plan without a deadline failed: no least height.")
    lines.append("The lowest swept height that makes it: " + ("none" if least is None else f"{least:g} m") + ".")
    if command:
        lines += ["", f"Made by `{command}`."]
    lines += ["", "| height (m) | deadline (s) | duration (s) | error at touchdown (deg) | made | plan |",
              "|---:|---:|---:|---:|:---:|---|"]
    for p in sweep.points:
        duration = "" if p.duration_s is None else f"{p.duration_s:.4f}"
        plan = ("failed" if p.duration_s is None else "in time" if not p.best_effort else "best effort"
                if p.from_height_m is None else f"the {p.from_height_m:g} m plan, then rest")
        lines.append(f"| {p.height_m:g} | {p.deadline_s:.4f} | {duration} | {p.attitude_error_deg:#.4g} | "
                     f"{'yes' if p.made else 'no'} | {plan} |")
    md_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    plot_fall(sweep, png_path)
    return csv_path, md_path, png_path
