"""The figure of a plan library (:mod:`ocp.tools.library`): which attitudes it covers, the duration over
them, and which failed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_family", "family_figure", "write_family_page"]

DPI = 110


MAX_PANELS = 6
"""A two-axis family over more momenta than this shows the first ones (the title says so)."""


def _momenta(index) -> tuple[np.ndarray, np.ndarray]:
    """The family's distinct momenta (P, 3) in the order the members first have them, and each member's
    index (M,) among them."""
    rows = [tuple(v) for v in np.asarray(index.momentum, float)]
    distinct = list(dict.fromkeys(rows))
    return np.array(distinct), np.array([distinct.index(r) for r in rows])


def _label(momentum: np.ndarray) -> str:
    return "L = (" + ", ".join(f"{v:g}" for v in momentum) + ") N m s"


def family_figure(index, axes: np.ndarray, title: str | None = None) -> Figure:
    """Coverage, durations and failures of a library.

    Parameters
    ----------
    index : LibraryIndex
        ``offset`` (M, 3) rad, ``duration`` (M,) s, ``success`` (M,), ``parent`` (M,), ``momentum``
        (M, 3) N m s (:class:`ocp.tools.library.Library` fills it in for a library written before
        families had momenta).
    axes : ndarray, shape (d, 3)
        The family's axes (:func:`ocp.tools.library.family_axes`): one gives T against the offset
        angle (a curve per initial momentum); two, a map of the offsets coloured by T (a panel per
        initial momentum).
    title : str, optional
    """
    offsets = np.degrees(np.asarray(index.offset, float) @ np.asarray(axes, float).T)   # (M, d)
    duration = np.asarray(index.duration, float)
    ok = np.asarray(index.success, bool)
    anchor = np.asarray(index.parent) < 0
    momenta, which = _momenta(index)
    spins = len(momenta) > 1
    if offsets.shape[1] == 1:
        fig = Figure(figsize=(7.5, 4.8), layout="constrained")
        ax = fig.add_subplot()
        x = offsets[:, 0]
        low = np.nanmin(duration[ok]) if ok.any() else 0.0
        for p, momentum in enumerate(momenta):
            own = which == p
            order = np.argsort(np.where(own, x, np.inf))[:int(own.sum())]
            good = order[ok[order]]
            ax.plot(x[good], duration[good], "-", color=f"C{p}" if spins else "0.6", lw=1,
                    label=_label(momentum) if spins else None)
            sel = own & ok
            ax.plot(x[sel & anchor], duration[sel & anchor], "o", color=f"C{p}" if spins else "tab:blue",
                    label=None if p else "verified, whole pipeline")
            ax.plot(x[sel & ~anchor], duration[sel & ~anchor], "s", mfc="none" if spins else "tab:green",
                    color=f"C{p}" if spins else "tab:green", label=None if p else "verified, from a neighbour")
        if (~ok).any():
            ax.plot(x[~ok], np.where(np.isfinite(duration[~ok]), duration[~ok], low), "x", color="tab:red", ms=9,
                    mew=2, label="failed")
        ax.set_xlabel("initial attitude offset about the joint axis (deg)")
        ax.set_ylabel("duration T (s)")
        ax.grid(alpha=0.3)
        panels = [ax]
    else:
        shown_count = min(len(momenta), MAX_PANELS)
        fig = Figure(figsize=(7.5 if shown_count == 1 else 4.2 * shown_count, 4.8), layout="constrained")
        panels = list(np.atleast_1d(fig.subplots(1, shown_count, squeeze=False)[0]))
        finite = duration[ok]
        norm = None
        if finite.size:
            from matplotlib.colors import Normalize
            norm = Normalize(float(finite.min()), float(max(finite.max(), finite.min() + 1e-9)))
        shown = None
        for p, ax in enumerate(panels):
            own = which == p
            x, y = offsets[own, 0], offsets[own, 1]
            good, fresh = ok[own], anchor[own]
            shown = ax.scatter(x[good], y[good], c=duration[own][good], cmap="viridis", norm=norm, s=80,
                               marker="o", edgecolors=np.where(fresh[good], "k", "none"))
            if (~good).any():
                ax.scatter(x[~good], y[~good], marker="x", color="tab:red", s=80, label="failed")
            for xk, yk, tk in zip(x[good], y[good], duration[own][good], strict=True):
                ax.annotate(f"{tk:.3f}", (xk, yk), textcoords="offset points", xytext=(6, 6), fontsize=7)
            ax.set_xlabel("offset about world x (deg)")
            ax.set_ylabel("offset about world y (deg)")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
            if spins:
                ax.set_title(_label(momenta[p]), fontsize=9)
        if ok.any() and shown is not None:
            fig.colorbar(shown, ax=panels, label="duration T (s); black edge: whole pipeline")
    for ax in panels:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    counts = f"{int(ok.sum())} of {len(ok)} verified"
    if spins and offsets.shape[1] > 1 and len(momenta) > MAX_PANELS:
        counts += f"; the first {MAX_PANELS} of {len(momenta)} momenta shown"
    heading = f"{title}: {counts}" if title else counts
    if len(panels) == 1 and not (spins and offsets.shape[1] > 1):
        panels[0].set_title(heading)
    else:
        fig.suptitle(heading)
    return fig


def plot_family(index, axes: np.ndarray, path: str | Path, title: str | None = None) -> Path:
    """:func:`family_figure`, written to ``path`` (PNG)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    family_figure(index, axes, title).savefig(path, dpi=DPI)
    return path


def write_family_page(index, axes: np.ndarray, path: str | Path, title: str) -> Path:
    """One self-contained HTML page of a library: the family figure (embedded, :func:`family_figure` of
    ``index`` and ``axes``) and a table of its plans with links to their directories."""
    import base64
    import html
    import io

    buffer = io.BytesIO()
    family_figure(index, axes, title).savefig(buffer, format="png", dpi=DPI)
    image = base64.b64encode(buffer.getvalue()).decode("ascii")
    offsets = np.degrees(np.asarray(index.offset, float))
    momenta = np.asarray(index.momentum, float)
    rows = []
    for k, name in enumerate(index.directory):
        parent = int(index.parent[k])
        start = "whole pipeline" if parent < 0 else html.escape(str(index.directory[parent]))
        ok = bool(index.success[k])
        rows.append(f"<tr class='{'ok' if ok else 'failed'}'><td><a href='{html.escape(str(name))}/summary.json'>"
                    f"{html.escape(str(name))}</a></td><td>{', '.join(f'{v:+.2f}' for v in offsets[k])}</td>"
                    f"<td>{', '.join(f'{v:g}' for v in momenta[k])}</td>"
                    f"<td>{index.duration[k]:.4f}</td><td>{'verified' if ok else 'FAILED'}</td>"
                    f"<td>{index.attitude_error_deg[k]:.2g}</td><td>{start}</td><td>{index.wall_time_s[k]:.2f}</td></tr>")
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse}}
td,th{{padding:2px 10px;border-bottom:1px solid #ddd;text-align:right}} tr.failed{{background:#fdd}}</style></head>
<body><h1>{html.escape(title)}</h1>
<p>{int(np.sum(index.success))} of {len(index.success)} plans verified; initial attitudes turned from the
scenario's by the offsets below (rotation vectors, world frame, deg).</p>
<img alt="family" src="data:image/png;base64,{image}">
<table><tr><th>plan</th><th>offset (deg)</th><th>initial momentum (N m s)</th><th>T (s)</th><th>verification</th><th>attitude error (deg)</th>
<th>started from</th><th>wall (s)</th></tr>
{''.join(rows)}
</table></body></html>
"""
    path = Path(path)
    path.write_text(page, encoding="utf-8")
    return path
