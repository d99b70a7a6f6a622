"""The figure of a plan library (:mod:`ocp.tools.library`): which attitudes it covers, the duration over
them, and which failed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_family", "family_figure", "write_family_page"]

DPI = 110


def family_figure(index, axes: np.ndarray, title: str | None = None) -> Figure:
    """Coverage, durations and failures of a library.

    Parameters
    ----------
    index : LibraryIndex
        ``offset`` (M, 3) rad, ``duration`` (M,) s, ``success`` (M,), ``parent`` (M,).
    axes : ndarray, shape (d, 3)
        The family's axes (:func:`ocp.tools.library.family_axes`): one gives T against the offset
        angle; two, a map of the offsets coloured by T.
    title : str, optional
    """
    offsets = np.degrees(np.asarray(index.offset, float) @ np.asarray(axes, float).T)   # (M, d)
    duration = np.asarray(index.duration, float)
    ok = np.asarray(index.success, bool)
    anchor = np.asarray(index.parent) < 0
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.add_subplot()
    if offsets.shape[1] == 1:
        x = offsets[:, 0]
        order = np.argsort(x)
        ax.plot(x[order][ok[order]], duration[order][ok[order]], "-", color="0.6", lw=1)
        ax.plot(x[ok & anchor], duration[ok & anchor], "o", color="tab:blue", label="verified, whole pipeline")
        ax.plot(x[ok & ~anchor], duration[ok & ~anchor], "s", color="tab:green", label="verified, from a neighbour")
        low = np.nanmin(duration[ok]) if ok.any() else 0.0
        if (~ok).any():
            ax.plot(x[~ok], np.where(np.isfinite(duration[~ok]), duration[~ok], low), "x", color="tab:red", ms=9,
                    mew=2, label="failed")
        ax.set_xlabel("initial attitude offset about the joint axis (deg)")
        ax.set_ylabel("duration T (s)")
        ax.grid(alpha=0.3)
    else:
        x, y = offsets[:, 0], offsets[:, 1]
        shown = ax.scatter(x[ok], y[ok], c=duration[ok], cmap="viridis", s=80,
                           marker="o", edgecolors=np.where(anchor[ok], "k", "none"))
        if (~ok).any():
            ax.scatter(x[~ok], y[~ok], marker="x", color="tab:red", s=80, label="failed")
        for xk, yk, tk in zip(x[ok], y[ok], duration[ok], strict=True):
            ax.annotate(f"{tk:.3f}", (xk, yk), textcoords="offset points", xytext=(6, 6), fontsize=7)
        if ok.any():
            fig.colorbar(shown, ax=ax, label="duration T (s); black edge: whole pipeline")
        ax.set_xlabel("offset about world x (deg)")
        ax.set_ylabel("offset about world y (deg)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    counts = f"{int(ok.sum())} of {len(ok)} verified"
    ax.set_title(f"{title}: {counts}" if title else counts)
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
    rows = []
    for k, name in enumerate(index.directory):
        parent = int(index.parent[k])
        start = "whole pipeline" if parent < 0 else html.escape(str(index.directory[parent]))
        ok = bool(index.success[k])
        rows.append(f"<tr class='{'ok' if ok else 'failed'}'><td><a href='{html.escape(str(name))}/summary.json'>"
                    f"{html.escape(str(name))}</a></td><td>{', '.join(f'{v:+.2f}' for v in offsets[k])}</td>"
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
<table><tr><th>plan</th><th>offset (deg)</th><th>T (s)</th><th>verification</th><th>attitude error (deg)</th>
<th>started from</th><th>wall (s)</th></tr>
{''.join(rows)}
</table></body></html>
"""
    path = Path(path)
    path.write_text(page, encoding="utf-8")
    return path
