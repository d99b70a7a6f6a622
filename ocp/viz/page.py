"""``reorient view`` and the comparison pages: one self-contained HTML file per page.

The page inlines the vendored three.js (``assets/three.module.min.js``, MIT, its licence text
kept at its head), the viewer script (``assets/viewer.js``) and the data as JSON, so that it
opens offline in any browser with WebGL and fetches nothing. For every plan the data are the
re-simulated motion (:func:`ocp.viz.frames.resimulate`) at up to :data:`PAGE_FPS` frames per
second: per frame the world-frame link polylines and capsules of
:func:`ocp.viz.frames.frame_geometry` (any number of links and points, so trees draw too), the
reference body's origin and axes, the joint angles and rates, Euler angles and the attitude
error. The summary table and the comparison table are written here, as HTML.
"""

from __future__ import annotations

import html
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ocp.model.geometry import is_planar
from ocp.plan.plan import Plan
from ocp.viz.frames import frame_geometry, frame_times, resimulate, trail_axis
from ocp.viz.overlap import overlay
from ocp.model.rotations import quat_to_matrix

__all__ = ["PAGE_FPS", "MAX_FRAMES", "THREE_VERSION", "plan_data", "summary_rows", "viewer_html", "write_viewer",
           "comparison_html", "table_html"]

PAGE_FPS = 30.0
MAX_FRAMES = 1800
THREE_VERSION = "0.170.0"
SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0)


def _asset(name: str) -> str:
    return resources.files("ocp.viz").joinpath("assets", name).read_text(encoding="utf-8")


def _three_module() -> str:
    """three.js with its licence as a leading comment; refuses a text that would end the script element."""
    code = _asset("three.module.min.js")
    if "</script" in code.lower() or "<!--" in code:
        raise RuntimeError("the vendored three.js contains '</script' or '<!--' and cannot be inlined")
    return f"/* three.js {THREE_VERSION}\n{_asset('THREE-LICENSE')}*/\n{code}"


def _r(values: np.ndarray, digits: int) -> list:
    return np.round(np.asarray(values, float), digits).tolist()


def _finite_or_none(values) -> list:
    return [None if v is None or not math.isfinite(float(v)) else float(v) for v in values]


def plan_data(plan: Plan, fps: float = PAGE_FPS, max_frames: int = MAX_FRAMES, view: str | None = None) -> dict:
    """The JSON-ready data of one plan for the viewer script (see the module docstring)."""
    fps = min(fps, max_frames / max(plan.duration, 1e-9))
    times = frame_times(plan.duration, fps)
    motion = resimulate(plan, times)
    geometry = [frame_geometry(plan.robot, q, th) for q, th in zip(motion.quaternion, motion.theta)]
    points = np.vstack([np.vstack(g.polylines) for g in geometry])
    reach = float(np.max(np.linalg.norm(points, axis=1)))
    caps = [c for g in geometry for c in g.capsules]
    if caps:
        reach = max(reach, max(float(max(np.linalg.norm(a), np.linalg.norm(b)) + r) for a, b, r, _ in caps))
    reach = reach if reach > 0 else 1.0
    digits = max(6, 4 - int(math.floor(math.log10(reach))))  # ~1e-6 of the robot's size
    frames = []
    for g in geometry:
        frames.append({"p": [_r(p.ravel(), digits) for p in g.polylines],
                       "c": [_r(np.concatenate([a, b]), digits) for a, b, _, _ in g.capsules],
                       "b": _r(np.concatenate([g.body_origin, g.body_axes.ravel()]), 7)})
    axis = trail_axis(plan)
    position = (plan.summary.get("limits") or {}).get("position") or [[None, None]] * plan.robot.n_joints
    return {
        "label": plan.label, "duration": plan.duration, "robot": plan.robot.name,
        "view": view or ("top" if is_planar(plan.robot) else "iso"),
        "reach": reach, "link_radius": 0.035 * reach, "axis_length": 0.45 * reach, "trail_axis": axis,
        "target_axis": quat_to_matrix(plan.target_quaternion)[:, axis].tolist(),
        "capsule_radius": [c[2] for c in geometry[0].capsules], "capsule_link": [c[3] for c in geometry[0].capsules],
        "t": _r(times, 6), "frames": frames, "theta": _r(motion.theta, 6), "dtheta": _r(motion.dtheta, 5),
        "euler": _r(motion.euler_xyz_deg, 4), "error": _r(motion.attitude_error_deg, 5),
        "joint_names": plan.joint_names,
        "position_limits": [None if lim is None or None in lim else [float(lim[0]), float(lim[1])] for lim in position],
        "velocity_limits": _finite_or_none(plan.limit("velocity")),
    }


def _num(value: Any, fmt: str = ".4g", unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:{fmt}}{' ' + unit if unit else ''}"
    return str(value)


def _used(values: np.ndarray, limits: np.ndarray, unit: str) -> str:
    peak = np.max(np.abs(values), axis=0)
    return ", ".join(f"{p:.3g}/{lim:g}" if math.isfinite(lim) else f"{p:.3g}/-" for p, lim in zip(peak, limits)) + \
        f" {unit} (peak/limit per joint)"


def summary_rows(plan: Plan) -> list[tuple[str, str]]:
    """(label, text) rows of the summary table: the result, its verification, limits used, bound and gap."""
    s = plan.summary
    ver = s.get("verification") or {}
    rows = [("method", f"{s.get('method', plan.label)} on {plan.robot.name}"
             + (f", scenario {s['scenario']}" if s.get("scenario") else ""))]
    verdict = "SUCCESS" if s.get("success") else "FAILED"
    rows.append(("result", f"{verdict}: {s.get('message', '')}".strip().rstrip(":")))
    rows.append(("duration", _num(plan.duration, ".4f", "s")))
    rows.append(("verification (independent re-simulation)",
                 f"attitude error {_num(s.get('attitude_error_deg'), '.4g', 'deg')}"
                 + (f" (about the turn axis {_num(ver.get('turn_error_deg'), '+.4g')}, tilt "
                    f"{_num(ver.get('tilt_error_deg'), '.4g')})" if "turn_error_deg" in ver else "")
                 + f"; shape error {_num(s.get('shape_error'), '.2g', 'rad')}; momentum drift "
                 f"{_num(s.get('momentum_drift'), '.2g', 'kg m^2/s')}; worst limit excess "
                 f"{_num(s.get('max_limit_excess'), '.2g')}"))
    if "linear_rate_error_deg" in ver:
        rows.append(("velocity-controlled motor (rates linear between samples)",
                     f"ends {_num(ver['linear_rate_error_deg'], '.4g', 'deg')} off"))
    clearance = ver.get("min_clearance_m", s.get("min_clearance_m"))
    if clearance is not None:
        rows.append(("minimum clearance between links", _num(clearance, ".4g", "m")))
    traj = plan.trajectory
    rows.append(("speed used", _used(traj.dtheta, plan.limit("velocity"), "rad/s")))
    rows.append(("acceleration used", _used(traj.ddtheta, plan.limit("acceleration"), "rad/s^2")))
    torque = getattr(traj, "torque", None)
    if torque is not None:
        rows.append(("peak torque", ", ".join(f"{v:.3g}" for v in np.max(np.abs(torque), axis=0)) + " N m per joint"))
    position = (s.get("limits") or {}).get("position")
    if position:
        rows.append(("joint ranges", "; ".join("free" if None in lim else f"[{math.degrees(lim[0]):.4g}, "
                                               f"{math.degrees(lim[1]):.4g}] deg" for lim in position)))
    if s.get("lower_bound_s") is not None:
        kind = s.get("lower_bound_kind")
        rows.append(("lower bound on the duration", _num(s["lower_bound_s"], ".4g", "s") + (f" ({kind})" if kind else "")))
    if s.get("optimality_gap") is not None:
        rows.append(("optimality gap", f"{100 * float(s['optimality_gap']):.2f} % above the bound"))
    solver = []
    if s.get("iterations") is not None:
        solver.append(f"{s['iterations']} iterations")
    for key, name in (("solve_time_s", "solve"), ("wall_time_s", "wall")):
        if isinstance(s.get(key), (int, float)):
            solver.append(f"{name} {s[key]:.2f} s")
    if solver:
        rows.append(("computation", ", ".join(solver)))
    rows.append(("samples", f"{len(traj.t)} at {1 / np.median(np.diff(traj.t)):.4g} Hz"))
    return rows


def table_html(columns: Sequence[str], rows: Sequence[Sequence[str]], caption: str = "") -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>" for row in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


_CSS = """
body { font-family: system-ui, sans-serif; margin: 16px; color: #222; }
h1 { font-size: 20px; margin: 0 0 4px 0; }
.sub { color: #555; margin: 0 0 8px 0; }
#status { color: #b00; }
#controls { display: flex; gap: 8px; align-items: center; margin: 8px 0; flex-wrap: wrap; }
#time { flex: 1; min-width: 240px; }
#clock { font-family: monospace; min-width: 170px; }
main.single { display: grid; grid-template-columns: minmax(360px, 3fr) minmax(300px, 2fr); gap: 12px; }
main.compare #views { display: grid; grid-template-columns: repeat(auto-fill, minmax(300px, 1fr)); gap: 10px; }
.panel { border: 1px solid #ddd; border-radius: 4px; padding: 4px; }
.panel-title { font-weight: 600; font-size: 13px; }
.readout { font-family: monospace; font-size: 12px; color: #333; }
main.single .view { height: 520px; }
main.compare .view { height: 300px; }
.view canvas { display: block; width: 100%; height: 100%; }
#plots { display: flex; flex-direction: column; gap: 6px; }
canvas.plot { width: 100%; height: 122px; }
main.compare canvas.plot { height: 200px; margin-top: 10px; }
table { border-collapse: collapse; margin-top: 12px; font-size: 13px; }
td, th { border: 1px solid #ddd; padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f4f4f4; }
caption { text-align: left; font-weight: 600; padding: 4px 0; }
footer { color: #777; font-size: 11px; margin-top: 16px; }
"""


def _json_script(data: Any) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _curve_styles(plans: list[dict]) -> None:
    """Each plan's ``curve``: how its attitude error is drawn among the others' (:func:`ocp.viz.overlap.overlay`:
    a curve under a later one wide, with a legend note, the one on top dashed)."""
    curves = [np.column_stack([p["t"], p["error"]]) for p in plans]
    errors = np.concatenate([p["error"] for p in plans])
    extent = (max(p["duration"] for p in plans), float(np.ptp(errors)) if errors.size else 1.0)
    for p, (label, depth, dashed) in zip(plans, overlay(curves, [p["label"] for p in plans], extent)):
        p["curve"] = {"label": label, "width": 1.4 + 2.2 * depth, "alpha": 0.55 if depth else 1.0, "dashed": dashed}


def viewer_html(plans: Sequence[Plan], title: str, subtitle: str = "", tables_html: str = "",
                mode: str | None = None, fps: float = PAGE_FPS) -> str:
    """The page's HTML: one plan (3D view, curves and summary) or several side by side (``mode="compare"``)."""
    mode = mode or ("single" if len(plans) == 1 else "compare")
    data = {"plans": [plan_data(p, fps=fps) for p in plans]}
    _curve_styles(data["plans"])
    panels = "".join(
        f'<div class="panel"><div class="panel-title">{html.escape(p.label)}: {p.duration:.3f} s, '
        f'{"verified" if p.summary.get("success") else "not verified"}</div>'
        f'<div class="view" id="view-{i}"></div><div class="readout" id="readout-{i}"></div></div>'
        for i, p in enumerate(plans))
    speeds = "".join(f'<option value="{v:g}"{" selected" if v == 1.0 else ""}>{v:g}x</option>' for v in SPEEDS)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>{_CSS}</style>
</head>
<body>
<header><h1>{html.escape(title)}</h1><p class="sub">{html.escape(subtitle)}</p><p id="status"></p></header>
<div id="controls">
<button id="play" type="button">play</button>
<input id="time" type="range" min="0" max="1" step="0.001" value="0" aria-label="time">
<span id="clock"></span>
<label>speed <select id="speed">{speeds}</select></label>
<span>view <button id="view-top" type="button">top</button><button id="view-side" type="button">side</button><button id="view-iso" type="button">iso</button></span>
</div>
<main class="{mode}">
<section id="views">{panels}</section>
<section id="plots"></section>
</main>
<section id="tables">{tables_html}</section>
<footer>Drag a view to turn it, scroll to zoom. The motion is the independent re-simulation of the exported joint
samples. Reference body in red with its x, y, z axes in red, green, blue; the grey trail is the tip of one of its
axes on a sphere around the robot, the black dot that axis at the target attitude. Written by reorient; includes
three.js {THREE_VERSION} (MIT licence).</footer>
<script id="three-module" type="text/plain">{_three_module()}</script>
<script id="reorient-data" type="application/json">{_json_script(data)}</script>
<script type="module">
{_asset("viewer.js")}
</script>
</body>
</html>
"""


def write_viewer(plan: Plan, out: str | Path) -> Path:
    """Write the viewer page of one plan: 3D view, curves, summary."""
    s = plan.summary
    title = f"{s.get('scenario') + ': ' if s.get('scenario') else ''}{s.get('method', plan.label)} on {plan.robot.name}"
    subtitle = (f"{'verified' if s.get('success') else 'NOT verified'}; duration {plan.duration:.4f} s; "
                f"{plan.robot.n_links} links, {plan.robot.n_joints} joints")
    tables = table_html(("", ""), summary_rows(plan), caption="Summary")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(viewer_html([plan], title, subtitle, tables), encoding="utf-8")
    return out


def comparison_html(plans: Sequence[Plan], title: str, columns: Sequence[str], rows: Sequence[Sequence[str]],
                    notes: Sequence[str] = (), subtitle: str = "", figures: Sequence[str | Path] = (),
                    caption: str = "Comparison") -> str:
    """A page with a table (and PNG ``figures``, embedded) and every plan's motion side by side, on one clock."""
    import base64
    notes_html = "".join(f"<li>{html.escape(n)}</li>" for n in notes)
    tables = table_html(columns, rows, caption=caption) + (f"<ul>{notes_html}</ul>" if notes_html else "")
    for figure in figures:
        data = base64.b64encode(Path(figure).read_bytes()).decode("ascii")
        tables += (f'<figure><img alt="{html.escape(Path(figure).name)}" style="max-width:100%" '
                   f'src="data:image/png;base64,{data}"><figcaption>{html.escape(Path(figure).name)}</figcaption></figure>')
    return viewer_html(plans, title, subtitle or "Every motion re-simulated by the same independent integrator; "
                       "one clock for all, so the faster methods finish first.", tables, mode="compare",
                       fps=min(PAGE_FPS, 20.0))
