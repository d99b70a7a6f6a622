"""The rest-to-rest NLP ordered stage by stage, as a structure-exploiting OCP solver (FATROP) takes it.

:class:`~ocp.transcription.nlp.NLP` orders its variables by kind (all mesh states, then all stage
states, then all controls) and its rows likewise; a Riccati-based interior-point solver needs them
interleaved by stage, every row of a stage depending on that stage's variables only, and the
stages chained by gap-closing rows ``x_{k+1} - F(x_k, u_k) = 0`` whose coefficient of ``x_{k+1}`` is
exactly one. :class:`StagewiseNLP` is that ordering of one :class:`NLP`, with the one pair of maps
between the two decision vectors. Layout, with the symbols of :mod:`ocp.transcription.nlp`::

    x_k = [ zs_k (nx),  T_k ]             k = 0 .. N      states; T_k only when T is free
    u_k = [ vec(zc_k) (nx ns),  zu_k (nu) ]  k = 0 .. N-1  controls (stage states and controls)
    w   = [ x_0, u_0, x_1, u_1, ..., x_N ]

    rows of stage k < N:  [ zs_{k+1} - x_end(k) / sx  (nx),  T_{k+1} - T_k,     gap-closing
                            defects(k) / sx (nx ns),  range, torque and plane rows (nr) ]
    rows of stage N:      [ terminal attitude (3) ]

The duration, one variable of the NLP, becomes a state carried from stage to stage (``T_{k+1} = T_k``),
so that interval ``k`` uses ``T_k / N`` and the Lagrangian Hessian is block diagonal by stage; the
objective reads ``T_0``. The structure is given explicitly (``nx``, ``nu``, ``ng`` per stage) rather
than detected.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.transcription.nlp import NLP, terminal_attitude

__all__ = ["StagewiseNLP", "stagewise"]


@dataclass(frozen=True)
class StagewiseNLP:
    """One :class:`~ocp.transcription.nlp.NLP` ordered stage by stage (module docstring).

    Attributes
    ----------
    nlp : NLP
        The NLP it orders (its layout reads the solutions back).
    problem : dict
        ``{"x": w (n,), "f": ..., "g": ...}`` as ``casadi.nlpsol`` takes it.
    index : ndarray of int, shape (n,)
        Entry ``i`` of the stagewise vector is entry ``index[i]`` of the NLP's (the duration's,
        0, once per stage).
    rows : ndarray of int, shape (m,)
        Row ``i`` of the stagewise ``g`` is row ``rows[i]`` of the NLP's (-1: a ``T_{k+1} = T_k`` row).
    lbx, ubx : ndarray, shape (n,)
    lbg, ubg : ndarray, shape (m,)
    nx, nu, ng : tuple of int, each of length N + 1
        States, controls and other rows per stage (the structure the solver is given).
    """

    nlp: NLP
    problem: dict
    index: np.ndarray
    rows: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    nx: tuple[int, ...]
    nu: tuple[int, ...]
    ng: tuple[int, ...]

    @property
    def horizon(self) -> int:
        """``N``: the number of stages minus one (the mesh intervals)."""
        return len(self.nx) - 1

    def to_stages(self, w: np.ndarray) -> np.ndarray:
        """The NLP's decision vector ``w`` (its size) in stage order (the duration repeated)."""
        return np.asarray(w, float)[self.index]

    def rows_from_stages(self, values: np.ndarray) -> np.ndarray:
        """Stagewise row values (or their multipliers) in the NLP's row order (the ``T`` rows dropped)."""
        out = np.zeros(self.nlp.lbg.size)
        keep = self.rows >= 0
        out[self.rows[keep]] = np.asarray(values, float)[keep]
        return out

    def from_stages(self, v: np.ndarray) -> np.ndarray:
        """A stagewise vector ``v`` back in the NLP's order (the duration: ``T_0``)."""
        v = np.asarray(v, float)
        w = np.empty(self.nlp.layout.size)
        w[self.index] = v
        if self.nlp.layout.free_time:
            w[0] = v[self.nlp.layout.nx]     # T_0 (the others equal it at a solution)
        return w


def stagewise(nlp: NLP) -> StagewiseNLP:
    """``nlp`` ordered stage by stage (module docstring)."""
    layout, problem = nlp.layout, nlp.problem
    n, ns, nx, nu, free = layout.n_intervals, layout.n_stage, layout.nx, layout.nu, layout.free_time
    first = int(free)
    mesh = first + nx * np.arange(n + 1)[:, None] + np.arange(nx)                       # (N+1, nx)
    stages = first + nx * (n + 1) + nx * ns * np.arange(n)[:, None] + np.arange(nx * ns)  # (N, nx ns)
    controls = first + nx * (n + 1) + nx * ns * n + nu * np.arange(n)[:, None] + np.arange(nu)
    parts = []
    for k in range(n + 1):
        parts += [mesh[k]] + ([np.zeros(1, int)] if free else [])
        if k < n:
            parts += [stages[k], controls[k]]
    index = np.concatenate(parts).astype(int)

    state_size, control_size = nx + first, nx * ns + nu
    period = state_size + control_size
    v = ca.MX.sym("v", index.size)

    def part(k: int, a: int, b: int) -> ca.MX:
        """Entries ``[a, b)`` of stage ``k``."""
        return v[k * period + a:k * period + b]

    zs = ca.horzcat(*[part(k, 0, nx) for k in range(n + 1)])
    zc = ca.horzcat(*[part(k, state_size, state_size + nx * ns) for k in range(n)])
    zu = ca.horzcat(*[part(k, state_size + nx * ns, period) for k in range(n)])
    if free:
        durations = ca.horzcat(*[v[k * period + nx] for k in range(n + 1)])
        steps = durations[:, :n] / n
    else:
        steps = ca.DM.ones(1, n) * (problem.duration / n)
    sx, su = layout.sx, layout.su
    states = zs * ca.DM(np.tile(sx[:, None], (1, n + 1)))
    stage_states = zc * ca.DM(np.tile(np.tile(sx, ns)[:, None], (1, n)))
    physical_controls = zu * ca.DM(np.tile(su[:, None], (1, n)))
    defects, x_end, energy, acc, jerk, rows = nlp.interval.map(n, "serial")(states[:, :n], stage_states,
                                                                            physical_controls, steps)
    # the coefficient of zs_{k+1} must be exactly one: no scaling of it
    gaps = [zs[:, 1:] - x_end / ca.DM(np.tile(sx[:, None], (1, n)))]
    if free:
        gaps.append(durations[:, 1:] - durations[:, :n])
    terminal = terminal_attitude(states[0:4, n], problem.target_quaternion)
    g = ca.vertcat(ca.vec(ca.vertcat(*gaps, defects, rows)), terminal)
    duration = durations[0, 0] if free else problem.duration
    terms = ca.vertcat(duration, ca.sum2(energy), ca.sum2(acc), ca.sum2(jerk))
    weights = problem.objective
    cost = sum(weights.get(name, 0.0) * terms[i] for i, name in enumerate(("time", "energy", "acceleration", "jerk")))

    n_gap, n_rows = state_size, rows.size1()
    zero_block = np.zeros(n_gap + nx * ns + n_rows)
    upper_block = np.concatenate([np.zeros(n_gap + nx * ns), np.full(n_rows, np.inf)])
    # the NLP's rows: defects (nx ns, N), continuity (nx, N), terminal (3), range rows (nr, N), each column-major
    n_def = nx * ns * n
    row_parts = []
    for k in range(n):
        row_parts += [n_def + nx * k + np.arange(nx)] + ([np.full(1, -1)] if free else [])
        row_parts += [nx * ns * k + np.arange(nx * ns), n_def + nx * n + 3 + n_rows * k + np.arange(n_rows)]
    row_index = np.concatenate(row_parts + [n_def + nx * n + np.arange(3)]).astype(int)
    lbg = np.concatenate([np.tile(zero_block, n), np.zeros(3)])
    ubg = np.concatenate([np.tile(upper_block, n), np.zeros(3)])
    return StagewiseNLP(nlp=nlp, problem={"x": v, "f": cost, "g": g}, index=index, rows=row_index,
                        lbx=nlp.lbx[index], ubx=nlp.ubx[index], lbg=lbg, ubg=ubg,
                        nx=(state_size,) * (n + 1), nu=(control_size,) * n + (0,),
                        ng=(nx * ns + n_rows,) * n + (3,))
