"""Assembled and compiled NLP derivatives against CasADi's own AD of the whole NLP graph.

The assembled Jacobian and Hessian (:mod:`ocp.transcription.derivatives`) are built from per-interval
blocks; CasADi's reference differentiates the full MX graph. Both are exact, so they must agree
to rounding (1e-12 relative to the largest entry) on the same sparsity, at random points, for
every kind of row: defects, continuity, terminal attitude, position-range rows (acceleration
and jerk control), free and fixed duration, and every transcription. The compiled functions
(:mod:`ocp.transcription.compiled`, C code through the C compiler) must give the interpreted numbers to 1e-12.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import ocp
from ocp.transcription.compiled import compile_functions, find_compiler
from ocp.transcription.derivatives import assembled_options, eval_threads, interval_derivatives, set_eval_threads
from ocp.transcription.nlp import build_nlp
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.problem.scenario import load_scenario
from ocp.solver.solve import SolverSettings, solve
from ocp.transcription import make_transcription

REL = 1e-12
needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def _problem(robot_name: str, control: str = "acceleration", fixed: bool = False, ranges: bool = True):
    robot = ocp.load_robot(robot_name)
    limits = Limits.from_robot(robot)
    if ranges:
        limits = Limits(position=np.tile([-1.2, 1.5], (robot.n_joints, 1)), velocity=limits.velocity,
                        acceleration=limits.acceleration)
    half = 0.6
    target = [math.cos(half), 0.48 * math.sin(half), -0.6 * math.sin(half), 0.64 * math.sin(half)]
    return ReorientationProblem(robot=robot, initial_quaternion=np.array([1.0, 0, 0, 0]), target_quaternion=target,
                                joint_start=np.zeros(robot.n_joints), limits=limits,
                                duration=1.5 if fixed else (0.1, 60.0), control=control,
                                objective={"time": 1.0, "energy": 0.3, "acceleration": 1e-3,
                                           **({"jerk": 1e-6} if control == "jerk" else {})},
                                jerk_limit=np.full(robot.n_joints, 5e3) if control == "jerk" else None)


def _dense(m) -> np.ndarray:
    return np.asarray(ca.densify(ca.DM(m)))


CASES = [("planar3", "radau", 3, "acceleration", False), ("spatial4", "radau", 3, "acceleration", False),
         ("planar3", "legendre", 2, "acceleration", True), ("planar3", "trapezoidal", 3, "acceleration", False),
         ("planar3", "radau", 3, "jerk", False), ("spatial4", "legendre", 3, "jerk", True)]


@pytest.mark.parametrize("robot_name,scheme,degree,control,fixed", CASES)
def test_assembled_derivatives_equal_casadi_ad_of_the_whole_nlp(robot_name, scheme, degree, control, fixed):
    _check_assembled(_problem(robot_name, control, fixed), scheme, degree)


FALLS = [("planar3", "acceleration", False, {"initial_momentum": [0.001, -0.0005, 0.002]}),
         ("spatial4", "jerk", True, {"initial_momentum": [0.03, -0.02, 0.05]}),
         ("planar3", "acceleration", True, {"objective": {"attitude": 10.0, "acceleration": 1e-3}}),
         ("spatial4", "acceleration", True, {"objective": {"attitude": 3.0, "energy": 0.1},
                                             "initial_momentum": [0.0, 0.01, -0.02]})]


@pytest.mark.parametrize("robot_name,control,fixed,changes", FALLS)
def test_assembled_derivatives_of_falling_robots_equal_casadi_ad(robot_name, control, fixed, changes):
    """With angular momentum (a constant of the dynamics), and the best effort's attitude penalty (the
    terminal rows free, their squares in the objective: a constant Hessian block)."""
    _check_assembled(_problem(robot_name, control, fixed).replace(**changes), "radau", 3)


def _check_assembled(problem, scheme: str, degree: int) -> None:
    nlp = build_nlp(problem, make_transcription(scheme, degree), 7)
    derivs = interval_derivatives(nlp.interval, "never")
    opts = assembled_options(nlp, nlp.interval, derivs)
    ref = ca.nlpsol("ref", "ipopt", nlp.nlp, {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})
    rng = np.random.default_rng(11)
    for _ in range(3):
        w = rng.uniform(-0.8, 0.8, nlp.layout.size)
        if nlp.layout.free_time:
            w[0] = rng.uniform(0.5, 3.0)
        lam_g = rng.normal(size=nlp.lbg.size)
        lam_f = rng.uniform(0.5, 2.0)
        g_ref, jac_ref = ref.get_function("nlp_jac_g")(w, [])
        g_asm, jac_asm = opts["jac_g"](w, [])
        np.testing.assert_array_equal(np.asarray(g_asm), np.asarray(g_ref))
        scale = np.max(np.abs(_dense(jac_ref)))
        assert np.max(np.abs(_dense(jac_asm) - _dense(jac_ref))) <= REL * scale
        h_ref = ref.get_function("nlp_hess_l")(w, [], lam_f, lam_g)
        h_asm = opts["hess_lag"](w, [], lam_f, lam_g)
        assert h_asm.sparsity().is_triu()
        scale = np.max(np.abs(_dense(h_ref)))
        assert scale > 0
        assert np.max(np.abs(_dense(h_asm) - _dense(h_ref))) <= REL * scale


def test_threaded_evaluation_gives_the_serial_numbers_bit_for_bit():
    """Interpreted derivatives are evaluated on threads, each interval in its own slot: the
    assembled Jacobian and Hessian must equal the serial ones exactly, not just to rounding."""
    nlp = build_nlp(_problem("spatial4"), make_transcription("radau", 3), 7)
    derivs = interval_derivatives(nlp.interval, "never")
    rng = np.random.default_rng(5)
    w = rng.uniform(-0.8, 0.8, nlp.layout.size)
    w[0] = 1.3
    lam_g = rng.normal(size=nlp.lbg.size)
    values = {}
    try:
        for threads in (1, 3):
            set_eval_threads(threads)
            kind = derivs.mapped(derivs.hess, 7).class_name()   # 7 intervals on 3 threads: an MX wrapper
            assert (kind == "Map") == (threads == 1)
            opts = assembled_options(nlp, nlp.interval, derivs)
            values[threads] = (_dense(opts["jac_g"](w, [])[1]), _dense(opts["hess_lag"](w, [], 1.0, lam_g)))
    finally:
        set_eval_threads(None)
    np.testing.assert_array_equal(values[3][0], values[1][0])
    np.testing.assert_array_equal(values[3][1], values[1][1])
    assert np.count_nonzero(values[1][1]) > 100


@needs_cc
def test_compiled_derivatives_are_mapped_serially(tmp_path, monkeypatch):
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    nlp = build_nlp(_problem("planar3"), make_transcription("radau", 3), 5)
    derivs = interval_derivatives(nlp.interval, "always")
    try:
        set_eval_threads(4)
        assert derivs.compiled and derivs.mapped(derivs.hess, 5).class_name() == "Map"
    finally:
        set_eval_threads(None)


@needs_cc
@pytest.mark.parametrize("robot_name", ["planar3", "spatial4"])
def test_compiled_functions_equal_interpreted_ones_and_are_cached(robot_name, tmp_path, monkeypatch):
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    nlp = build_nlp(_problem(robot_name), make_transcription("radau", 3), 5)
    plain = interval_derivatives(nlp.interval, "never")
    first = compile_functions([plain.jac, plain.hess])
    again = compile_functions([plain.jac, plain.hess])
    assert not first.cached and again.cached and first.path == again.path and first.path.exists()
    rng = np.random.default_rng(5)
    for _ in range(5):
        v = rng.uniform(-1.0, 1.0, plain.jac.size1_in(0))
        mu = rng.normal(size=plain.hess.size1_in(1))
        for interp, comp in ((plain.jac(v), again.functions[0](v)),
                             (plain.hess(v, mu), again.functions[1](v, mu))):
            a, b = np.asarray(interp).ravel(), np.asarray(comp).ravel()
            assert np.max(np.abs(a - b)) <= REL * max(1.0, np.max(np.abs(a)))


@needs_cc
def test_compile_auto_uses_the_cache_and_always_compiles(tmp_path, monkeypatch):
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    nlp = build_nlp(_problem("planar3"), make_transcription("radau", 3), 5)
    made = interval_derivatives(nlp.interval, "always")
    assert made.compiled and "compiled now" in made.note
    loaded = interval_derivatives(nlp.interval, "auto")
    assert loaded.compiled and "from the cache" in loaded.note
    assert len(list(tmp_path.glob("reorient_*.so"))) == 1


@needs_cc
def test_auto_interprets_large_hessians_and_always_still_compiles(tmp_path, monkeypatch):
    import sys

    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    nlp = build_nlp(_problem("spatial4"), make_transcription("radau", 3), 5)
    interpreted = interval_derivatives(nlp.interval, "never")
    size = interpreted.hess.n_instructions()
    monkeypatch.setattr(sys.modules["ocp.transcription.derivatives"], "COMPILE_MAX_INSTRUCTIONS", size - 1)
    auto = interval_derivatives(nlp.interval, "auto")
    assert not auto.compiled and f"{size} instructions" in auto.note
    assert not list(tmp_path.glob("reorient_*.so"))
    assert interval_derivatives(nlp.interval, "always").compiled
    monkeypatch.setattr(sys.modules["ocp.transcription.derivatives"], "COMPILE_MAX_INSTRUCTIONS", size)
    assert interval_derivatives(nlp.interval, "auto").compiled


def test_no_compiler_auto_interprets_and_always_fails(monkeypatch):
    import ocp.transcription.compiled as compiled
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    nlp = build_nlp(_problem("planar3"), make_transcription("radau", 3), 5)
    assert not interval_derivatives(nlp.interval, "auto").compiled
    with pytest.raises(ocp.ReorientError, match="no C compiler"):
        interval_derivatives(nlp.interval, "always")


def test_every_derivative_mode_finds_the_same_optimum():
    problem = load_scenario("planar3-flip")
    results = {mode: solve(problem, SolverSettings(nodes=40, max_refinements=0, derivatives=d, compile=c))
               for mode, (d, c) in {"casadi": ("casadi", "never"), "assembled": ("assembled", "never"),
                                    "compiled": ("assembled", "auto")}.items()}
    ref = results["casadi"]
    assert ref.success
    for mode, res in results.items():
        assert res.success, mode
        assert res.duration == pytest.approx(ref.duration, rel=1e-9), mode
    assert "assembled" in results["compiled"].params["ipopt_stats"]["derivatives"]


def test_bad_derivative_settings_name_the_field():
    with pytest.raises(ocp.InputError, match="derivatives"):
        SolverSettings(derivatives="finite")
    with pytest.raises(ocp.InputError, match="compile"):
        SolverSettings(compile="sometimes")


def test_thread_count_from_the_environment(monkeypatch):
    nlp = build_nlp(_problem("planar3"), make_transcription("radau", 3), 5)
    derivs = interval_derivatives(nlp.interval, "never")
    monkeypatch.setenv("REORIENT_THREADS", "1")
    assert eval_threads() == 1 and derivs.mapped(derivs.hess, 5).class_name() == "Map"
    monkeypatch.setenv("REORIENT_THREADS", "3")
    assert eval_threads() == 3 and derivs.mapped(derivs.hess, 5).class_name() != "Map"
    try:
        set_eval_threads(2)                  # the setting wins over the environment
        assert eval_threads() == 2
    finally:
        set_eval_threads(None)
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("REORIENT_THREADS", bad)
        with pytest.raises(ocp.InputError, match="REORIENT_THREADS") as info:
            eval_threads()
        assert info.value.field == "REORIENT_THREADS" and "\n" not in str(info.value)


def test_bad_thread_count_stops_the_command_with_one_line(tmp_path):
    import os
    import subprocess
    import sys

    env = {**os.environ, "REORIENT_THREADS": "many"}
    proc = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", "planar3-flip", "--no-plots", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("reorient: error:")]
    assert errors == lines[-1:] and "REORIENT_THREADS" in lines[-1] and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()
