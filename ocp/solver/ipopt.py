"""The one seam to the NLP solvers (IPOPT, and FATROP): options, the linear-solver choice, progress
lines, status words, runs.

Every NLP solver of the package is built here (:func:`nlpsol` is the only ``casadi.nlpsol`` call):
the rest-to-rest NLP of the planner (:func:`ocp.solver.solve.solve_nlp`), the multi-phase NLPs of the
gait search and the gait transcription (:func:`phase_solver`), and the shrinking-horizon re-plans
(:mod:`ocp.execute.replan`). The tools use it too, publicly. Its statistics come back in one shape
(:class:`IpoptRun`), its return statuses in words (:func:`describe_status`).

Options are built by :func:`ipopt_options` from the few numbers a caller chooses (iterations,
tolerance, verbosity, linear solver, extra ``ipopt.*`` options). MUMPS gets its QAMD ordering
(quasi-dense row detection): the free duration is a dense column of the KKT matrix. Measured against
MUMPS's automatic choice: planar3-flip at N = 800, 55 vs 127 iterations and 163 vs 291 ms per
iteration; planar3-flip-limited, 31.9 vs 50.4 s of solve.

:class:`Fatrop` runs FATROP, the structure-exploiting interior-point solver the CasADi wheel ships,
on the rest-to-rest NLP ordered stage by stage (:mod:`ocp.transcription.stagewise`): it factors the
KKT system by a Riccati recursion instead of as one sparse matrix. Its runs come back as
:class:`IpoptRun` too, in the NLP's own order. :data:`NLP_SOLVERS` names the choices of
``SolverSettings.nlp_solver``; ``auto`` is IPOPT, the faster of the two on every scenario measured
(``results/solvers.md``, ``python -m ocp.tools.solvers``).

The linear algebra under MUMPS (the OpenBLAS the CasADi wheel bundles, which ``threadpoolctl`` does
not see) runs on one thread (:func:`one_solver_thread`, called by :func:`nlpsol`). With its default of
one thread per core it bought no time on this 2-core machine and spent a second core spinning: on
solo12-righting's first NLP, 20 iterations in 8.4 s of IPOPT wall time with 16.4 s of CPU on two
threads, 8.5 s and 9.7 s of CPU on one; and two such solves side by side (``--jobs 2``, the test
suite's two workers) took 16.0 s each with two threads, 12.1 s with one. The thread count changes the
last bits of the factorisations, and a long solve can follow them to another local optimum
(solo12-righting: T = 1.051 s on one thread, 1.228 s on two; ``docs/performance.md``): on one thread a
solve's iterates do not depend on the number of cores.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from ocp.errors import InputError

__all__ = ["Ipopt", "Fatrop", "nlpsol", "one_solver_thread", "fatrop_options", "pick_nlp_solver", "NLP_SOLVERS",
           "IpoptRun", "PhaseSolver", "phase_solver", "ipopt_options", "linear_solver_options", "pick_linear_solver",
           "describe_status", "converged", "evaluation_time", "ProgressCallback", "CONVERGED", "Progress"]

Progress = Callable[[str], None]

CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Fatrop_Succeeded")
"""Return statuses that count as a converged run (IPOPT's two, and FATROP's success)."""

NLP_SOLVERS = ("ipopt", "fatrop", "auto")
"""The NLP solvers of ``SolverSettings.nlp_solver``; ``auto`` is IPOPT (module docstring)."""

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
    "Fatrop_Succeeded": "FATROP converged",
    "Fatrop_Failed": "FATROP stopped before converging (its iteration limit, or a failed line search); try IPOPT "
                     "(--solver ipopt) or another warm start",
}


def describe_status(status: str) -> str:
    """One human line for a return status of IPOPT (or FATROP)."""
    return _STATUS_WORDS.get(status, f"IPOPT stopped with status {status}")


def pick_nlp_solver(requested: str = "auto") -> str:
    """The NLP solver for ``requested`` (:data:`NLP_SOLVERS`): ``auto`` is ``ipopt``."""
    if requested not in NLP_SOLVERS:
        raise InputError(f"must be one of {', '.join(NLP_SOLVERS)} (got {requested!r})", field="solver")
    return "ipopt" if requested == "auto" else requested


@lru_cache(maxsize=1)
def _bundled_openblas() -> Any:
    """The OpenBLAS library of the CasADi wheel (ctypes), or None where there is none."""
    import ctypes
    from pathlib import Path
    for path in sorted(Path(ca.__file__).parent.glob("libcasadi-tp-openblas*")):
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:
            continue
        if hasattr(lib, "openblas_set_num_threads"):
            return lib
    return None


def one_solver_thread() -> bool:
    """Pin the CasADi wheel's own OpenBLAS (MUMPS's dense kernels) to one thread in the calling thread
    (module docstring); False where the wheel has none (then nothing changes)."""
    lib = _bundled_openblas()
    if lib is None:
        return False
    lib.openblas_set_num_threads(1)
    return True


def nlpsol(name: str, plugin: str, problem: dict, options: Mapping[str, Any]) -> ca.Function:
    """``casadi.nlpsol(name, plugin, problem, options)``: the package's only call of it (with the linear
    algebra pinned to one thread, :func:`one_solver_thread`)."""
    one_solver_thread()
    return ca.nlpsol(name, plugin, problem, dict(options))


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
        IPOPT's scalar statistics (``t_*``, ``n_*``, ``iter_count``, ``return_status``, ``success``;
        FATROP's as ``fatrop_*``), the CPU time of the run (``solve_cpu_s``) and the seam's notes
        (``derivatives``, ``derivatives_source``, ``linear_solver``, ``nlp_solver``).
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
        self.function = nlpsol(name, "ipopt", problem, self.options)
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
        started, cpu = time.perf_counter(), time.process_time()
        sol = self.function(**args)
        elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
        stats = self.function.stats()
        keep = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))
                and k.startswith(("t_", "n_", "iter", "return", "success"))}
        keep.update(self.notes, solve_cpu_s=cpu)
        return IpoptRun(x=np.asarray(sol["x"]).ravel(), lam_x=np.asarray(sol["lam_x"]).ravel(),
                        g=np.asarray(sol["g"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(), f=float(sol["f"]),
                        status=str(stats.get("return_status", "unknown")), iterations=int(stats.get("iter_count", 0)),
                        solve_time_s=elapsed, stats=keep)


FATROP_OPTIONS = ("mu_init", "bound_push", "bound_frac", "kappa_eta", "acceptable_tol", "acceptable_iter",
                  "warm_start_init_point", "warm_start_mult_bound_push")
"""The ``ipopt`` extras :func:`fatrop_options` passes on to FATROP (the options both solvers know by one
name); the others (``mumps_*``, ``linear_solver``, ``mu_strategy``, ...) are IPOPT's own."""


def fatrop_options(max_iter: int = 3000, tol: float = 1e-8, verbose: bool = False,
                   extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """nlpsol options for FATROP: quiet unless ``verbose``, and of ``extra`` (IPOPT option names) those
    in :data:`FATROP_OPTIONS`. The structure (``N``, ``nx``, ``nu``, ``ng``) is added by :class:`Fatrop`."""
    inner: dict[str, Any] = {"max_iter": int(max_iter), "tol": float(tol), "print_level": 5 if verbose else 0}
    inner.update({k: v for k, v in (extra or {}).items() if k in FATROP_OPTIONS})
    # the NLP is built from MX maps of SX interval functions, differentiated as they are (expand False):
    # expanded to SX, planar3-flip's coarse NLP took 133 iterations (to T 1.3e-7 off IPOPT's) and 1.24 s
    # of setup instead of 44 iterations (T within 1e-10) and 0.21 s
    return {"print_time": False, "expand": False, "structure_detection": "manual", "fatrop": inner}


class Fatrop:
    """FATROP on a stagewise NLP (:class:`~ocp.transcription.stagewise.StagewiseNLP`), built once and run
    from many starts given in the NLP's own order.

    Parameters
    ----------
    name : str
    staged : StagewiseNLP
    options : mapping
        nlpsol options (:func:`fatrop_options`); the structure is added here.
    notes : mapping, optional
        Strings added to every run's ``stats``.
    """

    def __init__(self, name: str, staged, options: Mapping[str, Any], notes: Mapping[str, str] | None = None) -> None:
        self.staged = staged
        self.options = {**dict(options), "N": staged.horizon, "nx": list(staged.nx), "nu": list(staged.nu),
                        "ng": list(staged.ng)}
        try:
            self.function = nlpsol(name, "fatrop", staged.problem, self.options)
        except RuntimeError as exc:   # CasADi's structure check: one line, not its C++ trace
            reason = next((line.strip() for line in str(exc).splitlines() if "Fatrop" in line or "structure" in line),
                          str(exc).splitlines()[0] if str(exc) else "unknown")
            raise InputError(f"FATROP cannot take this NLP's stage structure ({reason}); use --solver ipopt",
                             field="solver") from None
        self.notes = {"nlp_solver": "fatrop", "linear_solver": "Riccati (FATROP)", **(notes or {})}

    def __call__(self, x0: np.ndarray, lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> IpoptRun:
        """Run from ``x0`` (the NLP's order) within the NLP's bounds: an :class:`IpoptRun` in the NLP's order.
        FATROP starts from the primal point only: the multipliers are not passed on."""
        staged = self.staged
        started, cpu = time.perf_counter(), time.process_time()
        sol = self.function(x0=np.clip(staged.to_stages(x0), staged.lbx, staged.ubx), lbx=staged.lbx,
                            ubx=staged.ubx, lbg=staged.lbg, ubg=staged.ubg)
        elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
        stats = self.function.stats()
        keep = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))
                and k.startswith(("t_", "n_", "iter", "return", "success"))}
        keep.update({f"fatrop_{k}": v for k, v in stats.get("fatrop", {}).items() if isinstance(v, (int, float))})
        keep.update(self.notes, solve_cpu_s=cpu)
        status = "Fatrop_Succeeded" if stats.get("success") else "Fatrop_Failed"
        keep["return_status"] = status
        x = staged.from_stages(np.asarray(sol["x"]).ravel())
        lam_x = staged.from_stages(np.asarray(sol["lam_x"]).ravel())
        return IpoptRun(x=x, lam_x=lam_x, g=staged.rows_from_stages(np.asarray(sol["g"]).ravel()),
                        lam_g=staged.rows_from_stages(np.asarray(sol["lam_g"]).ravel()), f=float(sol["f"]),
                        status=status, iterations=int(stats.get("iter_count", 0)), solve_time_s=elapsed, stats=keep)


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
