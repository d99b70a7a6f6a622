"""``reorient bench``: end-to-end timings of ``reorient solve`` on the built-in scenarios.

Each run is a fresh ``reorient solve`` process (start-up, warm start, solve, verification and
export included), timed from outside; the table reports medians when ``--repeat`` > 1. Every run
is a self-contained task of :func:`ocp.solver.executor.run_tasks` (its own temporary directory, a row
dict back), so runs can go to ``jobs`` local processes or to the workers of a Dask cluster.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

from ocp.errors import InputError, ReorientError
from ocp.solver.executor import TaskDone, raise_failure, run_tasks

__all__ = ["run_bench", "bench_table", "machine_description", "DEFAULT_SCENARIOS"]

DEFAULT_SCENARIOS = ("planar3-flip", "planar3-flip-limited", "spatial4-flip")
"""What ``reorient bench`` times without ``--scenarios``: the thesis's robots, seconds to a minute
each. The trees (``solo12-righting``, ``astronaut-turn``) take minutes per run: name them."""

COLUMNS = ("scenario", "N", "iterations", "warm start s", "build s", "solve s", "evaluations s", "derivatives",
           "in-process s", "wall s", "wall with figures s", "duration T s", "lower bound s", "gap", "attitude error deg",
           "verified")


def _one(task: tuple[str, tuple[str, ...]]) -> dict:
    """One timed ``reorient solve SCENARIO [EXTRA...]`` process, wherever this task runs; its table row."""
    scenario, extra = task
    with tempfile.TemporaryDirectory(prefix="reorient-bench-") as tmp:
        out = Path(tmp) / Path(scenario).stem
        started = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", scenario, *extra, "--no-plots",
                               "--out", str(out)], capture_output=True, text=True)
        wall = time.perf_counter() - started
        # the same command with its figures, as a user who looks at them runs it
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ocp.cli", "solve", scenario, *extra, "--out", str(Path(tmp) / "figures")],
                       capture_output=True, text=True)
        wall_figures = time.perf_counter() - started
        if proc.returncode == 2 or not (out / "summary.json").is_file():
            last = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}"])[-1].removeprefix("reorient: ")
            error = InputError if proc.returncode == 2 else ReorientError  # bad name vs a crashed solve
            raise error(f"bench: {scenario}: {last}")
        summary = json.loads((out / "summary.json").read_text())
    params = summary["params"]
    return {"scenario": scenario, "N": params["nodes"], "degree": params["degree"],
            "warm start s": params.get("guess_time_s", float("nan")),
            "build s": summary["build_time_s"], "solve s": summary["solve_time_s"],
            "evaluations s": sum(h.get("evaluations_s", 0.0) for h in params.get("history", [])),
            "derivatives": params.get("ipopt_stats", {}).get("derivatives_source", "?"), "in-process s": summary.get("wall_time_s", float("nan")),
            "iterations": summary["iterations"], "duration T s": summary["duration"],
            "attitude error deg": summary["attitude_error_deg"], "verified": summary["success"], "wall s": wall,
            "wall with figures s": wall_figures, "lower bound s": summary.get("lower_bound_s"),
            "gap": summary.get("optimality_gap")}


def bench_table(rows: list[dict]) -> str:
    """Markdown table of bench rows."""
    def fmt(v) -> str:
        if v is None:
            return "-"
        if isinstance(v, bool):
            return "yes" if v else "NO"
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e-2 else f"{v:.3f}"
        return str(v)
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    return head + "".join("| " + " | ".join(fmt(r[c]) for c in COLUMNS) + " |\n" for r in rows)


def run_bench(scenarios: list[str] | None, repeat: int, out: Path, progress: Callable[[str], None],
              jobs: int = 1, scheduler: str | None = None, solve_args: tuple[str, ...] = ()) -> int:
    """Run, print and write the table; exit code 1 if any scenario failed to verify.

    Parameters
    ----------
    scenarios : list of str, optional
        Scenario names (default :data:`DEFAULT_SCENARIOS`).
    repeat : int
        Runs per scenario; the table has their medians.
    out : Path
        The markdown file to write.
    progress : callable
        One line per finished run.
    jobs, scheduler
        Where the runs go (:func:`ocp.solver.executor.run_tasks`). Parallel runs on one machine share
        its cores, so their times are not those of runs made one at a time.
    solve_args : tuple of str
        Extra ``reorient solve`` arguments for every run (e.g. ``("--starts", "4", "--jobs", "2")``).
    """
    names = scenarios or list(DEFAULT_SCENARIOS)
    repeat = max(1, repeat)
    tasks = [(name, tuple(solve_args)) for name in names for _ in range(repeat)]

    def report(done: TaskDone) -> None:
        run = done.index % repeat + 1
        what = done.value if done.failed else f"wall {done.value['wall s']:.1f} s"
        progress(f"bench: {done.done}/{done.total} done: {tasks[done.index][0]} run {run}/{repeat}: {what}")

    results = run_tasks(_one, tasks, jobs=jobs, scheduler=scheduler, progress=report)
    raise_failure(results)
    rows = []
    for k in range(len(names)):
        runs = results[k * repeat:(k + 1) * repeat]
        row = dict(runs[-1])
        for key in ("warm start s", "build s", "solve s", "evaluations s", "in-process s", "wall s", "wall with figures s"):
            row[key] = statistics.median(r[key] for r in runs)
        row["verified"] = all(r["verified"] for r in runs)
        rows.append(row)
    table = bench_table(rows)
    print(table)
    out.parent.mkdir(parents=True, exist_ok=True)
    where = (f"on the workers of the Dask cluster at {scheduler}" if scheduler else
             f"on a {machine_description()}" + (f", {jobs} runs at a time" if jobs > 1 else ""))
    command = "reorient bench" + (f" --scenarios {' '.join(scenarios)}" if scenarios else "") + \
        (f" --repeat {repeat}" if repeat > 1 else "") + (f" --solve-args='{' '.join(solve_args)}'" if solve_args else "")
    note = (f"Generated by `{command}` {where}; "
            f"times are medians of {repeat} run(s). *warm start*: the loop search; *build*: NLP construction and "
            "derivative functions (compiling them, or loading them from the on-disk cache); *solve*: IPOPT, of which "
            "*evaluations* is our functions (the rest is IPOPT's linear algebra); *in-process*: the whole solve command "
            "after start-up, incl. verification and export; *wall*: the whole `reorient solve --no-plots` process, "
            "incl. Python start-up and imports; *wall with figures*: the same command writing its figures; *lower "
            "bound*, *gap*: the plan's summary (gait estimate or certified bound, `reorient bound`). Caches (compiled "
            "derivatives, searched loops and gaits, certified bounds) are warm: the first run on a new robot adds "
            "their time.\n\n")
    out.write_text("# reorient bench\n\n" + note + table, encoding="utf-8")
    return 0 if all(r["verified"] for r in rows) else 1


def machine_description() -> str:
    """E.g. ``2-core x86_64 machine, Python 3.11.7``."""
    import os
    import platform
    return f"{os.cpu_count()}-core {platform.machine()} machine, Python {platform.python_version()}"
