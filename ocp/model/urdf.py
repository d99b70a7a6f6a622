"""URDF input: a URDF file (plus an optional overrides TOML) -> :class:`~ocp.model.tree.Robot`.

Parsing uses `yourdfpy <https://github.com/clemense/yourdfpy>`_ (the optional ``urdf`` extra):
a maintained, pure-Python URDF reader that returns the file's elements as plain dataclasses
(links, inertials, joints, limits, collision geometry, each with its 4x4 origin) without
computing any kinematics. We keep it over Pinocchio's parser for two reasons: the tests check
our import against Pinocchio's own URDF parser (``pin.buildModelFromUrdf``), which is only an
independent check if our import does not use it; and yourdfpy stays light (no compiled robotics
stack) for users who only want to plan. The frame conversion is ours, in
:func:`ocp.model.tree.assemble_tree`: link frames move to the link CM and are turned parallel to
the root at zero angles (inertias, joint vectors and axes rotated by each link's
zero-configuration rotation); fixed joints merge their links.

Files are read as they come: the bytes are decoded as the XML declaration or byte-order mark
says. Inertials are checked on the merged bodies, not on each link, as Pinocchio and MuJoCo do:
a root frame with a placeholder inertia (``1e-6 * ones(3, 3)``, singular) fixed to the trunk, or
a frame of mass 0 (no ``<inertial>``, or ``<mass value="0"/>`` with a zero tensor) fixed to a
link or between two joints, is fine when the body it belongs to is physical. A joint that moves
massless links only (a gripper or finger without inertial data) carries no momentum: it is held
at rest (0, or the limit nearest 0) and its links merge into its parent; the robot's description
names such joints. ``velocity="0"``, like ``effort="0"``, means "no figure". Mimic joints must be
fixed, or locked in the overrides.

What URDF does not carry comes from an *overrides* TOML next to the file
(``robot.urdf`` -> ``robot.overrides.toml``) or from the caller::

    name = "myrobot"                   # instead of the URDF's <robot name>
    description = "..."
    max_acceleration = 300.0           # rad/s^2, for every joint without its own
    locked = {left_knee = 0.3}         # joints held at an angle (rad): their links merge
    allowed_collisions = [["FL_UPPER_LEG", "base_link"]]
    [joint.FL_KFE]                     # per joint (all keys optional)
    max_acceleration = 400.0           # rad/s^2
    max_velocity = 20.0                # rad/s, replaces the URDF's
    limits = [-2.5, 2.5]               # rad, replaces the URDF's
    max_torque = 2.7                   # N m, replaces the URDF's effort
    [link.arm]
    reflected_rotor_inertia = true     # the tensor includes geared rotor inertia (see ocp.model.robot)
    [[link.base_link.capsule]]         # capsules, in the URDF link frame (m); replace the
    a = [0.1, 0, 0]                    # link's collision geometry
    b = [-0.1, 0, 0]
    radius = 0.05

Messages name the file and the element, e.g. ``robot.urdf: link[thigh].inertial.inertia (merged
with thigh_shoulder): must be positive definite (...)``.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ocp.errors import InputError, RobotFileError
from ocp.model import capsule_fit
from ocp.model.fields import number, parse_capsules, vector
from ocp.model.tree import (BodySpec, Capsule, JointSpec, Robot, assemble_tree, replace_joint,
                            unsupported_type_message)

__all__ = ["load_urdf", "parse_urdf", "read_overrides", "overrides_path", "Overrides", "fit_capsule",
           "capsules_of_shape", "capsules_of_points"]

_OVERRIDE_KEYS = {"name", "description", "max_acceleration", "locked", "allowed_collisions", "joint", "link"}
_JOINT_OVERRIDE_KEYS = {"max_acceleration", "max_velocity", "limits", "max_torque"}
_LINK_OVERRIDE_KEYS = {"capsule", "reflected_rotor_inertia"}


@dataclass(frozen=True)
class Overrides:
    """What a URDF lacks, from the overrides TOML (module docstring) or the command line."""

    max_acceleration: float | None = None
    joints: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    locked: Mapping[str, float] = field(default_factory=dict)
    allowed_collisions: tuple[tuple[str, str], ...] = ()
    capsules: Mapping[str, tuple[Capsule, ...]] = field(default_factory=dict)
    description: str | None = None
    source: str = "<overrides>"
    name: str | None = None
    reflected_rotor_inertia: frozenset[str] = frozenset()


def overrides_path(urdf: str | Path) -> Path:
    """``robot.urdf`` -> ``robot.overrides.toml`` (same directory)."""
    path = Path(urdf)
    return path.with_name(path.stem + ".overrides.toml")


def read_overrides(path: str | Path) -> Overrides:
    """Parse an overrides TOML (module docstring); errors name the file and the field."""
    source = str(path)

    def fail(fld: str, msg: str) -> RobotFileError:
        return RobotFileError(msg, source=source, field=fld)

    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise fail(None, f"not valid TOML ({' '.join(str(exc).split())})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise fail(None, f"cannot read the file ({' '.join(str(exc).split())})") from None
    for key in data:
        if key not in _OVERRIDE_KEYS:
            raise fail(key, f"unknown key; allowed keys are {', '.join(sorted(_OVERRIDE_KEYS))}")
    default = None
    if "max_acceleration" in data:
        default = number(data["max_acceleration"], "max_acceleration", fail)
        if default <= 0:
            raise fail("max_acceleration", f"must be > 0 rad/s^2 (got {default})")
    joints: dict[str, dict] = {}
    table = data.get("joint", {})
    if not isinstance(table, dict):
        raise fail("joint", "must be a table of [joint.NAME] tables")
    for name, raw in table.items():
        where = f"joint.{name}"
        if not isinstance(raw, dict):
            raise fail(where, "must be a table")
        values: dict[str, Any] = {}
        for key, value in raw.items():
            if key not in _JOINT_OVERRIDE_KEYS:
                raise fail(f"{where}.{key}", f"unknown key; allowed keys are {', '.join(sorted(_JOINT_OVERRIDE_KEYS))}")
            if key == "limits":
                lo, hi = vector(value, 2, f"{where}.limits", fail)
                if not lo < hi:
                    raise fail(f"{where}.limits", f"need lo < hi (got [{lo}, {hi}])")
                values[key] = (float(lo), float(hi))
            else:
                values[key] = number(value, f"{where}.{key}", fail)
                if values[key] <= 0:
                    raise fail(f"{where}.{key}", f"must be > 0 (got {values[key]})")
        joints[name] = values
    locked = data.get("locked", {})
    if not isinstance(locked, dict):
        raise fail("locked", "must be a table of joint = angle (rad), e.g. {left_knee = 0.3}")
    locked = {name: number(v, f"locked.{name}", fail) for name, v in locked.items()}
    pairs = data.get("allowed_collisions", [])
    if not isinstance(pairs, list) or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) for s in p)
                                              for p in pairs):
        raise fail("allowed_collisions", 'must be a list of link-name pairs, e.g. [["thigh", "base"]]')
    capsules = {}
    reflected: set[str] = set()
    links = data.get("link", {})
    if not isinstance(links, dict):
        raise fail("link", "must be a table of [link.NAME] tables")
    for name, raw in links.items():
        if not isinstance(raw, dict):
            raise fail(f"link.{name}", "must be a table")
        for key in raw:
            if key not in _LINK_OVERRIDE_KEYS:
                raise fail(f"link.{name}.{key}", "unknown key; allowed keys are capsule, reflected_rotor_inertia")
        if "capsule" in raw:
            capsules[name] = parse_capsules(raw["capsule"], f"link.{name}.capsule", fail)
        if "reflected_rotor_inertia" in raw:
            if not isinstance(raw["reflected_rotor_inertia"], bool):
                raise fail(f"link.{name}.reflected_rotor_inertia", "must be true or false")
            if raw["reflected_rotor_inertia"]:
                reflected.add(name)
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise fail(key, "must be a string")
    return Overrides(default, joints, locked, tuple((a, b) for a, b in pairs), capsules, data.get("description"),
                     source, data.get("name"), frozenset(reflected))


def load_urdf(path: str | Path, overrides: Overrides | str | Path | None = None,
              max_acceleration: float | None = None, fit_meshes: bool = False) -> Robot:
    """Load a URDF file as a :class:`Robot`.

    Parameters
    ----------
    path : str or Path
    overrides : Overrides, path, or None
        None reads ``robot.overrides.toml`` next to the file when it exists.
    max_acceleration : float, optional
        rad/s^2 for every joint that neither the overrides nor ... give one (``--max-acceleration``).
    fit_meshes : bool
        Fit capsules to mesh collision geometry (needs trimesh and the mesh files); otherwise
        links whose only collision geometry is a mesh get no capsule.

    Raises
    ------
    RobotFileError
        One line naming the file and the element: missing file, malformed XML, unsupported
        joint types, missing inertial elements or non-physical merged bodies, joints without an
        acceleration limit.
    """
    source = str(path)
    file = Path(path)
    if not file.is_file():
        raise RobotFileError("no such file; give a path to a .urdf file", source=source)
    if overrides is None:
        side = overrides_path(file)
        overrides = read_overrides(side) if side.is_file() else Overrides()
    elif not isinstance(overrides, Overrides):
        overrides = read_overrides(overrides)
    try:
        data = file.read_bytes()  # the XML declaration (or a byte-order mark) says how to decode it
    except OSError as exc:
        raise RobotFileError(f"cannot read the file ({' '.join(str(exc).split())})", source=source) from None
    return parse_urdf(data, source=source, overrides=overrides, max_acceleration=max_acceleration,
                      base_dir=file.parent, fit_meshes=fit_meshes)


def _yourdfpy():
    try:
        import yourdfpy
    except ImportError:
        raise InputError("reading URDF needs the optional 'urdf' extra: pip install 'reorient[urdf]' "
                         "(yourdfpy)") from None
    return yourdfpy


def parse_urdf(text: str | bytes, source: str = "<urdf>", overrides: Overrides | None = None,
               max_acceleration: float | None = None, base_dir: str | Path | None = None,
               fit_meshes: bool = False) -> Robot:
    """Parse URDF text (see :func:`load_urdf`): a string, or the file's bytes in whatever encoding
    its XML declaration or byte-order mark gives (UTF-8 without either; undeclared bytes that are
    not UTF-8 are read as Latin-1)."""
    import io
    import logging

    overrides = overrides or Overrides()

    def fail(fld: str | None, msg: str) -> RobotFileError:
        return RobotFileError(msg, source=source, field=fld)

    # yourdfpy falls back to a lenient parser and prints when the XML is broken: check it first
    root = _xml_root(text, fail)
    if root.tag != "robot":
        raise fail(None, f"not a URDF file: the root element is <{root.tag}>, not <robot>")
    _check_elements(root, fail, overrides.locked, overrides_path(source).name)
    yourdfpy = _yourdfpy()
    logging.getLogger("yourdfpy").setLevel(logging.ERROR)
    try:  # re-serialised as UTF-8 bytes: its XML reader takes neither declared strings nor other encodings
        urdf = yourdfpy.URDF.load(io.BytesIO(ET.tostring(root, encoding="utf-8")), build_scene_graph=False,
                                  load_meshes=False, load_collision_meshes=False)
    except Exception as exc:  # noqa: BLE001  yourdfpy raises bare KeyError/ValueError on bad input
        raise fail(None, f"cannot parse the URDF ({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    robot = urdf.robot

    bodies = [_body(link, overrides, base_dir, fit_meshes, fail) for link in robot.links]
    joints = [_joint(jt, overrides, fail) for jt in robot.joints]
    for name in overrides.joints:
        if name not in {jt.name for jt in robot.joints}:
            raise RobotFileError(f"unknown joint; URDF joints are {', '.join(jt.name for jt in robot.joints)}",
                                 source=overrides.source, field=f"joint.{name}")
    for name in (*overrides.capsules, *sorted(overrides.reflected_rotor_inertia)):
        if name not in {link.name for link in robot.links}:
            raise RobotFileError(f"unknown link; URDF links are {', '.join(link.name for link in robot.links)}",
                                 source=overrides.source, field=f"link.{name}")

    def fail_locked(fld: str, msg: str) -> RobotFileError:
        origin = overrides.source if fld.startswith(("locked", "allowed_collisions")) else source
        return RobotFileError(msg, source=origin, field=fld)

    for name, angle in overrides.locked.items():
        spec = next((j for j in joints if j.name == name), None)
        if spec is not None and spec.limits is not None and not spec.limits[0] <= angle <= spec.limits[1]:
            raise fail_locked(f"locked.{name}", f"{angle:g} rad is outside the joint's limits "
                                                f"[{spec.limits[0]:g}, {spec.limits[1]:g}]")
    name = overrides.name or robot.name or Path(source).stem
    out = assemble_tree(bodies, joints, name, fail_locked, "", source, locked=overrides.locked,
                        allowed_collisions=overrides.allowed_collisions, hold_massless=True)
    held = [j.name for j in joints if j.kind != "fixed" and j.name not in overrides.locked
            and j.name not in out.joint_names]
    description = overrides.description if overrides.description is not None else \
        f"imported from {Path(source).name}" + (f"; held at rest (they move massless links only): "
                                                f"{', '.join(held)}" if held else "")
    missing = [jt.name for jt in out.joints if jt.max_acceleration is None]
    if missing:
        if max_acceleration is None:
            raise fail("joint", f"no acceleration limit for {', '.join(missing)} (URDF has none): give "
                                f"[joint.NAME] max_acceleration or max_acceleration = ... in "
                                f"{overrides_path(source).name}, or --max-acceleration")
        if not (math.isfinite(max_acceleration) and max_acceleration > 0):
            raise InputError(f"must be > 0 rad/s^2 (got {max_acceleration})", field="max_acceleration")
        joints_out = tuple(replace_joint(jt, max_acceleration=float(max_acceleration))
                           if jt.max_acceleration is None else jt for jt in out.joints)
        out = Robot(out.name, out.links, joints_out, out.description, out.source, out.allowed_collisions)
    return Robot(out.name, out.links, out.joints, description, out.source, out.allowed_collisions)


def _xml_root(data: str | bytes, fail) -> ET.Element:
    """The parsed document; bytes are decoded as their declaration or byte-order mark says."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        error = exc
    if isinstance(data, bytes):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:  # undeclared and not UTF-8: a legacy 8-bit file
            try:
                return ET.fromstring(data.decode("latin-1"))
            except ET.ParseError:
                pass
    raise fail(None, f"not valid XML ({error})") from None


def _check_elements(root: ET.Element, fail, locked: Mapping[str, float], side: str) -> None:
    """The checks yourdfpy does not make (it fills defaults in silently)."""
    for el in root.findall("link"):
        name = el.get("name")
        inertial = el.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is None or mass.get("value") is None:
            raise fail(f"link[{name}].inertial.mass", "missing; give <mass value=\"...\"/> in kg")
        if inertial.find("inertia") is None:
            raise fail(f"link[{name}].inertial.inertia", "missing; give <inertia ixx=... iyy=... izz=... "
                                                         "ixy=... ixz=... iyz=.../> in kg m^2")
    for el in root.findall("joint"):
        name = el.get("name")
        kind = el.get("type")
        if kind in ("revolute", "prismatic") and el.find("limit") is None:
            raise fail(f"joint[{name}].limit", "missing; a revolute joint needs <limit lower upper velocity effort>")
    mimics = [el.get("name") for el in root.findall("joint") if el.find("mimic") is not None
              and el.get("type") != "fixed" and el.get("name") not in locked]  # a fixed joint mimics nothing
    if mimics:
        them = ", ".join(f"{name} = 0.0" for name in mimics)
        raise fail(f"joint[{mimics[0]}].mimic", "mimic joints are not supported: every joint must move on its own; "
                                                "remove the mimic elements, make the joints fixed, or lock them "
                                                f"(locked = {{{them}}} in {side})")


def _matrix(origin) -> tuple[np.ndarray, np.ndarray]:
    if origin is None:
        return np.eye(3), np.zeros(3)
    m = np.asarray(origin, float)
    rot = m[:3, :3]
    if np.allclose(rot, np.eye(3), rtol=0, atol=1e-15):
        rot = np.eye(3)  # rpy = 0 0 0, or "-0": keep the identity exact
    return rot, m[:3, 3].copy()


def _body(link, overrides: Overrides, base_dir, fit_meshes: bool, fail) -> BodySpec:
    where = f"link[{link.name}]"
    inertial = link.inertial
    if inertial is None:  # a massless frame; the merged body it belongs to is checked in assemble_tree
        mass, com, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
    else:
        mass = float(inertial.mass)
        if not math.isfinite(mass) or mass < 0:
            raise fail(f"{where}.inertial.mass", f"must be > 0 kg, or 0 for a massless frame (got {mass})")
        rot, com = _matrix(inertial.origin)
        tensor = np.asarray(inertial.inertia, float)
        if not np.all(np.isfinite(tensor)):
            raise fail(f"{where}.inertial.inertia", f"must be finite (got {tensor.tolist()})")
        # only the merged bodies must be physical (assemble_tree): a placeholder piece fixed to one is fine
        inertia = tensor if rot is np.eye(3) or np.array_equal(rot, np.eye(3)) else rot @ tensor @ rot.T
    if link.name in overrides.capsules:
        capsules = overrides.capsules[link.name]
    else:
        capsules = tuple(c for geom in (link.collisions or link.visuals or [])
                         for c in _geometry_capsules(geom, base_dir, fit_meshes))
    return BodySpec(link.name, mass, com, inertia, capsules, link.name in overrides.reflected_rotor_inertia,
                    where=where, inertial=f"{where}.inertial")


def _joint(jt, overrides: Overrides, fail) -> JointSpec:
    where = f"joint[{jt.name}]"
    if jt.type not in ("revolute", "continuous", "fixed"):
        raise fail(f"{where}.type", unsupported_type_message(jt.type))
    rot, pos = _matrix(jt.origin)
    extra = overrides.joints.get(jt.name, {})
    if jt.type == "fixed":
        return JointSpec(jt.name, "fixed", jt.parent, jt.child, pos, np.zeros(3), rot, None, where=where)
    axis = np.asarray(jt.axis if jt.axis is not None else (1.0, 0.0, 0.0), float)
    if not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
        raise fail(f"{where}.axis", f"must be a non-zero vector (got {axis.tolist()})")
    axis = axis / np.linalg.norm(axis)
    limit = jt.limit
    limits = None
    velocity = torque = None
    if limit is not None:
        if jt.type == "revolute" and limit.lower is not None and limit.upper is not None:
            if not limit.lower < limit.upper:
                raise fail(f"{where}.limit", f"needs lower < upper (got {limit.lower}, {limit.upper})")
            limits = (float(limit.lower), float(limit.upper))
        if limit.velocity is not None:  # velocity="0", like effort="0", is a placeholder: no figure
            if not (limit.velocity >= 0 and math.isfinite(limit.velocity)):
                raise fail(f"{where}.limit.velocity", f"must be > 0 rad/s, or 0 for no speed limit (got "
                                                      f"{limit.velocity})")
            velocity = float(limit.velocity) if limit.velocity > 0 else None
        if limit.effort is not None:  # effort="0" is the usual way of writing "no figure"
            if limit.effort < 0 or not math.isfinite(limit.effort):
                raise fail(f"{where}.limit.effort", f"must be >= 0 N m (0: no torque limit; got {limit.effort})")
            torque = float(limit.effort) if limit.effort > 0 else None
    limits = extra.get("limits", limits)
    return JointSpec(jt.name, jt.type, jt.parent, jt.child, pos, np.zeros(3), rot, axis, limits=limits,
                     max_velocity=extra.get("max_velocity", velocity),
                     max_acceleration=extra.get("max_acceleration", overrides.max_acceleration),
                     max_torque=extra.get("max_torque", torque), where=where)


# --------------------------------------------------------------------------------------------
# Collision geometry -> capsules
# --------------------------------------------------------------------------------------------


def capsules_of_shape(kind: str, size) -> tuple[Capsule, ...]:
    """The capsules of a primitive in its own frame: ``"sphere"`` (radius) is one exactly;
    ``"cylinder"`` (radius, length along z) and ``"box"`` (x, y, z sizes) get the fewest (1 to 4)
    that enclose them within ``max(5 mm, 10 %)`` of their size, or the tightest 4
    (:mod:`ocp.model.capsule_fit`)."""
    return _primitive_capsules(kind, tuple(float(v) for v in size))


@lru_cache(maxsize=256)
def _primitive_capsules(kind: str, size: tuple[float, ...]) -> tuple[Capsule, ...]:
    if kind == "sphere":
        return (Capsule(np.zeros(3), np.zeros(3), size[0]),)
    if kind == "cylinder":
        return capsule_fit.fit_capsules(capsule_fit.cylinder(size[0], size[1]), axes=np.eye(3)).capsules
    if kind == "box":
        return capsule_fit.fit_capsules(capsule_fit.box(size), axes=np.eye(3)).capsules
    raise ValueError(kind)


def capsules_of_points(points: np.ndarray, max_capsules: int = capsule_fit.MAX_CAPSULES) -> tuple[Capsule, ...]:
    """The capsules (1 to ``max_capsules``) that enclose the convex hull of ``points`` (N, 3),
    e.g. a mesh's vertices, within ``max(5 mm, 10 %)`` of its size when they can
    (:mod:`ocp.model.capsule_fit`, along the axes of the hull's smallest box)."""
    shape = _hull(np.asarray(points, float).reshape(-1, 3))
    return capsule_fit.fit_capsules(shape, max_capsules=max_capsules).capsules


def fit_capsule(points: np.ndarray) -> Capsule:
    """The one capsule that encloses ``points`` (N, 3) with the least excess over their hull
    (:func:`capsules_of_points` with one capsule)."""
    return capsules_of_points(points, max_capsules=1)[0]


def _hull(points: np.ndarray) -> capsule_fit.Convex:
    """The hull of ``points``; flat or straight sets are first thickened by 1e-4 of their size
    along their thin directions (a superset, so the capsules still enclose them)."""
    from scipy.spatial import QhullError

    try:
        return capsule_fit.hull(points)
    except (QhullError, ValueError):
        pass
    centre = points.mean(axis=0)
    _, sv, vt = np.linalg.svd(points - centre, full_matrices=False)
    size = float(np.ptp(points @ vt.T, axis=0).max()) or 1e-6
    thin = [vt[k] for k in range(3) if sv[k] <= 1e-9 * max(sv[0], 1e-300)] or [vt[2]]
    offsets = [np.zeros(3)] + [sign * 1e-4 * size * d for d in thin for sign in (-1.0, 1.0)]
    return capsule_fit.hull(np.vstack([points + o for o in offsets]))


def _geometry_capsules(geom, base_dir, fit_meshes: bool) -> list[Capsule]:
    rot, pos = _matrix(geom.origin)
    g = geom.geometry
    if g.cylinder is not None:
        caps = capsules_of_shape("cylinder", (g.cylinder.radius, g.cylinder.length))
    elif g.sphere is not None:
        caps = capsules_of_shape("sphere", (g.sphere.radius,))
    elif g.box is not None:
        caps = capsules_of_shape("box", g.box.size)
    elif g.mesh is not None and fit_meshes:
        points = _mesh_points(g.mesh.filename, g.mesh.scale, base_dir)
        if points is None:
            return []
        caps = capsules_of_points(points)
    else:
        return []
    return [cap.moved(rot, pos) for cap in caps]


def resolve_mesh(filename: str, base_dir) -> Path | None:
    """A mesh file named in a URDF (``package://PKG/...`` or a relative path), looked for next to
    the URDF and in its parent directories, and in the example-robot-data package when installed."""
    rel = filename
    candidates: list[Path] = []
    if filename.startswith("package://"):
        rel = filename[len("package://"):]
    elif filename.startswith("file://"):
        candidates.append(Path(filename[len("file://"):]))
    parts = Path(rel).parts
    roots = [Path(base_dir)] + list(Path(base_dir).resolve().parents) if base_dir is not None else []
    import sysconfig
    share = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
    roots.append(share)
    for root in roots:
        for k in range(len(parts)):
            candidates.append(root / Path(*parts[k:]))
    for path in candidates:
        if path.is_file():
            return path
    return None


def _mesh_points(filename: str, scale, base_dir) -> np.ndarray | None:
    path = resolve_mesh(filename, base_dir)
    if path is None:
        return None
    try:
        import trimesh
    except ImportError:
        return None
    mesh = trimesh.load(str(path), force="mesh")
    points = np.asarray(mesh.vertices, float)
    if scale is not None:
        points = points * np.asarray(scale, float)
    return points
