"""``reorient animate``: a movie of the re-simulated motion (GIF through Pillow, MP4 through ffmpeg).

Each frame draws, in an orthographic view (``top`` looks down the world z axis, ``side`` along
y, ``iso`` from azimuth -60 deg and elevation 30 deg), the links (their capsules when the robot
has them, else the segments of :func:`ocp.model.geometry.link_polylines`; the reference body in
red) and the reference body's axes (outlined dark in white, so that the red x axis shows along
the red body), over a faint world grid at a round spacing with a scale bar; beside them an
attitude dial (the reference body's axis most across the turn, as a unit vector in the same
view, with its trail so far and the target's direction dashed); in the frame the time, the
attitude error to the target and one bar per joint with its rate over its speed limit.

Frame ``k`` of ``F = round(T * fps)`` shows the motion at ``t_k = k T / (F - 1)`` and lasts
``1 / fps`` s, so the movie lasts ``T`` to within half a frame. GIF stores frame durations in
hundredths of a second: the durations are rounded cumulatively so that the total still matches.

The drawn coordinates are :attr:`AnimationScene.drawn` (the projected world points of the
frame geometry) so that tests check the geometry, not the pixels. matplotlib and PIL are
imported inside the functions that use them.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Literal

import numpy as np

from ocp.errors import InputError, ReorientError
from ocp.model.geometry import is_planar
from ocp.model.rotations import quat_to_matrix
from ocp.plan.plan import Plan
from ocp.viz.frames import FrameGeometry, Motion, frame_geometry, frame_times, resimulate, trail_axis

__all__ = ["VIEWS", "AnimationSettings", "AnimationScene", "AnimationReport", "view_basis", "gif_durations_ms",
           "find_ffmpeg", "animate_plan", "default_view", "nice_length"]

View = Literal["top", "side", "iso"]
VIEWS: tuple[str, ...] = ("top", "side", "iso")
BODY_COLOUR = "#c0392b"
LINK_COLOUR = "#2e6f9e"
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")


@dataclass(frozen=True)
class AnimationSettings:
    """How a plan is animated.

    Attributes
    ----------
    fps : float
        Frames per second of the movie (> 0).
    view : {"top", "side", "iso"}
    width_px, height_px : int
        Frame size (even numbers, as H.264 needs).
    """

    fps: float = 25.0
    view: View = "iso"
    width_px: int = 640
    height_px: int = 480

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and 0 < self.fps <= 100):
            raise InputError(f"must be in (0, 100] frames per second (got {self.fps:g})", field="--fps")
        if self.view not in VIEWS:
            raise InputError(f"must be one of {', '.join(VIEWS)} (got {self.view!r})", field="--view")
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 64 and value % 2 == 0):
                raise InputError(f"must be an even number of pixels >= 64 (got {value!r})", field=name)


def default_view(plan: Plan) -> View:
    """``top`` for robots that move in x-y planes, ``iso`` otherwise."""
    return "top" if is_planar(plan.robot) else "iso"


def view_basis(view: str) -> tuple[np.ndarray, np.ndarray]:
    """``(P, d)``: P (2, 3) maps world points to screen (right, up); d (3,) points to the viewer."""
    if view == "top":
        return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), np.array([0.0, 0.0, 1.0])
    if view == "side":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), np.array([0.0, -1.0, 0.0])
    if view == "iso":
        az, el = np.radians(-60.0), np.radians(30.0)
        toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        right = np.array([-np.sin(az), np.cos(az), 0.0])
        return np.vstack([right, np.cross(toward, right)]), toward
    raise InputError(f"must be one of {', '.join(VIEWS)} (got {view!r})", field="--view")


def gif_durations_ms(n_frames: int, fps: float) -> list[int]:
    """Per-frame GIF durations (ms, multiples of 10) whose running sums stay within 5 ms of ``k / fps``."""
    edges = np.round(np.arange(n_frames + 1) * 100.0 / fps).astype(int)  # hundredths of a second
    return [int(10 * d) for d in np.diff(edges)]


def nice_length(at_most: float) -> float:
    """The largest 1, 2 or 5 times a power of ten that is at most ``at_most`` (> 0)."""
    power = 10.0 ** np.floor(np.log10(at_most))
    return float(max(m * power for m in (1.0, 2.0, 5.0) if m * power <= at_most * (1 + 1e-12)))


def _metres(length: float) -> str:
    """``0.05 m``, ``20 cm`` style: metres from 1 m, centimetres from 1 cm, else millimetres."""
    if length >= 1.0:
        return f"{length:g} m"
    if length >= 0.01:
        return f"{100 * length:g} cm"
    return f"{1000 * length:g} mm"


def _stadium(p: np.ndarray, q: np.ndarray, radius: float, n_arc: int = 10) -> np.ndarray:
    """Outline (2 n_arc, 2) of the orthographic projection of a capsule: a 2D segment thickened by ``radius``."""
    d = q - p
    length = float(np.linalg.norm(d))
    ang = np.arctan2(d[1], d[0]) if length > 1e-12 else 0.0
    arc_q = ang + np.linspace(-np.pi / 2, np.pi / 2, n_arc)
    arc_p = ang + np.linspace(np.pi / 2, 3 * np.pi / 2, n_arc)
    return np.vstack([q + radius * np.column_stack([np.cos(arc_q), np.sin(arc_q)]),
                      p + radius * np.column_stack([np.cos(arc_p), np.sin(arc_p)])])


class AnimationScene:
    """The matplotlib figure of an animation; :meth:`draw` puts frame ``k`` on it.

    After ``draw(k)``, :attr:`drawn` holds what was drawn, as screen coordinates (m):
    ``"links"``: one (k_i, 2) array per link polyline, ``"capsules"``: one (2, 2) segment per
    capsule, ``"axes"``: (3, 2, 2) body axes from the body CM, ``"trail"``: (k + 1, 2) the
    attitude dial's trail (the unit vector of one body axis, projected; no unit).
    """

    def __init__(self, plan: Plan, motion: Motion, settings: AnimationSettings, title: str | None = None):
        from matplotlib import patheffects
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Polygon

        self.plan, self.motion, self.settings = plan, motion, settings
        self.projection, self.toward = view_basis(settings.view)
        self.geometry: list[FrameGeometry] = [frame_geometry(plan.robot, q, th)
                                              for q, th in zip(motion.quaternion, motion.theta)]
        pts = np.vstack([np.vstack(g.polylines) for g in self.geometry])
        reach = float(np.max(np.linalg.norm(pts, axis=1)))
        caps = [c for g in self.geometry for c in g.capsules]
        if caps:
            reach = max(reach, max(float(max(np.linalg.norm(a), np.linalg.norm(b)) + r) for a, b, r, _ in caps))
        reach = reach if reach > 0 else 1.0
        self.axis_length = 0.45 * reach
        self.trail_index = trail_axis(plan)
        # the attitude dial: the unit vector of that body axis, seen in the same view
        self.trail_world = np.array([g.body_axes[:, self.trail_index] for g in self.geometry])
        self.target_axis = quat_to_matrix(plan.target_quaternion)[:, self.trail_index]
        self.rate_limits = plan.limit("velocity")
        scale = np.where(np.isfinite(self.rate_limits), self.rate_limits,
                         np.maximum(np.max(np.abs(motion.dtheta), axis=0), 1e-12))
        self.rate_scale = scale

        dpi = 100
        fig = Figure(figsize=(settings.width_px / dpi, settings.height_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(fig)
        self.figure = fig
        ax = fig.add_axes((0.01, 0.01, 0.66, 0.87))
        ax.set_aspect("equal")
        lim = 1.15 * reach
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_visible(False)
        # a faint world grid in the view plane at a round spacing, for a sense of rotation, and a scale bar
        self.grid_m = nice_length(2 * lim / 8)
        grid = self.grid_m * np.arange(-np.floor(lim / self.grid_m), np.floor(lim / self.grid_m) + 1)
        for g in grid:
            ax.plot([g, g], [-lim, lim], color="#eeeeee", linewidth=0.6, zorder=0)
            ax.plot([-lim, lim], [g, g], color="#eeeeee", linewidth=0.6, zorder=0)
        self.scale_m = nice_length(0.3 * 2 * lim)
        right, top = 0.97 * lim, 0.93 * lim   # the top right corner: clear of the note under the view
        halo = [patheffects.withStroke(linewidth=4.0, foreground="white")]
        self.scale_bar = ax.plot([right - self.scale_m, right], [top, top], color="black", linewidth=2.0,
                                 solid_capstyle="butt", marker="|", markersize=7, zorder=7, path_effects=halo)[0]
        ax.text(right - 0.5 * self.scale_m, top - 0.04 * lim, _metres(self.scale_m), ha="center", va="top",
                fontsize=8, zorder=7, path_effects=halo)
        self.ax = ax
        n_links = plan.robot.n_links
        width = max(2.0, 240.0 * 0.04)  # points; capsules, when present, carry their true radius
        self.link_lines = [ax.plot([], [], color=BODY_COLOUR if i == 0 else LINK_COLOUR, linewidth=width,
                                   solid_capstyle="round", marker="o", markersize=3.5, markerfacecolor="white",
                                   markeredgecolor="white", zorder=3)[0] for i in range(n_links)]
        self.capsule_patches = []
        for _, _, _, link in self.geometry[0].capsules:
            patch = Polygon(np.zeros((2, 2)), closed=True, facecolor=BODY_COLOUR if link == 0 else LINK_COLOUR,
                            edgecolor="black", linewidth=0.5, alpha=0.85, zorder=3)
            ax.add_patch(patch)
            self.capsule_patches.append(patch)
        if self.capsule_patches:  # the capsules are the links' drawing; the segments stay as thin skeletons
            for line in self.link_lines:
                line.set_linewidth(1.0)
                line.set_zorder(4)
        # a dark outline inside a white one: the x axis (red) stays visible along the red reference body
        outline = [patheffects.Stroke(linewidth=5.6, foreground="white"), patheffects.Stroke(linewidth=3.8,
                   foreground="black"), patheffects.Normal()]
        self.axis_lines = [ax.plot([], [], color=c, linewidth=2.0, zorder=6, solid_capstyle="butt",
                                   path_effects=outline)[0] for c in AXIS_COLOURS]
        dial = fig.add_axes((0.71, 0.47, 0.27, 0.36))
        dial.set_aspect("equal")
        dial.set_xlim(-1.15, 1.15)
        dial.set_ylim(-1.15, 1.15)
        dial.set_xticks([])
        dial.set_yticks([])
        ring = np.linspace(0.0, 2 * np.pi, 121)
        dial.plot(np.cos(ring), np.sin(ring), color="#bbbbbb", linewidth=0.8)
        axis_name = "xyz"[self.trail_index]
        dial.set_title(f"attitude: body {axis_name} axis", fontsize=9)
        target = self._screen(self.target_axis)
        dial.plot([0, target[0]], [0, target[1]], color="black", linestyle="--", linewidth=1.0)
        dial.text(0.55 * target[0], 0.55 * target[1] + 0.12, "target", fontsize=7, ha="center", va="bottom")
        self.trail_line = dial.plot([], [], color="#7f7f7f", linewidth=1.2, alpha=0.9)[0]
        self.needle = dial.plot([], [], color=AXIS_COLOURS[self.trail_index], linewidth=2.0)[0]
        method = plan.summary.get("method") or plan.label
        scenario = plan.summary.get("scenario")
        fig.text(0.01, 0.955, title or f"{scenario + ': ' if scenario else ''}{method} on {plan.robot.name} "
                 f"({settings.view} view)", fontsize=11, weight="bold")
        self.clock = fig.text(0.01, 0.905, "", fontsize=10, family="monospace")
        self.error_text = fig.text(0.36, 0.905, "", fontsize=10, family="monospace")
        bars = fig.add_axes((0.77, 0.06, 0.20, 0.31))
        j = plan.robot.n_joints
        self.bars = bars.barh(np.arange(j), np.zeros(j), color=LINK_COLOUR, height=0.6)
        bars.set_xlim(-1.1, 1.1)
        bars.set_ylim(-0.6, j - 0.4)
        bars.invert_yaxis()
        bars.axvline(0.0, color="black", linewidth=0.6)
        for x in (-1.0, 1.0):
            bars.axvline(x, color="black", linewidth=0.8, linestyle="--")
        bars.set_yticks(np.arange(j), [f"{k + 1}" for k in range(j)], fontsize=8)
        bars.tick_params(axis="x", labelsize=7)
        limited = np.all(np.isfinite(self.rate_limits))
        bars.set_title("joint rate / limit" if limited else "joint rate / peak", fontsize=9)
        bars.set_ylabel("joint", fontsize=8)
        fig.text(0.01, 0.015, f"reference body in red; its axes x, y, z in red, green, blue (outlined); grid every "
                 f"{_metres(self.grid_m)}", fontsize=7, color="#555555")
        self.drawn: dict[str, object] = {}

    def _screen(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, float) @ self.projection.T

    def draw(self, k: int) -> None:
        """Put frame ``k`` on the figure and record its screen coordinates in :attr:`drawn`."""
        geom = self.geometry[k]
        links = []
        order = np.argsort([float(np.mean(p @ self.toward)) for p in geom.polylines])
        for rank, i in enumerate(order):  # nearer links drawn on top (matters in the iso and side views)
            self.link_lines[i].set_zorder(3 + 0.01 * rank if not self.capsule_patches else 4)
        for line, poly in zip(self.link_lines, geom.polylines):
            xy = self._screen(poly)
            line.set_data(xy[:, 0], xy[:, 1])
            links.append(xy)
        segments = []
        for patch, (a, b, radius, _) in zip(self.capsule_patches, geom.capsules):
            seg = self._screen(np.vstack([a, b]))
            patch.set_xy(_stadium(seg[0], seg[1], radius))
            patch.set_zorder(3 + 0.001 * float(np.mean([a @ self.toward, b @ self.toward])))
            segments.append(seg)
        axes = []
        for c, line in enumerate(self.axis_lines):
            seg = self._screen(np.vstack([geom.body_origin, geom.body_origin + self.axis_length * geom.body_axes[:, c]]))
            line.set_data(seg[:, 0], seg[:, 1])
            axes.append(seg)
        trail = self._screen(self.trail_world[:k + 1])
        self.trail_line.set_data(trail[:, 0], trail[:, 1])
        self.needle.set_data([0.0, trail[-1, 0]], [0.0, trail[-1, 1]])
        m = self.motion
        self.clock.set_text(f"t = {m.t[k]:6.2f} s / {m.t[-1]:.2f} s")
        self.error_text.set_text(f"attitude error {m.attitude_error_deg[k]:7.2f} deg")
        ratio = m.dtheta[k] / self.rate_scale
        for bar, value in zip(self.bars, ratio):
            bar.set_width(float(value))
            bar.set_color(BODY_COLOUR if abs(value) > 0.999 else LINK_COLOUR)
        self.drawn = {"links": links, "capsules": segments, "axes": np.array(axes), "trail": trail}

    def rgb(self, k: int) -> np.ndarray:
        """Frame ``k`` rendered: (height, width, 3) uint8."""
        self.draw(k)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


@dataclass(frozen=True)
class AnimationReport:
    """What :func:`animate_plan` wrote."""

    path: Path
    format: str
    n_frames: int
    fps: float
    duration_s: float
    size_bytes: int
    note: str = ""


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: the ``imageio-ffmpeg`` extra's, else one on PATH, else None."""
    try:
        import imageio_ffmpeg
        exe = imageio_ffmpeg.get_ffmpeg_exe()
        if exe and Path(exe).is_file():
            return exe
    except (ImportError, RuntimeError):
        pass
    return shutil.which("ffmpeg")


def _write_gif(frames: Iterator[np.ndarray], n_frames: int, fps: float, path: Path) -> None:
    from PIL import Image
    images = [Image.fromarray(rgb).quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
              for rgb in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=gif_durations_ms(n_frames, fps),
                   loop=0, optimize=False, disposal=1)


def _write_mp4(frames: Iterator[np.ndarray], settings: AnimationSettings, path: Path, ffmpeg: str) -> None:
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{settings.width_px}x{settings.height_px}", "-r", f"{settings.fps:g}", "-i", "-",
           "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for rgb in frames:
            proc.stdin.write(rgb.tobytes())
    except BrokenPipeError:
        pass
    _, err = proc.communicate()
    if proc.returncode != 0:
        last = (err.decode(errors="replace").strip().splitlines() or ["no message"])[-1]
        raise ReorientError(f"ffmpeg could not write {path} ({last})")


def animate_plan(plan: Plan, out: str | Path, fmt: str = "gif", settings: AnimationSettings | None = None,
                 progress: Callable[[str], None] | None = None) -> AnimationReport:
    """Render ``plan``'s re-simulated motion into ``out`` (``.gif`` or ``.mp4``).

    Parameters
    ----------
    plan : Plan
    out : path
        The movie file. With ``fmt="mp4"`` and no ffmpeg, the GIF is written beside it (same
        name, ``.gif``) and the report's ``note`` says so in one line.
    fmt : {"gif", "mp4"}
    settings : AnimationSettings, optional
        Default: 25 fps, the :func:`default_view`.
    progress : callable, optional
        Receives a line before rendering.

    Returns
    -------
    AnimationReport
    """
    settings = settings or AnimationSettings(view=default_view(plan))
    if fmt not in ("gif", "mp4"):
        raise InputError(f"must be gif or mp4 (got {fmt!r})", field="--format")
    out = Path(out)
    note = ""
    ffmpeg = find_ffmpeg() if fmt == "mp4" else None
    if fmt == "mp4" and ffmpeg is None:
        note = "no ffmpeg found (pip install 'reorient[video]' ships one): wrote a GIF instead"
        fmt, out = "gif", out.with_suffix(".gif")
    times = frame_times(plan.duration, settings.fps)
    if progress is not None:
        progress(f"animate: {len(times)} frames at {settings.fps:g} fps, {settings.view} view")
    motion = resimulate(plan, times)
    scene = AnimationScene(plan, motion, settings)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames = (scene.rgb(k) for k in range(len(times)))
    if fmt == "gif":
        _write_gif(frames, len(times), settings.fps, out)
    else:
        _write_mp4(frames, settings, out, ffmpeg)
    return AnimationReport(path=out, format=fmt, n_frames=len(times), fps=settings.fps,
                           duration_s=len(times) / settings.fps, size_bytes=out.stat().st_size, note=note)

