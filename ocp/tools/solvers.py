"""IPOPT against FATROP on the planner's first NLP: ``python -m ocp.tools.solvers``.

For each scenario, the NLP the planner solves first (:class:`ocp.solver.session.Session`: the first
warm start of ``auto``, its coarse mesh, the working sets of capsule pairs and torque rows it
brings near, the planner's IPOPT options for it) is solved from that start by each NLP solver of
:data:`ocp.solver.ipopt.NLP_SOLVERS` asked for, ``--repeats`` times each, alternately. One row per
scenario and solver (and a row of FATROP started from IPOPT's solution, :data:`FROM_SOLUTION_MU`): status,
iterations, setup (derivatives, expansion, the solver's own setup),
solve wall and CPU time (medians), CPU time per iteration, the duration reached, and its relative
difference from IPOPT's. ``results/solvers.md`` was written from its output.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from dataclasses import replace
from pathlib import Path

__all__ = ["compare_solvers", "main", "FROM_SOLUTION_MU"]

FROM_SOLUTION_MU = 1e-6
"""FATROP's ``mu_init`` when it starts from IPOPT's solution. From the default 0.1 on spatial4-flip's
coarse NLP it took 74 iterations and stopped 1.1e-6 (relative) from IPOPT's duration; from 1e-6, 10
iterations, 1.3e-7 from it, as close as IPOPT's own re-solve from its solution lands (1.3e-7)."""


def compare_solvers(scenario: str, solvers: tuple[str, ...] = ("ipopt", "fatrop"), repeats: int = 1,
                    scale: int = 1, max_iter: int | None = None) -> list[dict]:
    """One row (a dict) per solver of ``solvers`` on ``scenario``'s first NLP, its mesh ``scale`` times
    the coarse one (module docstring); ``max_iter`` caps every run (the per-iteration costs of a big
    robot without its whole solve)."""
    from ocp.problem.scenario import load_scenario
    from ocp.solver.mesh import coarse_nodes
    from ocp.solver.nlpsolve import solve_nlp
    from ocp.solver.session import Session
    from ocp.solver.settings import SolverSettings

    problem = load_scenario(scenario)
    session = Session(problem, SolverSettings())
    start = session.starts("auto")[0]
    n = scale * coarse_nodes(start, session.settings)
    job = session.job(n, start, None, "bench")
    nlp, sets = session.build(job)
    w0, _, settings = session.start_point(job, nlp, sets)
    if max_iter is not None:
        settings = replace(settings, max_iter=max_iter)
    runs: dict[str, list] = {name: [] for name in solvers}
    for _ in range(repeats):
        for name in solvers:
            sol = solve_nlp(nlp, w0, replace(settings, nlp_solver=name))
            runs[name].append((sol, sol.stats["solve_cpu_s"]))
    rows = []
    for name in solvers:
        sols = [s for s, _ in runs[name]]
        first = sols[0]
        wall = statistics.median(s.solve_time_s for s in sols)
        cpu = statistics.median(c for _, c in runs[name])
        rows.append({"scenario": scenario, "solver": name, "intervals": n, "variables": nlp.layout.size,
                     "rows": int(nlp.lbg.size), "status": first.status, "iterations": first.iterations,
                     "setup_s": statistics.median(s.setup_time_s for s in sols), "solve_wall_s": wall,
                     "cpu_s": cpu, "ms_per_iteration": 1000.0 * wall / max(first.iterations, 1),
                     "cpu_ms_per_iteration": 1000.0 * cpu / max(first.iterations, 1),
                     "duration_s": first.duration, "repeats": repeats, **_split(first)})
    if "ipopt" in runs and "fatrop" in runs and runs["ipopt"][0][0].success:
        # from IPOPT's solution, with a small barrier parameter as the planner's re-solves from a solution
        # start: does FATROP stay at the optimum IPOPT found (when its own path ends at another)?
        sol = solve_nlp(nlp, runs["ipopt"][0][0].w, replace(settings, nlp_solver="fatrop",
                                                            ipopt={**settings.ipopt, "mu_init": FROM_SOLUTION_MU}))
        rows.append({**rows[-1], "solver": "fatrop, from IPOPT's solution", "status": sol.status,
                     "iterations": sol.iterations, "setup_s": sol.setup_time_s, "solve_wall_s": sol.solve_time_s,
                     "cpu_s": sol.stats["solve_cpu_s"],
                     "ms_per_iteration": 1000.0 * sol.solve_time_s / max(sol.iterations, 1),
                     "cpu_ms_per_iteration": 1000.0 * sol.stats["solve_cpu_s"] / max(sol.iterations, 1),
                     "duration_s": sol.duration, "repeats": 1, **_split(sol)})
    reference = next((r["duration_s"] for r in rows if r["solver"] == "ipopt"), None)
    for row in rows:
        row["relative_to_ipopt"] = None if reference is None else row["duration_s"] / reference - 1.0
    return rows


def _split(sol) -> dict:
    """Where a run's wall time went: function evaluations, and the solver's own work (IPOPT: the rest of its
    run, MUMPS mostly; FATROP: its search-direction computation, the Riccati recursion)."""
    stats = sol.stats
    if stats.get("nlp_solver") == "fatrop":
        evaluations = sum(v for k, v in stats.items() if k.startswith("fatrop_eval_") and k.endswith("_time"))
        return {"evaluations_s": evaluations, "internal_s": stats.get("fatrop_compute_sd_time", float("nan"))}
    from ocp.solver.ipopt import evaluation_time

    evaluations = evaluation_time(stats)
    return {"evaluations_s": evaluations, "internal_s": sol.solve_time_s - evaluations}


def _table(rows: list[dict]) -> str:
    head = ("| scenario | solver | intervals | variables / rows | status | iterations | setup (s) | solve wall (s) "
            "| solve CPU (s) | CPU ms / iteration | evaluations / solver's own (wall s) | T (s) | T vs IPOPT |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        rel = "-" if r["relative_to_ipopt"] is None else f"{r['relative_to_ipopt']:+.1e}"
        lines.append(f"| {r['scenario']} | {r['solver']} | {r['intervals']} | {r['variables']} / {r['rows']} | "
                     f"{r['status']} | {r['iterations']} | {r['setup_s']:.2f} | {r['solve_wall_s']:.2f} | "
                     f"{r['cpu_s']:.2f} | {r['cpu_ms_per_iteration']:.1f} | "
                     f"{r['evaluations_s']:.2f} / {r['internal_s']:.2f} | "
                     f"{r['duration_s']:.7f} | {rel} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ocp.tools.solvers", description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["planar3-flip", "spatial4-flip"])
    parser.add_argument("--solvers", nargs="+", default=["ipopt", "fatrop"], choices=("ipopt", "fatrop"))
    parser.add_argument("--repeats", type=int, default=3, help="runs per solver, alternately (default 3)")
    parser.add_argument("--scale", type=int, default=1, help="mesh intervals: this many times the coarse mesh's")
    parser.add_argument("--max-iter", type=int, help="cap every run at this many iterations")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args(argv)
    rows = []
    for scenario in args.scenarios:
        rows += compare_solvers(scenario, tuple(args.solvers), args.repeats, args.scale, args.max_iter)
        print(_table([r for r in rows if r["scenario"] == scenario]).split("\n", 2)[-1], file=sys.stderr, flush=True)
    print(_table(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
