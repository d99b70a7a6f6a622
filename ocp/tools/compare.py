"""``reorient compare``: every method on one scenario, verified alike, in one table and overlays.

Each method's trajectory goes through the same :func:`ocp.check.verify.verify` (independent
re-simulation of the exported samples), so the table compares like with like.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ocp import methods as registry
from ocp.errors import InputError
from ocp.plan.io import write_result
from ocp.problem import ReorientationProblem
from ocp.plan.result import Result
from ocp.check.verify import verify

__all__ = ["run_method", "compare", "comparison_rows", "write_comparison_page", "page_from_directory",
           "overlays_from_directory"]

COLUMNS = ("method", "success", "attitude error deg", "eta final", "duration s", "max |rate| / limit",
           "max |acc| / limit", "joint range used deg", "limit excess", "compute s")

Progress = Callable[[str], None]


def run_method(problem: ReorientationProblem, method: str, seed: int = 0, progress: Progress | None = None) -> Result:
    """Run the registered method ``method`` (:func:`ocp.methods.method`) on ``problem`` and verify it.

    Every method runs with the default :class:`~ocp.methods.MethodSettings` and ``seed``, and is
    verified with the same settings (a method whose plans are verified already keeps its own
    verification); the result's ``params['compute_s']`` is the time of both.
    """
    started = time.perf_counter()
    chosen = registry.method(method)
    settings = registry.MethodSettings(seed=seed)
    result = chosen.run(problem, settings, progress)
    if not chosen.verified:
        result = verify(result, problem, settings.verify_settings())
    result.params["compute_s"] = time.perf_counter() - started
    return result


def _ratio(values: np.ndarray, limits: np.ndarray) -> str:
    used = np.max(np.abs(values), axis=0)
    return ", ".join(f"{u:.3g}/{lim:g}" if math.isfinite(lim) else f"{u:.3g}/inf" for u, lim in zip(used, limits))


def comparison_rows(results: dict[str, Result]) -> list[dict]:
    """One row per method (the table's columns)."""
    rows = []
    for method, res in results.items():
        ver = res.verification
        span = np.degrees(np.max(res.theta, axis=0) - np.min(res.theta, axis=0))
        rows.append({
            "method": method, "success": res.success, "attitude error deg": ver.attitude_error_deg,
            "eta final": ver.eta_final, "duration s": res.duration,
            "max |rate| / limit": _ratio(res.dtheta, res.limits.velocity),
            "max |acc| / limit": _ratio(res.ddtheta, res.limits.acceleration),
            "joint range used deg": ", ".join(f"{s:.0f}" for s in span),
            "limit excess": ver.max_limit_excess, "compute s": res.params.get("compute_s", float("nan")),
        })
    return rows


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if value is None or not math.isfinite(value):
            return "-"
        return f"{value:.3g}" if (abs(value) < 1e-2 and value != 0) or abs(value) >= 1e4 else f"{value:.4g}"
    return "-" if value is None else str(value)


def compare(problem: ReorientationProblem, out: Path, methods: Sequence[str] | None = None, seed: int = 0,
            progress: Progress | None = None) -> list[dict]:
    """Run the registered methods ``methods`` (default all, :func:`ocp.methods.method_names`) on ``problem``;
    write per-method files, ``comparison.md/.csv``, overlays and ``comparison.html`` (the table with
    every method's motion side by side, self-contained)."""
    say = progress or (lambda line: None)
    methods = registry.method_names() if methods is None else list(methods)
    for method in methods:   # refused before any method runs: the thesis's methods plan no falls
        if method != "ocp":
            problem.check_zero_momentum_rest_to_rest(f"the {method} method", "compare --methods ocp, or reorient solve")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Result] = {}
    for k, method in enumerate(methods):
        say(f"compare {problem.name}: method {k + 1}/{len(methods)}: {method}")
        results[method] = run_method(problem, method, seed, progress)
        write_result(out / method, results[method], extra={"scenario": problem.name})
    rows = comparison_rows(results)
    with (out / "comparison.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (row[k] if not isinstance(row[k], float) else f"{row[k]:.6g}") for k in COLUMNS})
    table = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    table += "".join("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |\n" for r in rows)
    notes = "\n".join(f"- **{m}**: {r.message}" + ("; " + "; ".join(r.verification.reasons) if r.verification.reasons else "")
                      for m, r in results.items())
    (out / "comparison.md").write_text(
        f"# {problem.name}: method comparison\n\nEvery trajectory re-simulated by the same independent "
        f"integrator from its exported samples; success = within 0.01 deg of the target, back in the start "
        f"shape, no limit exceeded.\n\n{table}\n{notes}\n", encoding="utf-8")
    _overlays(problem, results, out)
    write_comparison_page(problem.name, list(results), rows, [notes_line for notes_line in notes.splitlines()], out)
    return rows


def write_comparison_page(name: str, methods: list[str], rows: list[dict], notes: list[str], out: Path) -> Path:
    """``comparison.html``: the table and every method's motion side by side, read back from ``out/<method>``."""
    from ocp.plan.plan import Plan
    from ocp.viz.page import comparison_html
    plans = [Plan.read(out / method, label=method) for method in methods]
    table = [[r[c] if isinstance(r[c], str) else _fmt(r[c]) for c in COLUMNS] for r in rows]
    page = out / "comparison.html"
    page.write_text(comparison_html(plans, f"{name}: method comparison", COLUMNS, table,
                                    [n.removeprefix("- ").replace("**", "") for n in notes]), encoding="utf-8")
    return page


def _overlays(problem: ReorientationProblem, results: dict[str, Result], out: Path) -> None:
    sims = {m: r.verification.simulation for m, r in results.items()}
    _plot_overlays(problem, [(m, sims[m].t, sims[m].eta) for m in results if sims[m] is not None
                             and sims[m].eta is not None], [(m, r.theta) for m, r in results.items()], out)


def _plot_overlays(problem: ReorientationProblem, etas: list, paths: list, out: Path) -> list[Path]:
    """``eta_overlay.png`` from ``(method, t, eta)`` and, for two joints, ``joint_paths.png`` from
    ``(method, theta)``."""
    from ocp.viz.plots import plot_eta, plot_joint_path
    written = []
    if etas:
        written.append(plot_eta(etas, out / "eta_overlay.png", title=f"eta vs time, all methods: {problem.name}"))
    if problem.n_joints == 2:
        written.append(plot_joint_path(paths, out / "joint_paths.png", title=f"Joint paths: {problem.name}"))
    return written


def overlays_from_directory(out: Path, problem: ReorientationProblem) -> list[Path]:
    """Redraw the overlays of an earlier :func:`compare` run in ``out`` from its files: each method of
    ``comparison.csv`` from ``out/<method>``, its samples replayed as its verification replayed them
    (the interpolation its summary names, the same simulator), eta along the way."""
    from ocp.check.simulate import JointMotion, simulate
    from ocp.plan.plan import Plan
    table = Path(out) / "comparison.csv"
    if not table.is_file():
        raise InputError("no comparison.csv here; run reorient compare with this --out first", source=str(out))
    with table.open(newline="", encoding="utf-8") as fh:
        methods = [row["method"] for row in csv.DictReader(fh)]
    etas, paths = [], []
    for method in methods:
        plan = Plan.read(Path(out) / method, label=method)
        traj = plan.trajectory
        interpolation = (plan.summary.get("verification") or {}).get("interpolation") or "linear"
        motion = JointMotion.from_interpolation(interpolation, traj.t, traj.theta, traj.dtheta, traj.ddtheta)
        sim = simulate(plan.robot, motion, plan.initial_quaternion, t_eval=traj.t, pointing=problem.pointing)
        if sim.eta is not None:
            etas.append((method, sim.t, sim.eta))
        paths.append((method, traj.theta))
    return _plot_overlays(problem, etas, paths, Path(out))


def page_from_directory(out: Path, name: str) -> Path:
    """Rewrite ``out/comparison.html`` from the files of an earlier :func:`compare` run in ``out``
    (:func:`overlays_from_directory` redraws its figures)."""
    out = Path(out)
    table = out / "comparison.csv"
    if not table.is_file():
        raise InputError("no comparison.csv here; run reorient compare with this --out first", source=str(out))
    with table.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or any(c not in rows[0] for c in COLUMNS):
        raise InputError(f"needs the columns {', '.join(COLUMNS)}", source=str(table))
    for row in rows:  # the CSV's numbers, shown as the markdown table shows them
        for c in COLUMNS:
            try:
                row[c] = _fmt(float(row[c])) if c not in ("method", "success") else row[c]
            except ValueError:
                pass
        row["success"] = {"True": "yes", "False": "no"}.get(row["success"], row["success"])
    md = out / "comparison.md"
    notes = [line for line in md.read_text(encoding="utf-8").splitlines() if line.startswith("- **")] \
        if md.is_file() else []
    return write_comparison_page(name, [r["method"] for r in rows], rows, notes, out)
