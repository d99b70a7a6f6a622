"""The gait transcription of a long turn: entry, repeated cycles, exit (a structured NLP).

A turn that takes tens of gait cycles is, near its optimum, an entry from the start shape at rest
into a cycle, the cycle repeated ``k`` times, and an exit back to the start shape at rest. On one
mesh of equal intervals over the whole motion that structure costs tens of intervals per cycle
(the issue with warm-starting the rest-to-rest NLP from a gait). Here each part is a phase of
:class:`ocp.transcription.phases.MultiPhaseNLP` with its own mesh and duration, and a repeated cycle is
transcribed once: because the zero-momentum attitude rate is left-invariant, ``k`` repetitions of
a cycle whose body-frame rotation is ``H`` turn the body by ``H^k``, so the terminal attitude is

    q0 (x) Q_entry (x) H_1^k1 (x) Q_mid (x) H_2^k2 (x) Q_exit = q_target     (3 equations)

with ``H^k`` by repeated squaring. The joint angles and rates are continuous from phase to phase,
each cycle is periodic, and every limit of the rest-to-rest problem holds on every phase (the same
per-interval function, :func:`ocp.transcription.nlp.interval_function`).

One cycle or two: a nearly planar robot (``planar3``) tilts a little about a body axis on every
cycle of its fastest gait, and ``k`` identical cycles add the tilts up (11 deg at the end of a
180 deg turn of ``planar3-flip-limited``), which no single cycle can cancel without most of its
turn (measured: holding the tilt at half its value collapses the loop). The mirror image of the
loop (``theta -> -theta``, traversed backwards) turns the same way and tilts about a reflected
axis, so ``k1`` cycles of one and ``k2`` of the other, with a transition between them, land the
attitude (measured: 24.47 s, against 34.7 s with one cycle repeated). :func:`plan_gait` uses the
pair when the gait tilts and its mirror image turns the same way.

The result is a verified plan like any other (:func:`ocp.solver.solve.verified_result` samples it at the
export rate and re-simulates the samples), and a warm start for the rest-to-rest NLP.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from ocp.errors import ReorientError
from ocp.warmstart.gait import Gait, _body_attitude, cycle_guess
from ocp.warmstart.guess import Guess, guess_from_arrays
from ocp.model.rotations import quat_conjugate, quat_multiply
from ocp.transcription.nlp import terminal_attitude
from ocp.solver.ipopt import phase_solver
from ocp.transcription.phases import MultiPhaseNLP, Phase, PhaseSolution
from ocp.problem import ReorientationProblem
from ocp.transcription import make_transcription

__all__ = ["GaitPlanSettings", "GaitPlan", "plan_gait", "align_gait_plan", "phase_samples", "mirror_cycle", "quat_power_sx"]

Progress = Callable[[str], None]


PAIR_COUNT_FACTOR = 0.8
"""With the mirror pair, fewer, larger cycles than the gait's own turn asks for land the attitude
sooner: their cancelling of each other's tilt costs less. Measured on planar3-flip-limited (42
cycles at the gait's turn): 42 cycles 24.45 s, 38 23.77 s, 36 23.51 s, 34 23.40 s, 33 23.41 s,
31 23.87 s."""


@dataclass(frozen=True)
class GaitPlanSettings:
    """Meshes of the gait transcription.

    Attributes
    ----------
    cycle_intervals : int or None
        Intervals per cycle (default: the gait's own mesh).
    transition_intervals : int
        Intervals of the entry, the exit and the transition between two cycles.
    two_cycles : {"auto", "yes", "no"}
        Use the gait and its mirror image (module docstring); ``auto`` when the gait tilts and the
        mirror image turns the same way.
    shift : int
        Cycles moved from the first repeated cycle to the second (a single cycle: added to it).
    count_factor : float or None
        Cycles repeated, as a fraction of ``turn / gait turn`` (the optimiser then enlarges each
        cycle to land the turn). None: :data:`PAIR_COUNT_FACTOR` with the mirror pair, 1 with one
        cycle.
    max_iter : int
    """

    cycle_intervals: int | None = None
    transition_intervals: int = 16
    two_cycles: str = "auto"
    shift: int = 0
    count_factor: float | None = None
    max_iter: int = 1500


@dataclass(frozen=True)
class Segment:
    """One phase of the plan and how many times it is traversed."""

    phase: Phase
    repeat: int


@dataclass
class GaitPlan:
    """A solved gait transcription.

    Attributes
    ----------
    nlp : MultiPhaseNLP
    segments : list of Segment
        In time order.
    solution : PhaseSolution
    duration : float
        Total time (s): sum of phase durations times repetitions.
    build_time_s : float
    description : str
        E.g. ``"entry + 22 x cycle + mid + 20 x mirror + exit"``.
    """

    problem: ReorientationProblem
    nlp: MultiPhaseNLP
    segments: list
    solution: PhaseSolution
    duration: float
    build_time_s: float
    description: str
    extra: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.solution.success

    @property
    def status(self) -> str:
        return self.solution.status

    @property
    def stats(self) -> dict:
        return self.solution.stats

    def objective_terms(self) -> dict[str, float]:
        """``time, energy, acceleration, jerk`` of the whole motion (repetitions counted)."""
        terms = ca.vertcat(*[seg.repeat * ca.vertcat(seg.phase.energy, seg.phase.acceleration, seg.phase.jerk)
                             for seg in self.segments])
        values = np.asarray(ca.Function("terms", [self.nlp.w], [terms])(self.solution.w)).reshape(-1, 3).sum(axis=0)
        return {"time": self.duration, "energy": float(values[0]), "acceleration": float(values[1]),
                "jerk": float(values[2])}

    @property
    def n_intervals(self) -> int:
        """Intervals of the NLP (each repeated cycle counted once)."""
        return int(sum(seg.phase.n for seg in self.segments))

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The planned motion at ``times`` (M,) in [0, duration]: ``q (M, 4)`` (world attitude of link 1),
        ``theta, dtheta, ddtheta (M, j)``, from each phase's collocation polynomials."""
        times = np.asarray(times, float)
        j = self.problem.n_joints
        q_out = np.empty((len(times), 4))
        th_out, dth_out, ddth_out = (np.empty((len(times), j)) for _ in range(3))
        q_acc = self.problem.initial_quaternion.copy()
        start = 0.0
        w = self.solution.w
        for index, seg in enumerate(self.segments):
            period = self.nlp.phase_values(seg.phase, w)[0]
            h_end = self.nlp.sample(seg.phase, w, np.array([period]))[0][0]
            last = index == len(self.segments) - 1
            for r in range(seg.repeat):
                end = start + period
                # a time on a phase boundary belongs to the phase it starts (its acceleration is that one's)
                sel = (times >= start - 1e-9) & ((times < end - 1e-9) | (last and r == seg.repeat - 1))
                if np.any(sel):
                    local = np.clip(times[sel] - start, 0.0, period)
                    q, th, dth, ddth = self.nlp.sample(seg.phase, w, local)
                    q_out[sel] = quat_multiply(np.broadcast_to(q_acc, q.shape), q)
                    th_out[sel], dth_out[sel], ddth_out[sel] = th, dth, ddth
                q_acc = quat_multiply(q_acc, h_end)
                start = end
        q_out /= np.linalg.norm(q_out, axis=1, keepdims=True)
        return q_out, th_out, dth_out, ddth_out

    def to_guess(self, rate_hz: float = 500.0) -> Guess:
        """The plan sampled at ``rate_hz``, as a warm start of the rest-to-rest NLP."""
        t = np.linspace(0.0, self.duration, max(2, int(math.ceil(self.duration * rate_hz)) + 1))
        return guess_from_arrays(t, *self.sample(t), f"gait plan ({self.description}, {self.duration:.4g} s)")


def quat_power_sx(q, k: int):
    """``q^k`` (k >= 1) by repeated squaring, as a CasADi expression."""
    def mul(a, b):
        return ca.vertcat(a[0] * b[0] - ca.dot(a[1:4], b[1:4]), a[0] * b[1:4] + b[0] * a[1:4] + ca.cross(a[1:4], b[1:4]))

    out, base = None, q
    while k:
        if k & 1:
            out = base if out is None else mul(out, base)
        k >>= 1
        if k:
            base = mul(base, base)
    return out


def _qmul_sx(a, b):
    return ca.vertcat(a[0] * b[0] - ca.dot(a[1:4], b[1:4]), a[0] * b[1:4] + b[0] * a[1:4] + ca.cross(a[1:4], b[1:4]))


def mirror_cycle(cycle: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Samples ``t, theta, dtheta, ddtheta`` of a cycle's mirror image: ``-theta``, traversed backwards."""
    t, theta, dtheta, ddtheta = cycle
    return t, -theta[::-1].copy(), dtheta[::-1].copy(), -ddtheta[::-1].copy()


def _transition(problem: ReorientationProblem, a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray,
                samples: int = 401) -> tuple[np.ndarray, ...]:
    """A quintic from ``(a, da)`` to ``(b, db)`` (zero accelerations at the ends) in a time the speed
    and acceleration limits allow about: samples ``t, theta, dtheta, ddtheta``."""
    v = np.where(np.isfinite(problem.limits.velocity), problem.limits.velocity, 10.0)
    acc = np.where(np.isfinite(problem.limits.acceleration), problem.limits.acceleration, 100.0)
    duration = float(max(0.1, 1.5 * np.max(np.abs(b - a) / v) + 2.0 * np.max(np.abs(db - da) / acc)))
    t = np.linspace(0.0, duration, samples)
    s = (t / duration)[:, None]
    h = [1 - 10 * s**3 + 15 * s**4 - 6 * s**5, s - 6 * s**3 + 8 * s**4 - 3 * s**5,
         10 * s**3 - 15 * s**4 + 6 * s**5, -4 * s**3 + 7 * s**4 - 3 * s**5]
    dh = [(-30 * s**2 + 60 * s**3 - 30 * s**4), (1 - 18 * s**2 + 32 * s**3 - 15 * s**4),
          (30 * s**2 - 60 * s**3 + 30 * s**4), (-12 * s**2 + 28 * s**3 - 15 * s**4)]
    ddh = [(-60 * s + 180 * s**2 - 120 * s**3), (-36 * s + 96 * s**2 - 60 * s**3),
           (60 * s - 180 * s**2 + 120 * s**3), (-24 * s + 84 * s**2 - 60 * s**3)]
    coef = (a, duration * da, b, duration * db)
    theta = sum(hk * c for hk, c in zip(h, coef))
    dtheta = sum(hk * c for hk, c in zip(dh, coef)) / duration
    ddtheta = sum(hk * c for hk, c in zip(ddh, coef)) / duration ** 2
    return t, theta, dtheta, ddtheta


def _cycle_turn(problem: ReorientationProblem, cycle: tuple, u: np.ndarray) -> tuple[float, np.ndarray]:
    """Turn about ``u`` (rad) and holonomy (4,) of one cycle of samples (midpoint rule; a screening value)."""
    t, th, dth, _ = cycle
    q = _body_attitude(problem, t, th, dth)[-1]
    return 2.0 * math.atan2(float(q[1:] @ u), float(q[0])), q


def plan_gait(problem: ReorientationProblem, gait: Gait, turn: float | None = None,
              settings: GaitPlanSettings | None = None, progress: Progress | None = None,
              compile: str = "auto") -> GaitPlan:
    """Solve the gait transcription of ``problem`` from ``gait`` (module docstring).

    Parameters
    ----------
    problem : ReorientationProblem
        Acceleration control; the objective's time, energy and acceleration terms are kept.
    gait : Gait
        The cycle to repeat (``gait.turn > 0`` about ``gait.axis_body``).
    turn : float, optional
        Signed turn (rad) about the target axis to make (default: the turn angle; ``angle - 2 pi``
        for the other way round, which reverses the cycles).
    settings : GaitPlanSettings, optional
    progress : callable, optional

    Raises
    ------
    ReorientError
        When the turn is less than two cycles (use the rest-to-rest NLP).
    """
    started = time.perf_counter()
    settings = settings or GaitPlanSettings()
    say = progress or (lambda line: None)
    turn = problem.turn_angle if turn is None else float(turn)
    cycle_list, cycles, use_two = _cycles_to_repeat(problem, gait, turn, settings)
    reps = _repetitions(settings, cycles, len(cycle_list), use_two)
    nlp = MultiPhaseNLP(problem, make_transcription("radau", gait.degree))
    pieces = _pieces(problem, cycle_list, reps, settings.cycle_intervals or gait.intervals,
                     settings.transition_intervals)
    segments, blocks = _add_phases(nlp, problem, pieces)
    _link_phases(nlp, problem, segments)
    objective, interval_weights = _duration_and_objective(nlp, problem, segments)
    description = " + ".join(f"{seg.repeat} x {seg.phase.name.rstrip('0123456789')}" if seg.repeat > 1
                             else seg.phase.name.rstrip("0123456789") for seg in segments)
    solver = phase_solver(nlp, objective, {"ipopt.max_iter": settings.max_iter}, interval_weights=interval_weights,
                          compile=compile)
    build = time.perf_counter() - started
    say(f"gait plan: {description}, {sum(s.phase.n for s in segments)} intervals")
    sol = solver(nlp.pack(blocks))
    total_time = float(sum(seg.repeat * nlp.phase_values(seg.phase, sol.w)[0] for seg in segments))
    say(f"gait plan: {sol.status} after {sol.iterations} iterations, T = {total_time:.4g} s ({sol.solve_time_s:.2f} s)")
    return GaitPlan(problem, nlp, segments, sol, total_time, build, description,
                    {"cycles": reps, "two_cycles": use_two})


def _cycles_to_repeat(problem: ReorientationProblem, gait: Gait, turn: float,
                      settings: GaitPlanSettings) -> tuple[list[tuple[str, tuple]], float, bool]:
    """The cycles to repeat (``("cycle", samples)``, then ``("mirror", samples)`` with the mirror
    pair), the turn in gait cycles, and whether the mirror pair is used."""
    cycle = (gait.t, gait.theta, gait.dtheta, gait.ddtheta)
    if turn < 0:  # the other way round: the cycle backwards
        cycle = (gait.t, gait.theta[::-1].copy(), -gait.dtheta[::-1], gait.ddtheta[::-1].copy())
    cycles = abs(turn) / gait.turn
    if cycles < 2:
        raise ReorientError(f"the turn is {cycles:.2g} gait cycles: too short for the gait transcription")
    cycle_list = [("cycle", cycle)]
    mirrored = mirror_cycle(cycle)
    use_two = settings.two_cycles == "yes"
    if settings.two_cycles == "auto" and gait.off_axis_deg > 1e-3 * math.degrees(gait.turn):
        m_turn, _ = _cycle_turn(problem, mirrored, gait.axis_body)
        use_two = m_turn * math.copysign(1.0, turn) > 0.9 * gait.turn
    if use_two:
        cycle_list.append(("mirror", mirrored))
    return cycle_list, cycles, use_two


def _repetitions(settings: GaitPlanSettings, cycles: float, kinds: int, use_two: bool) -> list[int]:
    """How many times each of the ``kinds`` repeated cycles is traversed, for a turn of ``cycles`` gait cycles."""
    factor = settings.count_factor if settings.count_factor is not None else (PAIR_COUNT_FACTOR if use_two else 1.0)
    total = max(kinds, int(round(factor * cycles)))
    reps = [total // kinds + (1 if i < total % kinds else 0) for i in range(kinds)]
    reps[-1] = max(1, reps[-1] - 1)  # the entry and exit turn the body too
    if settings.shift:
        reps[0] = max(1, reps[0] - settings.shift) if len(reps) > 1 else reps[0] + settings.shift
        reps[-1] = max(1, reps[-1] + settings.shift) if len(reps) > 1 else reps[-1]
    return reps


def _pieces(problem: ReorientationProblem, cycle_list: list[tuple[str, tuple]], reps: list[int], n_cycle: int,
            n_tr: int) -> list[tuple[str, int, int, tuple]]:
    """The phases in time order as ``(name, repeat, intervals, samples)``: the entry, each repeated
    cycle after a transition into it, the exit back to the start shape at rest."""
    j = problem.n_joints
    pieces: list[tuple[str, int, int, tuple]] = []
    prev = (problem.joint_start, np.zeros(j))
    for (name, cyc), rep in zip(cycle_list, reps):
        tr_name = "entry" if not pieces else "transition"
        pieces.append((tr_name, 1, n_tr, _transition(problem, prev[0], prev[1], cyc[1][0], cyc[2][0])))
        pieces.append((name, rep, n_cycle, cyc))
        prev = (cyc[1][0], cyc[2][0])
    pieces.append(("exit", 1, n_tr, _transition(problem, prev[0], prev[1], problem.joint_start, np.zeros(j))))
    return pieces


def _add_phases(nlp: MultiPhaseNLP, problem: ReorientationProblem,
                pieces: list[tuple[str, int, int, tuple]]) -> tuple[list[Segment], list[np.ndarray]]:
    """One phase of ``nlp`` per piece, and its start (the piece's samples)."""
    _, hi = problem.duration_bounds
    segments, blocks = [], []
    for name, rep, n, (t, th, dth, ddth) in pieces:
        phase = nlp.add_phase(f"{name}{len(segments)}", n, (1e-3, hi))
        segments.append(Segment(phase, rep))
        q = _body_attitude(problem, t, th, dth)
        blocks.append(cycle_guess(nlp, phase, t[-1], t, th, dth, ddth, q))
    return segments, blocks


def _duration_and_objective(nlp: MultiPhaseNLP, problem: ReorientationProblem,
                            segments: list[Segment]) -> tuple[ca.MX, dict[str, tuple[float, ...]]]:
    """The row of the total duration (fixed, or within the bounds), the objective's time term, and
    each phase's weights of its energy, acceleration and jerk terms (repetitions counted)."""
    lo, hi = problem.duration_bounds
    duration = sum(seg.repeat * seg.phase.duration for seg in segments)
    if problem.is_fixed_duration:
        nlp.add_constraint(duration - problem.duration)
    else:
        nlp.add_constraint(duration, lo, hi)
    weights = problem.objective
    objective = weights.get("time", 0.0) * duration
    interval_weights = {seg.phase.name: tuple(seg.repeat * weights.get(k, 0.0) for k in ("energy", "acceleration", "jerk"))
                        for seg in segments}
    return objective, interval_weights


def _link_phases(nlp: MultiPhaseNLP, problem: ReorientationProblem, segments: list) -> None:
    """The rows that make ``segments`` one motion: rest in the start shape at both ends, joint angles
    and rates continuous from phase to phase, repeated phases periodic, and the terminal attitude."""
    j = problem.n_joints
    start = np.concatenate([problem.joint_start, np.zeros(j)])
    nlp.fix_state(segments[0].phase, 0, slice(4, 4 + 2 * j), start)
    nlp.fix_state(segments[-1].phase, -1, slice(4, 4 + 2 * j), start)
    sj = ca.DM(nlp.sx[4:4 + 2 * j])
    for a, b in zip(segments[:-1], segments[1:]):
        nlp.add_constraint((b.phase.states[4:4 + 2 * j, 0] - a.phase.states[4:4 + 2 * j, -1]) / sj)
    for seg in segments:
        if seg.repeat > 1:
            nlp.add_constraint((seg.phase.states[4:4 + 2 * j, -1] - seg.phase.states[4:4 + 2 * j, 0]) / sj)
    rotation = None
    for seg in segments:
        power = quat_power_sx(seg.phase.states[0:4, -1], seg.repeat)
        rotation = power if rotation is None else _qmul_sx(rotation, power)
    relative = quat_multiply(quat_conjugate(problem.initial_quaternion), problem.target_quaternion)
    nlp.add_constraint(terminal_attitude(rotation, relative))


ALIGN_WEIGHT = 1e-12
"""Acceleration weight of the aligned gait plan's objective when the problem has only a time term.
Measured on planar3-flip-limited at 125 Hz: 20 IPOPT iterations (3.0 s) against 71 (6.6 s) with 1e-6."""


def align_gait_plan(plan: GaitPlan, rate_hz: float, progress: Progress | None = None, compile: str = "auto",
                    max_iter: int = 1500, options: dict | None = None,
                    weights: dict[str, float] | None = None) -> GaitPlan:
    """``plan`` re-solved with every phase a whole number of export samples, one mesh interval per sample.

    Every mesh point is then an export sample, so the exported rows are exact under linear rate
    interpolation (accelerations constant between samples; :mod:`ocp.check.resample`). Each phase's
    duration is rounded to whole samples of ``1 / rate_hz`` (:func:`phase_samples`, first with the
    repeated phases' fractions carried to a phase traversed once, then, if that does not converge,
    every phase rounded up) and fixed, its mesh refined to one interval per sample (a repeated
    cycle is transcribed once, so this costs a few hundred intervals however many times it
    repeats), and the NLP re-solved from the plan with the fixed-time objective (the problem's
    non-time weights, else a small acceleration weight).

    Raises
    ------
    ReorientError
        For a fixed-duration problem (rounding every phase up would change its duration).
    """
    problem = plan.problem
    if problem.is_fixed_duration:
        raise ReorientError("a fixed-duration gait plan cannot round its phases up to whole samples")
    periods = [plan.nlp.phase_values(seg.phase, plan.solution.w)[0] for seg in plan.segments]
    first = None
    for carry in (True, False):
        counts = phase_samples(plan.segments, periods, rate_hz, carry)
        aligned = _align_with(plan, counts, rate_hz, progress, compile, max_iter, options, weights)
        if aligned.success:
            return aligned
        first = first or aligned
    return first


def phase_samples(segments: list, periods: list[float], rate_hz: float, carry: bool = True) -> list[int]:
    """Whole export samples per phase of a gait plan (:func:`align_gait_plan`).

    ``carry=False``: every phase rounded up, so the plan grows by up to one sample per phase
    *traversed* (a cycle repeated 18 times adds up to 18). ``carry=True``: repeated phases rounded
    down, and the samples they lose (fractions times repeats) given to the longest phase that is
    traversed once, rounded up, so the total grows by less than two samples. Measured on
    planar3-flip-limited (18 cycles and 16 mirror cycles): 23.401 s becomes 23.416 s with the carry,
    23.632 s rounding every phase up.
    """
    counts, lost = [], 0.0
    for seg, period in zip(segments, periods):
        exact = period * rate_hz
        if carry and seg.repeat > 1 and exact >= 2.0:
            counts.append(math.floor(exact + 1e-9))
            lost += seg.repeat * (exact - counts[-1])
        else:
            counts.append(max(1, math.ceil(exact - 1e-9)))
    once = [k for k, seg in enumerate(segments) if seg.repeat == 1]
    if lost > 0.0 and once:
        k = max(once, key=lambda i: periods[i])
        counts[k] = math.ceil(periods[k] * rate_hz + lost - 1e-9)
    elif lost > 0.0:
        return phase_samples(segments, periods, rate_hz, carry=False)
    return counts


def _align_with(plan: GaitPlan, counts: list[int], rate_hz: float, progress: Progress | None, compile: str,
                max_iter: int, options: dict | None, weights: dict[str, float] | None) -> GaitPlan:
    """:func:`align_gait_plan` with ``counts`` samples per phase."""
    problem = plan.problem
    started = time.perf_counter()
    say = progress or (lambda line: None)
    old, w_old = plan.nlp, plan.solution.w
    nlp = MultiPhaseNLP(problem, old.transcription)
    segments, blocks = [], []
    for seg, samples in zip(plan.segments, counts):
        period = old.phase_values(seg.phase, w_old)[0]
        aligned = samples / rate_hz
        phase = nlp.add_phase(seg.phase.name, samples, (aligned, aligned))
        segments.append(Segment(phase, seg.repeat))
        t = np.linspace(0.0, period, max(201, 4 * samples + 1))
        q, th, dth, ddth = old.sample(seg.phase, w_old, t)
        blocks.append(cycle_guess(nlp, phase, aligned, t, th, dth, ddth, q))
    _link_phases(nlp, problem, segments)
    if weights is None:
        weights = {k: v for k, v in problem.objective.items() if k != "time" and v > 0} or {"acceleration": ALIGN_WEIGHT}
    interval_weights = {seg.phase.name: tuple(seg.repeat * weights.get(k, 0.0) for k in ("energy", "acceleration", "jerk"))
                        for seg in segments}
    solver = phase_solver(nlp, ca.MX(0.0), {"ipopt.max_iter": max_iter, "ipopt.mu_init": 1e-3, **(options or {})},
                          interval_weights=interval_weights, compile=compile)
    build = time.perf_counter() - started
    say(f"controller-exact gait plan: {sum(s.phase.n for s in segments)} intervals of one sample")
    sol = solver(nlp.pack(blocks))
    total = float(sum(seg.repeat * nlp.phase_values(seg.phase, sol.w)[0] for seg in segments))
    say(f"controller-exact gait plan: {sol.status} after {sol.iterations} iterations, T = {total:.4g} s "
        f"({sol.solve_time_s:.2f} s)")
    return GaitPlan(problem, nlp, segments, sol, total, build, plan.description,
                    {**plan.extra, "aligned_rate_hz": rate_hz})
