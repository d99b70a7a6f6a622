"""Multi-phase direct collocation: phases of the same dynamics, each on its own mesh and clock.

The rest-to-rest NLP of :mod:`ocp.transcription.nlp` has one mesh of equal intervals over the whole motion.
Two problems need another shape, and are built here from the same per-interval function
(:func:`ocp.transcription.nlp.interval_function`, so the same transcription, scaling and limit rows):

* the fastest gait (:mod:`ocp.warmstart.gait`): one periodic cycle with a free period;
* the gait transcription of a long turn (:mod:`ocp.warmstart.gaitplan`): an entry from the start shape,
  one cycle repeated ``k`` times, and an exit back to the start shape, each phase with its own
  duration.

Layout of one phase (written down once; :class:`Phase` is the only code computing its indices)::

    [ T (1,), vec(Zs) (nx, n + 1), vec(Zc) (nx ns, n), vec(Zu) (nu, n) ]     scaled like ocp.transcription.nlp

with the control ``u = [joint control (j), planes (np)]`` of :mod:`ocp.transcription.nlp` (the separating
planes of robots with capsules, ``np = 0`` without).

and the decision vector is the phases' blocks in the order they were added, then any extra
variables (:meth:`MultiPhaseNLP.add_variable`). Every phase's attitude state starts from the
identity (bounds), so it integrates the body-frame rotation of that phase alone: the attitude
after phases ``a, b, ...`` is the product ``q0 (x) Q_a (x) Q_b ...`` because the zero-momentum
attitude rate ``dq/dt = q (x) w(theta, dtheta) / 2`` is left-invariant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ocp.transcription.nlp import dynamics_function, interval_function, point_angles, sample_mesh, scales, separation, state_box
from ocp.problem import ReorientationProblem
from ocp.transcription.separation import Separation
from ocp.transcription import Transcription

__all__ = ["Phase", "MultiPhaseNLP", "PhaseSolution", "IDENTITY"]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass
class Phase:
    """One phase: its symbols (physical values) and where its block sits in ``w``.

    Attributes
    ----------
    name : str
    n : int
        Mesh intervals.
    offset : int
        Index of the phase's duration in ``w``; the block is ``w[offset:offset + size]``.
    duration : casadi.MX
    states : casadi.MX, shape (nx, n + 1)
    stages : casadi.MX, shape (nx ns, n)
    controls : casadi.MX, shape (nu, n)
        The whole control, planes included.
    energy, acceleration, jerk : casadi.MX
        The phase's objective terms (quadrature sums).
    separation : Separation or None
        The separating planes (their variables are the controls' last rows).
    """

    name: str
    n: int
    offset: int
    nx: int
    ns: int
    nu: int
    duration: Any = field(repr=False)
    states: Any = field(repr=False)
    stages: Any = field(repr=False)
    controls: Any = field(repr=False)
    energy: Any = field(repr=False)
    acceleration: Any = field(repr=False)
    jerk: Any = field(repr=False)
    separation: Separation | None = field(default=None, repr=False)

    @property
    def n_joint_controls(self) -> int:
        return self.nu - (0 if self.separation is None else self.separation.size)

    @property
    def size(self) -> int:
        return 1 + self.nx * (self.n + 1) + self.nx * self.ns * self.n + self.nu * self.n

    def state_index(self, column: int) -> np.ndarray:
        """Indices in ``w`` of the mesh state in ``column`` (0..n; negative counts from the end), (nx,)."""
        column = column % (self.n + 1)
        return self.offset + 1 + column * self.nx + np.arange(self.nx)

    def split(self, w: np.ndarray, sx: np.ndarray, su: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Physical ``(T, states (nx, n+1), stages (nx, ns, n), controls (j, n))`` of this phase in ``w``:
        the joint controls only."""
        nx, ns, nu, n = self.nx, self.ns, self.nu, self.n
        block = np.asarray(w, float)[self.offset:self.offset + self.size]
        duration = float(block[0])
        i = 1
        states = block[i:i + nx * (n + 1)].reshape(nx, n + 1, order="F") * sx[:, None]
        i += nx * (n + 1)
        stages = block[i:i + nx * ns * n].reshape(nx * ns, n, order="F").reshape(nx, ns, n, order="F") * sx[:, None, None]
        i += nx * ns * n
        controls = block[i:i + nu * n].reshape(nu, n, order="F") * su[:, None]
        return duration, states, stages, controls[:self.n_joint_controls]

    def pack(self, duration: float, states: np.ndarray, stages: np.ndarray, controls: np.ndarray,
             sx: np.ndarray, su: np.ndarray) -> np.ndarray:
        """Physical values -> this phase's scaled block (size,).

        ``controls`` is the whole control (nu, n), or the joint controls (j, n): the planes are
        then those of the configurations at the collocation points (as in :meth:`ocp.transcription.nlp.Layout.pack`).
        """
        controls = np.asarray(controls, float)
        if self.separation is not None and controls.shape[0] != self.nu:
            planes = self.separation.initial(point_angles(states, stages, self.n_joint_controls))
            controls = np.vstack([controls, planes])
        zs = states / sx[:, None]
        zc = (stages / sx[:, None, None]).reshape(self.nx * self.ns, self.n, order="F")
        zu = controls / su[:, None]
        return np.concatenate([[duration], zs.ravel(order="F"), zc.ravel(order="F"), zu.ravel(order="F")])


@dataclass(frozen=True)
class PhaseSolution:
    """An IPOPT run of a :class:`MultiPhaseNLP`."""

    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    objective: float
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    stats: dict = field(default_factory=dict)


class MultiPhaseNLP:
    """Builder of a multi-phase NLP over one problem's dynamics, limits and transcription.

    Parameters
    ----------
    problem : ReorientationProblem
        Robot, limits and control order (its attitudes and duration are not used here).
    transcription : Transcription
    """

    def __init__(self, problem: ReorientationProblem, transcription: Transcription) -> None:
        self.problem = problem
        self.transcription = transcription
        self.f = dynamics_function(problem)
        self.separation = separation(problem, transcription)
        self.interval = interval_function(problem, transcription, self.f, None if self.separation is None
                                          else self.separation.pairs)
        self.sx, self.su = scales(problem)
        self.lo, self.hi, self.ulim = state_box(problem, self.separation)
        if self.separation is not None:
            self.su = np.concatenate([self.su, np.ones(self.separation.size)])
        # nu: the whole control (joint control and planes), as the interval function takes it
        self.nx, self.nu, self.ns = self.f.size1_in(0), self.interval.size1_in(2), transcription.n_stage
        self.phases: list[Phase] = []
        self.blocks: list[tuple[str, Any, int]] = []   # g in order: ("phase", Phase, rows) or ("extra", expr, rows)
        self._symbols: list = []                        # every decision symbol, in w order
        self._phase_symbols: dict[str, tuple] = {}
        self._phase_rows: dict[str, Any] = {}
        self._w: list = []
        self._lbw: list[np.ndarray] = []
        self._ubw: list[np.ndarray] = []
        self._g: list = []
        self._lbg: list[np.ndarray] = []
        self._ubg: list[np.ndarray] = []
        self.size = 0
        self._lbw_all: np.ndarray | None = None
        self._parameter = None
        self._ubw_all: np.ndarray | None = None

    # -- construction -------------------------------------------------------------------------

    def add_phase(self, name: str, n: int, duration_bounds: tuple[float, float]) -> Phase:
        """A phase of ``n`` intervals with a free duration in ``duration_bounds``; its attitude starts at identity."""
        nx, nu, ns = self.nx, self.nu, self.ns
        sx, su = self.sx, self.su
        t = ca.MX.sym(f"{name}_T")
        zs = ca.MX.sym(f"{name}_Zs", nx, n + 1)
        zc = ca.MX.sym(f"{name}_Zc", nx * ns, n)
        zu = ca.MX.sym(f"{name}_Zu", nu, n)
        states = zs * ca.DM(np.tile(sx[:, None], (1, n + 1)))
        stages = zc * ca.DM(np.tile(np.tile(sx, ns)[:, None], (1, n)))
        controls = zu * ca.DM(np.tile(su[:, None], (1, n)))
        dfc, xend, e_k, a_k, j_k, rows = self.interval.map(n, "serial")(states[:, :n], stages, controls, t / n)
        phase = Phase(name, n, self.size, nx, ns, nu, t, states, stages, controls,
                      ca.sum2(e_k), ca.sum2(a_k), ca.sum2(j_k), self.separation)
        s_lo = np.tile(self.lo[:, None], (1, n + 1))
        s_hi = np.tile(self.hi[:, None], (1, n + 1))
        s_lo[0:4, 0] = s_hi[0:4, 0] = IDENTITY
        c_lo = np.tile(self.lo[:, None, None], (1, ns, n))
        c_hi = np.tile(self.hi[:, None, None], (1, ns, n))
        u_lo = np.tile(-self.ulim[:, None], (1, n))
        u_hi = np.tile(self.ulim[:, None], (1, n))
        self._w += [t, ca.vec(zs), ca.vec(zc), ca.vec(zu)]
        self._symbols += [t, zs, zc, zu]
        self._phase_symbols[name] = (t, zs, zc, zu)
        self._lbw.append(phase.pack(duration_bounds[0], s_lo, c_lo, u_lo, sx, su))
        self._ubw.append(phase.pack(duration_bounds[1], s_hi, c_hi, u_hi, sx, su))
        self.size += phase.size
        continuity = (states[:, 1:] - xend) / ca.DM(np.tile(sx[:, None], (1, n)))
        block = ca.vertcat(ca.vec(dfc), ca.vec(continuity), ca.vec(rows))
        eq = nx * ns * n + nx * n
        self._g.append(block)
        self._lbg.append(np.zeros(block.numel()))
        self._ubg.append(np.concatenate([np.zeros(eq), np.full(block.numel() - eq, np.inf)]))
        self.blocks.append(("phase", phase, block.numel()))
        self._phase_rows[name] = block
        self.phases.append(phase)
        return phase

    def phase_rows(self, phase: Phase):
        """The phase's constraint rows (defects, continuity, range rows) as an expression."""
        return self._phase_rows[phase.name]

    @property
    def n_rows(self) -> int:
        return int(sum(height for _, _, height in self.blocks))

    @property
    def parameter_size(self) -> int:
        return 0 if self._parameter is None else int(self._parameter.numel())

    def symbols_from(self, w, p) -> tuple[list, list, dict]:
        """Substitution of every decision symbol (and the parameter) by slices of one vector ``w``.

        Returns ``(old symbols, new expressions, per phase {duration, states, stages, controls}
        as physical expressions of w)``.
        """
        old, new, phases = [], [], {}
        i = 0
        for sym in self._symbols:
            rows, cols = sym.shape
            new.append(ca.reshape(w[i:i + rows * cols], rows, cols))
            old.append(sym)
            i += rows * cols
        if self._parameter is not None:
            old.append(self._parameter)
            new.append(p)
        lookup = {id(sym): expr for sym, expr in zip(old, new)}
        for phase in self.phases:
            t, zs, zc, zu = (lookup[id(sym)] for sym in self._phase_symbols[phase.name])
            n = phase.n
            phases[phase.name] = {
                "duration": t,
                "states": zs * ca.DM(np.tile(self.sx[:, None], (1, n + 1))),
                "stages": zc * ca.DM(np.tile(np.tile(self.sx, self.ns)[:, None], (1, n))),
                "controls": zu * ca.DM(np.tile(self.su[:, None], (1, n)))}
        return old, new, phases

    def add_variable(self, name: str, lo: float, hi: float):
        """An extra scalar decision variable (appended after the phases)."""
        v = ca.MX.sym(name)
        self._w.append(v)
        self._symbols.append(v)
        self._lbw.append(np.array([lo], float))
        self._ubw.append(np.array([hi], float))
        self.size += 1
        return v

    def add_constraint(self, expr, lo: float | np.ndarray = 0.0, hi: float | np.ndarray | None = None) -> None:
        """Rows ``lo <= expr <= hi`` (an equality when ``hi`` is None)."""
        m = expr.numel()
        lo_arr = np.broadcast_to(np.asarray(lo, float), (m,)).copy()
        hi_arr = lo_arr.copy() if hi is None else np.broadcast_to(np.asarray(hi, float), (m,)).copy()
        self._g.append(ca.vec(expr))
        self._lbg.append(lo_arr)
        self._ubg.append(hi_arr)
        self.blocks.append(("extra", ca.vec(expr), m))

    def fix_state(self, phase: Phase, column: int, rows: np.ndarray | slice, values: np.ndarray | float,
                  upper: np.ndarray | float | None = None) -> None:
        """Bound rows of a mesh state (physical values): fixed to ``values``, or in ``[values, upper]``."""
        self._bounds_ready()
        index = phase.state_index(column)[rows]
        scale = self.sx[rows]
        self._lbw_all[index] = np.asarray(values, float) / scale
        self._ubw_all[index] = (np.asarray(values if upper is None else upper, float)) / scale

    def _bounds_ready(self) -> None:
        if self._lbw_all is None or self._lbw_all.size != self.size:
            self._lbw_all = np.concatenate(self._lbw)
            self._ubw_all = np.concatenate(self._ubw)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        self._bounds_ready()
        return self._lbw_all, self._ubw_all

    @property
    def w(self):
        return ca.vertcat(*self._w)

    def pack(self, blocks: list[np.ndarray], extra: list[float] = ()) -> np.ndarray:
        """The decision vector from each phase's scaled block (:meth:`Phase.pack`) and the extras."""
        return np.concatenate(list(blocks) + [np.asarray(extra, float)])

    # -- handing it to a solver --------------------------------------------------------------------

    def nlp_problem(self, objective, parameter=None, interval_weights: dict[str, tuple[float, float, float]] | None = None,
                    derivatives: str = "assembled", compile: str = "auto") -> tuple[dict, dict[str, Any], dict[str, str]]:
        """What a solver needs: ``(problem, derivative options, notes)``.

        ``problem`` is the ``{"x", "f", "g"[, "p"]}`` dict of ``casadi.nlpsol``, the derivative options
        are its ``jac_g``/``hess_lag`` (assembled from the per-interval blocks, compiled and cached as
        for the rest-to-rest NLP, :mod:`ocp.transcription.derivatives`) or ``expand`` (CasADi's AD of the
        whole expanded NLP), and the notes say which (``derivatives``, ``derivatives_source``). The
        solver itself is built by :func:`ocp.solver.ipopt.phase_solver`.

        Parameters
        ----------
        objective : casadi.MX
            An expression of the decision symbols (durations, states, extra variables) that does
            not involve the phases' quadrature terms; those enter through ``interval_weights``.
        parameter : casadi.MX, optional
            A symbol the objective or the extra constraints depend on, given at each call.
        interval_weights : dict, optional
            Phase name -> weights of its ``(energy, acceleration, jerk)`` terms in the objective.
        derivatives : {"assembled", "casadi"}
        compile : {"auto", "always", "never"}
        """
        from ocp.transcription.derivatives import cached_interval_derivatives, multiphase_options

        weights = interval_weights or {}
        f = objective
        for phase in self.phases:
            we, wa, wj = weights.get(phase.name, (0.0, 0.0, 0.0))
            f = f + we * phase.energy + wa * phase.acceleration + wj * phase.jerk
        self._parameter = parameter
        notes = {"derivatives": "CasADi AD of the expanded NLP", "derivatives_source": "CasADi AD"}
        if derivatives == "assembled":
            derivs = cached_interval_derivatives(self.interval, compile)
            options = multiphase_options(self, derivs, objective, weights)
            notes = {"derivatives": f"assembled per interval, {derivs.note}", "derivatives_source": derivs.source}
        else:
            options = {"expand": True}
        problem = {"x": self.w, "f": f, "g": ca.vertcat(*self._g)}
        if parameter is not None:
            problem["p"] = parameter
        return problem, options, notes

    @property
    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)`` of every row added so far."""
        return np.concatenate(self._lbg), np.concatenate(self._ubg)

    # -- reading back ------------------------------------------------------------------------------

    def phase_values(self, phase: Phase, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Physical ``(T, states, stages, controls)`` of ``phase`` in ``w``."""
        return phase.split(w, self.sx, self.su)

    def sample(self, phase: Phase, w: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """The phase's collocation polynomials at local times (M,) in [0, T]: ``q (M, 4), theta, dtheta, ddtheta``."""
        duration, states, stages, controls = self.phase_values(phase, w)
        return sample_mesh(self.transcription, self.f, self.problem.control, duration, states, stages, controls,
                           times)
