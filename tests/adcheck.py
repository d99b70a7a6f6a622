"""One check shared by the row tests: an NLP's assembled derivatives equal CasADi's AD of the same NLP."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ocp.transcription.derivatives import assembled_options, interval_derivatives


def dense(m) -> np.ndarray:
    """A CasADi matrix as a dense numpy array."""
    return np.asarray(ca.densify(ca.DM(m)))


def assert_assembled_equals_ad(nlp, seed: int = 3, duration: float = 1.7) -> None:
    """At a seeded random point (scaled duration ``duration``) and random multipliers: the constraint
    values bit for bit, the Jacobian and the upper-triangular Lagrangian Hessian to 1e-12 relative."""
    opts = assembled_options(nlp, nlp.interval, interval_derivatives(nlp.interval, "never"))
    ref = ca.nlpsol("ref", "ipopt", nlp.nlp, {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})
    rng = np.random.default_rng(seed)
    w = rng.uniform(-0.8, 0.8, nlp.layout.size)
    w[0] = duration
    lam_g = rng.normal(size=nlp.lbg.size)
    g_ref, jac_ref = ref.get_function("nlp_jac_g")(w, [])
    g_asm, jac_asm = opts["jac_g"](w, [])
    np.testing.assert_array_equal(np.asarray(g_asm), np.asarray(g_ref))
    assert np.max(np.abs(dense(jac_asm) - dense(jac_ref))) <= 1e-12 * np.max(np.abs(dense(jac_ref)))
    h_ref = np.triu(dense(ref.get_function("nlp_hess_l")(w, [], 1.0, lam_g)))
    h_asm = dense(opts["hess_lag"](w, [], 1.0, lam_g))
    assert np.max(np.abs(h_asm - h_ref)) <= 1e-12 * np.max(np.abs(h_ref))
