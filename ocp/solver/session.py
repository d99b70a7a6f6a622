"""The solve pipeline of one problem, as one object with named steps.

A :class:`Session` owns what one solve accumulates: the working sets (the capsule pairs with
separating planes, :class:`~ocp.transcription.separation.WorkingPairs`, and the joints with torque
rows, :class:`~ocp.transcription.nlp.WorkingTorques`), the history of every IPOPT run, and the
totals of build time, solve time and iterations. :meth:`Session.run` is the pipeline::

    checks -> starts -> coarse mesh -> fitted mesh -> refine -> controller-exact -> refine -> verify

* **checks**: requests that no motion can meet are answered before solving
  (:func:`ocp.check.reachability.check_reachable`, the start shape's clearances, the export grid);
* **starts**: the warm-start registry's guesses (:func:`ocp.warmstart.make_guesses`);
* **coarse mesh**: one solve per start on a mesh that follows it (:func:`ocp.solver.mesh.coarse_nodes`),
  the cheapest converged one kept;
* **fitted mesh**: the mesh fitted to the solution's duration (:func:`ocp.solver.mesh.refined_nodes`);
* **refine**: while verification fails on the attitude error alone (the collocation error: every
  constraint holds on the mesh, the re-simulation between mesh points drifts), a finer mesh, from
  the solution (not for big robots on the planner's own first mesh, whose free plan goes to the
  controller-exact step as it is: :attr:`Session.aligned_remeshes`);
* **controller-exact**: the plan re-solved on a mesh aligned with the export grid
  (:meth:`Session.controller_exact`), and refined again the same way, with fewer samples per interval;
* **verify**: under the controller's interpolation (:func:`ocp.check.verify.verify`).

:meth:`Session.resume` is the short pipeline from a solved plan of a neighbouring problem (another
initial attitude, :mod:`ocp.tools.library`)::

    checks -> that plan's mesh, from its solution and multipliers -> controller-exact -> refine -> verify

the controller-exact solve starting from the multipliers of that plan's own, carried to the new mesh
(:func:`ocp.solver.resolve.mapped_multipliers`); where the first solve does not converge within
:data:`RESUME_MAX_ITER` iterations, :meth:`Session.run` from the usual warm start.

Every step solves meshes through :meth:`Session.solve_mesh`, which grows the working sets with what
each solution brings near, and solves again on the same mesh, from the solution and its
multipliers (:mod:`ocp.solver.resolve`), while a solution breaks a new pair's margin or a torque
limit.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Callable, Mapping

import numpy as np

from ocp.check.reachability import check_reachable, check_shapes_clear
from ocp.check.simulate import INTERPOLATIONS
from ocp.check.verify import verify
from ocp.model.inverse_dynamics import joint_torques
from ocp.plan.result import Result
from ocp.plan.trajectory import Trajectory
from ocp.problem import BIG_ROBOT_JOINTS, ReorientationProblem
from ocp.solver.ipopt import Progress, describe_status, evaluation_time
from ocp.solver.mesh import ALIGN_RETRY_MARGIN, aligned_mesh, coarse_nodes, export_grid, refined_nodes
from ocp.solver.nlpsolve import NLPSolution, cost_of, fixed_time_objective, guess_from_solution, solve_nlp
from ocp.solver.resolve import (WARM_IPOPT, PlanStart, WarmStart, WorkingSets, mapped_multipliers, moved_start,
                                same_mesh_start)
from ocp.solver.settings import POLISH_MAX_NODES, SolverSettings
from ocp.transcription import make_transcription
from ocp.transcription.nlp import WorkingTorques, build_nlp
from ocp.transcription.separation import WorkingPairs
from ocp.warmstart import make_guesses
from ocp.warmstart.guess import Guess, guess_to_w, wrap_turns_of

__all__ = ["Session", "MeshJob", "RESUME_MAX_ITER", "verified_result", "check_controller_exact",
           "WARM_MIN_ITER", "CLEARANCE_DIP_FACTOR"]

SOLUTIONS_KEPT = 8
"""IPOPT runs :attr:`Session.solutions` keeps (with their NLPs)."""

RESUME_MAX_ITER = 200
"""Iterations the first solve of :meth:`Session.resume` may take: a start that needs more is not near
(planar3-flip from 5-7 deg away: 10-25; the whole pipeline takes 70-100 there, solo12-righting 275-296)."""

CLEARANCE_DIP_FACTOR = 1.5
"""A verified clearance short of the margin by ``d`` between the mesh's points raises the margin the
NLP keeps at them by this many times ``d`` (:meth:`Session.refine`): the dip is about the same for a
slightly larger margin, and a finer mesh shrinks it slowly (corpus tree5, 180 deg: 4.39 mm on 52
intervals, 4.88 mm on 104, of a 5 mm margin)."""

WARM_MIN_ITER = 100
"""Iterations a re-solve from a solution and its multipliers (:mod:`ocp.solver.resolve`) may take at
least; at most it may take as many as the solve it follows, and then the planner starts over."""


@dataclass(frozen=True)
class MeshJob:
    """One solve on one mesh.

    Attributes
    ----------
    n : int
        Mesh intervals.
    start : Guess
        The trajectory the solve starts from.
    duration : float or None
        The duration to start from: a solution's (the barrier then starts small,
        ``SolverSettings.refine_mu_init``), or None for the guess's own.
    label : str
        Name in the progress lines and the history.
    turns : ndarray of int, shape (j,)
        Whole turns of the ``wrap`` joints (:func:`ocp.warmstart.guess.wrap_turns_of`).
    fixed : float or None
        A fixed duration (the controller-exact solve of a free-duration problem).
    fractions : tuple of float
        Interval fractions where torque rows also hold (the export samples inside an interval).
    carried : ndarray of bool or None
        The working pairs this solve gives planes (default every working pair).
    warm : (NLPSolution, WorkingSets) or None
        Start from this solution of the same mesh with smaller working sets, and its multipliers.
    point : WarmStart or None
        Start from this point and its multipliers, of an NLP of the same layout (a solved plan of a
        neighbouring problem, :meth:`Session.resume`).
    multipliers : (int, WarmStart) or None
        Start from ``start`` and these multipliers of a solution on that many intervals of an NLP of
        the same structure, carried to this mesh (:func:`ocp.solver.resolve.mapped_multipliers`).
    """

    n: int
    start: Guess
    duration: float | None
    label: str
    turns: np.ndarray
    fixed: float | None = None
    fractions: tuple[float, ...] = ()
    carried: np.ndarray | None = None
    warm: tuple[NLPSolution, WorkingSets] | None = None
    point: WarmStart | None = None
    multipliers: tuple[int, WarmStart] | None = None


@dataclass
class Totals:
    """What a session's solves cost so far."""

    build_s: float = 0.0
    solve_s: float = 0.0
    iterations: int = 0

    def copy(self) -> "Totals":
        return Totals(self.build_s, self.solve_s, self.iterations)


class Session:
    """One solve of ``problem`` (module docstring).

    Parameters
    ----------
    problem : ReorientationProblem
    settings : SolverSettings
    progress : callable, optional
        Receives one line per report.
    """

    def __init__(self, problem: ReorientationProblem, settings: SolverSettings, progress: Progress | None = None):
        self.problem = problem
        self.final = settings
        # until the plan is final (aligned with the export grid), judge and refine it by how well its
        # samples follow its own polynomials (C1 Hermite), not by what a controller would make of them:
        # a finer mesh cannot fix what interpolation does between samples
        self.settings = replace(settings, interpolation="cubic")
        self.transcription = make_transcription(settings.transcription, settings.degree)
        self.progress = progress
        self.history: list[dict[str, Any]] = []
        self.totals = Totals()
        self.working = WorkingPairs(problem)     # capsule pairs with separating planes
        self.torques = WorkingTorques(problem)   # joints with torque rows
        self.guess_time = 0.0
        self.start_guess: Guess | None = None
        # the last IPOPT runs, in order, with their working sets (a plan library stores the solution the
        # controller-exact step re-meshed, :mod:`ocp.tools.library`); bounded: each holds its NLP
        self.solutions: deque[tuple[MeshJob, WorkingSets, NLPSolution]] = deque(maxlen=SOLUTIONS_KEPT)
        self.before_exact: NLPSolution | None = None   # the solution the controller-exact step re-meshed
        self.exact_multipliers: tuple[int, WarmStart] | None = None   # for the first controller-exact solve
        self.after_exact: NLPSolution | None = None    # the controller-exact solution, when it converged
        # clearance (m) the NLP keeps beyond the problem's margin, raised when a verified plan dips below
        # the margin between the mesh's points (:meth:`refine`)
        self.margin_extra = 0.0

    @property
    def best_effort(self) -> bool:
        """Whether the target is a wish (the ``attitude`` objective term), not a constraint."""
        return self.problem.objective.get("attitude", 0.0) > 0

    def collocation_error(self, result: Result) -> float:
        """The attitude error (deg) a finer mesh reduces: the replay's from the target, or for a best effort
        from the plan's own last attitude (its error from the target is what it is)."""
        ver = result.verification
        return ver.extra["replay_vs_plan_deg"] if self.best_effort else ver.attitude_error_deg

    def say(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)

    # -- the pipeline ---------------------------------------------------------------------------

    def run(self, guess: Any = "auto") -> Result:
        """Plan the problem from ``guess`` (see :func:`ocp.solver.solve.solve`): a verified :class:`Result`."""
        check_controller_exact(self.problem, self.final)
        if not self.best_effort:   # a best effort need not reach the target
            check_reachable(self.problem, self.final.tolerance_deg)
        check_shapes_clear(self.problem)
        sol = self.coarse(self.starts(guess))
        if self.start_guess.plan is not None and sol is self.start_guess.plan:
            polished = self.polish(sol)
            if isinstance(polished, Result):
                return polished
            sol, result = polished
        else:
            sol = self.fitted(sol)
            result = self.finish(sol, self.settings)
        if not self.aligned_remeshes:
            sol, result = self.refine(sol, result, self.finer_mesh, self.settings)
        if self.final.controller_exact and sol.success:
            sol, result = self.controller_exact(sol, result)
        return self.verified_as(result)

    @property
    def aligned_remeshes(self) -> bool:
        """Whether the free plan goes to the controller-exact solve as it is, neither fitted nor refined:
        robots of :data:`~ocp.problem.BIG_ROBOT_JOINTS` joints when that solve follows, on the planner's
        own first mesh (not a ``nodes`` the caller fixed).

        The aligned mesh re-meshes the motion anyway (intervals no longer than the free mesh's), and
        is verified and refined on its own, while a finer free mesh started from the solution, without
        or with its multipliers, left the optimum it refines (astronaut-turn: T = 0.99 s on 24
        intervals, 4.27 s after 50 iterations on 48; solo12-fall: 1.29 s on 30 intervals, 4.0 s after
        20 iterations on 60, and 4.5 s after 50 with the multipliers carried by time). The aligned
        solve keeps the free plan's duration, so a mesh much coarser than the planner's own first one
        is refined free first: a 6-joint random chain turned 90 deg on 6 and 8 intervals lasts 0.48 s
        refined, 0.704 s and 0.600 s aligned as it was."""
        return (self.final.controller_exact and self.settings.nodes is None
                and self.problem.n_joints >= BIG_ROBOT_JOINTS)

    def resume(self, start: PlanStart, fallback: Any = "auto") -> Result:
        """Plan the problem from a solved plan of a neighbouring problem of the same structure
        (another initial attitude, :mod:`ocp.tools.library`): its mesh solved again from its solution
        and multipliers, then the controller-exact step, skipping the warm starts, the coarse and the
        fitted meshes. Where that solve does not converge, the whole pipeline from ``fallback``."""
        check_controller_exact(self.problem, self.final)
        check_reachable(self.problem, self.final.tolerance_deg)
        check_shapes_clear(self.problem)
        started = time.perf_counter()
        guess = start.guess
        self.working.extend(guess.theta)
        self.torques.extend(guess.theta, guess.dtheta, guess.ddtheta)
        if start.pairs is not None and start.pairs.shape == self.working.active.shape:
            self.working.active |= start.pairs
        if start.torque_joints is not None:
            self.torques.active[np.asarray(start.torque_joints, int)] = True
        self.guess_time = time.perf_counter() - started
        self.start_guess = guess
        n = start.n_intervals
        if start.exact is not None:
            self.exact_multipliers = (start.exact_intervals, start.exact)
        sol = self.solve_mesh(self.job(n, guess, guess.duration, f"mesh {n} (from {guess.source})", point=start.point))
        if not sol.success:
            self.say(f"mesh {n}: no convergence from the neighbouring plan; solving from the {fallback} warm start")
            return self.run(fallback)
        if self.final.controller_exact:
            # no verification of this mesh first: the aligned mesh is verified, and refined, on its own
            return self.verified_as(self.controller_exact(sol, None)[1])
        result = self.finish(sol, self.settings)
        return self.verified_as(self.refine(sol, result, self.finer_mesh, self.settings)[1])

    def starts(self, guess: Any) -> list[Guess]:
        """The warm starts, and the working sets they bring near (planes, torque rows)."""
        started = time.perf_counter()
        guesses = make_guesses(self.problem, guess, self.settings.seed, self.progress)
        for candidate in guesses:
            self.working.extend(candidate.theta)
            self.torques.extend(candidate.theta, candidate.dtheta, candidate.ddtheta, quaternion=candidate.quaternion)
        self.guess_time = time.perf_counter() - started
        return guesses

    def coarse(self, guesses: list[Guess]):
        """Each start solved on its coarse mesh (or, for a solved gait transcription, taken as it is):
        the cheapest converged solution, and its start as :attr:`start_guess`."""
        best = None
        for k, candidate in enumerate(guesses):
            if candidate.plan is not None:  # already solved by a structured transcription (ocp.warmstart.gaitplan)
                trial = candidate.plan
                self.record_plan(trial, "gait transcription")
            else:
                n0 = self.settings.nodes or coarse_nodes(candidate, self.settings)
                label = f"mesh {n0}" + (f" (start {k + 1}/{len(guesses)}: {candidate.source})" if len(guesses) > 1
                                        else "")
                trial = self.solve_mesh(self.job(n0, candidate, None, label))
            if best is None or (trial.success and (not best[0].success or cost_of(trial) < cost_of(best[0]))):
                best = (trial, candidate)
        self.start_guess = best[1]
        return best[0]

    def fitted(self, sol: NLPSolution) -> NLPSolution:
        """The coarse solution re-solved on the mesh fitted to its duration; not when
        :attr:`aligned_remeshes`."""
        n0 = sol.nlp.n_intervals
        if self.settings.nodes is None and sol.success and not self.aligned_remeshes:
            want = refined_nodes(sol.duration, n0, self.settings)
            if want > n0:
                sol = self.solve_mesh(self.job(want, guess_from_solution(sol), sol.duration, f"mesh {want}"))
        return sol

    def refine(self, sol, result: Result, remesh: Callable[[Any, Result], MeshJob | None],
               settings: SolverSettings, extra: Callable[[MeshJob], dict] | None = None):
        """Refine while verification fails on what the mesh explains (:meth:`mesh_shortfall`): the
        attitude error on a finer mesh; a clearance short of the margin (the attitude within
        tolerance) on the same mesh with a larger margin at its points (:data:`CLEARANCE_DIP_FACTOR`).

        ``remesh(sol, result)`` gives the finer mesh's job (None: no finer mesh); ``extra(job)`` the
        params its result records. Returns the last ``(solution, result)``."""
        done = 0
        while sol.success and done < self.settings.max_refinements:
            why = self.mesh_shortfall(result)
            if why is None:
                break
            short = self.clearance_short(result)
            if short > 0.0 and self.collocation_error(result) <= self.settings.tolerance_deg:
                # the dip between the mesh's points is about the same whatever the margin at them: keep
                # that much more at them, on the same mesh, from this solution and its multipliers
                self.margin_extra += CLEARANCE_DIP_FACTOR * short
                job = self.same_mesh(sol)
                self.say(f"verification: {why}: solving again keeping {1000 * self.margin_extra:.2g} mm more "
                         "at the mesh's points")
            else:
                job = remesh(sol, result)
                if job is None:
                    break
                self.say(f"verification: {why}: refining the mesh to {job.n} intervals")
            done += 1
            sol = self.solve_mesh(job)
            result = self.finish(sol, settings, None if extra is None else extra(job))
        return sol, result

    def mesh_shortfall(self, result: Result) -> str | None:
        """Why ``result``'s verification fails on what the collocation error explains, else None.

        Two failures are the mesh's: the attitude error (the dynamics integrated between collocation
        points; :meth:`collocation_error`), and a clearance short of the margin while the NLP kept
        its planes (they hold at the mesh's points only: corpus tree0, 180 deg, came within 4.17 mm
        of a 5 mm margin between them; the next solve also adds any pair its plan brings near). Any
        other reason (a limit exceeded, an unconverged solve) is not the mesh's."""
        ver = result.verification
        if ver.success:
            return None
        error = self.collocation_error(result)
        if error > self.settings.tolerance_deg:
            what = "the replay ends off the plan's own attitude by" if self.best_effort else "attitude error"
            return f"{what} {error:.3g} deg > {self.settings.tolerance_deg:g}"
        if self.clearance_short(result) > 0.0:
            links = ver.extra.get("min_clearance_links") or ("?", "?")
            return (f"links {links[0]} and {links[1]} come within {1000 * ver.extra['min_clearance_m']:.3g} mm "
                    f"between the mesh's points (margin {1000 * ver.extra['clearance_margin_m']:g} mm)")
        return None

    def clearance_short(self, result: Result) -> float:
        """How far (m) ``result``'s verified clearance falls short of the problem's margin (0: it does
        not, or there are no capsules)."""
        extra = result.verification.extra
        clearance, margin = extra.get("min_clearance_m"), extra.get("clearance_margin_m")
        return 0.0 if clearance is None or margin is None else max(0.0, float(margin) - float(clearance))

    def same_mesh(self, sol: NLPSolution) -> MeshJob:
        """The job that solves ``sol``'s mesh again (the last solve's job: aligned or free, its pairs)
        with the NLP's margin as it is now, from ``sol`` and its multipliers."""
        job, sets, last = self.solutions[-1]
        warm = (last, sets) if last is sol else None
        label = f"{job.label.split(' (margin +')[0]} (margin +{1000 * self.margin_extra:.2g} mm)"
        return replace(job, start=guess_from_solution(sol), duration=sol.duration, label=label, warm=warm,
                       point=None, multipliers=None)

    def finer_mesh(self, sol: NLPSolution, result: Result) -> MeshJob | None:
        """The refinement of a free mesh: intervals multiplied by a factor from the error and the degree."""
        settings = self.settings
        if sol.nlp.n_intervals >= settings.max_nodes:
            return None
        err = self.collocation_error(result)
        factor = max(2, math.ceil(1.3 * (err / settings.tolerance_deg) ** (1.0 / (2 * settings.degree - 1))))
        n = int(min(settings.max_nodes, sol.nlp.n_intervals * factor))
        return self.job(n, guess_from_solution(sol), sol.duration, f"mesh {n}")

    # -- one mesh ---------------------------------------------------------------------------------

    def job(self, n: int, start: Guess, duration: float | None, label: str, **changes) -> MeshJob:
        """A :class:`MeshJob` from ``start`` (its wrap turns computed here)."""
        turns = wrap_turns_of(start, self.problem.end_joints, self.problem.wrap)
        return MeshJob(n=n, start=start, duration=duration, label=label, turns=turns, **changes)

    def solve_mesh(self, job: MeshJob) -> NLPSolution:
        """Solve ``job``; then, while its solution breaks a new pair's margin or a torque limit of a joint
        without rows, solve again on the same mesh from the solution and its multipliers with the grown
        working sets (:meth:`grown`). A warm re-solve that does not converge starts over from the job's
        start with the grown sets."""
        while True:
            nlp, sets = self.build(job)
            w0, multipliers, settings = self.start_point(job, nlp, sets)
            sol = solve_nlp(nlp, w0, settings, self.progress, job.label, multipliers)
            self.solutions.append((job, sets, sol))
            self.record(job, sol)
            if job.warm is not None and not sol.success:
                # solo12-righting with a 15 cm first net: from a solution that passed through a pair,
                # T climbed to its 20 s bound
                self.say(f"{job.label}: no convergence from the previous solution within {settings.max_iter} "
                         "iterations; starting over from the warm start with the same pairs and torque rows")
                job = replace(job, label=f"{job.label} (started over)", warm=None, carried=sets.pairs)
                continue
            again = self.grown(job, sol, sets)
            if again is None:
                return sol
            job = again

    def build(self, job: MeshJob):
        """The NLP of ``job`` and the working sets it was built with."""
        problem = self.problem
        if job.fixed is not None:
            problem = problem.replace(duration=job.fixed, objective=fixed_time_objective(problem))
        if self.margin_extra > 0.0:
            problem = problem.replace(collision_margin=problem.collision_margin + self.margin_extra)
        carry = self.working.active.copy() if job.carried is None else job.carried & self.working.active
        sets = WorkingSets(carry, self.torques.joints.copy())
        nlp = build_nlp(problem, self.transcription, job.n, job.turns, pairs=self.working.checked.select(carry),
                        torque_joints=self.torques.joints, torque_fractions=job.fractions)
        self.totals.build_s += nlp.build_time_s
        return nlp, sets

    def start_point(self, job: MeshJob, nlp, sets: WorkingSets):
        """``(w0, multipliers or None, settings)`` of ``job``'s IPOPT run."""
        settings = self.settings
        if job.warm is not None:
            # the same mesh, grown working sets: the solution and its multipliers carry over exactly;
            # at most as many iterations as the solve it follows (at least WARM_MIN_ITER)
            before, before_sets = job.warm
            ws = same_mesh_start(before.nlp, before.w, before.lam_x, before.lam_g, before_sets, nlp, sets,
                                 self.transcription.n_stage + 1 + len(job.fractions))
            settings = replace(settings, ipopt={**WARM_IPOPT, **settings.ipopt},
                               max_iter=min(settings.max_iter, max(WARM_MIN_ITER, before.iterations)))
            return ws.w, (ws.lam_x, ws.lam_g), settings
        if job.point is not None and job.point.w.size == nlp.layout.size and job.point.lam_g.size == nlp.lbg.size:
            # a neighbouring problem's solution of the same layout, and its multipliers (resume)
            settings = replace(settings, ipopt={**WARM_IPOPT, **settings.ipopt},
                               max_iter=min(settings.max_iter, RESUME_MAX_ITER))
            w0 = np.clip(moved_start(nlp, job.point.w), nlp.lbx, nlp.ubx)
            return w0, (job.point.lam_x, job.point.lam_g), settings
        w0 = guess_to_w(nlp, job.start, job.duration)
        mapped = None if job.multipliers is None else mapped_multipliers(job.multipliers[1], job.multipliers[0], nlp)
        if mapped is not None:
            return w0, mapped, replace(settings, ipopt={**WARM_IPOPT, **settings.ipopt})
        if job.duration is not None and settings.refine_mu_init is not None and "mu_init" not in settings.ipopt:
            # warm-started from a solution: start with a small barrier parameter
            settings = replace(settings, ipopt={**settings.ipopt, "mu_init": settings.refine_mu_init})
        elif job.duration is None and self.problem.n_joints >= BIG_ROBOT_JOINTS and "mu_strategy" not in settings.ipopt:
            settings = replace(settings, ipopt={**settings.ipopt, "mu_strategy": "adaptive"})
        return w0, None, settings

    def record(self, job: MeshJob, sol: NLPSolution) -> None:
        """Add ``sol`` to the totals and the history, and say how it went."""
        self.totals.build_s += sol.setup_time_s
        self.totals.solve_s += sol.solve_time_s
        self.totals.iterations += sol.iterations
        self.history.append({"nodes": job.n, "status": sol.status, "iterations": sol.iterations,
                             "solve_time_s": sol.solve_time_s, "evaluations_s": evaluation_time(sol.stats),
                             "setup_time_s": sol.setup_time_s, "duration": sol.duration, "label": job.label})
        self.say(f"{job.label}: {describe_status(sol.status)} after {sol.iterations} iterations, "
                 f"T = {sol.duration:.4g} s ({sol.solve_time_s:.2f} s)")

    def record_plan(self, plan, label: str) -> None:
        """Add a gait-transcription plan (:mod:`ocp.warmstart.gaitplan`) to the totals and the history."""
        self.totals.build_s += plan.build_time_s
        self.totals.solve_s += plan.solution.solve_time_s
        self.totals.iterations += plan.solution.iterations
        self.history.append({"nodes": plan.n_intervals, "status": plan.status, "iterations": plan.solution.iterations,
                             "solve_time_s": plan.solution.solve_time_s,
                             "evaluations_s": evaluation_time(plan.solution.stats), "setup_time_s": plan.build_time_s,
                             "duration": plan.duration, "label": f"{label}: {plan.description}"})

    def grown(self, job: MeshJob, sol: NLPSolution, sets: WorkingSets) -> MeshJob | None:
        """Grow the working sets with what ``sol`` brings near; the job that solves this mesh again
        (when ``sol`` passes through a new pair or breaks a torque limit of a joint without rows), else None.

        When the new planes and rows would all be inactive at ``sol``, it is their optimum too: they
        join the next solves (a finer or the controller-exact mesh) instead. A pass-through also gives
        the next solve every pair within the warm start's wider net, so that it cannot pass through the
        next pair it did not see (astronaut-turn: +2 pairs, then +7, each one more solve)."""
        working, torques = self.working, self.torques
        if not (len(working.checked) or torques.limited):
            return None
        q, th, dth, ddth = sol.sample(np.linspace(0.0, sol.duration, 2000))
        before = working.active.copy()
        nearest = working.nearest(th) if len(working.checked) else None   # every checked pair's clearance
        added, clearance = working.update(th, nearest=nearest)
        peak = torques.peak(th, dth, ddth, q)    # every joint's |tau| / limit (0 without a limit)
        added_torques = torques.extend(th, dth, ddth, peak)
        if job.carried is not None and nearest is not None:
            # working pairs this solve left out and its solution brings near: new ones for it
            added += int(np.sum(before & ~sets.pairs & (nearest < working.threshold)))
        if not sol.success or not (added or added_torques):
            return None
        clear = not added or clearance >= self.problem.collision_margin
        broken = bool(np.any(np.delete(peak, sets.torque_joints) > 1.0))  # a joint without rows past its limit
        near = _grown_words(added, working, added_torques, torques)
        if clear and not broken:
            self.say(f"{job.label}: {near}; they join the next solves (this solution keeps them)")
            return None
        if not clear:
            wider = working.update(th, working.start_threshold, nearest)[0]
            added += wider
            near += f" (and {wider} more pairs within {1000 * working.start_threshold:.0f} mm)" if wider else ""
        why = "it passes through a pair" if not clear else "it breaks a torque limit"
        self.say(f"{job.label}: {near}; solving again with {len(working)} of {len(working.checked)} pairs and torque "
                 f"rows on {len(torques.joints)} of {torques.limited} joints, from this solution ({why})")
        tag = f"{job.label} (" + ", ".join(([f"+{added} pairs"] if added else [])
                                           + ([f"+{added_torques} torque rows"] if added_torques else [])) + ")"
        carried = None
        if job.carried is not None:     # the carried pairs, those new to the working set and those near
            carried = sets.pairs | (working.active & ~before)
            if nearest is not None:
                carried |= working.active & (nearest < working.threshold)
        return replace(job, label=tag, warm=(sol, sets), carried=carried)

    # -- the controller-exact step ------------------------------------------------------------------

    def controller_exact(self, sol: NLPSolution, result: Result | None):
        """Re-solve on a mesh aligned with the export grid (the duration rounded up to whole samples),
        with planes for the working pairs near the plan it re-meshes
        (:meth:`~ocp.transcription.separation.WorkingPairs.near`), then refine it while the collocation
        error fails: the same samples, fewer of them per interval. ``result`` is ``sol`` verified (None:
        verified here only if the aligned solve fails, and the report has no errors from before)."""
        started, before = time.perf_counter(), self.totals.copy()
        self.before_exact = sol
        problem, rate = self.problem, self.final.rate_hz
        # a little slack over the optimum, and intervals no longer than the solved mesh's: the aligned
        # mesh's own minimum time must fit in the rounded duration
        slack = 0.0 if problem.is_fixed_duration else self.final.time_margin
        margins = [slack] if problem.is_fixed_duration or slack >= ALIGN_RETRY_MARGIN else [slack, ALIGN_RETRY_MARGIN]
        # every exported row's torque must be one the NLP bounds: with acceleration control the torque
        # rows also hold at the samples inside each interval (exact there: constant acceleration); with
        # jerk control every sample is a mesh point (solo12-righting: 46 intervals of three samples
        # instead of 138 of one)
        one = problem.control == "jerk" and problem.limits.has_torque_limits
        # a deadline caps the free duration: the rounded duration stays within it
        most = None if problem.is_fixed_duration or problem.deadline is None else \
            math.floor(problem.duration_bounds[1] * rate + 1e-9)
        # a fixed duration of whole samples keeps exactly those samples (a best effort's, at its deadline)
        exact = problem.is_fixed_duration and abs(problem.duration * rate - round(problem.duration * rate)) <= 1e-9
        for margin in margins:
            samples, per = aligned_mesh(sol.duration * (1.0 + margin), rate, sol.nlp.n_intervals, 1 if one else None,
                                        most, exact)
            job = self.aligned_job(sol, samples, per)
            if self.exact_multipliers is not None:   # resumed: the neighbour's controller-exact multipliers
                job = replace(job, multipliers=self.exact_multipliers)
                self.exact_multipliers = None
            aligned = self.solve_mesh(job)
            if aligned.success:
                break

        def report(final_job: MeshJob, converged: bool) -> dict[str, Any]:
            return _exact_report(result, self.final.interpolation, sol.duration, samples / rate,
                                 time.perf_counter() - started, self.totals.iterations - before.iterations,
                                 f"{final_job.n} intervals of {samples // final_job.n} samples", converged)

        if not aligned.success:
            # keep the plan that converged (refined here if it went to this step as it was); its summary
            # says the export is not exact
            result = self.finish(sol, self.settings) if result is None else result
            if self.aligned_remeshes:
                sol, result = self.refine(sol, result, self.finer_mesh, self.settings)
            result.params["controller_exact"] = report(job, False)
            return sol, self.verified_as(result)
        def params(final_job: MeshJob) -> dict[str, Any]:
            return {"controller_exact": report(final_job, True), "samples_per_interval": samples // final_job.n}

        exact = self.finish(aligned, self.final, params(job))
        sol, result = self.refine(aligned, exact, lambda s, r: self.finer_aligned(s, r, samples), self.final, params)
        self.after_exact = sol if sol.success else None
        return sol, result

    def aligned_job(self, sol: NLPSolution, samples: int, per: int, label: str | None = None) -> MeshJob:
        """The controller-exact job of ``samples`` export samples in intervals of ``per``, from ``sol``."""
        problem, rate = self.problem, self.final.rate_hz
        duration, n = samples / rate, samples // per
        start = guess_from_solution(sol)
        # (no rows for joints without torque rows, whichever fractions)
        fractions = () if problem.control == "jerk" else tuple(k / per for k in range(1, per))
        return self.job(n, start, duration, label or f"controller-exact mesh {n} x {per} samples",
                        fixed=None if problem.is_fixed_duration else duration, fractions=fractions,
                        carried=self.working.near(start.theta))

    def finer_aligned(self, sol: NLPSolution, result: Result, samples: int) -> MeshJob | None:
        """The refinement of an aligned mesh: the same ``samples``, fewer per interval (a divisor of
        ``samples``, at most the current count over the factor :meth:`finer_mesh` would take); None at one
        sample per interval."""
        per = samples // sol.nlp.n_intervals
        err = self.collocation_error(result)
        factor = max(2, math.ceil(1.3 * (err / self.settings.tolerance_deg) ** (1.0 / (2 * self.settings.degree - 1))))
        finer = [p for p in range(1, per) if samples % p == 0 and p <= max(1, per // factor)]
        if not finer:
            return None
        p = finer[-1]
        return self.aligned_job(sol, samples, p, f"controller-exact mesh {samples // p} x {p} samples (refined)")

    # -- plans from the gait transcription ------------------------------------------------------------

    def polish(self, plan):
        """A solved gait transcription (:mod:`ocp.warmstart.gaitplan`) as the plan, or re-solved as the
        rest-to-rest NLP on the fitted mesh (``SolverSettings.polish``) when that is better.

        Returns the final :class:`Result` (the gait plan, aligned with the export grid), or the polished
        ``(solution, result)`` for the rest of the pipeline."""
        settings = self.settings
        result = self.finish(plan, settings)
        fitted = refined_nodes(plan.duration, 1, settings)
        if not (settings.polish == "always" or not result.success
                or (settings.polish == "auto" and fitted <= POLISH_MAX_NODES)):
            return self.aligned_gait(plan, result)
        n = settings.nodes or fitted
        sol = self.solve_mesh(self.job(n, self.start_guess, plan.duration, f"mesh {n} (from the gait transcription)"))
        polished = self.finish(sol, settings)
        if result.success and not (polished.success and _objective_of(polished) < _objective_of(result)):
            return self.aligned_gait(plan, result)
        return sol, polished

    def aligned_gait(self, plan, result: Result) -> Result:
        """The gait plan ``plan`` (verified as ``result``) aligned with the export grid
        (:func:`ocp.warmstart.gaitplan.align_gait_plan`)."""
        if not self.final.controller_exact or not result.success:
            return self.verified_as(result)
        from ocp.warmstart.gaitplan import align_gait_plan

        started = time.perf_counter()
        aligned = align_gait_plan(plan, self.final.rate_hz, progress=self.progress, compile=self.final.compile)
        self.record_plan(aligned, "controller-exact gait transcription")
        report = _exact_report(result, self.final.interpolation, plan.duration, aligned.duration,
                               time.perf_counter() - started, aligned.solution.iterations,
                               f"gait phases of whole samples ({aligned.n_intervals} intervals of one sample)",
                               aligned.success)
        if not aligned.success:
            self.say(f"controller-exact gait transcription: {describe_status(aligned.status)}; keeping the plan as it was")
            result.params["controller_exact"] = report
            return self.verified_as(result)
        return self.finish(aligned, self.final, {"controller_exact": report, "samples_per_interval": 1})

    # -- results ------------------------------------------------------------------------------------

    def finish(self, sol, settings: SolverSettings, extra: Mapping[str, Any] | None = None) -> Result:
        """Sample, package and verify one solution (an :class:`NLPSolution` or a gait plan)."""
        problem = self.problem
        if isinstance(sol, NLPSolution):
            scheme, nodes, turns = sol.nlp.transcription.describe(), sol.nlp.n_intervals, sol.nlp.wrap_turns.tolist()
        else:
            scheme = f"gait transcription ({sol.description}), {sol.nlp.transcription.describe()}"
            nodes, turns = sol.n_intervals, [0] * problem.n_joints
        start = self.start_guess
        params = {"transcription": scheme, "degree": settings.degree,
                  "nodes": nodes, "control": problem.control, "objective_weights": dict(problem.objective),
                  "warm_start": start.source, "warm_start_duration": start.duration,
                  "guess_time_s": self.guess_time, "rate_hz": settings.rate_hz, "interpolation": settings.interpolation,
                  "wrap_turns": turns,
                  "history": list(self.history), "ipopt_stats": sol.stats, "scenario": problem.name}
        params.update(extra or {})
        # a plan judged under another reading than the controller's is not final (verified_as judges it
        # again if it becomes so): besides its own replay, it needs the controller's only (the summary's
        # "before it" of the controller-exact step)
        readings = None if settings.interpolation == self.final.interpolation else (self.final.interpolation,)
        return verified_result(sol, settings, "ocp", params, self.totals.iterations, self.totals.build_s,
                               self.totals.solve_s, problem, readings)

    def verified_as(self, result: Result) -> Result:
        """``result``, verified under the controller's interpolation (and every other reading) when it was
        not already."""
        ver = result.verification
        if (ver is not None and ver.extra.get("interpolation") == self.final.interpolation
                and set(ver.extra.get("replay_error_deg", ())) == set(INTERPOLATIONS)):
            return result
        result.params["interpolation"] = self.final.interpolation
        return verify(result, self.problem, self.final.verify_settings)


def verified_result(sol, settings: SolverSettings, method: str, params: dict, iterations: int,
                    build_time_s: float, solve_time_s: float, problem: ReorientationProblem | None = None,
                    readings: tuple[str, ...] | None = None) -> Result:
    """``sol`` sampled at ``settings.rate_hz``, packaged as a :class:`Result` and verified by re-simulation
    against ``problem`` (default ``sol.problem``), replaying also the interpolations ``readings``
    (default all: :attr:`ocp.check.verify.VerifySettings.readings`).

    ``sol`` is any solved transcription with ``problem``, ``duration``, ``success``, ``status``,
    ``sample(times)`` and ``objective_terms()``: an :class:`NLPSolution` or a
    :class:`ocp.warmstart.gaitplan.GaitPlan`.
    """
    problem = problem or sol.problem
    t = export_grid(sol.duration, settings.rate_hz)
    q, th, dth, ddth = sol.sample(t)

    def interpolant(s):
        out = sol.sample(np.atleast_1d(s))
        return out[1][0], out[2][0], out[3][0]

    trajectory = Trajectory(t, q, th, dth, ddth, joint_torques(problem.robot, th, dth, ddth, q, problem.initial_momentum))
    result = Result(method=method, robot=problem.robot, trajectory=trajectory,
                    initial_quaternion=problem.initial_quaternion, target_quaternion=problem.target_quaternion,
                    converged=sol.success, status=sol.status, message=describe_status(sol.status),
                    limits=problem.limits, params=params, iterations=iterations, build_time_s=build_time_s,
                    solve_time_s=solve_time_s, objective=sol.objective_terms(), interpolant=interpolant)
    return verify(result, problem, replace(settings.verify_settings, readings=readings))


def check_controller_exact(problem: ReorientationProblem, settings: SolverSettings) -> None:
    """Raise :class:`~ocp.errors.InputError` before solving when the export cannot be made exact under
    ``settings.interpolation`` (:attr:`SolverSettings.controller_exact`)."""
    from ocp.errors import InputError

    if not settings.controller_exact:
        return
    if settings.interpolation == "linear" and problem.control == "jerk":
        raise InputError("linear rate interpolation cannot follow a jerk-controlled plan exactly (its rates are "
                         "quadratic between samples); use --interpolation quintic or cubic, or --control acceleration",
                         field="interpolation")
    if settings.interpolation == "quintic" and problem.control != "jerk":
        raise InputError("quintic interpolation needs continuous accelerations; plan with --control jerk, or use "
                         "--interpolation linear or cubic", field="interpolation")
    if problem.is_fixed_duration:
        samples = problem.duration * settings.rate_hz
        if abs(samples - round(samples)) > 1e-6:
            raise InputError(f"a fixed duration of {problem.duration:g} s is {samples:.6g} samples at "
                             f"{settings.rate_hz:g} Hz: an export exact under {settings.interpolation} interpolation "
                             f"needs a whole number of samples; give a multiple of 1/{settings.rate_hz:g} s, or "
                             "--no-controller-exact", field="duration")


def _grown_words(added: int, working: WorkingPairs, added_torques: int, torques: WorkingTorques) -> str:
    """What a solution added to the working sets, for the progress line."""
    parts = []
    if added:
        parts.append(f"{added} more capsule pairs come within {1000 * working.threshold:.0f} mm")
    if added_torques:
        parts.append(f"{added_torques} more joints reach {100 * torques.fraction:.0f} % of their torque limit")
    return " and ".join(parts)


def _objective_of(result: Result) -> float:
    weights = result.params.get("objective_weights", {"time": 1.0})
    return float(sum(w * result.objective.get(name, 0.0) for name, w in weights.items()))


def _exact_report(before: Result | None, interpolation: str, duration_before: float, duration_after: float,
                  seconds: float, iterations: int, mesh: str, converged: bool) -> dict[str, Any]:
    """``params["controller_exact"]``: what aligning the plan with the export grid cost."""
    ver = None if before is None else before.verification
    return {"applied": bool(converged), "interpolation": interpolation,
            "mesh": mesh, "duration_before_s": duration_before, "duration_after_s": duration_after,
            "duration_increase": duration_after / duration_before - 1.0, "extra_solve_s": seconds,
            "extra_iterations": iterations,
            "error_before_deg": None if ver is None else ver.attitude_error_deg,
            "replay_error_before_deg": None if ver is None else ver.extra.get("replay_error_deg")}
