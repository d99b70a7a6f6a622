"""``reorient bench --variants``: where IPOPT's time goes, and what each solver choice changes.

Every variant solves the *same* discretised problem (a built-in scenario, a fixed mesh, the same
warm start) in one IPOPT run, so the rows differ only by how derivatives are evaluated and by
IPOPT's options. Runs alternate between variants (round-robin) and the table reports medians,
so that a noisy machine slows every variant alike. Columns: IPOPT iterations, time in function
evaluations (IPOPT's ``t_wall_nlp_*`` statistics), time inside IPOPT itself (mostly the linear
solver), total, and the duration found.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

__all__ = ["Variant", "VARIANTS", "run_variants", "variants_table"]


@dataclass(frozen=True)
class Variant:
    """One way of solving: solver-settings overrides and extra IPOPT options."""

    name: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    ipopt: Mapping[str, Any] = field(default_factory=dict)


VARIANTS: tuple[Variant, ...] = (
    Variant("CasADi AD of the whole NLP (MX)", {"derivatives": "casadi", "compile": "never"}),
    Variant("assembled blocks, interpreted (SX)", {"derivatives": "assembled", "compile": "never"}),
    Variant("assembled blocks, compiled, QAMD (default)", {"derivatives": "assembled", "compile": "auto"}),
    Variant("compiled + limited-memory Hessian", {"compile": "auto"}, {"hessian_approximation": "limited-memory"}),
    Variant("compiled + mu_strategy adaptive", {"compile": "auto"}, {"mu_strategy": "adaptive"}),
    Variant("compiled + MUMPS automatic ordering", {"compile": "auto"}, {"mumps_pivot_order": 7}),
    Variant("compiled + MUMPS AMF ordering", {"compile": "auto"}, {"mumps_pivot_order": 2}),
)

COLUMNS = ("scenario", "N", "variant", "iterations", "evaluations s", "IPOPT internal s", "solve s", "duration T s",
           "status")


def run_variants(scenarios: list[str], nodes: int, repeat: int, progress: Callable[[str], None],
                 variants: tuple[Variant, ...] = VARIANTS) -> list[dict]:
    """Solve each scenario with every variant, ``repeat`` rounds; rows of medians.

    Parameters
    ----------
    scenarios : list of str
        Built-in scenario names or TOML paths.
    nodes : int
        Mesh intervals (the same for every variant).
    repeat : int
        Rounds; every round runs every variant once, in order.
    """
    from ocp.warmstart.guess import guess_to_w, wrap_turns_of
    from ocp.transcription.nlp import build_nlp
    from ocp.problem.scenario import load_scenario
    from ocp.solver.ipopt import evaluation_time, pick_linear_solver
    from ocp.solver.solve import SolverSettings, solve_nlp
    from ocp.warmstart import make_guesses
    from ocp.transcription import make_transcription

    all_variants = list(variants)
    if pick_linear_solver("auto") != "mumps":
        all_variants.append(Variant("compiled + HSL MA57", {"compile": "auto"}, {"linear_solver": "ma57"}))
    rows = []
    for name in scenarios:
        problem = load_scenario(name)
        guess = make_guesses(problem)[0]
        nlp = build_nlp(problem, make_transcription("radau", 3), nodes, wrap_turns_of(guess, problem.joint_start,
                                                                                      problem.wrap))
        w0 = guess_to_w(nlp, guess, None)
        base = SolverSettings(nodes=nodes)
        runs: dict[str, list] = {v.name: [] for v in all_variants}
        # one untimed round first: compiles (or loads) the derivative library, warms caches
        solve_nlp(nlp, w0, replace(base, compile="auto"))
        for k in range(max(1, repeat)):
            for v in all_variants:
                settings = replace(base, **dict(v.settings), ipopt=dict(v.ipopt))
                sol = solve_nlp(nlp, w0, settings)
                runs[v.name].append(sol)
                progress(f"variants: {name} round {k + 1}/{repeat}: {v.name}: {sol.iterations} iterations, "
                         f"{sol.solve_time_s:.2f} s")
        for v in all_variants:
            sols = runs[v.name]
            evals = statistics.median(evaluation_time(s.stats) for s in sols)
            total = statistics.median(s.solve_time_s for s in sols)
            last = sols[-1]
            duration = last.duration
            rows.append({"scenario": name, "N": nodes, "variant": v.name, "iterations": last.iterations,
                         "evaluations s": evals, "IPOPT internal s": max(0.0, total - evals), "solve s": total,
                         "duration T s": duration, "status": last.status})
    return rows


def variants_table(rows: list[dict]) -> str:
    """Markdown table of :func:`run_variants` rows."""
    def fmt(v) -> str:
        return f"{v:.3f}" if isinstance(v, float) else str(v)
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    return head + "".join("| " + " | ".join(fmt(r[c]) for c in COLUMNS) + " |\n" for r in rows)
