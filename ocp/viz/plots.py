"""The thesis's figure types, written as PNG files (the only module importing matplotlib).

Every plotting function builds a :class:`matplotlib.figure.Figure` directly (no pyplot, so no
GUI backend and no global figure state is ever touched), saves it and returns the file's
:class:`~pathlib.Path`. :func:`save_figure_set` writes the standard set for one
:class:`~ocp.plan.result.Result`.

Units on the axes: time in s, joint angles and Euler angles in deg, joint rates in rad/s,
accelerations in rad/s^2, positions in m.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib import colormaps, patheffects
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure

from ocp.errors import InputError
from ocp.model.geometry import is_planar, joint_positions, link_polylines, stadium, world_capsules
from ocp.model.robot import Robot
from ocp.model.rotations import euler_xyz_from_quat, normalize_quat
from ocp.plan.result import Result
from ocp.problem.limits import Limits
from ocp.check.simulate import eta_series
from ocp.problem.limits import Pointing
from ocp.viz.overlap import overlay

__all__ = ["plot_sweep", "plot_monte_carlo", "plot_eta", "plot_euler", "plot_joints", "plot_rates", "plot_attitude", "plot_strobe",
           "strobe_figure", "joint_path_figure", "plot_robustness", "robustness_figure",
           "plot_joint_path", "save_figure_set"]

DPI = 120
_LIMIT_STYLE = {"linestyle": "--", "linewidth": 1.0, "alpha": 0.8}

EtaSeries = Sequence[tuple[str, np.ndarray, np.ndarray]]
PathSeries = Sequence[tuple[str, np.ndarray]]


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


# Margins (inches) of the time-series figures, laid out once instead of by a layout engine: the
# constrained layout drew each figure twice (once to measure its texts); measured on the standard
# set of planar3-flip, 3.17 s -> 2.12 s of CPU for its seven figures.
_MARGINS_IN = {"left": 0.85, "right": 0.15, "bottom": 0.55, "top": 0.4, "gap": 0.3}


def _series_figure(height: float, panels: int = 1, title_above: bool = False, width: float = 7.0):
    """A ``width`` x ``height`` in figure of ``panels`` stacked axes sharing x, with fixed margins
    (:data:`_MARGINS_IN`; a figure title, ``title_above``, takes 0.15 in more): ``(fig, axes (panels,))``."""
    m = _MARGINS_IN
    fig = Figure(figsize=(width, height))
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0]
    top = m["top"] + (0.15 if title_above else 0.0)
    inner = height - m["bottom"] - top
    fig.subplots_adjust(left=m["left"] / width, right=1.0 - m["right"] / width, bottom=m["bottom"] / height,
                        top=1.0 - top / height, hspace=m["gap"] * panels / max(inner - m["gap"] * (panels - 1), 0.1))
    return fig, axes


def _time(t) -> np.ndarray:
    t = np.asarray(t, float).ravel()
    if t.size < 2:
        raise InputError(f"a time series needs at least 2 samples (got {t.size})")
    return t


def _series(t: np.ndarray, values, name: str, width: int | None = None) -> np.ndarray:
    """``values`` as an (N, k) array on the grid ``t`` (N,)."""
    arr = np.asarray(values, float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != len(t) or (width is not None and arr.shape[1] != width):
        want = f"({len(t)}, {width if width is not None else 'k'})"
        raise InputError(f"{name} must have shape {want} to match t (got {np.shape(values)})")
    return arr


def _position_limits(limits: Limits | np.ndarray | None, j: int) -> np.ndarray | None:
    if limits is None:
        return None
    pos = limits.position if isinstance(limits, Limits) else np.asarray(limits, float)
    pos = np.asarray(pos, float).reshape(-1, 2)
    if pos.shape[0] != j:
        raise InputError(f"position limits must have shape ({j}, 2) (got {pos.shape})")
    return pos


def _rate_limits(values: np.ndarray | None, j: int, name: str) -> np.ndarray | None:
    if values is None:
        return None
    values = np.asarray(values, float).ravel()
    if values.shape != (j,):
        raise InputError(f"{name} limits must have shape ({j},) (got {values.shape})")
    return values


def _limit_lines(ax, bounds: np.ndarray, colours: list, mirror: bool = False) -> None:
    """Dashed lines at finite limits ``bounds`` (j, m): one grey line when all joints share them."""
    bounds = np.asarray(bounds, float).reshape(len(colours), -1)
    if mirror:
        bounds = np.hstack([bounds, -bounds])
    shared = len(bounds) > 1 and np.all(bounds == bounds[0])
    rows = [(bounds[0], "0.4")] if shared or len(bounds) == 1 else list(zip(bounds, colours))
    labelled = False
    for row, colour in rows:
        for value in row:
            if np.isfinite(value):
                label = None if labelled else ("limit" if len(rows) == 1 else "limits (joint colour)")
                ax.axhline(value, color=colour, label=label, **_LIMIT_STYLE)
                labelled = True


def _colours(k: int) -> list:
    cycle = colormaps["tab10"]
    return [cycle(i % 10) for i in range(k)]


def _finish(ax, xlabel: str, ylabel: str, legend: bool = True) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")


def _continuous_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions agree (q and -q are one attitude); w(0) >= 0."""
    q = np.array(quaternion, float)
    if q[0, 0] < 0:
        q[0] *= -1.0
    for k in range(1, len(q)):
        if np.dot(q[k], q[k - 1]) < 0:
            q[k] *= -1.0
    return q


def _rotation_vector(q: np.ndarray) -> np.ndarray:
    """Axis * angle (rad) of sign-continuous quaternions (N, 4); the angle may exceed pi.

    Unlike scipy's ``as_rotvec`` (angle in [0, pi]) this does not jump when a reorientation
    passes through a half turn.
    """
    w, v = q[:, 0], q[:, 1:]
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, w)
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)  # small-angle limit
    return v * scale[:, None]


def _slerp(t: np.ndarray, quaternion: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Attitudes (M, 4) at ``times``: spherical interpolation between the samples around each time."""
    k = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    a, b = normalize_quat(quaternion[k]), normalize_quat(quaternion[k + 1])
    b = b * np.where(np.sum(a * b, axis=1, keepdims=True) < 0, -1.0, 1.0)   # the short way
    u = np.clip((times - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)[:, None]
    dot = np.clip(np.sum(a * b, axis=1, keepdims=True), -1.0, 1.0)
    omega = np.arccos(dot)
    sin = np.sin(omega)
    with np.errstate(invalid="ignore", divide="ignore"):
        wa = np.where(sin > 1e-9, np.sin((1 - u) * omega) / np.where(sin > 1e-9, sin, 1.0), 1 - u)
        wb = np.where(sin > 1e-9, np.sin(u * omega) / np.where(sin > 1e-9, sin, 1.0), u)
    return normalize_quat(wa * a + wb * b)


def _title(ax_or_fig, title: str | None) -> None:
    if title:
        ax_or_fig.suptitle(title) if isinstance(ax_or_fig, Figure) else ax_or_fig.set_title(title)


_DASHED = (0, (4.0, 2.5))


def _overlay_styles(curves: Sequence[np.ndarray], labels: Sequence[str],
                    extent: Sequence[float] | None = None) -> list[tuple[str, dict]]:
    """``(label, line keywords)`` per overlaid curve: one that a later curve would hide
    (:func:`ocp.viz.overlap.hidden_under`) is drawn wide and says so in its label, the one on top
    dashed, so that both show where they coincide."""
    styles = []
    for label, depth, dashed in overlay(curves, labels, extent):
        style: dict = {"linewidth": 1.5 + 2.2 * depth}
        if depth:
            style.update(alpha=0.55, solid_capstyle="butt")
        if dashed:
            style.update(linestyle=_DASHED)
        styles.append((label, style))
    return styles


# --------------------------------------------------------------------------------------------
# time series
# --------------------------------------------------------------------------------------------

def plot_eta(series: EtaSeries, path: str | Path, title: str | None = None) -> Path:
    """The thesis's potential eta (eq. 2.4) against time, several series overlaid.

    Parameters
    ----------
    series : sequence of (str, ndarray (N,), ndarray (N,))
        ``(label, t, eta)`` per method; each series has its own time grid.
    path : str or Path
        PNG file to write.
    title : str, optional

    Returns
    -------
    Path
    """
    if not series:
        raise InputError("plot_eta needs at least one (label, t, eta) series")
    fig, (ax,) = _series_figure(4.0)
    curves = []
    for label, t, eta in series:
        t = _time(t)
        curves.append(np.column_stack([t, _series(t, eta, f"eta of {label!r}", 1)[:, 0]]))
    for curve, (label, style) in zip(curves, _overlay_styles(curves, [s[0] for s in series])):
        ax.plot(curve[:, 0], curve[:, 1], label=label, **style)
    _finish(ax, "time (s)", r"$\eta$ (-)", legend=len(series) > 1 or bool(series[0][0]))
    _title(ax, title or r"Potential $\eta$")
    return _save(fig, path)


def plot_euler(t, euler_xyz, path: str | Path, title: str | None = None) -> Path:
    """Euler XYZ angles ``phi, rho, psi`` of link 1 (deg) against time.

    Parameters
    ----------
    t : array_like, shape (N,)
    euler_xyz : array_like, shape (N, 3)
        ``[phi, rho, psi]`` in rad (unwrapped, as :class:`ocp.check.simulate.Simulation` gives them).
    path : str or Path
    title : str, optional

    Returns
    -------
    Path
    """
    t = _time(t)
    angles = np.degrees(_series(t, euler_xyz, "euler_xyz", 3))
    fig, (ax,) = _series_figure(4.0)
    for k, name in enumerate((r"$\phi$ (about x)", r"$\rho$ (about y)", r"$\psi$ (about z)")):
        ax.plot(t, angles[:, k], label=name)
    _finish(ax, "time (s)", "angle (deg)")
    _title(ax, title or "Base attitude, Euler XYZ angles")
    return _save(fig, path)


def plot_joints(t, theta, path: str | Path, limits: Limits | np.ndarray | None = None,
                title: str | None = None) -> Path:
    """Joint angles (deg) against time, finite position limits as dashed lines.

    Parameters
    ----------
    t : array_like, shape (N,)
    theta : array_like, shape (N, j)
        Joint angles in rad.
    path : str or Path
    limits : Limits or array_like of shape (j, 2), optional
        Position limits in rad (``+-inf`` when free; only finite ones are drawn).
    title : str, optional

    Returns
    -------
    Path
    """
    t = _time(t)
    theta = _series(t, theta, "theta")
    j = theta.shape[1]
    pos = _position_limits(limits, j)
    fig, (ax,) = _series_figure(4.0)
    for i, colour in enumerate(_colours(j)):
        ax.plot(t, np.degrees(theta[:, i]), color=colour, label=rf"$\theta_{{{i + 1}}}$")
    if pos is not None:
        _limit_lines(ax, np.degrees(pos), _colours(j))
    _finish(ax, "time (s)", "joint angle (deg)")
    _title(ax, title or "Joint angles")
    return _save(fig, path)


def plot_rates(t, dtheta, path: str | Path, limits: Limits | None = None, ddtheta=None,
               title: str | None = None) -> Path:
    """Joint rates against time (speed limits dashed), and accelerations when given.

    Parameters
    ----------
    t : array_like, shape (N,)
    dtheta : array_like, shape (N, j)
        Joint rates, rad/s.
    path : str or Path
    limits : Limits, optional
        Finite ``velocity`` (and ``acceleration``) limits are drawn as dashed lines at +-limit.
    ddtheta : array_like, shape (N, j), optional
        Joint accelerations, rad/s^2, drawn in a second panel.
    title : str, optional

    Returns
    -------
    Path
    """
    t = _time(t)
    dtheta = _series(t, dtheta, "dtheta")
    j = dtheta.shape[1]
    panels = [(dtheta, None if limits is None else _rate_limits(limits.velocity, j, "velocity"),
               r"$\dot\theta$", "joint rate (rad/s)")]
    if ddtheta is not None:
        panels.append((_series(t, ddtheta, "ddtheta", j),
                       None if limits is None else _rate_limits(limits.acceleration, j, "acceleration"),
                       r"$\ddot\theta$", "joint acceleration (rad/s$^2$)"))
    fig, axes = _series_figure(3.2 * len(panels) + 0.6, len(panels), title_above=True)
    for ax, (values, bound, symbol, ylabel) in zip(axes, panels):
        for i, colour in enumerate(_colours(j)):
            ax.plot(t, values[:, i], color=colour, label=rf"{symbol}$_{{{i + 1}}}$")
        if bound is not None:
            _limit_lines(ax, bound, _colours(j), mirror=True)
        _finish(ax, "time (s)" if ax is axes[-1] else "", ylabel)
    _title(fig, title or "Joint rates")
    return _save(fig, path)


def plot_attitude(t, quaternion, path: str | Path, title: str | None = None) -> Path:
    """Quaternion components and the axis-angle rotation vector (deg) of link 1 against time.

    Quaternions are made sign-continuous (``w >= 0`` at the start), and the rotation vector is
    taken from them, so neither jumps when the attitude passes a half turn.

    Parameters
    ----------
    t : array_like, shape (N,)
    quaternion : array_like, shape (N, 4)
        Unit quaternions, scalar first ``[w, x, y, z]``.
    path : str or Path
    title : str, optional

    Returns
    -------
    Path
    """
    t = _time(t)
    q = _continuous_quaternion(_series(t, quaternion, "quaternion", 4))
    rotvec = np.degrees(_rotation_vector(q))
    fig, (ax_q, ax_v) = _series_figure(6.6, 2, title_above=True)
    for k, name in enumerate("wxyz"):
        ax_q.plot(t, q[:, k], label=f"$q_{name}$")
    _finish(ax_q, "", "quaternion component (-)")
    for k, name in enumerate("xyz"):
        ax_v.plot(t, rotvec[:, k], label=rf"$\varphi\, e_{name}$")
    ax_v.plot(t, np.linalg.norm(rotvec, axis=1), color="k", linestyle=":", label=r"$\varphi$ (angle)")
    _finish(ax_v, "time (s)", "rotation vector (deg)")
    _title(fig, title or "Base attitude")
    return _save(fig, path)


def plot_joint_path(series: PathSeries, path: str | Path, title: str | None = None,
                    curvature: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                    region: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> Path:
    """Joint paths in the ``theta1``-``theta2`` plane (deg), for 2-joint robots.

    Parameters
    ----------
    series : sequence of (str, ndarray (N, 2))
        ``(label, theta)`` per method, joint angles in rad. Each path's start is a dot, its
        end a cross; a "path" that stays in one place (a shape) is one dot. A path that another
        drawn after it would hide is drawn wide under it, the other dashed (the legend says so).
    path : str or Path
    title : str, optional
    curvature : (theta1 (P,), theta2 (Q,), F (P, Q)), optional
        The connection's curvature (:func:`ocp.solver.bound.curvature_grid`, rad per rad^2) drawn as a
        heat map behind the paths (red turns the body positively about the axis for a
        counter-clockwise loop, blue negatively): loops enclose where it is strongest.
    region : (theta1 (P,), theta2 (Q,), w (P, Q)), optional
        A winding-number field (the certified bound's optimal one) drawn as a dashed contour at half
        its largest value: where the bound's optimal loop runs (in the legend).

    Returns
    -------
    Path
    """
    return _save(joint_path_figure(series, title, curvature, region), path)


def joint_path_figure(series: PathSeries, title: str | None = None,
                      curvature: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                      region: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> Figure:
    """The :class:`~matplotlib.figure.Figure` of :func:`plot_joint_path` (same arguments, no file)."""
    if not series:
        raise InputError("plot_joint_path needs at least one (label, theta) series")
    fig = Figure(figsize=(6.2 if curvature is not None else 5.5, 5.5), layout="constrained")
    ax = fig.add_subplot()
    if curvature is not None:
        t1, t2, values = curvature
        scale = float(np.max(np.abs(values))) or 1.0
        mesh = ax.pcolormesh(np.degrees(t1), np.degrees(t2), np.asarray(values).T, cmap="RdBu_r",
                             vmin=-scale, vmax=scale, shading="auto", rasterized=True)
        fig.colorbar(mesh, ax=ax, shrink=0.8, label="curvature F (rad / rad$^2$)")
    if region is not None:
        r1, r2, w = region
        level = 0.5 * float(np.max(np.abs(w))) if np.any(w) else 0.5
        ax.contour(np.degrees(r1), np.degrees(r2), np.abs(np.asarray(w)).T, levels=[level], colors="k",
                   linestyles="--", linewidths=1.0)
        ax.plot([], [], color="k", linestyle="--", linewidth=1.0, label="certified bound's optimal loop")
    paths = []
    for label, theta in series:
        theta = np.degrees(np.asarray(theta, float))
        if theta.ndim != 2 or theta.shape[1] != 2:
            raise InputError(f"joint path {label!r} must have shape (N, 2) (got {theta.shape}); "
                             "the theta1-theta2 plane needs a 2-joint robot")
        paths.append(theta)
    box = np.ptp(np.vstack(paths), axis=0)
    styles = _overlay_styles(paths, [s[0] for s in series], extent=[box.max()] * 2)   # equal aspect
    for (name, _), theta, (label, style), colour in zip(series, paths, styles, _colours(len(series))):
        if not np.any(np.ptp(theta, axis=0)):   # a shape, not a path: one marker, as the legend shows it
            ax.plot(*theta[0], "o", color=colour, markersize=8, markeredgecolor="k", label=name)
            continue
        ax.plot(theta[:, 0], theta[:, 1], color="k" if curvature is not None and len(series) == 1 else colour,
                label=label, **style)
        ax.plot(*theta[0], "o", color=colour)
        ax.plot(*theta[-1], "x", color=colour, markersize=8)
    if any(np.any(np.ptp(theta, axis=0)) for theta in paths):
        ax.plot([], [], "o", color="0.4", label="start")
        ax.plot([], [], "x", color="0.4", markersize=8, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    _finish(ax, r"$\theta_1$ (deg)", r"$\theta_2$ (deg)")
    _title(ax, title or "Joint paths")
    fig.draw_without_rendering()   # the equal aspect widens the limits as it draws: lay out again with their ticks
    return fig


# --------------------------------------------------------------------------------------------
# stroboscopic drawing
# --------------------------------------------------------------------------------------------

def _strobe_samples(t: np.ndarray, quaternion: np.ndarray, theta: np.ndarray,
                    n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evenly spaced times over ``t`` with the attitude (slerp) and joints (linear) there."""
    times = np.linspace(t[0], t[-1], n_frames)
    q = _slerp(t, quaternion, times)
    th = np.column_stack([np.interp(times, t, theta[:, i]) for i in range(theta.shape[1])])
    return times, q, th


def plot_strobe(robot: Robot, t, quaternion, theta, path: str | Path, n_frames: int = 10,
                title: str | None = None) -> Path:
    """Stroboscopic drawing of the robot in the world frame, about the system CM.

    At ``n_frames`` evenly spaced times (attitude slerped, joints interpolated between
    samples) every link is drawn by :func:`link_polylines`, lighter early and darker late;
    the first and last frames are drawn thicker, opaque and outlined, the first one dashed and
    on top of all (so that a motion ending where it started still shows its start pose), each
    named at link 1's free end; link 1 has its own colour so that its rotation is visible.
    Joints are dots, the system CM a cross; links with capsules have their outlines shaded (each
    capsule's orthographic projection). A planar robot (all joint axes along z) is drawn in top
    view (x-y); otherwise in two panels, x-y and x-z.

    Parameters
    ----------
    robot : Robot
    t : array_like, shape (N,)
    quaternion : array_like, shape (N, 4)
        Attitude of link 1, scalar first.
    theta : array_like, shape (N, j)
        Joint angles, rad.
    path : str or Path
    n_frames : int
        Number of drawn configurations (>= 2), first and last included.
    title : str, optional

    Returns
    -------
    Path
    """
    return _save(strobe_figure(robot, t, quaternion, theta, n_frames, title), path)


def strobe_figure(robot: Robot, t, quaternion, theta, n_frames: int = 10, title: str | None = None) -> Figure:
    """The :class:`~matplotlib.figure.Figure` of :func:`plot_strobe` (same arguments, no file); each frame's
    link lines carry the gid ``frame K link I``."""
    t = _time(t)
    quaternion = _series(t, quaternion, "quaternion", 4)
    theta = _series(t, theta, "theta", robot.n_joints)
    if int(n_frames) < 2:
        raise InputError(f"n_frames must be >= 2 (got {n_frames})")
    times, q, th = _strobe_samples(t, quaternion, theta, int(n_frames))
    frames = [link_polylines(robot, q[k], th[k]) for k in range(len(times))]
    joint_points = [joint_positions(robot, q[k], th[k]) for k in range(len(times))]
    capsules = [world_capsules(robot, q[k], th[k]) for k in range(len(times))]

    views = [(0, 1, "x (m)", "y (m)")] if is_planar(robot) else \
        [(0, 1, "x (m)", "y (m)"), (0, 2, "x (m)", "z (m)")]
    fig = Figure(figsize=(6.5 * len(views) + 1.0, 6.0), layout="constrained")
    axes = fig.subplots(1, len(views), squeeze=False)[0]
    base_map = _faded(colormaps["Reds"])    # link 1
    body_map = _faded(colormaps["Blues"])   # the other links and the joints
    span = max(t[-1] - t[0], 1e-300)
    last = len(times) - 1
    # the first frame is drawn last, dashed: a motion that ends where it started (a turn in place,
    # a closed joint loop) would otherwise hide its start pose under the last frame
    order = list(range(1, last + 1)) + [0]
    for ax, (a, b, xlabel, ylabel) in zip(axes, views):
        for k in order:
            time, lines = times[k], frames[k]
            edge, start = k in (0, last), k == 0
            width, alpha, z = ((2.0, 1.0, 4) if start else (2.6, 1.0, 3)) if edge else (1.2, 0.6, 2)
            level = (time - t[0]) / span
            for i, pts in enumerate(lines):
                colour = (base_map if i == 0 else body_map)(level)
                lw = width + (0.8 if i == 0 else 0.0)
                outline = [patheffects.withStroke(linewidth=lw + 1.6, foreground="0.15")] if edge else None
                ax.plot(pts[:, a], pts[:, b], color=colour, linewidth=lw, alpha=alpha, zorder=z,
                        linestyle=(0, (3.0, 1.6)) if start else "-", solid_capstyle="round", dash_capstyle="butt",
                        path_effects=outline, gid=f"frame {k} link {i}")
            joints = joint_points[k]
            for i, p0, p1, radius in capsules[k]:  # the collision geometry, as its outline in this view
                ring = stadium(p0[[a, b]], p1[[a, b]], radius)
                colour = (base_map if i == 0 else body_map)(level)
                ax.fill(ring[:, 0], ring[:, 1], color=colour, alpha=0.18 if edge else 0.06, linewidth=0, zorder=1)
                if edge:
                    ax.plot(ring[:, 0], ring[:, 1], "--" if start else "-", color=colour, linewidth=0.6, alpha=0.7,
                            zorder=1)
            ax.plot(joints[:, a], joints[:, b], "o", color="w" if start else body_map(level),
                    markersize=5 if edge else 3, markeredgecolor="k" if edge else "none", markeredgewidth=0.6,
                    alpha=alpha, zorder=z + 1)
        tips = [frames[0][0][0][[a, b]], frames[last][0][0][[a, b]]]   # link 1's free end
        reach = max(float(np.max(np.abs(np.vstack([np.vstack(f) for f in frames])[:, [a, b]]))), 1e-300)
        same = np.linalg.norm(tips[0] - tips[1]) < 0.05 * reach
        for tip, word in ([(tips[0], "start = end")] if same else list(zip(tips, ("start", "end")))):
            away = tip / (np.linalg.norm(tip) or 1.0)   # outwards, away from the CM
            ax.annotate(word, tip, xytext=(8 * away[0], 8 * away[1]), textcoords="offset points",
                        ha="left" if away[0] >= 0 else "right", va="bottom" if away[1] > 0.5 else
                        "top" if away[1] < -0.5 else "center", fontsize=8, color="0.15", zorder=6)
            ax.update_datalim([tip + 0.25 * reach * away])   # room for the word inside the axes
        ax.plot(0.0, 0.0, "k+", markersize=10, zorder=5, label="system CM")
        first = ax is axes[0]
        if first:  # legend proxies, on the first panel only
            ax.plot([], [], "-", color=base_map(0.8), linewidth=3, label="link 1")
            ax.plot([], [], "-", color=body_map(0.8), linewidth=2, label="links 2..n, joints")
            ax.plot([], [], color=base_map(0.0), linewidth=2.8, linestyle=(0, (3.0, 1.6)), dash_capstyle="butt",
                    label=f"start, t = {t[0]:.3g} s (dashed, on top)",
                    path_effects=[patheffects.withStroke(linewidth=4.4, foreground="0.15")])
            ax.plot([], [], "-", color=base_map(1.0), linewidth=3.4, label=f"end, t = {t[-1]:.3g} s (outlined)",
                    path_effects=[patheffects.withStroke(linewidth=5.0, foreground="0.15")])
        ax.set_aspect("equal", adjustable="datalim")
        _finish(ax, xlabel, ylabel, legend=first)
    fig.colorbar(ScalarMappable(norm=Normalize(t[0], t[-1]), cmap=body_map), ax=list(axes),
                 label="time (s)", shrink=0.8)
    _title(fig, title or f"Stroboscopic view, {len(times)} frames over {t[-1] - t[0]:.3g} s")
    return fig


def _faded(cmap, lo: float = 0.3) -> ListedColormap:
    """The upper part of a sequential colour map: light (early) to dark (late), never white."""
    return ListedColormap(cmap(np.linspace(lo, 1.0, 256)))


# --------------------------------------------------------------------------------------------
# the standard set
# --------------------------------------------------------------------------------------------

def _on_grid(t_from: np.ndarray, values: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    if len(t_from) == len(t_to) and np.allclose(t_from, t_to, rtol=0, atol=1e-12):
        return values
    return np.column_stack([np.interp(t_to, t_from, values[:, i]) for i in range(values.shape[1])])


def save_figure_set(result: Result, out_dir: str | Path, pointing: Pointing | None = None) -> list[Path]:
    """Write the standard figures of one result into ``out_dir`` and return their paths.

    Files: ``eta.png`` (when an eta series is available: the re-simulation's, the method's
    own, or computed from ``pointing``), ``euler.png``, ``joints.png``, ``rates.png``,
    ``attitude.png``, ``strobe.png``. The attitude and joint motion come from the
    verification's independent re-simulation when present, else from the result's own arrays
    (the title says which).

    Parameters
    ----------
    result : Result
    out_dir : str or Path
        Created if missing.
    pointing : Pointing, optional
        Pointing vectors to compute eta with when neither the result nor its verification
        carries an eta series.

    Returns
    -------
    list of Path
        The files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = result.verification.simulation if result.verification is not None else None
    if sim is not None:
        t, quaternion, theta, dtheta = sim.t, sim.quaternion, sim.theta, sim.dtheta
        euler = sim.euler_xyz
        source = "re-simulated"
    else:
        t, quaternion, theta, dtheta = result.t, result.quaternion, result.theta, result.dtheta
        euler = euler_xyz_from_quat(quaternion)
        source = "as planned"
    t = np.asarray(t, float)
    ddtheta = _on_grid(np.asarray(result.t, float), np.asarray(result.ddtheta, float), t)
    name = f"{result.method} on {result.robot.name}"
    written: list[Path] = []

    eta_lines: list[tuple[str, np.ndarray, np.ndarray]] = []
    if result.eta is not None:
        eta_lines.append((f"{result.method} (planned)", result.t, result.eta))
    if sim is not None and sim.eta is not None:
        eta_lines.append(("re-simulation", sim.t, sim.eta))
    if not eta_lines and pointing is not None:
        eta_lines.append((f"{result.method} ({source})", t, eta_series(result.robot, quaternion, theta, pointing)))
    if eta_lines:
        written.append(plot_eta(eta_lines, out / "eta.png", title=rf"Potential $\eta$: {name}"))
    written.append(plot_euler(t, euler, out / "euler.png", title=f"Euler XYZ angles ({source}): {name}"))
    written.append(plot_joints(t, theta, out / "joints.png", limits=result.limits,
                               title=f"Joint angles: {name}"))
    written.append(plot_rates(t, dtheta, out / "rates.png", limits=result.limits, ddtheta=ddtheta,
                              title=f"Joint rates and accelerations: {name}"))
    written.append(plot_attitude(t, quaternion, out / "attitude.png", title=f"Base attitude ({source}): {name}"))
    written.append(plot_strobe(result.robot, t, quaternion, theta, out / "strobe.png",
                               title=f"Stroboscopic view ({source}): {name}"))
    return written


def plot_sweep(sweep, path: str | Path) -> Path:
    """One study sweep (:class:`ocp.tools.studies.Sweep`): each plotted series against ``x``, references dashed."""
    png_path = Path(path)
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    for name in sweep.plotted:
        ax.plot(sweep.x, sweep.series[name], marker="o", markersize=4, label=name)
    for k, (label, value) in enumerate(sweep.references.items()):
        ax.axhline(value, color=f"C{len(sweep.plotted) + k}", linestyle="--", linewidth=1.0,
                   label=f"{label} {value:.4g}")
    ax.set_xlabel(sweep.x_label)
    ax.set_ylabel(sweep.y_label)
    ax.set_title(sweep.title, fontsize=10)
    ax.grid(True, alpha=0.3)
    if len(sweep.plotted) > 1 or sweep.references:
        ax.legend(fontsize=8)
    fig.savefig(png_path, dpi=DPI)
    return png_path


def plot_fall(sweep, path: str | Path) -> Path:
    """A drop-height sweep (:class:`ocp.tools.falls.FallSweep`): the attitude error at touchdown against the
    height (log scale), the heights that make it filled, the tolerance dashed and the least height that makes
    it (the time-optimal plan's fall) a vertical line."""
    png_path = Path(path)
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    heights = np.array([p.height_m for p in sweep.points])
    errors = np.array([p.attitude_error_deg for p in sweep.points])
    made = np.array([p.made for p in sweep.points], bool)
    floor = 1e-6   # a plan that ends on the target: drawn on the axis's floor
    shown = np.where(np.isfinite(errors), np.maximum(errors, floor), np.nan)
    ax.plot(heights, shown, color="C0", linewidth=1.0)
    ax.plot(heights[~made], shown[~made], "o", color="C3", markersize=5, label="misses at touchdown")
    ax.plot(heights[made], shown[made], "o", color="C2", markersize=5, label="makes it")
    ax.axhline(sweep.tolerance_deg, color="0.4", linestyle="--", linewidth=1.0,
               label=f"tolerance {sweep.tolerance_deg:g} deg")
    if sweep.min_drop_height_m is not None:
        ax.axvline(sweep.min_drop_height_m, color="k", linewidth=1.0,
                   label=f"least height {sweep.min_drop_height_m:.4g} m ({sweep.min_deadline_s:.4g} s)")
    ax.set_yscale("log")
    ax.set_xlabel("drop height (m)")
    ax.set_ylabel("attitude error at touchdown (deg)")
    ax.set_title(f"{sweep.scenario}: drop heights at {sweep.gravity:g} m/s^2", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(png_path, dpi=DPI)
    return png_path


def plot_monte_carlo(mc, path: str | Path) -> Path:
    """Box and strip plot of a Monte-Carlo study (:class:`ocp.tools.studies.MonteCarlo`), nominal errors marked."""
    png_path = Path(path)
    methods = list(mc.errors)
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.add_subplot()
    data = [mc.errors[name] for name in methods]
    ax.boxplot(data, positions=range(1, len(methods) + 1), widths=0.5, showfliers=False)
    jitter = np.random.default_rng(0)  # fixed: the figure is reproducible
    for k, values in enumerate(data, start=1):
        ax.plot(k + jitter.uniform(-0.12, 0.12, len(values)), values, "o", color=f"C{k - 1}", alpha=0.6,
                markersize=4)
    ax.plot(range(1, len(methods) + 1), [mc.nominal[name] for name in methods], "D", color="k",
            markersize=6, label="nominal robot")
    ax.set_xticks(range(1, len(methods) + 1), methods)
    values = np.concatenate(data + [np.array(list(mc.nominal.values()))])
    positive = values[values > 0]
    if positive.size and positive.max() / positive.min() > 100:
        ax.set_yscale("log")
    ax.set_ylabel("final attitude error (deg)")
    ax.set_title(f"Open-loop replay on robots with \u00b1{100 * mc.relative_error:g} % mass/inertia errors "
                 f"({len(data[0])} samples, seed {mc.seed})", fontsize=10)
    ax.grid(True, alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.savefig(png_path, dpi=DPI)
    return png_path


def plot_scaling(study, path: str | Path, target: tuple[int, float] | None = None) -> Path:
    """Log-log figure of a scaling study (:class:`ocp.tools.scaling.ScalingStudy`), two panels.

    Left: solve time and time per iteration against the mesh intervals ``N``, with a slope-1
    reference through the first solve time. Right: wall and solve time against the number of
    links, with the wall-time target ``(links, seconds)`` dashed when given. Fitted slopes are
    in the legends; failed points (left out of the fits) are drawn as crosses.
    """
    png_path = Path(path)
    panels = [(name, points) for name, points in (("intervals", study.intervals), ("links", study.links)) if points]
    fig = Figure(figsize=(6 * len(panels), 4.5), layout="constrained")
    slopes = {f.name: f.slope for f in study.fits}

    def label(text: str, fit: str) -> str:
        slope = slopes.get(fit, float("nan"))
        return text if not np.isfinite(slope) else f"{text} (slope {slope:.2f})"

    def series(ax, points, value, text: str, fit: str, marker: str, colour: str) -> None:
        ok = [(p.x, value(p)) for p in points if p.usable and np.isfinite(value(p)) and value(p) > 0]
        bad = [(p.x, value(p)) for p in points if not p.usable and np.isfinite(value(p)) and value(p) > 0]
        if ok:
            ax.plot(*zip(*ok), marker=marker, color=colour, label=label(text, fit))
        if bad:
            ax.plot(*zip(*bad), "x", color=colour, markersize=9, mew=2, label=f"{text}: failed (not fitted)")

    for k, (name, points) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        xs = sorted({p.x for p in points})
        if name == "intervals":
            series(ax, points, lambda p: p.solve_s, "solve time", "solve time vs N", "o", "C0")
            series(ax, points, lambda p: p.s_per_iteration, "time per iteration", "time per iteration vs N", "s", "C1")
            first = next((p for p in points if p.usable and p.solve_s > 0), None)
            if first is not None:
                ref = np.array([xs[0], xs[-1]], float)
                ax.plot(ref, first.solve_s * ref / first.x, "--", color="0.5", linewidth=1.0, label="slope 1")
            ax.set_xlabel("mesh intervals N")
            ax.set_title(f"{points[0].problem}: one IPOPT run per N, same warm start", fontsize=10)
        else:
            series(ax, points, lambda p: p.wall_s, "wall time", "wall time vs links", "o", "C2")
            series(ax, points, lambda p: p.solve_s, "solve time", "solve time vs links", "s", "C3")
            if target is not None:
                ax.axhline(target[1], color="0.5", linestyle="--", linewidth=1.0,
                           label=f"target: {target[0]} links in {target[1]:g} s")
            ax.set_xlabel("links")
            ax.set_title(f"random 3D chains (seed {study.config.seed}), {study.config.turn_deg:g} deg turn, "
                         "default solve", fontsize=10)
        ax.set_xticks(xs, [str(x) for x in xs])
        ax.tick_params(axis="x", which="minor", labelbottom=False)
        ax.set_ylabel("time (s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(png_path, dpi=DPI)
    return png_path


def plot_optimality(rows: list[dict], path: str | Path) -> Path:
    """Per scenario: the default and multi-start durations against the lower bounds (bars, seconds).

    ``rows`` as :func:`ocp.tools.optimality.run_optimality` returns them. Durations are normalised by
    the best bound, so every scenario reads on one axis: 1 is the bound, the bar's excess the gap.
    """
    fig = Figure(figsize=(1.6 * len(rows) + 3.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    x = np.arange(len(rows))
    width = 0.2
    series = [("default plan", "default T s", "C0"), ("multi-start plan", "multi-start T s", "C2"),
              ("gait estimate", "gait estimate s", "C1"), ("certified bound", "certified bound s", "k")]
    for k, (label, key, colour) in enumerate(series):
        values = np.array([r[key] / r["best bound s"] for r in rows], float)
        ax.bar(x + (k - 1.5) * width, np.nan_to_num(values, nan=0.0), width, label=label, color=colour,
               alpha=0.85 if k < 2 else 0.6)
        for xi, (v, r) in enumerate(zip(values, rows)):
            if np.isfinite(v):
                ax.text(xi + (k - 1.5) * width, v + 0.01, f"{r[key]:.3g}", ha="center", va="bottom", fontsize=6,
                        rotation=90)
    ax.axhline(1.0, color="0.4", linewidth=0.8, linestyle="--")
    ax.set_xticks(x, [r["scenario"] for r in rows], rotation=15, ha="right", fontsize=8)
    ax.set_ylabel("duration / best lower bound")
    ax.set_ylim(0.0, max(1.4, max(r["default T s"] / r["best bound s"] for r in rows) * 1.15))
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=4)   # below: clear of the bars
    _title(ax, "Plans against lower bounds (seconds on the bars)")
    return _save(fig, path)


def plot_tracking(run, path: str | Path, title: str | None = None) -> Path:
    """Planned against executed motion of a closed-loop run (:class:`ocp.execute.track.TrackResult`), three panels.

    Top: joint angles, the original plan dashed, the executed motion solid. Middle: how far the
    executed attitude is from the planned one, open loop (the same plant on the original plan)
    and closed loop (against the plan being followed, re-plans included); the legend gives each
    final error to the target. Bottom: each re-plan's time against the re-plan period (crosses: the
    plan was kept, :mod:`ocp.execute.track`).
    """
    from ocp.model.rotations import attitude_error_deg

    png_path = Path(path)
    fig = Figure(figsize=(8, 8.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t = run.t
    colours = _colours(run.theta.shape[1])
    planned = run.planned
    for k, colour in enumerate(colours):
        axes[0].plot(planned.t, planned.theta[:, k], "--", color=colour, linewidth=1.0)
        axes[0].plot(t, run.theta[:, k], "-", color=colour, linewidth=1.2, label=f"joint {k + 1}")
    axes[0].plot([], [], "k--", linewidth=1.0, label="planned")
    _finish(axes[0], "", "angle (rad)")
    # executed against planned attitude: open loop against the original plan, closed loop against
    # the plan it was following at the time (the original spliced with every re-plan)
    followed = run.executed_plan
    t_plan = t[:len(run.open_loop_quaternion)]
    series = ((t_plan, run.open_loop_quaternion, planned.attitude_at(t_plan),
               f"open loop, off the plan (ends {run.open_loop_error_deg:.3g} deg from the target)", "C3"),
              (t, run.quaternion, followed.attitude_at(t),
               f"closed loop, off the plan followed (ends {run.final_error_deg:.3g} deg from the target)", "C0"))
    for times, quats, reference, label, colour in series:
        gap = np.maximum(attitude_error_deg(quats, reference), 1e-9)
        axes[1].plot(times, gap, "-", color=colour, label=label)
    for k, corr in enumerate(getattr(run, "corrections", [])):
        for ax in axes:
            ax.axvline(corr["start_s"], color="0.6", linestyle=":", linewidth=1.0,
                       label="correction" if k == 0 and ax is axes[1] else None)
    axes[1].set_yscale("log")
    _finish(axes[1], "", "attitude off the plan (deg)")
    if run.replans:
        times = np.array([r["time_s"] for r in run.replans])
        ms = np.array([1000 * r["replan_s"] for r in run.replans])
        ok = np.array([not r["kept_plan"] for r in run.replans], bool)
        axes[2].plot(times[ok], ms[ok], "o", color="C0", label="re-plan time")
        if np.any(~ok):
            axes[2].plot(times[~ok], ms[~ok], "x", color="C3", markersize=8, label="plan kept (failed or worse)")
        if run.settings.replan_hz > 0:
            axes[2].axhline(1000 / run.settings.replan_hz, color="0.5", linestyle="--", linewidth=1.0,
                            label=f"re-plan period ({run.settings.replan_hz:g} Hz)")
        _finish(axes[2], "time (s)", "re-plan time (ms)")
    else:
        axes[2].text(0.5, 0.5, "open loop: no re-plans", ha="center", va="center", transform=axes[2].transAxes)
        _finish(axes[2], "time (s)", "re-plan time (ms)", legend=False)
    _title(fig, title)
    return _save(fig, png_path)


def plot_robustness(study, path: str | Path) -> Path:
    """Final attitude errors open against closed loop (:class:`ocp.tools.studies.Robustness`): box and strip
    plot on a log scale, and beside it the closed loop's re-plan times (an open-loop study has none: one
    panel, and its title says so)."""
    return _save(robustness_figure(study), path)


def robustness_figure(study) -> Figure:
    """The :class:`~matplotlib.figure.Figure` of :func:`plot_robustness` (no file)."""
    loops = list(study.errors)
    times = study.replan_times_s
    if times.size:
        fig = Figure(figsize=(9, 4.5), layout="constrained")
        ax, bx = fig.subplots(1, 2, width_ratios=[2, 1])
    else:
        fig = Figure(figsize=(3.0 + 1.6 * len(loops), 4.5), layout="constrained")
        ax, bx = fig.add_subplot(), None
    data = [np.maximum(study.errors[loop], 1e-6) for loop in loops]
    ax.boxplot(data, positions=range(1, len(loops) + 1), widths=0.5, showfliers=False)
    jitter = np.random.default_rng(0)  # fixed: the figure is reproducible
    for k, values in enumerate(data, start=1):
        ax.plot(k + jitter.uniform(-0.12, 0.12, len(values)), values, "o", color=f"C{k - 1}", alpha=0.6, markersize=4)
        ax.annotate(f"median {np.median(values):.3g}\np90 {np.percentile(values, 90):.3g}", (k + 0.28, np.median(values)),
                    fontsize=8, va="center")
    ax.set_xticks(range(1, len(loops) + 1), loops)
    if len(loops) == 1:
        ax.set_xlim(0.4, 1.9)   # one box: not across the whole panel, and room for its note
    ax.set_yscale("log")
    ax.set_ylabel("final attitude error (deg)")
    st = study.settings
    if times.size:
        ax.set_title(f"{study.scenario}: \u00b1{100 * st['relative_error']:g} % mass/inertia, CM "
                     f"{100 * st['cm_error']:g} % of link size; delay {1000 * st['delay_s']:g} ms, noise "
                     f"{st['noise_deg']:g} deg; {st['samples']} samples", fontsize=9)
    else:
        ax.set_title(f"{study.scenario}, open loop only (no re-plans):\n\u00b1{100 * st['relative_error']:g} % "
                     f"mass/inertia, CM {100 * st['cm_error']:g} % of link size; {st['samples']} samples", fontsize=9)
    ax.grid(True, alpha=0.3, axis="y")
    if bx is not None:
        bx.hist(1000 * times, bins=30, color="C1", alpha=0.8)
        bx.axvline(1000 * np.median(times), color="k", linewidth=1.0, label=f"median {1000 * np.median(times):.0f} ms")
        if st["replan_hz"] > 0:
            bx.axvline(1000 / st["replan_hz"], color="0.5", linestyle="--", linewidth=1.0,
                       label=f"period ({st['replan_hz']:g} Hz)")
        bx.set_xlabel("re-plan time (ms)")
        bx.set_ylabel("re-plans")
        bx.legend(fontsize=8)
    return fig
