"""How to solve (not what): :class:`SolverSettings`, one frozen, validated declaration."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from ocp.check.simulate import INTERPOLATIONS
from ocp.check.verify import DEFAULT_TOLERANCE_DEG, VerifySettings
from ocp.errors import InputError
from ocp.solver.ipopt import NLP_SOLVERS
from ocp.transcription import make_transcription

__all__ = ["SolverSettings", "POLISH_MAX_NODES"]

POLISH_MAX_NODES = 400  # see SolverSettings.polish


@dataclass(frozen=True)
class SolverSettings:
    """How to solve (not what): transcription, mesh, IPOPT options, verification.

    Attributes
    ----------
    transcription : str
        ``radau`` (default), ``legendre`` or ``trapezoidal``.
    degree : int
        Collocation degree (default 3).
    nodes : int or None
        Number of mesh intervals; None picks it from the duration (``interval_s``) and refines.
    interval_s : float
        Target interval length (s) when ``nodes`` is None.
    min_nodes, max_nodes : int
    max_refinements : int
        Mesh refinements allowed when verification fails on the attitude error.
    tolerance_deg : float
        Final attitude error counted as success.
    rate_hz : float
        Export (controller) sample rate.
    interpolation : {"linear", "cubic", "quintic"}
        What the robot's controller does between samples (:data:`ocp.check.simulate.INTERPOLATIONS`):
        ``linear`` (default) interpolates the rates linearly, as a velocity-controlled motor at
        the export rate does; ``cubic`` follows the C1 Hermite through angles and rates;
        ``quintic`` the C2 Hermite through angles, rates and accelerations (needs jerk control).
        Verification replays the samples the same way.
    controller_exact : bool
        Make the export exact under ``interpolation`` (default True): the plan is re-solved on a
        mesh aligned with the export grid, the duration rounded up to whole samples, so that
        each joint's motion between two samples is one polynomial piece the interpolation
        reproduces (constant accelerations for ``linear``). The summary reports its cost
        (``params["controller_exact"]``). ``linear`` needs acceleration control (jerk control
        makes the rates quadratic between samples).
    time_margin : float
        Extra duration (fraction of the optimum) of the controller-exact plan of a free-duration
        problem before it is rounded up to whole samples: 0 by default (when the aligned mesh's own
        minimum time does not fit in the rounded duration, it is solved again with
        :data:`ALIGN_RETRY_MARGIN`); more leaves a closed-loop controller room to correct model
        errors (:mod:`ocp.execute.track`: the re-plans keep the end time), at that cost in duration.
    max_iter : int
    tol : float
        IPOPT ``tol``.
    ipopt : mapping
        Extra IPOPT options, passed through (``{"linear_solver": "ma57"}``, ...).
    verbose : bool
        Show IPOPT's own log instead of the compact progress line.
    seed : int
        Seed of any randomised guess.
    derivatives : {"assembled", "casadi"}
        ``assembled`` (default): the constraint Jacobian and Lagrangian Hessian are summed from
        per-interval blocks (:mod:`ocp.transcription.derivatives`); ``casadi``: CasADi differentiates the
        whole NLP graph (the reference; same numbers, slower).
    compile : {"auto", "always", "never"}
        Compile the per-interval derivative functions to C (cached on disk, :mod:`ocp.transcription.compiled`).
        ``auto``: when a C compiler is found, unless the environment variable
        ``REORIENT_COMPILE`` says ``never``; ``always``: fail without a compiler.
    linear_solver : str
        IPOPT's linear solver; ``auto`` picks HSL's MA57 when an HSL library is installed
        (``libhsl``/``libcoinhsl``), else MUMPS (with its QAMD ordering,
        ``mumps_pivot_order = 6``, unless ``ipopt`` sets another).
    refine_mu_init : float or None
        IPOPT ``mu_init`` for the runs that start from a previous solution (mesh refinement,
        controller-exact): the start is nearly optimal, and the default 0.1 would push it back
        into the interior first. Measured: 38 -> 22 iterations on planar3-flip, 84 -> 42 on
        spatial4-flip, same durations to 0.03 %. None: IPOPT's default.
    nlp_solver : {"ipopt", "fatrop", "auto"}
        The NLP solver of every mesh (:data:`ocp.solver.ipopt.NLP_SOLVERS`): IPOPT (MUMPS on the whole
        sparse KKT system, the assembled derivatives), or FATROP on the NLP ordered stage by stage
        (:mod:`ocp.transcription.stagewise`: a Riccati factorisation per stage, CasADi's derivatives,
        no multipliers carried between solves). ``auto`` is IPOPT: it was the faster on every scenario
        measured (``results/solvers.md``).
    polish : {"auto", "always", "never"}
        When the warm start is a solved gait transcription (:mod:`ocp.warmstart.gaitplan`): re-solve it as
        the rest-to-rest NLP on the fitted mesh, and keep the better verified plan. ``auto``: when
        that mesh has at most :data:`POLISH_MAX_NODES` intervals (or the plan does not verify).
    """

    transcription: str = "radau"
    degree: int = 3
    nodes: int | None = None
    interval_s: float = 0.05
    min_nodes: int = 40
    max_nodes: int = 2000
    max_refinements: int = 3
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG
    rate_hz: float = 125.0
    interpolation: str = "linear"
    controller_exact: bool = True
    time_margin: float = 0.0
    max_iter: int = 3000
    tol: float = 1e-8
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    verbose: bool = False
    seed: int = 0
    derivatives: str = "assembled"
    compile: str = "auto"
    linear_solver: str = "auto"
    refine_mu_init: float | None = 1e-3
    nlp_solver: str = "ipopt"
    polish: str = "auto"

    @property
    def verify_settings(self) -> VerifySettings:
        """How verification judges the plans of these settings (tolerance, controller interpolation)."""
        return VerifySettings(tolerance_deg=self.tolerance_deg, interpolation=self.interpolation)

    def __post_init__(self) -> None:
        make_transcription(self.transcription, self.degree)  # validates both
        if self.derivatives not in ("assembled", "casadi"):
            raise InputError(f"must be assembled or casadi (got {self.derivatives!r})", field="derivatives")
        if self.compile not in ("auto", "always", "never"):
            raise InputError(f"must be auto, always or never (got {self.compile!r})", field="compile")
        if self.nodes is not None and not (isinstance(self.nodes, int) and self.nodes >= 2):
            raise InputError(f"must be an integer >= 2 (got {self.nodes!r})", field="nodes")
        if not self.rate_hz > 0:
            raise InputError(f"must be > 0 Hz (got {self.rate_hz})", field="rate")
        if not self.tolerance_deg > 0:
            raise InputError(f"must be > 0 deg (got {self.tolerance_deg})", field="tolerance")
        if self.nlp_solver not in NLP_SOLVERS:
            raise InputError(f"must be one of {', '.join(NLP_SOLVERS)} (got {self.nlp_solver!r})", field="solver")
        if self.polish not in ("auto", "always", "never"):
            raise InputError(f"must be auto, always or never (got {self.polish!r})", field="polish")
        if not (math.isfinite(self.time_margin) and 0.0 <= self.time_margin < 1.0):
            raise InputError(f"must be in [0, 1) (got {self.time_margin})", field="time_margin")
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(f"must be one of {', '.join(INTERPOLATIONS)} (got {self.interpolation!r})",
                             field="interpolation")
