"""Which overlaid curves hide others: the figures and the comparison page draw them apart.

Two methods often share a stretch of their curves (the adaptive method replays the gradient
method's motion before it goes on), and a curve drawn later then lies exactly on an earlier one,
which seems to be missing. :func:`hidden_under` finds such pairs and :func:`overlay` says how to
draw them: the hidden curve wide beneath the later one, which is dashed, and the legend says so.

NumPy and SciPy's k-d tree: the figures (matplotlib) and the pages (canvas) share it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["TOLERANCE", "SHARE", "hidden_under", "hidden_label", "overlay"]

TOLERANCE = 0.002   # of the plot's extent: about a pixel of a 600 px wide plot
SHARE = 0.6          # of a curve's length under another before it counts as hidden


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    """Points along the polyline ``points`` (N, 2) at most ``step`` apart (by arc length), ends included."""
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) < 2:
        return points
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0:
        return points[:1]
    s = np.linspace(0.0, arc[-1], int(np.ceil(arc[-1] / step)) + 1)
    return np.column_stack([np.interp(s, arc, points[:, 0]), np.interp(s, arc, points[:, 1])])


def hidden_under(curves: Sequence[np.ndarray], extent: Sequence[float] | None = None, tolerance: float = TOLERANCE,
                 share: float = SHARE) -> dict[int, int]:
    """``{k: m}`` for every curve ``k`` that lies, for at least ``share`` of its length, within
    ``tolerance`` of a curve ``m > k`` drawn after it (the first such ``m``).

    Parameters
    ----------
    curves : sequence of ndarray (N_k, 2)
        Each curve's points in plot coordinates, in drawing order.
    extent : (2,) floats, optional
        The plot's width and height in those coordinates (default: the curves' bounding box);
        ``tolerance`` is a fraction of it, so that closeness is what the eye sees.
    tolerance, share : float

    Returns
    -------
    dict of int to int
    """
    from scipy.spatial import cKDTree   # here: the figures and pages need it, the planner never does

    finite = [a[np.all(np.isfinite(a), axis=1)] for a in (np.asarray(c, float).reshape(-1, 2) for c in curves)]
    if extent is None:
        extent = np.ptp(np.vstack([a for a in finite if len(a)] or [np.zeros((1, 2))]), axis=0)
    extent = np.asarray(extent, float)
    extent = np.where(extent > 0, extent, 1.0)
    dense = [_resample(a / extent, 0.5 * tolerance) for a in finite]   # by length, not by sample
    trees = [cKDTree(a) if len(a) else None for a in dense]
    hidden = {}
    for k, a in enumerate(dense):
        if len(a) < 2:
            continue
        for m in range(k + 1, len(dense)):
            if trees[m] is None:
                continue
            distance, _ = trees[m].query(a, distance_upper_bound=tolerance)
            if np.mean(np.isfinite(distance)) >= share:
                hidden[k] = m
                break
    return hidden


def hidden_label(label: str, above: str) -> str:
    """The legend text of a curve drawn wide under the curve ``above``."""
    return f"{label} (wide, under {above})"


def overlay(curves: Sequence[np.ndarray], labels: Sequence[str],
            extent: Sequence[float] | None = None) -> list[tuple[str, int, bool]]:
    """``(legend label, depth, dashed)`` per curve, in drawing order: a curve :func:`hidden_under` a later
    one has ``depth`` 1 (2 when that one is hidden too, and so on), to be drawn that much wider, and a
    label that says so; the curve on top of such a pile is ``dashed``, so that the ones under it show
    through."""
    hidden = hidden_under(curves, extent)
    out = []
    for k, label in enumerate(labels):
        depth, m = 0, k
        while m in hidden:
            depth, m = depth + 1, hidden[m]
        out.append((hidden_label(label, labels[hidden[k]]) if depth else label, depth,
                    not depth and k in hidden.values()))
    return out
