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


@dataclass(frozen=True)
class _Blocks:
    """Where the interval blocks of one mesh land in the NLP (``S_k`` and ``R_k`` of the module
    docstring), and the constant matrices that place, scale and sum their nonzeros.

    Attributes
    ----------
    derivatives : IntervalDerivatives
    n, nx, nd, nr : int
        Intervals, states, defects (``nx ns``) and range rows per interval.
    first_state : int
        The decision variable of the mesh's first state ``x_0``.
    c0, r0 : int
        The mesh's first continuity row and first range row (its defects start at row 0).
    var : ndarray of int, shape (nv, n)
        The decision variable of local input ``a`` in interval ``k`` (-1: not a variable).
    scale : ndarray, shape (nv,)
        Its scale.
    row : ndarray of int, shape (no, n)
        The constraint row of local output ``o`` in interval ``k`` (-1: an objective term).
    row_scale : ndarray, shape (no,)
        Its scale.
    """

    derivatives: IntervalDerivatives
    n: int
    nx: int
    nd: int
    nr: int
    first_state: int
    c0: int
    r0: int
    var: np.ndarray
    scale: np.ndarray
    row: np.ndarray
    row_scale: np.ndarray

    @classmethod
    def place(cls, derivatives: IntervalDerivatives, no: int, n: int, ns: int, sx: np.ndarray, su: np.ndarray,
              first_state: int, time_var: int | None, r0: int) -> _Blocks:
        """The blocks of ``n`` intervals with ``no`` outputs each, states scaled by ``sx`` (nx,) and
        controls by ``su`` (nu,); the variables are the states from ``first_state``, then the stage
        states, then the controls, and the duration at ``time_var`` (None: a fixed duration)."""
        nx, nu = sx.size, su.size
        nd = nx * ns
        nr = no - nd - nx - 3
        nv = nx + nd + nu + 1
        off_c = first_state + nx * (n + 1)
        off_u = off_c + nd * n
        c0 = nd * n
        k_idx = np.arange(n)
        var = np.empty((nv, n), np.int64)
        scale = np.empty(nv)
        var[:nx] = first_state + k_idx * nx + np.arange(nx)[:, None]
        scale[:nx] = sx
        var[nx:nx + nd] = off_c + k_idx * nd + np.arange(nd)[:, None]
        scale[nx:nx + nd] = np.tile(sx, ns)
        var[nx + nd:nv - 1] = off_u + k_idx * nu + np.arange(nu)[:, None]
        scale[nx + nd:nv - 1] = su
        var[nv - 1] = -1 if time_var is None else time_var
        scale[nv - 1] = 0.0 if time_var is None else 1.0 / n
        row = np.full((no, n), -1, np.int64)
        row_scale = np.ones(no)
        row[:nd] = k_idx * nd + np.arange(nd)[:, None]
        row[nd:nd + nx] = c0 + k_idx * nx + np.arange(nx)[:, None]
        row_scale[nd:nd + nx] = -1.0 / sx
        row[nd + nx + 3:] = r0 + k_idx * nr + np.arange(nr)[:, None]
        return cls(derivatives, n, nx, nd, nr, first_state, c0, r0, var, scale, row, row_scale)

    def continuity_entries(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns (nx n,) of the constant ``+x_{k+1}`` entries of the continuity rows
        (scaled by ``sx / sx = 1``)."""
        nx, k_idx = self.nx, np.arange(self.n)
        rows = (self.c0 + k_idx * nx + np.arange(nx)[:, None]).ravel(order="F")
        cols = (self.first_state + (k_idx + 1) * nx + np.arange(nx)[:, None]).ravel(order="F")
        return rows, cols

    def jacobian_pattern(self, n_rows: int, n_cols: int, const_rows: np.ndarray, const_cols: np.ndarray,
                         const_vals: np.ndarray) -> tuple[ca.Sparsity, ca.DM, np.ndarray]:
        """The Jacobian's sparsity with the constant entries, the matrix that places the mapped
        nonzeros in it, and the constant nonzeros."""
        n = self.n
        jr, jc = self.derivatives.jac_rows, self.derivatives.jac_cols
        nnz_j = jr.size
        g_rows, g_cols = self.row[jr, :], self.var[jc, :]                # (nnz_j, n)
        factor = (self.row_scale[jr] * self.scale[jc])[:, None] * np.ones((1, n))
        keep = (g_rows >= 0) & (g_cols >= 0) & (factor != 0)
        # local nonzero e of interval k sits at position k * nnz_j + e of the mapped output
        local = np.arange(n)[None, :] * nnz_j + np.arange(nnz_j)[:, None]
        all_rows = np.concatenate([g_rows[keep], const_rows])
        all_cols = np.concatenate([g_cols[keep], const_cols])
        sp, where = _pattern(n_rows, n_cols, all_rows, all_cols)
        n_var = int(keep.sum())
        assemble = _to_dm(factor[keep], where[:n_var], local[keep], (sp.nnz(), nnz_j * n))
        const = np.zeros(sp.nnz())
        np.add.at(const, where[n_var:], const_vals)
        return sp, assemble, const

    def hessian_pattern(self, n_cols: int) -> tuple[ca.Sparsity, ca.DM]:
        """The Hessian's upper-triangular sparsity and the matrix that places the mapped nonzeros in it."""
        n = self.n
        hr, hc = self.derivatives.hess_rows, self.derivatives.hess_cols
        nnz_h = hr.size
        h_rows, h_cols = self.var[hr, :], self.var[hc, :]
        h_factor = (self.scale[hr] * self.scale[hc])[:, None] * np.ones((1, n))
        # keep the entries that land in the upper triangle of the global matrix
        h_keep = (h_rows >= 0) & (h_cols >= 0) & (h_rows <= h_cols) & (h_factor != 0)
        h_local = np.arange(n)[None, :] * nnz_h + np.arange(nnz_h)[:, None]
        sp, h_where = _pattern(n_cols, n_cols, h_rows[h_keep], h_cols[h_keep])
        return sp, _to_dm(h_factor[h_keep], h_where, h_local[h_keep], (sp.nnz(), nnz_h * n))

    def multipliers(self, lam: ca.MX, objective_mu: ca.MX) -> ca.MX:
        """``mu_k`` (no, n) of every interval from the multipliers ``lam`` of the mesh's rows and the
        objective weights ``objective_mu`` (3,) of its energy, acceleration and jerk terms."""
        n, nx, nd, nr, c0, r0 = self.n, self.nx, self.nd, self.nr, self.c0, self.r0
        return ca.vertcat(ca.reshape(lam[:c0], nd, n),
                          ca.reshape(lam[c0:c0 + nx * n], nx, n)
                          * ca.DM(np.tile(self.row_scale[nd:nd + nx, None], (1, n))),
                          ca.repmat(objective_mu, 1, n),
                          ca.reshape(lam[r0:r0 + nr * n], nr, n))

    def jacobian(self, pattern: tuple[ca.Sparsity, ca.DM, np.ndarray], inputs: ca.MX) -> ca.MX:
        """The Jacobian block on :meth:`jacobian_pattern`'s sparsity at the intervals' ``inputs`` (nv, n)."""
        sp, assemble, const = pattern
        d = self.derivatives
        return ca.MX(sp, ca.mtimes(assemble, ca.vec(d.mapped(d.jac, self.n)(inputs))) + ca.DM(const))

    def hessian(self, pattern: tuple[ca.Sparsity, ca.DM], inputs: ca.MX, mu: ca.MX) -> ca.MX:
        """The Hessian block of ``sum_k mu_k' out_k`` on :meth:`hessian_pattern`'s sparsity."""
        sp, assemble = pattern
        d = self.derivatives
        return ca.MX(sp, ca.mtimes(assemble, ca.vec(d.mapped(d.hess, self.n)(inputs, mu))))


def _terminal_entries(target: np.ndarray, sx: np.ndarray, first_row: int,
                      first_var: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and values (12,) of the terminal attitude's constant Jacobian ``d terminal / d q``
    (3, 4), for the final quaternion's variables from ``first_var`` and its rows from ``first_row``."""
    tw, tv = float(target[0]), np.asarray(target[1:], float)
    cross = np.array([[0.0, -tv[2], tv[1]], [tv[2], 0.0, -tv[0]], [-tv[1], tv[0], 0.0]])
    terminal = np.column_stack([-tv, tw * np.eye(3) - cross])       # d terminal / d q (3, 4)
    return (np.repeat(first_row + np.arange(3), 4), np.tile(first_var + np.arange(4), 3),
            terminal.ravel() * sx[np.tile(np.arange(4), 3)])


def _nlp_inputs(nlp, step_parameter: ca.MX | None) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
    """Symbols ``x`` (nw,) and ``p``, the NLP's rows ``g`` of them, and the interval inputs (nv, n) as
    the NLP's own expressions (interval lengths ``T / N``, or the parameter ``p`` (N, 1))."""
    layout, problem = nlp.layout, nlp.problem
    n, ns, sx, su = layout.n_intervals, layout.n_stage, layout.sx, layout.su
    w = ca.MX.sym("x", layout.size)
    t_sym, zs, zc, zu = layout.split(w)
    states = zs[:, :n] * ca.DM(np.tile(sx[:, None], (1, n)))
    stages = zc * ca.DM(np.tile(np.tile(sx, ns)[:, None], (1, n)))
    controls = zu * ca.DM(np.tile(su[:, None], (1, n)))
    if step_parameter is None:
        p = ca.MX.sym("p", 0, 1)
        steps = ca.repmat((t_sym if layout.free_time else problem.duration) / n, 1, n)
        g = ca.Function("g", [nlp.nlp["x"]], [nlp.nlp["g"]])(w)
    else:
        p = ca.MX.sym("p", n, 1)
        steps = p.T
        g = ca.Function("g", [nlp.nlp["x"], step_parameter], [nlp.nlp["g"]])(w, p)
    return w, p, g, ca.vertcat(states, stages, controls, steps)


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
    n, nx, free = layout.n_intervals, layout.nx, layout.free_time
    nw, ng = layout.size, nlp.lbg.size
    t0 = (nx * layout.n_stage + nx) * n             # the terminal attitude's rows, after the continuity
    blocks = _Blocks.place(derivatives, interval.numel_out(), n, layout.n_stage, layout.sx, layout.su,
                           first_state=int(free), time_var=0 if free else None, r0=t0 + 3)
    # constant entries: +x_{k+1} in continuity and the terminal attitude
    c_rows, c_cols = blocks.continuity_entries()
    q_rows, q_cols, q_vals = _terminal_entries(problem.target_quaternion, layout.sx, t0, int(free) + n * nx)
    jac_pattern = blocks.jacobian_pattern(ng, nw, np.concatenate([c_rows, q_rows]), np.concatenate([c_cols, q_cols]),
                                          np.concatenate([np.ones(nx * n), q_vals]))
    hess_pattern = blocks.hessian_pattern(nw)

    w, p, g, inputs = _nlp_inputs(nlp, step_parameter)
    jac_g = ca.Function("nlp_jac_g", [w, p], [g, blocks.jacobian(jac_pattern, inputs)], ["x", "p"], ["g", "jac_g_x"])

    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ng)
    weights = problem.objective
    objective_mu = ca.vertcat(*(lam_f * weights.get(name, 0.0) for name in ("energy", "acceleration", "jerk")))
    mu = blocks.multipliers(lam_g, objective_mu)
    hess = blocks.hessian(hess_pattern, inputs, mu)
    if weights.get("attitude", 0.0) > 0:
        # the terminal rows are linear in q(T): the penalty weight |rows|^2 adds a constant block
        hess = hess + lam_f * _penalty_block(problem.target_quaternion, layout.sx, int(free) + n * nx, nw,
                                             weights["attitude"])
    hess_lag = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(hess) if weights.get("attitude", 0.0) > 0
                                                                else hess],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"jac_g": jac_g, "hess_lag": hess_lag}


def _penalty_block(target: np.ndarray, sx: np.ndarray, first_var: int, nw: int, weight: float) -> ca.DM:
    """The upper triangle (nw, nw) of the Hessian of ``weight |terminal rows|^2`` in ``w``: ``2 weight T' T``
    on the final quaternion's variables from ``first_var`` (``T`` the rows' constant Jacobian, scaled)."""
    rows, cols, values = _terminal_entries(target, sx, 0, 0)
    jac = np.zeros((3, 4))
    jac[rows, cols] = values
    block = 2.0 * weight * jac.T @ jac
    r, c = np.triu_indices(4)
    at = first_var + np.arange(4)
    return ca.DM.triplet(at[r].tolist(), at[c].tolist(), ca.DM(block[r, c]), nw, nw)


def multiphase_options(mp, derivatives: IntervalDerivatives, objective, interval_weights: dict) -> dict:
    """``jac_g`` and ``hess_lag`` nlpsol options for a :class:`ocp.transcription.phases.MultiPhaseNLP`.

    Each phase's rows (defects, continuity, range rows, in that order) are assembled from the
    per-interval blocks exactly as in :func:`assembled_options`; every other row (links between
    phases, periodicity, the terminal attitude) and ``objective`` are small expressions of a few
    variables, differentiated by CasADi. ``interval_weights`` maps a phase name to the weights of
    its ``(energy, acceleration, jerk)`` terms in the objective (repetitions included).
    """
    w = ca.MX.sym("x", mp.size)
    p = ca.MX.sym("p", mp.parameter_size, 1)
    w_parts = mp.symbols_from(w, p)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", mp.n_rows)
    jac_blocks, g_blocks, hess_terms = [], [], []
    row0 = 0
    extras = []                         # (expression, (first row, rows)) of the rows CasADi differentiates
    for kind, item, height in mp.blocks:
        if kind == "extra":
            extras.append((item, (row0, height)))
            expr = ca.substitute([item], w_parts[0], w_parts[1])[0]
            g_blocks.append(expr)
            jac_blocks.append(ca.jacobian(expr, w))
        else:
            weights = interval_weights.get(item.name, (0.0, 0.0, 0.0))
            g, jac, hess = _phase_blocks(mp, derivatives, item, height, w_parts, lam_g[row0:row0 + height],
                                         lam_f * ca.DM(list(weights)))
            jac_blocks.append(jac)
            g_blocks.append(g)
            hess_terms.append(hess)
        row0 += height
    hess = _extra_hessian(objective, extras, w, w_parts, lam_f, lam_g)
    for term in hess_terms:
        hess = hess + term
    jac_g = ca.Function("nlp_jac_g", [w, p], [ca.vertcat(*g_blocks), ca.vertcat(*jac_blocks)], ["x", "p"],
                        ["g", "jac_g_x"])
    hess_lag = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(hess)], ["x", "p", "lam_f", "lam_g"],
                           ["triu_hess_gamma_x_x"])
    return {"jac_g": jac_g, "hess_lag": hess_lag}


def _phase_blocks(mp, derivatives: IntervalDerivatives, phase, height: int, w_parts, lam: ca.MX,
                  objective_mu: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
    """One phase's rows ``g`` (height,), their Jacobian block and the Hessian of ``lam' g`` plus the
    phase's objective terms (weights ``objective_mu`` (3,)), assembled from the interval blocks."""
    n, off = phase.n, phase.offset
    # a phase's variables: its duration, then its states, stage states and controls
    blocks = _Blocks.place(derivatives, mp.interval.numel_out(), n, mp.ns, mp.sx, mp.su,
                           first_state=off + 1, time_var=off, r0=(mp.nx * mp.ns + mp.nx) * n)
    c_rows, c_cols = blocks.continuity_entries()
    jac_pattern = blocks.jacobian_pattern(height, mp.size, c_rows, c_cols, np.ones(c_rows.size))
    states = w_parts[2][phase.name]
    inputs = ca.vertcat(states["states"][:, :n], states["stages"], states["controls"],
                        ca.repmat(states["duration"] / n, 1, n))
    jac = blocks.jacobian(jac_pattern, inputs)
    g = ca.substitute([mp.phase_rows(phase)], w_parts[0], w_parts[1])[0]
    hess = blocks.hessian(blocks.hessian_pattern(mp.size), inputs, blocks.multipliers(lam, objective_mu))
    return g, jac, hess


def _extra_hessian(objective, extras: list, w: ca.MX, w_parts, lam_f: ca.MX, lam_g: ca.MX) -> ca.MX:
    """The upper triangle of the Hessian of ``lam_f objective + lam_g' (the extra rows)``, by CasADi's AD."""
    f_expr = ca.substitute([objective], w_parts[0], w_parts[1])[0]
    lagrangian = lam_f * f_expr
    for expr, (r, h) in extras:
        lagrangian += ca.dot(lam_g[r:r + h], ca.substitute([expr], w_parts[0], w_parts[1])[0])
    return ca.triu(ca.hessian(lagrangian, w)[0])
