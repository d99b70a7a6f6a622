"""The interface every transcription implements."""

from __future__ import annotations

from abc import ABC, abstractmethod

import casadi as ca
import numpy as np

__all__ = ["Transcription"]


class Transcription(ABC):
    """Discretisation of ``dx/dt = f(x, u)`` on one mesh interval of length ``h``.

    Each interval holds its start state ``x0`` (a mesh point, shared with the previous interval)
    and ``n_stage`` stage states at local times ``tau`` in (0, 1]; the control ``u`` is constant
    on the interval. A transcription supplies the equations tying them together, the state at
    the interval's end (for continuity with the next mesh point), quadrature weights and a dense
    interpolant.
    """

    name: str = "abstract"

    @property
    @abstractmethod
    def tau(self) -> np.ndarray:
        """Local times of the stage states, shape (n_stage,), in (0, 1]."""

    @property
    def n_stage(self) -> int:
        return len(self.tau)

    @property
    def points(self) -> np.ndarray:
        """Local times of ``[x0, stage states]``, shape (n_stage + 1,)."""
        return np.concatenate([[0.0], self.tau])

    @abstractmethod
    def defects(self, f: ca.Function, x0, xc, u, h) -> ca.SX:
        """Equations (nx, n_stage) that vanish when ``x0``, ``xc`` (nx, n_stage) follow ``f``."""

    @abstractmethod
    def end_state(self, x0, xc) -> ca.SX:
        """State (nx,) at the end of the interval."""

    @property
    @abstractmethod
    def quadrature(self) -> np.ndarray:
        """Weights (n_stage + 1,) over ``[x0, stage states]``: integral = h * sum(w * g)."""

    @abstractmethod
    def interpolate(self, x0: np.ndarray, xc: np.ndarray, fx: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
        """Dense output (len(tau), nx) on one interval.

        Parameters
        ----------
        x0 : (nx,), xc : (nx, n_stage), fx : (nx, n_stage + 1)
            Start state, stage states, and ``f`` evaluated at ``[x0, stage states]``.
        tau : (M,) local times in [0, 1].
        h : interval length.
        """

    def describe(self) -> str:
        return self.name
