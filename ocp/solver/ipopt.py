"""The one seam to IPOPT: options, the linear-solver choice, progress lines, status words, runs.

Every IPOPT solver of the package is built here (:class:`Ipopt`, the only ``casadi.nlpsol`` call):
the rest-to-rest NLP of the planner (:func:`ocp.solver.solve.solve_nlp`), the multi-phase NLPs of the
gait search and the gait transcription (:func:`phase_solver`), and the shrinking-horizon re-plans
(:mod:`ocp.execute.replan`). The tools use it too, publicly. Its statistics come back in one shape
(:class:`IpoptRun`), its return statuses in words (:func:`describe_status`).

Options are built by :func:`ipopt_options` from the few numbers a caller chooses (iterations,
tolerance, verbosity, linear solver, extra ``ipopt.*`` options). MUMPS gets its QAMD ordering
(quasi-dense row detection): the free duration is a dense column of the KKT matrix. Measured against
MUMPS's automatic choice: planar3-flip at N = 800, 55 vs 127 iterations and 163 vs 291 ms per
iteration; planar3-flip-limited, 31.9 vs 50.4 s of solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

__all__ = ["Ipopt", "IpoptRun", "PhaseSolver", "phase_solver", "ipopt_options", "linear_solver_options", "pick_linear_solver", "describe_status",
           "converged", "evaluation_time", "ProgressCallback", "CONVERGED", "Progress"]

Progress = Callable[[str], None]

CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""IPOPT return statuses that count as a converged run."""

_STATUS_WORDS = {
    "Solve_Succeeded": "IPOPT converged",
    "Solved_To_Acceptable_Level": "IPOPT converged to its acceptable tolerance",
    "Infeasible_Problem_Detected": "no motion meets the target within these limits and duration bounds "
                                   "(IPOPT found the constraints locally infeasible); widen the limits or the duration",
    "Maximum_Iterations_Exceeded": "IPOPT stopped at its iteration limit before converging; try another warm start "
                                   "or more iterations",
    "Restoration_Failed": "IPOPT could not restore feasibility from this start; try another warm start",
    "Maximum_CpuTime_Exceeded": "IPOPT ran out of time",
    "Search_Direction_Becomes_Too_Small": "IPOPT stalled (search direction too small)",
    "Error_In_Step_Computation": "IPOPT's linear algebra failed (singular KKT system)",
    "Invalid_Number_Detected": "a NaN or Inf appeared in the model evaluation",
}


def describe_status(status: str) -> str:
    """One human line for an IPOPT return status."""
    return _STATUS_WORDS.get(status, f"IPOPT stopped with status {status}")


def converged(status: str) -> bool:
    """Whether ``status`` is one of :data:`CONVERGED`."""
    return status in CONVERGED


def evaluation_time(stats: Mapping[str, Any]) -> float:
    """Seconds IPOPT spent in our function evaluations (its ``t_wall_nlp_*`` statistics)."""
    return float(sum(v for k, v in stats.items() if k.startswith("t_wall_nlp") and isinstance(v, (int, float))))


@lru_cache(maxsize=8)
def pick_linear_solver(requested: str = "auto") -> str:
    """IPOPT ``linear_solver``: ``requested`` unless ``auto``; then MA57 if HSL is installed, else MUMPS."""
    if requested != "auto":
        return requested
    import ctypes.util
    if any(ctypes.util.find_library(name) for name in ("hsl", "coinhsl")):
        return "ma57"
    return "mumps"


def linear_solver_options(requested: str = "auto") -> dict[str, Any]:
    """IPOPT's linear-solver options (``ipopt.``-prefixed) for ``requested`` (:func:`pick_linear_solver`);
    MUMPS with its QAMD ordering (module docstring). Extra options given later may override either."""
    solver = pick_linear_solver(requested)
    opts: dict[str, Any] = {"ipopt.linear_solver": solver}
    if solver == "mumps":
        opts["ipopt.mumps_pivot_order"] = 6
    return opts


def ipopt_options(max_iter: int = 3000, tol: float = 1e-8, verbose: bool = False, linear_solver: str = "auto",
                  extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """nlpsol options for IPOPT: quiet unless ``verbose``, the linear solver, then ``extra`` (IPOPT option
    names without the ``ipopt.`` prefix, e.g. ``{"mu_strategy": "adaptive"}``), which win."""
    opts: dict[str, Any] = {"print_time": False, "ipopt.max_iter": int(max_iter), "ipopt.tol": float(tol),
                            "ipopt.print_level": 5 if verbose else 0, "ipopt.sb": "yes"}
    opts.update(linear_solver_options(linear_solver))
    opts.update({f"ipopt.{k}": v for k, v in (extra or {}).items()})
    return opts


class ProgressCallback(ca.Callback):
    """Reports a compact line every 10 iterations (iteration, objective, infeasibility, elapsed).

    Parameters
    ----------
    nx, ng : int
        Sizes of the decision vector and of the constraint vector.
    n_eq : int
        The first ``n_eq`` constraints are the equalities whose largest residual is reported.
    report : callable
        Receives each line.
    label : str
        Prefix of each line.
    """

    def __init__(self, nx: int, ng: int, n_eq: int, report: Progress, label: str) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.n_eq = nx, ng, n_eq
        self.report, self.label = report, label
        self.iteration = -1
        self.started = time.perf_counter()
        self.construct("progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.iteration += 1
        if self.iteration % 10 == 0:
            g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
            infeas = float(np.max(np.abs(g[:self.n_eq]), initial=0.0))
            self.report(f"{self.label} iter {self.iteration:4d}  objective {float(arg[ca.nlpsol_out().index('f')]):.6g}"
                        f"  infeasibility {infeas:.1e}  {time.perf_counter() - self.started:.1f} s")
        return [0]


@dataclass(frozen=True)
class IpoptRun:
    """One IPOPT run.

    Attributes
    ----------
    x, lam_x : ndarray, shape (n,)
        The solution and its bound multipliers.
    g, lam_g : ndarray, shape (m,)
        The constraint values and their multipliers.
    f : float
        The objective.
    status : str
        IPOPT's return status (:func:`describe_status` says it in words).
    iterations : int
    solve_time_s : float
        Wall time of the run.
    stats : dict
        IPOPT's scalar statistics (``t_*``, ``n_*``, ``iter_count``, ``return_status``, ``success``)
        and the seam's notes (``derivatives``, ``derivatives_source``, ``linear_solver``).
    """

    x: np.ndarray
    lam_x: np.ndarray
    g: np.ndarray
    lam_g: np.ndarray
    f: float
    status: str
    iterations: int
    solve_time_s: float
    stats: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return converged(self.status)


class Ipopt:
    """An IPOPT solver built once (the package's only ``casadi.nlpsol`` call) and run from many starts.

    Parameters
    ----------
    name : str
    problem : dict
        ``{"x": ..., "f": ..., "g": ..., "p": ...}`` as ``casadi.nlpsol`` takes it.
    options : mapping
        nlpsol options (:func:`ipopt_options`, plus derivative options).
    notes : mapping, optional
        Strings added to every run's ``stats`` (``derivatives``, ``derivatives_source``).
    """

    def __init__(self, name: str, problem: dict, options: Mapping[str, Any],
                 notes: Mapping[str, str] | None = None) -> None:
        self.options = dict(options)
        self.function = ca.nlpsol(name, "ipopt", problem, self.options)
        self.notes = {"linear_solver": str(self.options.get("ipopt.linear_solver", "mumps")), **(notes or {})}

    def get_function(self, name: str) -> ca.Function:
        """One of the solver's own functions (``nlp_jac_g``, ``nlp_hess_l``, ...), for checks."""
        return self.function.get_function(name)

    def __call__(self, x0: np.ndarray, lbx, ubx, lbg, ubg, p=None, lam_x0: np.ndarray | None = None,
                 lam_g0: np.ndarray | None = None) -> IpoptRun:
        """Run from ``x0`` within the bounds (and from the multipliers, when given: pair them with
        ``warm_start_init_point``)."""
        args: dict[str, Any] = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        for key, value in (("p", p), ("lam_x0", lam_x0), ("lam_g0", lam_g0)):
            if value is not None:
                args[key] = value
        started = time.perf_counter()
        sol = self.function(**args)
        elapsed = time.perf_counter() - started
        stats = self.function.stats()
        keep = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))
                and k.startswith(("t_", "n_", "iter", "return", "success"))}
        keep.update(self.notes)
        return IpoptRun(x=np.asarray(sol["x"]).ravel(), lam_x=np.asarray(sol["lam_x"]).ravel(),
                        g=np.asarray(sol["g"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(), f=float(sol["f"]),
                        status=str(stats.get("return_status", "unknown")), iterations=int(stats.get("iter_count", 0)),
                        solve_time_s=elapsed, stats=keep)


class PhaseSolver:
    """An IPOPT solver of a :class:`~ocp.transcription.phases.MultiPhaseNLP` and its bounds; call it with a
    start (:func:`phase_solver` builds it)."""

    def __init__(self, ipopt: Ipopt, lbw: np.ndarray, ubw: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> None:
        self.ipopt, self.lbw, self.ubw, self.lbg, self.ubg = ipopt, lbw, ubw, lbg, ubg

    def __call__(self, w0: np.ndarray, lam_g0: np.ndarray | None = None, lam_x0: np.ndarray | None = None,
                 parameter: float | np.ndarray | None = None):
        """Run from ``w0`` (clipped into the bounds): a :class:`~ocp.transcription.phases.PhaseSolution`."""
        from ocp.transcription.phases import PhaseSolution

        run = self.ipopt(np.clip(w0, self.lbw, self.ubw), self.lbw, self.ubw, self.lbg, self.ubg, p=parameter,
                         lam_x0=lam_x0, lam_g0=lam_g0)
        return PhaseSolution(run.x, run.lam_g, run.lam_x, run.f, run.success, run.status, run.iterations,
                             run.solve_time_s, run.stats)


def phase_solver(nlp, objective, options: Mapping[str, Any] | None = None, parameter=None,
                 interval_weights: Mapping[str, tuple[float, float, float]] | None = None,
                 derivatives: str = "assembled", compile: str = "auto") -> PhaseSolver:
    """An IPOPT solver of the multi-phase NLP ``nlp``, built once and run from many starts.

    ``objective``, ``parameter``, ``interval_weights``, ``derivatives`` and ``compile`` are those of
    :meth:`ocp.transcription.phases.MultiPhaseNLP.nlp_problem`; ``options`` are extra nlpsol options
    (``ipopt.``-prefixed), over :func:`ipopt_options`' defaults (quiet, ``tol`` 1e-8, 3000 iterations,
    MUMPS with its QAMD ordering: each phase's duration is a dense column).
    """
    problem, derivative_options, notes = nlp.nlp_problem(objective, parameter, dict(interval_weights or {}),
                                                         derivatives, compile)
    opts = ipopt_options()
    opts.update(derivative_options)
    opts.update(options or {})
    lbw, ubw = nlp.bounds
    lbg, ubg = nlp.constraint_bounds
    return PhaseSolver(Ipopt("multiphase", problem, opts, notes), lbw, ubw, lbg, ubg)
