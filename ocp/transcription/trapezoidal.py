"""Trapezoidal transcription: the second scheme, to show the seam."""

from __future__ import annotations

import numpy as np

from ocp.transcription.base import Transcription

__all__ = ["Trapezoidal"]


class Trapezoidal(Transcription):
    """``x1 = x0 + h/2 (f(x0, u) + f(x1, u))``; quadratic interpolant (linear rates). Order 2."""

    name = "trapezoidal"

    @property
    def tau(self) -> np.ndarray:
        return np.array([1.0])

    def defects(self, f, x0, xc, u, h):
        return xc - x0 - 0.5 * h * (f(x0, u) + f(xc, u))

    def end_state(self, x0, xc):
        return xc[:, 0]

    @property
    def quadrature(self) -> np.ndarray:
        return np.array([0.5, 0.5])

    def interpolate(self, x0, xc, fx, tau, h):
        tau = np.asarray(tau, float)[:, None]
        f0, f1 = fx[:, 0], fx[:, 1]
        return x0 + h * (f0 * tau + 0.5 * (f1 - f0) * tau ** 2)
