"""The NLP solvers behind the seam: IPOPT and FATROP on the stagewise ordering of the same NLP.

Tolerances: the two interior-point solvers stop at ``tol`` 1e-8 on their own KKT errors, so the
durations they reach at one optimum of one fixed mesh agree to about 1e-7 (IPOPT re-solving from its
own solution moves spatial4-flip's T by 1.3e-7); the test asks for 1e-6, relative. The ordering test
is exact up to rounding (the same expressions evaluated in another order).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from ocp.errors import InputError
from ocp.problem.scenario import load_scenario
from ocp.solver.ipopt import NLP_SOLVERS, pick_nlp_solver
from ocp.solver.nlpsolve import solve_nlp
from ocp.solver.settings import SolverSettings
from ocp.tools.solvers import compare_solvers
from ocp.transcription import make_transcription
from ocp.transcription.nlp import build_nlp
from ocp.transcription.stagewise import stagewise


@pytest.fixture(scope="module")
def planar3_nlp():
    problem = load_scenario("planar3-flip")
    return build_nlp(problem, make_transcription("radau", 3), 12)


def _variant(name: str):
    """The NLPs the planner builds, small: free and fixed duration, torque rows at export samples,
    jerk control, the other transcriptions."""
    problem = load_scenario("planar3-flip")
    if name == "radau":
        return build_nlp(problem, make_transcription("radau", 3), 12)
    if name == "fixed, torque rows at fractions":
        limited = problem.replace(duration=3.0, objective={"acceleration": 1e-6},
                                  limits=dataclasses.replace(problem.limits, torque=np.array([0.2, 0.2])))
        return build_nlp(limited, make_transcription("radau", 3), 12, torque_fractions=(1 / 3, 2 / 3))
    if name == "jerk":
        return build_nlp(problem.replace(control="jerk", jerk_limit=np.array([1e4, 1e4])),
                         make_transcription("radau", 3), 12)
    return build_nlp(problem, make_transcription(name, 3), 12)


@pytest.mark.parametrize("variant", ["radau", "fixed, torque rows at fractions", "jerk", "legendre", "trapezoidal"])
def test_stagewise_order_is_the_same_nlp(variant):
    """The stagewise vector maps back to the NLP's, and its objective and rows are the NLP's at the same
    point (the T_{k+1} = T_k rows vanish there); its structure adds up to its sizes."""
    nlp = _variant(variant)
    staged = stagewise(nlp)
    rng = np.random.default_rng(3)
    w = rng.uniform(0.5, 1.5, nlp.layout.size)
    v = staged.to_stages(w)
    np.testing.assert_array_equal(staged.from_stages(v), w)
    f_nlp, g_nlp = (ca.Function("nlp", [nlp.nlp["x"]], [nlp.nlp["f"], nlp.nlp["g"]])(w))
    f_st, g_st = (ca.Function("st", [staged.problem["x"]], [staged.problem["f"], staged.problem["g"]])(v))
    assert float(f_st) == pytest.approx(float(f_nlp), rel=1e-14)
    g_st = np.asarray(g_st).ravel()
    np.testing.assert_allclose(staged.rows_from_stages(g_st), np.asarray(g_nlp).ravel(), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(g_st[staged.rows < 0], 0.0, atol=1e-15)
    assert sum(staged.nx) + sum(staged.nu) == v.size
    assert sum(staged.nx[1:]) + sum(staged.ng) == g_st.size
    np.testing.assert_array_equal(staged.lbx, nlp.lbx[staged.index])


@pytest.fixture(scope="module", params=["planar3-flip", "spatial4-flip"])
def compared(request):
    return request.param, {row["solver"]: row for row in compare_solvers(request.param, ("ipopt", "fatrop"))}


def test_fatrop_and_ipopt_reach_the_same_optimum(compared):
    """The planner's first NLP (its coarse mesh from the first warm start). On planar3-flip both solvers
    converge from that start to the same duration (1.2e-12 apart, measured); on spatial4-flip their paths
    end at different local optima (T = 4.444 s and 4.635 s), and FATROP started from IPOPT's solution
    stays at it (1.3e-7). Both within 1e-6 relative."""
    scenario, rows = compared
    assert rows["ipopt"]["status"] == "Solve_Succeeded"
    assert rows["fatrop"]["status"] == "Fatrop_Succeeded"
    same = rows["fatrop"] if scenario == "planar3-flip" else rows["fatrop, from IPOPT's solution"]
    assert same["status"] == "Fatrop_Succeeded"
    assert same["duration_s"] == pytest.approx(rows["ipopt"]["duration_s"], rel=1e-6)


def test_solver_choice_is_checked_and_auto_is_ipopt(planar3_nlp):
    assert pick_nlp_solver("auto") == "ipopt" and set(NLP_SOLVERS) == {"ipopt", "fatrop", "auto"}
    with pytest.raises(InputError, match="solver"):
        SolverSettings(nlp_solver="snopt")
    # an NLP with a parameter (unequal interval lengths, as the re-plans have) is refused in one line
    parametrised = dataclasses.replace(planar3_nlp, nlp={**planar3_nlp.nlp, "p": ca.MX.sym("p")})
    with pytest.raises(InputError, match="--solver ipopt"):
        solve_nlp(parametrised, np.zeros(planar3_nlp.layout.size), SolverSettings(nlp_solver="fatrop"))


def test_the_solvers_linear_algebra_runs_on_one_thread():
    """The CasADi wheel's OpenBLAS (under MUMPS) defaults to a thread per core; every solver the package
    builds pins it to one (ocp.solver.ipopt.one_solver_thread). In a fresh process without the
    thread variables, so that the default is the library's own."""
    import os
    import subprocess
    import sys
    code = ("from ocp.solver.ipopt import _bundled_openblas, nlpsol\n"
            "import casadi as ca\n"
            "lib = _bundled_openblas()\n"
            "before = lib.openblas_get_num_threads() if lib is not None else -1\n"
            "x = ca.SX.sym('x')\n"
            "nlpsol('s', 'ipopt', {'x': x, 'f': (x - 1) ** 2}, {'print_time': False, 'ipopt.print_level': 0,"
            " 'ipopt.sb': 'yes'})(x0=0)\n"
            "print(before, lib.openblas_get_num_threads() if lib is not None else -1)\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    before, after = (int(v) for v in out.stdout.split()[-2:])
    if before == -1:
        pytest.skip("this CasADi wheel bundles no OpenBLAS")
    assert after == 1
    # the library's default is one thread per core this process may run on, which the pin changes
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if cores > 1:
        assert before > 1
