"""The rockit comparison: both sides solve the same discretised problem from the same start."""

import sys
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from ocp.tools import peers
from ocp.cli import main
from ocp.errors import InputError
from ocp.warmstart.guess import guess_to_w
from ocp.problem.scenario import load_scenario
from ocp.solver.solve import SolverSettings, solve_nlp
from ocp.warmstart import make_guesses

N = 40
# The 40-interval mesh's own collocation error re-simulates to 0.0101 deg, just over the default
# 0.01 deg; the planner refines the mesh for that. Here both sides share the mesh, so both
# verify at 0.02 deg and land within 1e-6 deg of each other.
SETTINGS = SolverSettings(tolerance_deg=0.02)


@pytest.fixture(scope="module")
def flip():
    pytest.importorskip("rockit")
    return load_scenario("planar3-flip")


@pytest.fixture(scope="module")
def guess(flip):
    return make_guesses(flip)[0]


@pytest.fixture(scope="module")
def comparison(flip):
    return peers.compare_peers(flip, N, repeat=1, settings=SETTINGS)


def test_same_discretised_problem_same_optimum(comparison):
    """Both sides converge; rockit's optimum is an optimum of *our* NLP too.

    From the same start the two IPOPT paths may end at different nearby local optima (rockit
    sends bounds as rows and scales rows differently), so the check is on the problem, not the
    path: rockit's solution, read into our layout, satisfies our equations to 1e-9, and our
    IPOPT started there (with a tiny barrier) stays there.
    """
    ours, rockit = comparison.ours, comparison.rockit
    assert ours.status == rockit.status == "Solve_Succeeded"
    assert ours.n_intervals == rockit.n_intervals == N
    assert 3.0 < ours.duration < 3.2 and 3.0 < rockit.duration < 3.2
    nlp = peers.start_point(load_scenario("planar3-flip"), make_guesses(load_scenario("planar3-flip"))[0], N).nlp
    g = np.asarray(ca.Function("g", [nlp.nlp["x"]], [nlp.nlp["g"]])(rockit.w)).ravel()
    n_eq = int(np.sum(nlp.lbg == nlp.ubg))
    assert np.max(np.abs(g[:n_eq])) <= 1e-9
    assert np.all(rockit.w >= nlp.lbx - 1e-9) and np.all(rockit.w <= nlp.ubx + 1e-9)
    again = solve_nlp(nlp, rockit.w, replace(SETTINGS, ipopt={"mu_init": 1e-9, "bound_push": 1e-12,
                                                              "bound_frac": 1e-12}))
    assert again.success and again.iterations <= 10
    assert abs(again.w[0] - rockit.duration) <= 1e-6 * rockit.duration
    # both verified by the same independent re-simulation
    assert ours.verified and rockit.verified
    assert ours.result.verification.max_limit_excess == rockit.result.verification.max_limit_excess == 0.0
    assert comparison.wall_ratio > 0 and comparison.duration_ratio == pytest.approx(1.0, abs=0.01)


def test_rockit_starts_where_we_start(flip, guess):
    start = peers.start_point(flip, guess, 12)
    formulation = peers.rockit_ocp(flip, start, SETTINGS)
    ocp = formulation.ocp

    class Initial:
        """The rockit start read through the solution interface."""

        def sample(self, expr, grid):
            t, values = ocp.sample(expr, grid=grid)        # symbolic (n, points), not sol.sample's (points, n)
            return t, np.asarray(ocp.initial_value(values)).T

        def value(self, expr):
            return ocp.initial_value(ocp.value(expr))

    w_rockit = peers._rockit_to_w(formulation, Initial(), start)
    w_ours = guess_to_w(start.nlp, guess)
    assert np.max(np.abs(w_rockit - w_ours)) <= 1e-12
    assert float(Initial().value(ocp.T)) == pytest.approx(guess.duration, rel=1e-14)


def test_table_and_file(comparison, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(peers, "compare_peers", lambda problem, *args, **kwargs: comparison)
    out = tmp_path / "peers.md"
    code = main(["bench", "--peers", "--nodes", str(N), "--scenarios", "planar3-flip", "--out", str(out)])
    text = out.read_text()
    assert code == 0
    assert text.startswith("# reorient vs rockit") and "reorient bench --peers" in text
    row = next(line for line in text.splitlines() if line.startswith("| planar3-flip"))
    assert f"| {N} |" in row and row.count("| yes") == 2
    assert row in capsys.readouterr().out


def test_missing_rockit_names_the_fix(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rockit", None)  # import rockit -> ImportError
    with pytest.raises(InputError, match=r"pip install 'reorient\[peers\]'"):
        peers.require_rockit()
    assert main(["bench", "--peers", "--out", "unused.md"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'reorient[peers]'" in err


def test_nodes_needs_peers(capsys):
    assert main(["bench", "--nodes", "40"]) == 2
    assert "--peers" in capsys.readouterr().err


def test_jerk_control_is_refused(flip, guess):
    with pytest.raises(InputError, match="acceleration control"):
        peers.start_point(flip.replace(control="jerk"), guess, 8)
