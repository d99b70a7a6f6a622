"""``reorient bench --corpus``: the robot corpus, the planner's measure of success.

The corpus is a fixed, seeded set of robots, each given seeded turns, each turn solved by the
real command a user runs (``reorient solve SCENARIO --no-plots --out DIR``, a subprocess timed
from outside). It exists so that a change tuned on the built-in examples is measured on robots
nobody tuned for. Three groups:

* **chains**: :func:`~ocp.model.chains.random_chain` ``(n, seed)`` for ``n`` = 3 ... 12 links
  (masses, inertias, joint placements and axes), given here a stream of their own for what the
  generator leaves out: position ranges on about 60 % of the joints (the rest continuous),
  speed limits of 4-12 rad/s, acceleration limits of 100-400 rad/s^2 and, on every other chain,
  a collision cylinder along each link. Written as URDF (the acceleration limits in the
  overrides file beside it), as users bring robots.
* **trees**: :func:`~ocp.tools.corpus_robots.random_tree_urdf`: a root body with 2-4 limbs of
  1-3 links, at most :data:`~ocp.tools.corpus_robots.MAX_TREE_JOINTS` moving joints. As in real
  URDFs, some joints have two axes written through a massless intermediate frame (a link
  between two revolute joints at the same point: even-numbered trees write it without
  ``<inertial>``, odd-numbered ones with ``<mass value="0"/>``), some limbs hang from a fixed,
  turned mount frame without ``<inertial>``, and some end in a fixed light foot or a massless
  tip frame.
* **quadrupeds** and **humanoids**: public URDFs from example-robot-data (the optional
  ``corpus`` extra), copied as they are with their meshes; the only file added is an overrides
  file beside the URDF (``ocp/tools/corpus_overrides/NAME.overrides.toml``: acceleration limits
  and, for humanoids, the joints locked so that only the shoulders and hips move), each value
  with its source. Without the package this part is skipped with a one-line note.

Every robot gets the turns :data:`TURNS_DEG` about seeded random axes, from rest in a seeded
start shape back to rest in the same shape (today's planner ends where it starts): random robots
draw it inside the inner 60 % of each joint range (+-1.2 rad for continuous joints), redrawn
until every checked capsule pair is :data:`START_CLEARANCE_M` apart; public robots perturb
a nominal shape (the SRDF's standing pose, or the astronaut's relaxed star for humanoids) by
up to 0.1 rad. Scenarios use the planner's defaults for everything else.

Each run ends in one of three outcome classes (:func:`classify`): ``verified`` (exit code 0),
``refused`` (exit code 2 with a structural reason, answered before solving: unreachable, a
start shape in collision, limits that forbid the turn; :data:`STRUCTURAL`) or ``failed``
(anything else: exit code 1, an exit code 2 whose reason is not structural such as a valid URDF
the importer refuses, a traceback, a timeout). The team's target is no ``failed`` run.

:mod:`ocp.tools.corpus_robots` defines the robots and :func:`corpus_runs` the runs (pure: the
same seed gives the same files); :func:`run_corpus` runs them through
:func:`ocp.solver.executor.run_tasks` (one process, ``--jobs J`` local processes, or a Dask cluster;
every task writes its own files into a temporary directory, so it runs anywhere reorient and
example-robot-data are installed); :func:`write_corpus` is the I/O leaf (``corpus.md``,
``corpus.csv``).
"""

from __future__ import annotations

import csv
import fnmatch
import io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal, Mapping, Sequence

import numpy as np

from ocp.errors import InputError
from ocp.tools.corpus_robots import (PUBLIC_ROBOTS, GeneratedRobot, PublicRobot, fmt_number, fmt_vector,
                                     overrides_text, package_robots_dir, package_version, random_chain_urdf,
                                     random_tree_urdf, srdf_state, urdf_joints)

__all__ = ["CorpusRun", "generated_run", "corpus_runs", "classify", "run_corpus", "corpus_markdown", "write_corpus",
           "success_line", "run_corpus_command", "CSV_COLUMNS", "STRUCTURAL", "TURNS_DEG", "CHAIN_LINKS", "TREES",
           "START_CLEARANCE_M", "DEFAULT_TIMEOUT_S", "CORPUS_HINT", "SCHEMA_VERSION"]

SCHEMA_VERSION = 1
DEFAULT_SEED = 0
DEFAULT_TIMEOUT_S = 900.0
TURNS_DEG = (90.0, 180.0)
CHAIN_LINKS = tuple(range(3, 13))
TREES = 6
QUICK_CHAINS = (4, 5, 7)
QUICK_TREES = (4,)
"""``--quick``: a smoke run of the plumbing, not a measure. Three chains and a tree whose 90 deg turn
verified in 1-3 minutes each in the baseline (chain03's times out), so that it ends in minutes."""
START_CLEARANCE_M = 0.02
START_PERTURBATION_RAD = 0.1
CORPUS_HINT = "pip install 'reorient[corpus]'"
GROUPS = ("chains", "trees", "quadrupeds", "humanoids")

Outcome = Literal["verified", "refused", "failed"]
Progress = Callable[[str], None]

STRUCTURAL = re.compile(r"\bunreachable\b|\bin collision\b|\bcollid|\boverlap|\bcannot (turn|reach|tilt)\b|"
                        r"\blimits? (forbid|prevent|do not allow)", re.IGNORECASE)
"""Reasons of an exit code 2 that say the request itself is impossible (structurally unreachable,
a start shape in collision, limits that forbid the turn), as opposed to an input the planner
should have taken (a valid URDF its importer refuses) or a crash."""

CSV_COLUMNS = ("group", "robot", "joints", "turn_deg", "axis", "outcome", "exit_code", "reason", "wall_s", "cpu_s",
               "duration_s", "lower_bound_s", "gap", "min_clearance_m", "iterations", "run")

Vec3 = tuple[float, float, float]


# --------------------------------------------------------------------------------------------
# Runs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CorpusRun:
    """One corpus run: what a task needs to write its files and solve, wherever it runs.

    Attributes
    ----------
    run_id : str
        ``ROBOT-TURN``, e.g. ``chain05-90``.
    group, robot : str
    joints : int
        Moving joints of the scenario's robot (after locking).
    turn_deg : float
    axis : tuple of float, shape (3,)
        Unit world axis of the turn.
    files : tuple of (str, str)
        Relative path and text of every file to write into the run's directory (URDF,
        overrides, scenario).
    package_folder : str, optional
        example-robot-data folder copied into the run's directory before the files.
    scenario : str
        Relative path of the scenario file.
    """

    run_id: str
    group: str
    robot: str
    joints: int
    turn_deg: float
    axis: Vec3
    files: tuple[tuple[str, str], ...]
    package_folder: str | None
    scenario: str


def _seed_of(seed: int, name: str, what: int) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode()), what])


def _axis(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _scenario(run_id: str, robot_ref: str, turn_deg: float, axis: np.ndarray, start: Mapping[str, float],
              what: str) -> str:
    half = math.radians(turn_deg) / 2.0
    q = [math.cos(half), *(math.sin(half) * axis)]
    shape = ", ".join(f"{name} = {fmt_number(round(v, 6))}" for name, v in start.items())
    return (f"# reorient corpus run {run_id}: {what}, {turn_deg:g} deg about a seeded random axis\n"
            f"# [{fmt_vector(np.round(axis, 6))}], from rest in a seeded start shape back to rest in it; defaults "
            "otherwise.\n"
            f'robot = "{robot_ref}"\n'
            f"target_quaternion = [{', '.join(fmt_number(round(v, 12)) for v in q)}]\n"
            f"joint_start = {{{shape}}}\n")


def _generated_start(robot: GeneratedRobot, rng: np.random.Generator) -> dict[str, float]:
    """A start shape inside the joint ranges, redrawn until the capsules are apart (module docstring)."""
    shape: dict[str, float] = {}
    for _ in range(100):
        shape = {}
        for name in robot.moving_joints:
            jt = robot.joint(name)
            if jt.limits is not None:
                lo, hi = jt.limits
                shape[name] = float(rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo)))
            else:
                shape[name] = float(rng.uniform(-1.2, 1.2))
        if robot.start_clearance(shape) >= START_CLEARANCE_M:
            return shape
    return shape  # never apart: the planner should refuse it as in collision


def generated_run(robot: GeneratedRobot, turn_deg: float, axis: Sequence[float],
                  start: Mapping[str, float]) -> CorpusRun:
    """The run that turns a generated robot by ``turn_deg`` about the unit world ``axis``, from rest
    in the ``start`` shape (rad by joint name) back to it: its URDF, overrides and scenario files."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    run_id = f"{robot.name}-{turn_deg:g}"
    text = _scenario(run_id, f"{robot.name}.urdf", turn_deg, axis, start,
                     robot.description.removeprefix("reorient corpus: "))
    files = ((f"{robot.name}.urdf", robot.urdf()), (f"{robot.name}.overrides.toml", robot.overrides()),
             (f"{run_id}.toml", text))
    return CorpusRun(run_id, robot.group, robot.name, len(robot.moving_joints), float(turn_deg),
                     tuple(map(float, axis)), files, None, f"{run_id}.toml")


def _generated_runs(robot: GeneratedRobot, seed: int, turns: Sequence[float]) -> list[CorpusRun]:
    runs = []
    for turn in turns:
        rng = _seed_of(seed, robot.name, int(turn))
        axis = _axis(rng)
        runs.append(generated_run(robot, turn, axis, _generated_start(robot, rng)))
    return runs


def _public_runs(robot: PublicRobot, root: Path, seed: int, turns: Sequence[float]) -> list[CorpusRun]:
    folder = root / robot.folder
    urdf = folder / robot.urdf
    overrides = overrides_text(robot.name)
    locked = set(tomllib.loads(overrides).get("locked", {}))
    nominal = dict(srdf_state(folder / robot.srdf, robot.state)) if robot.srdf else {}
    nominal.update(robot.nominal)
    moving = [(name, rng) for name, kind, rng in urdf_joints(urdf)
              if kind in ("revolute", "continuous") and name not in locked]
    overrides_rel = str(Path(robot.folder) / Path(robot.urdf).with_name(Path(robot.urdf).stem + ".overrides.toml"))
    runs = []
    for turn in turns:
        rng = _seed_of(seed, robot.name, int(turn))
        axis = _axis(rng)
        start = {}
        for name, bounds in moving:
            value = nominal.get(name, 0.0) + float(rng.uniform(-START_PERTURBATION_RAD, START_PERTURBATION_RAD))
            if bounds is not None:
                inset = min(0.02, 0.25 * (bounds[1] - bounds[0]))
                value = min(max(value, bounds[0] + inset), bounds[1] - inset)
            start[name] = value
        run_id = f"{robot.name}-{turn:g}"
        what = f"example-robot-data {robot.folder}/{robot.urdf}"
        text = _scenario(run_id, f"{robot.folder}/{robot.urdf}", turn, axis, start, what)
        runs.append(CorpusRun(run_id, robot.group, robot.name, len(moving), float(turn), tuple(map(float, axis)),
                              ((overrides_rel, overrides), (f"{run_id}.toml", text)), robot.folder,
                              f"{run_id}.toml"))
    return runs


def _matches(name: str, only: str | None) -> bool:
    """``--only``: comma-separated shell patterns; a pattern without wildcards matches names that
    contain it."""
    if not only:
        return True
    for pattern in (p.strip() for p in only.split(",") if p.strip()):
        if any(c in pattern for c in "*?[") and fnmatch.fnmatchcase(name, pattern):
            return True
        if pattern in name:
            return True
    return False


def corpus_runs(seed: int = DEFAULT_SEED, quick: bool = False, only: str | None = None,
                package_root: Path | None | Literal["auto"] = "auto") -> tuple[list[CorpusRun], list[str]]:
    """The corpus's runs and notes (e.g. that the public robots were skipped).

    Parameters
    ----------
    seed : int
        Seed of every draw (robots, axes, start shapes).
    quick : bool
        A smoke subset: chains of :data:`QUICK_CHAINS` links and the trees :data:`QUICK_TREES`,
        90 deg only, no public robots.
    only : str, optional
        Keep robots whose name matches (:func:`_matches`).
    package_root : Path, None or "auto"
        example-robot-data's ``robots/`` folder; ``"auto"`` finds the installed package; None
        leaves the public robots out.
    """
    turns = TURNS_DEG[:1] if quick else TURNS_DEG
    notes: list[str] = []
    runs: list[CorpusRun] = []
    for n in (QUICK_CHAINS if quick else CHAIN_LINKS):
        if _matches(f"chain{n:02d}", only):
            runs += _generated_runs(random_chain_urdf(n, seed), seed, turns)
    for k in (QUICK_TREES if quick else range(TREES)):
        if _matches(f"tree{k}", only):
            runs += _generated_runs(random_tree_urdf(k, seed), seed, turns)
    if quick:
        return runs, notes
    public = [r for r in PUBLIC_ROBOTS if _matches(r.name, only)]
    root = package_robots_dir() if package_root == "auto" else package_root
    if public and root is None:
        notes.append(f"public robots skipped ({', '.join(r.name for r in public)}): example-robot-data is not "
                     f"installed; {CORPUS_HINT}")
    elif public:
        for robot in public:
            runs += _public_runs(robot, root, seed, turns)
    return runs, notes


# --------------------------------------------------------------------------------------------
# Solving and classifying
# --------------------------------------------------------------------------------------------


def classify(exit_code: int | None, reason: str) -> Outcome:
    """The outcome class of a run (module docstring).

    Parameters
    ----------
    exit_code : int or None
        The solve command's exit code; None when it timed out.
    reason : str
        Its one-line reason (empty on success). A reason that starts with ``traceback:`` is a crash.
    """
    if exit_code == 0:
        return "verified"
    if exit_code == 2 and not reason.startswith("traceback:") and STRUCTURAL.search(reason):
        return "refused"
    return "failed"


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _reason(code: int | None, stderr: str, summary: dict | None, timeout_s: float) -> str:
    if code is None:  # where it was: the solve's last progress line
        last = next((line.strip() for line in reversed(stderr.splitlines()) if line.strip()), "")
        return f"timeout (no answer within {timeout_s:g} s)" + (f"; last: {_one_line(last)}" if last else "")
    if code == 0:
        return ""
    lines = [line for line in stderr.splitlines() if line.strip()]
    if "Traceback (most recent call last)" in stderr:
        return "traceback: " + _one_line(lines[-1])
    if summary is not None and code == 1 and not summary.get("success", False):
        message = _one_line(summary.get("message") or "")
        reasons = [_one_line(r) for r in (summary.get("verification") or {}).get("reasons") or []]
        if reasons:
            return (f"{message}; " if message else "") + "not verified: " + "; ".join(reasons)
        if message:
            return message
    last = _one_line(lines[-1]) if lines else f"exit code {code}, nothing on stderr"
    for prefix in ("reorient: error: ", "reorient: failed: ", "reorient: "):
        if last.startswith(prefix):
            return last[len(prefix):]
    return last


def _number(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _solve_run(task: tuple[CorpusRun, float, tuple[tuple[str, str], ...], str | None]) -> dict:
    """One corpus run, wherever this task lands: write the files, run ``reorient solve``, read the
    plan; the run's row (:data:`CSV_COLUMNS`)."""
    run, timeout_s, env_extra, keep = task
    if keep:
        base = Path(keep).resolve() / run.run_id
        shutil.rmtree(base, ignore_errors=True)
        base.mkdir(parents=True)
    else:
        base = Path(tempfile.mkdtemp(prefix="reorient-corpus-"))
    row = {"group": run.group, "robot": run.robot, "joints": run.joints, "turn_deg": run.turn_deg,
           "axis": "[" + ", ".join(f"{v:.3f}" for v in run.axis) + "]", "run": run.run_id}
    try:
        if run.package_folder:
            root = package_robots_dir()
            if root is None:
                stderr = f"example-robot-data is not installed here; {CORPUS_HINT}"
                return {**row, **_outcome(2, stderr, None, timeout_s, 0.0, base), "cpu_s": None}
            shutil.copytree(root / run.package_folder, base / run.package_folder)
        for rel, text in run.files:
            path = base / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        out = base / "plan"
        env = dict(os.environ)
        env.update(dict(env_extra))
        command = [sys.executable, "-m", "ocp.cli", "solve", run.scenario, "--no-plots", "--out", str(out)]
        code, wall, cpu = _run_solve(command, base, env, timeout_s)
        stderr = (base / "stderr.txt").read_text(encoding="utf-8", errors="replace")
        summary = None
        if (out / "summary.json").is_file():
            summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        return {**row, **_outcome(code, stderr, summary, timeout_s, wall, base), "cpu_s": cpu}
    finally:
        if not keep:
            shutil.rmtree(base, ignore_errors=True)


def _run_solve(command: list[str], cwd: Path, env: dict, timeout_s: float) -> tuple[int | None, float, float]:
    """Run a solve with its output in ``cwd/stdout.txt`` and ``stderr.txt``; (exit code or None on a
    timeout, wall s, CPU s). The CPU time (user + system, the solve and what it waited for, such as
    the compiler) is the child's own resource usage (``os.wait4``), so it is exact wherever the task
    runs, also beside other tasks in one Dask worker."""
    with open(cwd / "stdout.txt", "w") as out, open(cwd / "stderr.txt", "w") as err:
        started = time.perf_counter()
        proc = subprocess.Popen(command, cwd=cwd, stdout=out, stderr=err, env=env, start_new_session=True)
        timed_out = False
        try:
            while True:
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
                if pid:
                    break
                if time.perf_counter() - started > timeout_s:
                    _stop(proc)
                    pid, status, usage = os.wait4(proc.pid, 0)
                    timed_out = True
                    break
                time.sleep(0.1)
        except BaseException:  # interrupted: the solve has a session of its own, so stop it too
            _stop(proc)
            raise
        wall = time.perf_counter() - started
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    return (None if timed_out else proc.returncode), wall, usage.ru_utime + usage.ru_stime


def _stop(proc: subprocess.Popen) -> None:
    """Kill a solve and anything it started (a compiler), by its process group."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (AttributeError, ProcessLookupError, PermissionError):
        proc.kill()


def _outcome(code: int | None, stderr: str, summary: dict | None, timeout_s: float, wall: float, base: Path) -> dict:
    reason = _reason(code, stderr, summary, timeout_s)
    for prefix in (str(base) + os.sep, str(base.resolve()) + os.sep):
        reason = reason.replace(prefix, "")
    values = {"duration_s": None, "lower_bound_s": None, "gap": None, "min_clearance_m": None, "iterations": None}
    if summary is not None:
        bound = (summary.get("params") or {}).get("bound") or {}
        values = {"duration_s": _number(summary.get("duration")),
                  "lower_bound_s": _number(bound.get("lower_bound_s", summary.get("lower_bound_s"))),
                  "gap": _number(bound.get("optimality_gap", summary.get("optimality_gap"))),
                  "min_clearance_m": _number((summary.get("verification") or {}).get("min_clearance_m")),
                  "iterations": summary.get("iterations")}
    if code == 0 and summary is None:
        code, reason = 0, "exit code 0 but no summary.json"
        return {"exit_code": 0, "outcome": "failed", "reason": reason, "wall_s": wall, **values}
    return {"exit_code": code, "outcome": classify(code, reason), "reason": reason, "wall_s": wall, **values}


def run_corpus(runs: Sequence[CorpusRun], jobs: int = 1, scheduler: str | None = None,
               timeout_s: float = DEFAULT_TIMEOUT_S, work_dir: Path | None = None,
               progress: Progress | None = None) -> list[dict]:
    """Solve every run; the rows in run order.

    Parameters
    ----------
    runs : sequence of CorpusRun
    jobs, scheduler
        Where the runs go (:func:`ocp.solver.executor.run_tasks`). With ``jobs > 1`` every solve gets
        ``REORIENT_THREADS=1`` (unless set), as the executor's own workers do, so that the runs do
        not oversubscribe the cores.
    timeout_s : float
        A run still going after this many seconds is stopped and counted as failed ("timeout").
    work_dir : Path, optional
        Keep every run's files, plan directory and log in ``work_dir/RUN`` (on the machine that ran
        it); by default they go to a temporary directory, removed afterwards.
    progress : callable, optional
        One line per finished run.
    """
    from ocp.solver.executor import TaskDone, run_tasks

    report = progress or (lambda line: None)
    env: tuple[tuple[str, str], ...] = ()
    if (jobs > 1 or scheduler) and "REORIENT_THREADS" not in os.environ:
        env = (("REORIENT_THREADS", "1"),)
    tasks = [(run, float(timeout_s), env, str(work_dir) if work_dir is not None else None) for run in runs]

    def done(item: TaskDone) -> None:
        row = item.value
        if item.failed:
            report(f"corpus: {item.done}/{item.total} done: {runs[item.index].run_id}: {row}")
            return
        what = row["outcome"] + (f" ({row['reason']})" if row["reason"] else "")
        report(f"corpus: {item.done}/{item.total} done: {row['robot']} {row['turn_deg']:g} deg: {what}, "
               f"wall {row['wall_s']:.1f} s, CPU {row['cpu_s'] or 0.0:.1f} s")

    results = run_tasks(_solve_run, tasks, jobs=jobs, scheduler=scheduler, progress=done)
    rows = []
    for run, value in zip(runs, results, strict=True):
        if isinstance(value, dict):
            rows.append(value)
        else:  # a ReorientError raised inside the task itself (not by the solve): a failure of the run
            rows.append({"group": run.group, "robot": run.robot, "joints": run.joints, "turn_deg": run.turn_deg,
                         "axis": "[" + ", ".join(f"{v:.3f}" for v in run.axis) + "]", "run": run.run_id,
                         "exit_code": None, "outcome": "failed", "reason": _one_line(value), "wall_s": None,
                         "cpu_s": None,
                         "duration_s": None, "lower_bound_s": None, "gap": None, "min_clearance_m": None,
                         "iterations": None})
    return rows


# --------------------------------------------------------------------------------------------
# Reports
# --------------------------------------------------------------------------------------------


def success_line(rows: Sequence[dict]) -> str:
    """``N of M runs verified, K refused (structural), F failed``."""
    count = {k: sum(r["outcome"] == k for r in rows) for k in ("verified", "refused", "failed")}
    return (f"{count['verified']} of {len(rows)} runs verified, {count['refused']} refused (structural), "
            f"{count['failed']} failed")


def _fmt(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _table(rows: Sequence[dict]) -> str:
    head = ("| robot | joints | turn | axis | outcome | exit | wall s | CPU s | T s | lower bound s | gap | "
            "min clearance mm |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    body = ""
    for r in rows:
        gap = "-" if r["gap"] is None else f"{100.0 * r['gap']:.1f} %"
        clearance = "-" if r["min_clearance_m"] is None else f"{1000.0 * r['min_clearance_m']:.1f}"
        exit_code = "timeout" if r["exit_code"] is None else str(r["exit_code"])
        outcome = r["outcome"] if r["outcome"] == "verified" else f"**{r['outcome']}**"
        body += (f"| {r['robot']} | {r['joints']} | {r['turn_deg']:g} deg | {r['axis']} | {outcome} | {exit_code} | "
                 f"{_fmt(r['wall_s'], 1)} | {_fmt(r['cpu_s'], 1)} | {_fmt(r['duration_s'])} | {_fmt(r['lower_bound_s'])} | {gap} | "
                 f"{clearance} |\n")
    return head + body


def corpus_markdown(rows: Sequence[dict], command: str, where: str, notes: Sequence[str] = (),
                    elapsed_s: float | None = None) -> str:
    """The text of ``corpus.md``."""
    version = package_version()
    out = ["# Robot corpus", "",
           f"Generated by `{command}` {where}. Wall times are from this machine (2 cores shared with other work "
           "when measured): indicative only. Each run is `reorient solve SCENARIO --no-plots --out DIR` with the "
           "defaults, timed from outside: *wall* is what the user waits, *CPU* the solve's own processor time (user + "
           "system), which a loaded machine inflates less. See `ocp/tools/corpus.py` for the robots, turns and "
           "start shapes, and the outcome classes.", "",
           f"**{success_line(rows)}.** Target: every run verified, or refused before solving with a structural "
           "reason.", ""]
    groups = [g for g in GROUPS if any(r["group"] == g for r in rows)]
    public = version and any(r["group"] in ("quadrupeds", "humanoids") for r in rows)
    out.append(f"{len(rows)} runs" + (f", {elapsed_s / 60:.0f} min in all" if elapsed_s else "") +
               (f"; public URDFs from example-robot-data {version}" if public else "") + ":")
    for group in groups:
        mine = [r for r in rows if r["group"] == group]
        robots = list(dict.fromkeys(r["robot"] for r in mine))
        joints = sorted({r["joints"] for r in mine})
        span = f"{joints[0]}" if len(joints) == 1 else f"{joints[0]}-{joints[-1]}"
        turns = "/".join(f"{t:g}" for t in sorted({r["turn_deg"] for r in mine}))
        out.append(f"- {group}: {', '.join(robots)} ({span} moving joints), turned {turns} deg: {len(mine)} runs")
    out += [f"- {note}" for note in notes]
    out += ["", "*T*: the plan's duration; *lower bound*, *gap*: the planner's bound where it computes one (`-`: "
            "none); *min clearance*: the closest capsules along the verified plan (robots with capsules).", ""]
    for group in groups:
        mine = [r for r in rows if r["group"] == group]
        out += [f"## {group.capitalize()}: {success_line(mine)}", "", _table(mine)]
    failed = [r for r in rows if r["outcome"] != "verified"]
    out += ["## Not verified", ""]
    if not failed:
        out.append("None.")
    for r in failed:
        exit_code = "timeout" if r["exit_code"] is None else f"exit {r['exit_code']}"
        out.append(f"- {r['outcome']}: `{r['robot']}` {r['turn_deg']:g} deg ({exit_code}): {r['reason']}")
    if failed:
        out += ["", "By cause (the reasons with file names, element names and numbers blurred):", "",
                "| reason | runs |", "|---|---|"]
        by: dict[str, list[str]] = {}
        for r in failed:
            key = _reason_kind(r["reason"])
            by.setdefault(key, []).append(f"{r['robot']} {r['turn_deg']:g}")
        for key, names in sorted(by.items(), key=lambda kv: -len(kv[1])):
            out.append(f"| {key} | {len(names)}: {', '.join(names)} |")
    return "\n".join(out).rstrip() + "\n"


def _reason_kind(reason: str) -> str:
    """A reason with its file names, element names and numbers blurred, to group runs by cause."""
    text = re.sub(r"\S+\.(urdf|toml)", "FILE", reason)
    text = re.sub(r"\[[^\]]*\]", "[...]", text)
    text = re.sub(r" iter .*", "", text)  # a timeout's last progress line: its stage only
    text = re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "#", text)
    return text[:160]


def write_corpus(rows: Sequence[dict], out_dir: Path, command: str, where: str, notes: Sequence[str] = (),
                 elapsed_s: float | None = None) -> list[Path]:
    """Write ``corpus.md`` and ``corpus.csv`` into ``out_dir``; the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "corpus.md"
    md.write_text(corpus_markdown(rows, command, where, notes, elapsed_s), encoding="utf-8")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    buffer.write(f"# reorient corpus, schema {SCHEMA_VERSION}: {command}\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow(["" if r[c] is None else (f"{r[c]:.6g}" if isinstance(r[c], float) else r[c])
                         for c in CSV_COLUMNS])
    path = out_dir / "corpus.csv"
    path.write_text(buffer.getvalue(), encoding="utf-8")
    return [md, path]


# --------------------------------------------------------------------------------------------
# Command line (``reorient bench --corpus``)
# --------------------------------------------------------------------------------------------


def run_corpus_command(args, progress: Progress) -> int:
    """``reorient bench --corpus [--quick] [--only P] [--seed S] [--timeout S] [--jobs J | --scheduler A]
    [--out-dir DIR] [--work-dir DIR]``: exit code 0 when no run failed, else 1."""
    from ocp.tools.bench import machine_description

    if not args.corpus:
        given = [f"--{k.replace('_', '-')}" for k in ("only", "quick", "timeout", "work_dir")
                 if getattr(args, k, None) not in (None, False)]
        raise InputError(f"{', '.join(given)} needs --corpus")
    for flag in ("variants", "peers", "optimality", "scaling"):
        if getattr(args, flag, False):
            raise InputError(f"--corpus and --{flag} are different benchmarks; run them one at a time")
    for name in ("scenarios", "nodes", "intervals", "links"):
        if getattr(args, name, None) is not None:
            raise InputError(f"--{name} does not apply to --corpus (its robots and turns are fixed by the seed)")
    if getattr(args, "repeat", 1) != 1:
        raise InputError("--repeat does not apply to --corpus (each run is solved once)")
    if args.jobs < 1:
        raise InputError(f"must be >= 1 (got {args.jobs})", field="--jobs")
    seed = DEFAULT_SEED if args.seed is None else args.seed
    if seed < 0:
        raise InputError(f"must be >= 0 (got {seed})", field="--seed")
    timeout = DEFAULT_TIMEOUT_S if args.timeout is None else args.timeout
    out = args.out_dir if args.out_dir is not None else Path("out")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out-dir {out} exists and is not a directory; choose another --out-dir")
    runs, notes = corpus_runs(seed, quick=args.quick, only=args.only)
    if not runs:
        raise InputError(f"no corpus robot matches {args.only!r}", field="--only")
    for note in notes:
        progress(f"corpus: {note}")
    command = "reorient bench --corpus" + (" --quick" if args.quick else "") + \
        (f" --only '{args.only}'" if args.only else "") + (f" --seed {seed}" if args.seed is not None else "") + \
        (f" --timeout {timeout:g}" if args.timeout is not None else "") + \
        (f" --jobs {args.jobs}" if args.jobs > 1 and not args.scheduler else "") + \
        (f" --out-dir {out}" if args.out_dir is not None else "")
    where = (f"on the workers of the Dask cluster at {args.scheduler}" if args.scheduler else
             f"on a {machine_description()}" + (f", {args.jobs} runs at a time" if args.jobs > 1 else ""))
    progress(f"corpus: {len(runs)} runs of {len({r.robot for r in runs})} robots")
    started = time.perf_counter()
    rows = run_corpus(runs, jobs=args.jobs, scheduler=args.scheduler, timeout_s=timeout, work_dir=args.work_dir,
                      progress=progress)
    elapsed = time.perf_counter() - started
    files = write_corpus(rows, out, command, where, notes, elapsed)
    print(success_line(rows))
    for r in rows:
        if r["outcome"] != "verified":
            print(f"  {r['outcome']}: {r['robot']} {r['turn_deg']:g} deg: {r['reason']}")
    print(f"wrote {', '.join(str(f) for f in files)} ({elapsed:.0f} s)")
    return 0 if all(r["outcome"] != "failed" for r in rows) else 1
