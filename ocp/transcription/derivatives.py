"""Exact NLP derivatives assembled from per-interval blocks (optionally compiled).

Every nonlinear constraint row and objective term of the NLP (:mod:`ocp.transcription.nlp`) belongs to one
mesh interval ``k`` and depends only on that interval's inputs

    v_k = [x_k (nx), vec(stage states) (nx ns), u_k (nu), h (1)]          (nv,)

which are the decision variables times constant scale factors (``h = T / N``). So the
constraint Jacobian and the Lagrangian Hessian are sums of small blocks:

    J = sum_k  R_k  J_k(v_k)  S_k            H = sum_k  S_k'  H_k(v_k, mu_k)  S_k

with ``J_k = d out / d v`` and ``H_k = d2 (mu' out) / d v2`` of the interval function's stacked
outputs ``out`` (no,), ``mu_k`` the multipliers of those outputs (constraint multipliers times
the row scales, and the objective weights), ``S_k`` the selection and scaling of the variables
and ``R_k`` of the rows. The only other rows are linear (continuity's ``x_{k+1}`` part and the
terminal attitude), whose Jacobian entries are constants and whose Hessian is zero.

``J_k`` and ``H_k`` are two small SX functions whose size does not depend on ``N``; they are
mapped over the intervals, and one constant sparse matrix per derivative places, scales and sums
their nonzeros into IPOPT's sparsity pattern. The two functions can be compiled to C
(:mod:`ocp.transcription.compiled`, cached on disk), which is where the speed comes from: compiling them costs
the same for 25 intervals as for 800.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from ocp.errors import InputError

__all__ = ["IntervalDerivatives", "interval_derivatives", "cached_interval_derivatives", "assembled_options", "COMPILE_MAX_INSTRUCTIONS",
           "EVAL_THREADS", "eval_threads", "set_eval_threads",
           "multiphase_options"]


@dataclass(frozen=True)
class IntervalDerivatives:
    """The per-interval derivative functions and their sparsity.

    Attributes
    ----------
    jac : casadi.Function
        ``v (nv,) -> nonzeros of d out / d v (nnz_j,)``.
    hess : casadi.Function
        ``v (nv,), mu (no,) -> nonzeros of d2 (mu' out) / d v2 (nnz_h,)``, both triangles.
    jac_rows, jac_cols : ndarray of int, shape (nnz_j,)
        Output row and input column of each Jacobian nonzero.
    hess_rows, hess_cols : ndarray of int, shape (nnz_h,)
    source : {"compiled, cached", "compiled now", "interpreted"}
        How the functions were obtained.
    note : str
        The same in words, with the time it took.
    """

    jac: ca.Function
    hess: ca.Function
    jac_rows: np.ndarray
    jac_cols: np.ndarray
    hess_rows: np.ndarray
    hess_cols: np.ndarray
    source: str
    note: str

    @property
    def compiled(self) -> bool:
        """True when the functions are compiled C code."""
        return self.source != "interpreted"

    def mapped(self, fn: ca.Function, n: int) -> ca.Function:
        """``fn`` (``jac`` or ``hess``) mapped over ``n`` intervals: serially when compiled, on
        :func:`eval_threads` threads when interpreted (:data:`EVAL_THREADS`)."""
        threads = eval_threads()        # checks $REORIENT_THREADS whichever way the functions run
        threads = 1 if self.compiled else min(threads, n)
        return fn.map(n, "thread", threads) if threads > 1 else fn.map(n, "serial")


EVAL_THREADS: int | None = None
"""Threads that evaluate interpreted interval derivatives (None: ``$REORIENT_THREADS``, else the
cores this process may use, at most 4; :func:`eval_threads`, :func:`set_eval_threads`).

Each interval's block is computed by one thread into its own slot, so the values are the same
bit for bit with any count. Compiled derivatives stay serial: they take well under a
millisecond an interval, which leaves threads little to save. Measured on solo12-righting (30
intervals, 49 capsule pairs, 60 IPOPT iterations, 2 cores): Hessians 3.98 -> 2.61 s, Jacobians
2.28 -> 1.79 s. The count is read when an NLP's derivative functions are built."""


def eval_threads() -> int:
    """The thread count of :data:`EVAL_THREADS` (at least 1); when unset, ``$REORIENT_THREADS``
    (a whole number >= 1), else the cores this process may use, at most 4."""
    if EVAL_THREADS is not None:
        return max(1, int(EVAL_THREADS))
    text = os.environ.get("REORIENT_THREADS", "").strip()
    if text:
        if not text.isdigit() or int(text) < 1:
            raise InputError(f"must be a whole number >= 1 (got {text!r}); unset it to use the cores",
                             field="REORIENT_THREADS")
        return int(text)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:      # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, 4))


def set_eval_threads(threads: int | None) -> None:
    """Set :data:`EVAL_THREADS` for the NLPs built from now on (worker processes of a sweep use 1)."""
    global EVAL_THREADS
    EVAL_THREADS = None if threads is None else int(threads)


COMPILE_MAX_INSTRUCTIONS = 250_000
"""``auto`` compiles an interval's derivatives only while its Hessian has at most this many
instructions. Compiled code (``-O0``) beats CasADi's SX virtual machine on small functions and
loses on large ones, where it also takes minutes to compile. Measured per Hessian evaluation,
interpreted / compiled, and the compile time: spatial4 (39k instructions) 4.0x, 3 s; a random
6-link chain (180k) 1.8x, 13 s; 8 links (367k) 0.8x, 25 s; 10 links (649k) 0.7x, 57 s; solo12
with its torque rows and 19 capsule pairs (2.0M) about 1x (20 ms either way), 138 s."""


def interval_derivatives(interval: ca.Function, compile: str = "never") -> IntervalDerivatives:
    """``J_k`` and ``H_k`` of the NLP's interval function (module docstring).

    Parameters
    ----------
    interval : casadi.Function
        ``(x0, vec(xc), u, h) -> outputs``, SX, as built by :func:`ocp.transcription.nlp.build_nlp`.
    compile : {"never", "auto", "always"}
        See :func:`ocp.transcription.compiled.should_compile`; ``always`` raises
        :class:`~ocp.errors.InputError` without a compiler.
    """
    sizes = [interval.size1_in(i) for i in range(interval.n_in())]
    v = ca.SX.sym("v", sum(sizes))
    parts, offset = [], 0
    for size in sizes:
        parts.append(v[offset:offset + size])
        offset += size
    out = ca.vertcat(*interval.call(parts))
    mu = ca.SX.sym("mu", out.size1())
    jac = ca.jacobian(out, v)
    hess = ca.hessian(ca.dot(mu, out), v)[0]
    jac_rows, jac_cols = (np.asarray(a, int) for a in jac.sparsity().get_triplet())
    hess_rows, hess_cols = (np.asarray(a, int) for a in hess.sparsity().get_triplet())
    jac_fn = ca.Function("interval_jac", [v], [ca.vertcat(*jac.nonzeros())])
    hess_fn = ca.Function("interval_hess", [v, mu], [ca.vertcat(*hess.nonzeros())])
    from ocp.transcription.compiled import compile_functions, find_compiler, should_compile
    big = compile == "auto" and hess_fn.n_instructions() > COMPILE_MAX_INSTRUCTIONS
    if should_compile(compile) and not big:
        lib = compile_functions([jac_fn, hess_fn])
        jac_fn, hess_fn = lib.functions
        source = "compiled, cached" if lib.cached else "compiled now"
        note = (f"compiled, loaded from the cache ({lib.seconds:.2f} s)" if lib.cached
                else f"compiled now ({lib.seconds:.1f} s, cached for next time)")
    else:
        source = "interpreted"
        if big:
            note = (f"interpreted (CasADi SX: a Hessian of {hess_fn.n_instructions()} instructions, above "
                    f"{COMPILE_MAX_INSTRUCTIONS}, runs no faster compiled)")
        elif compile == "auto" and find_compiler() is None:
            note = "interpreted (no C compiler found)"
        else:
            note = "interpreted (CasADi SX)"
    return IntervalDerivatives(jac_fn, hess_fn, jac_rows, jac_cols, hess_rows, hess_cols, source, note)


def cached_interval_derivatives(interval: ca.Function, mode: str) -> IntervalDerivatives:
    """:func:`interval_derivatives`, reused within a process while the interval function is the same."""
    from ocp.transcription.compiled import should_compile
    return _derivatives_of(interval.serialize(), mode, should_compile(mode))


@lru_cache(maxsize=32)
def _derivatives_of(serialized_interval: str, mode: str, compiles: bool) -> IntervalDerivatives:
    # keyed by the interval's serialisation (a Function is not hashable) and by whether this
    # mode compiles now ($REORIENT_COMPILE, the compiler on PATH)
    return interval_derivatives(ca.Function.deserialize(serialized_interval), mode)


def _to_dm(values: np.ndarray, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> ca.DM:
    """A sparse DM from triplets, duplicates summed (what scipy's ``coo_matrix`` would give)."""
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    keys = cols * shape[0] + rows
    unique, where = np.unique(keys, return_inverse=True)
    data = np.bincount(where, weights=np.asarray(values, float), minlength=unique.size)
    u_cols, u_rows = unique // shape[0], unique % shape[0]
    colind = np.searchsorted(u_cols, np.arange(shape[1] + 1))
    return ca.DM(ca.Sparsity(shape[0], shape[1], colind.tolist(), u_rows.tolist()), data)


def _pattern(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    """CCS sparsity of the entries (rows, cols) and the nonzero index of each entry."""
    keys = cols.astype(np.int64) * n_rows + rows
    unique, where = np.unique(keys, return_inverse=True)
    u_cols, u_rows = unique // n_rows, unique % n_rows
    colind = np.searchsorted(u_cols, np.arange(n_cols + 1))
    return ca.Sparsity(n_rows, n_cols, colind.tolist(), u_rows.tolist()), where


def assembled_options(nlp, interval: ca.Function, derivatives: IntervalDerivatives,
                      step_parameter: ca.MX | None = None) -> dict:
    """``jac_g`` and ``hess_lag`` nlpsol options for ``nlp`` (an :class:`ocp.transcription.nlp.NLP`).

    The interval outputs are, in order: defects (nx ns), end state (nx), energy, acceleration,
    jerk (1 each), range rows (nr); the rows of ``g`` are the defects, the continuity, the
    terminal attitude (3) and the range rows (see :mod:`ocp.transcription.nlp`).

    ``step_parameter``: for an NLP on a fixed mesh of unequal intervals whose lengths are its
    parameter (``nlp.nlp["p"]``, an (N, 1) symbol, :mod:`ocp.execute.replan`): that symbol, used as the
    interval lengths instead of ``T / N``.
    """
    layout, problem = nlp.layout, nlp.problem
    n, ns, nx, nu = layout.n_intervals, layout.n_stage, layout.nx, layout.nu
    sx, su = layout.sx, layout.su
    nd = nx * ns
    no = interval.numel_out()
    nr = no - nd - nx - 3
    nv = nx + nd + nu + 1
    nw, ng = layout.size, nlp.lbg.size
    free = layout.free_time
    off_s = int(free)
    off_c = off_s + nx * (n + 1)
    off_u = off_c + nd * n
    c0, t0 = nd * n, nd * n + nx * n
    r0 = t0 + 3

    # variable of local input a in interval k, and its scale (-1: not a variable)
    k_idx = np.arange(n)
    var = np.empty((nv, n), np.int64)
    scale = np.empty(nv)
    var[:nx] = off_s + k_idx * nx + np.arange(nx)[:, None]
    scale[:nx] = sx
    var[nx:nx + nd] = off_c + k_idx * nd + np.arange(nd)[:, None]
    scale[nx:nx + nd] = np.tile(sx, ns)
    var[nx + nd:nv - 1] = off_u + k_idx * nu + np.arange(nu)[:, None]
    scale[nx + nd:nv - 1] = su
    var[nv - 1] = 0 if free else -1
    scale[nv - 1] = 1.0 / n if free else 0.0

    # constraint row of local output o in interval k, and its scale (-1: objective term)
    row = np.full((no, n), -1, np.int64)
    row_scale = np.ones(no)
    row[:nd] = k_idx * nd + np.arange(nd)[:, None]
    row[nd:nd + nx] = c0 + k_idx * nx + np.arange(nx)[:, None]
    row_scale[nd:nd + nx] = -1.0 / sx
    row[nd + nx + 3:] = r0 + k_idx * nr + np.arange(nr)[:, None]

    # Jacobian: local nonzero e of interval k sits at position k * nnz_j + e of the mapped output
    jr, jc = derivatives.jac_rows, derivatives.jac_cols
    nnz_j = jr.size
    g_rows = row[jr, :]                       # (nnz_j, n)
    g_cols = var[jc, :]
    factor = (row_scale[jr] * scale[jc])[:, None] * np.ones((1, n))
    keep = (g_rows >= 0) & (g_cols >= 0) & (factor != 0)
    local = (np.arange(n)[None, :] * nnz_j + np.arange(nnz_j)[:, None])
    # constant entries: +x_{k+1} in continuity (scaled by sx / sx = 1) and the terminal attitude
    q_t = problem.target_quaternion
    tw, tv = float(q_t[0]), np.asarray(q_t[1:], float)
    cross = np.array([[0.0, -tv[2], tv[1]], [tv[2], 0.0, -tv[0]], [-tv[1], tv[0], 0.0]])
    terminal = np.column_stack([-tv, tw * np.eye(3) - cross])       # d terminal / d q (3, 4)
    c_rows = np.concatenate([(c0 + k_idx * nx + np.arange(nx)[:, None]).ravel(order="F"),
                             np.repeat(t0 + np.arange(3), 4)])
    c_cols = np.concatenate([(off_s + (k_idx + 1) * nx + np.arange(nx)[:, None]).ravel(order="F"),
                             np.tile(off_s + n * nx + np.arange(4), 3)])
    c_vals = np.concatenate([np.ones(nx * n), terminal.ravel() * sx[np.tile(np.arange(4), 3)]])
    all_rows = np.concatenate([g_rows[keep], c_rows])
    all_cols = np.concatenate([g_cols[keep], c_cols])
    jac_sp, where = _pattern(ng, nw, all_rows, all_cols)
    n_var = int(keep.sum())
    assemble_j = _to_dm(factor[keep], where[:n_var], local[keep], (jac_sp.nnz(), nnz_j * n))
    const_j = np.zeros(jac_sp.nnz())
    np.add.at(const_j, where[n_var:], c_vals)

    # Hessian: keep the entries that land in the upper triangle of the global matrix
    hr, hc = derivatives.hess_rows, derivatives.hess_cols
    nnz_h = hr.size
    h_rows, h_cols = var[hr, :], var[hc, :]
    h_factor = (scale[hr] * scale[hc])[:, None] * np.ones((1, n))
    h_keep = (h_rows >= 0) & (h_cols >= 0) & (h_rows <= h_cols) & (h_factor != 0)
    h_local = (np.arange(n)[None, :] * nnz_h + np.arange(nnz_h)[:, None])
    hess_sp, h_where = _pattern(nw, nw, h_rows[h_keep], h_cols[h_keep])
    assemble_h = _to_dm(h_factor[h_keep], h_where, h_local[h_keep], (hess_sp.nnz(), nnz_h * n))

    # the same interval inputs as the NLP's own expressions
    w = ca.MX.sym("x", nw)
    t_sym, zs, zc, zu = layout.split(w)
    states = zs[:, :n] * ca.DM(np.tile(sx[:, None], (1, n)))
    stages = zc * ca.DM(np.tile(np.tile(sx, ns)[:, None], (1, n)))
    controls = zu * ca.DM(np.tile(su[:, None], (1, n)))
    if step_parameter is None:
        p = ca.MX.sym("p", 0, 1)
        steps = ca.repmat((t_sym if free else problem.duration) / n, 1, n)
        g = ca.Function("g", [nlp.nlp["x"]], [nlp.nlp["g"]])(w)
    else:
        p = ca.MX.sym("p", n, 1)
        steps = p.T
        g = ca.Function("g", [nlp.nlp["x"], step_parameter], [nlp.nlp["g"]])(w, p)
    inputs = ca.vertcat(states, stages, controls, steps)
    jac_nz = ca.mtimes(assemble_j, ca.vec(derivatives.mapped(derivatives.jac, n)(inputs))) + ca.DM(const_j)
    jac_g = ca.Function("nlp_jac_g", [w, p], [g, ca.MX(jac_sp, jac_nz)], ["x", "p"], ["g", "jac_g_x"])

    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ng)
    weights = problem.objective
    objective_mu = ca.vertcat(*(lam_f * weights.get(name, 0.0) for name in ("energy", "acceleration", "jerk")))
    mu = ca.vertcat(ca.reshape(lam_g[:c0], nd, n),
                    ca.reshape(lam_g[c0:t0], nx, n) * ca.DM(np.tile(row_scale[nd:nd + nx, None], (1, n))),
                    ca.repmat(objective_mu, 1, n),
                    ca.reshape(lam_g[r0:r0 + nr * n], nr, n))
    hess_nz = ca.mtimes(assemble_h, ca.vec(derivatives.mapped(derivatives.hess, n)(inputs, mu)))
    hess_lag = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.MX(hess_sp, hess_nz)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"jac_g": jac_g, "hess_lag": hess_lag}


def multiphase_options(mp, derivatives: IntervalDerivatives, objective, interval_weights: dict) -> dict:
    """``jac_g`` and ``hess_lag`` nlpsol options for a :class:`ocp.transcription.phases.MultiPhaseNLP`.

    Each phase's rows (defects, continuity, range rows, in that order) are assembled from the
    per-interval blocks exactly as in :func:`assembled_options`; every other row (links between
    phases, periodicity, the terminal attitude) and ``objective`` are small expressions of a few
    variables, differentiated by CasADi. ``interval_weights`` maps a phase name to the weights of
    its ``(energy, acceleration, jerk)`` terms in the objective (repetitions included).
    """
    nx, ns, nu = mp.nx, mp.ns, mp.nu
    nd = nx * ns
    no = mp.interval.numel_out()
    nr = no - nd - nx - 3
    nv = nx + nd + nu + 1
    nw = mp.size
    sx, su = mp.sx, mp.su
    w = ca.MX.sym("x", nw)
    p = ca.MX.sym("p", mp.parameter_size, 1)
    w_parts = mp.symbols_from(w, p)
    lam_f = ca.MX.sym("lam_f")
    ng = mp.n_rows
    lam_g = ca.MX.sym("lam_g", ng)
    jac_blocks, g_blocks, hess_terms = [], [], []
    row0 = 0
    extra_exprs, extra_rows = [], []
    for kind, item, height in mp.blocks:
        if kind == "extra":
            extra_exprs.append(item)
            extra_rows.append((row0, height))
            expr = ca.substitute([item], w_parts[0], w_parts[1])[0]
            g_blocks.append(expr)
            jac_blocks.append(ca.jacobian(expr, w))
            row0 += height
            continue
        phase = item
        n, off = phase.n, phase.offset
        k_idx = np.arange(n)
        var = np.empty((nv, n), np.int64)
        scale = np.empty(nv)
        var[:nx] = off + 1 + k_idx * nx + np.arange(nx)[:, None]
        scale[:nx] = sx
        var[nx:nx + nd] = off + 1 + nx * (n + 1) + k_idx * nd + np.arange(nd)[:, None]
        scale[nx:nx + nd] = np.tile(sx, ns)
        var[nx + nd:nv - 1] = off + 1 + nx * (n + 1) + nd * n + k_idx * nu + np.arange(nu)[:, None]
        scale[nx + nd:nv - 1] = su
        var[nv - 1] = off
        scale[nv - 1] = 1.0 / n
        row = np.full((no, n), -1, np.int64)
        row_scale = np.ones(no)
        row[:nd] = k_idx * nd + np.arange(nd)[:, None]
        c0 = nd * n
        row[nd:nd + nx] = c0 + k_idx * nx + np.arange(nx)[:, None]
        row_scale[nd:nd + nx] = -1.0 / sx
        r0 = c0 + nx * n
        row[nd + nx + 3:] = r0 + k_idx * nr + np.arange(nr)[:, None]
        jr, jc = derivatives.jac_rows, derivatives.jac_cols
        nnz_j = jr.size
        g_rows, g_cols = row[jr, :], var[jc, :]
        factor = (row_scale[jr] * scale[jc])[:, None] * np.ones((1, n))
        keep = (g_rows >= 0) & (factor != 0)
        local = np.arange(n)[None, :] * nnz_j + np.arange(nnz_j)[:, None]
        c_rows = (c0 + k_idx * nx + np.arange(nx)[:, None]).ravel(order="F")
        c_cols = (off + 1 + (k_idx + 1) * nx + np.arange(nx)[:, None]).ravel(order="F")
        all_rows = np.concatenate([g_rows[keep], c_rows])
        all_cols = np.concatenate([g_cols[keep], c_cols])
        sp, where = _pattern(height, nw, all_rows, all_cols)
        n_var = int(keep.sum())
        assemble = _to_dm(factor[keep], where[:n_var], local[keep], (sp.nnz(), nnz_j * n))
        const = np.zeros(sp.nnz())
        np.add.at(const, where[n_var:], 1.0)
        states = w_parts[2][phase.name]
        inputs = ca.vertcat(states["states"][:, :n], states["stages"], states["controls"],
                            ca.repmat(states["duration"] / n, 1, n))
        jac_nz = ca.mtimes(assemble, ca.vec(derivatives.mapped(derivatives.jac, n)(inputs))) + ca.DM(const)
        jac_blocks.append(ca.MX(sp, jac_nz))
        g_blocks.append(ca.substitute([mp.phase_rows(phase)], w_parts[0], w_parts[1])[0])
        # Hessian of this phase's rows (and its objective terms)
        hr, hc = derivatives.hess_rows, derivatives.hess_cols
        nnz_h = hr.size
        h_rows, h_cols = var[hr, :], var[hc, :]
        h_factor = (scale[hr] * scale[hc])[:, None] * np.ones((1, n))
        h_keep = (h_rows <= h_cols) & (h_factor != 0)
        h_local = np.arange(n)[None, :] * nnz_h + np.arange(nnz_h)[:, None]
        hsp, h_where = _pattern(nw, nw, h_rows[h_keep], h_cols[h_keep])
        assemble_h = _to_dm(h_factor[h_keep], h_where, h_local[h_keep], (hsp.nnz(), nnz_h * n))
        lam = lam_g[row0:row0 + height]
        weights = interval_weights.get(phase.name, (0.0, 0.0, 0.0))
        mu = ca.vertcat(ca.reshape(lam[:c0], nd, n),
                        ca.reshape(lam[c0:r0], nx, n) * ca.DM(np.tile(row_scale[nd:nd + nx, None], (1, n))),
                        ca.repmat(lam_f * ca.DM(list(weights)), 1, n),
                        ca.reshape(lam[r0:r0 + nr * n], nr, n))
        hess_terms.append(ca.MX(hsp, ca.mtimes(assemble_h, ca.vec(derivatives.mapped(derivatives.hess, n)(inputs, mu)))))
        row0 += height
    f_expr = ca.substitute([objective], w_parts[0], w_parts[1])[0]
    lagrangian = lam_f * f_expr
    for expr, (r, h) in zip(extra_exprs, extra_rows):
        lagrangian += ca.dot(lam_g[r:r + h], ca.substitute([expr], w_parts[0], w_parts[1])[0])
    hess_extra = ca.triu(ca.hessian(lagrangian, w)[0])
    hess = hess_extra
    for term in hess_terms:
        hess = hess + term
    jac_g = ca.Function("nlp_jac_g", [w, p], [ca.vertcat(*g_blocks), ca.vertcat(*jac_blocks)], ["x", "p"],
                        ["g", "jac_g_x"])
    hess_lag = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(hess)], ["x", "p", "lam_f", "lam_g"],
                           ["triu_hess_gamma_x_x"])
    return {"jac_g": jac_g, "hess_lag": hess_lag}
