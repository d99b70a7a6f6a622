"""Robot files: the TOML format (chain and tree forms), its validation, and the writer.

The data model itself (links, joints, trees, merging) is :mod:`ocp.model.tree`; its types are
re-exported here. :func:`load_robot` takes a built-in name, a ``.toml`` file or a ``.urdf``
file (:mod:`ocp.model.urdf`); :func:`robot_to_toml` writes any robot back as TOML so that
``parse_robot(robot_to_toml(robot)) == robot``.

Chain form (every file written before trees existed is one)
-----------------------------------------------------------
``[[link]]`` tables in chain order, ``[[joint]]`` tables one between each pair. Link ``i``
gives ``to_next_joint`` (thesis ``r0_i``: CM -> joint with the next link) and ``to_prev_joint``
(thesis ``l0_i``: CM -> joint with the previous link), both in its own frame; joint ``i``'s
``axis`` is in link ``i``'s frame.

Tree form
---------
Every ``[[joint]]`` names its ``parent`` and ``child`` link and gives ``at_parent`` / ``at_child``
(CM -> joint in each link's frame); links carry no joint vectors and may come in any order
(they are re-ordered parents first; the root, the one link that is no joint's child, is the
reference body). ``type`` is ``"revolute"`` (default), ``"continuous"`` (no ``limits``) or
``"fixed"`` (no ``axis``; its two links merge into one rigid body). A link of mass 0 with zero
inertia is allowed between joints (an intermediate frame).

Both forms
----------
``inertia`` is the tensor about the link's CM in the link frame; it must be symmetric, positive
definite and satisfy the rigid-body triangle inequality of its principal moments, unless the
link sets ``reflected_rotor_inertia = true``: an effective tensor that includes a geared motor's
rotor inertia seen through the gearbox (thesis eq. 3.1) is not a rigid body's and may break it
(the thesis's distal link does). ``[[link.capsule]]`` tables (``a``, ``b``: segment end points
in the link frame about the CM, m; ``radius``, m) give collision geometry; the top-level
``allowed_collisions = [["name1", "name2"], ...]`` lists link pairs whose capsules may touch.
Joints may give ``limits = [lo, hi]`` (rad), ``max_velocity`` (rad/s), ``max_acceleration``
(rad/s^2) and ``max_torque`` (N m).

Convention: all link frames are parallel when every joint angle is zero and
``R_child = R_parent @ Rot(axis, +theta)``. The thesis prints eq. (1.9)/(A.2) as
``[[c, s, 0], [-s, c, 0], [0, 0, 1]]``, which read as an active rotation is ``Rot(e, -theta)``,
i.e. the opposite sign of ours. But its 3D example (section 2.1.2.5: start shape
``[pi/2, 0, pi/2]`` with eta = 4, final state with eta = 0.0805) is reproduced by our model only
with the *same* sign (with the angles negated eta starts at 2), so that matrix is best read as
the change of frame from i to i - 1, and the thesis's joint angles as meaning what ours do
(tests/test_scenarios.py checks eta = 4).
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ocp.errors import InputError, RobotFileError
from ocp.model.fields import number, parse_capsules, reject_unknown as _reject_unknown, vector
from ocp.model.urdf import load_urdf
from ocp.model.tree import (JOINT_TYPES, BodySpec, Capsule, Joint, JointPlacement, JointSpec, Link, Robot,
                            assemble_tree, check_inertia, lock_joints, unsupported_type_message)

__all__ = ["Capsule", "Link", "Joint", "JointPlacement", "Robot", "load_robot", "parse_robot", "robot_to_toml",
           "lock_joints", "builtin_robots", "builtin_names", "read_named_toml"]

_TOP_KEYS = {"name", "description", "link", "joint", "allowed_collisions"}
_LINK_KEYS = {"name", "mass", "inertia", "to_next_joint", "to_prev_joint", "reflected_rotor_inertia", "capsule"}
_TREE_LINK_KEYS = {"name", "mass", "inertia", "reflected_rotor_inertia", "capsule"}
_JOINT_KEYS = {"name", "type", "axis", "limits", "max_velocity", "max_acceleration", "max_torque"}
_TREE_JOINT_KEYS = _JOINT_KEYS | {"parent", "child", "at_parent", "at_child"}


def builtin_names(package: str) -> list[str]:
    """Names of the ``*.toml`` files shipped in ``package`` (``"ocp.model.robots"``, ``"ocp.scenarios"``)."""
    return sorted(p.name[:-5] for p in resources.files(package).iterdir() if p.name.endswith(".toml"))


def builtin_robots() -> list[str]:
    """Names of the robots shipped with the package."""
    return builtin_names("ocp.model.robots")


def read_named_toml(name_or_path: str | Path, package: str, kind: str,
                    error: type[InputError] = InputError) -> tuple[str, str, Path | None]:
    """The text of a built-in TOML by name, or of a file by path: ``(text, source, path)``.

    A name ending in ``.toml``, containing ``/`` or naming an existing file is a path (``path``
    is then set); anything else must be one of ``builtin_names(package)`` (``path`` is None).
    Failures raise ``error`` with one line naming ``kind`` and the fix.
    """
    text_name = str(name_or_path)
    path = Path(text_name)
    names = builtin_names(package)
    if path.suffix == ".toml" or path.is_file() or "/" in text_name:
        if not path.is_file():
            raise error(f"no such file; give a {kind} TOML path or one of the built-ins ({', '.join(names)})",
                        source=text_name)
        try:
            return path.read_text(encoding="utf-8"), text_name, path
        except (OSError, UnicodeDecodeError) as exc:
            raise error(f"cannot read the file ({' '.join(str(exc).split())})", source=text_name) from None
    if text_name not in names:
        raise error(f"unknown {kind}; built-ins are {', '.join(names)}, or give a path to a .toml file",
                    source=text_name)
    return resources.files(package).joinpath(f"{text_name}.toml").read_text(encoding="utf-8"), \
        f"{text_name} (built-in)", None


def load_robot(name_or_path: str | Path, max_acceleration: float | None = None) -> Robot:
    """Load a built-in robot by name (e.g. ``"planar3"``), a robot TOML file or a URDF file.

    A path ending in ``.urdf`` is imported by :func:`ocp.model.urdf.load_urdf` (with the
    overrides file next to it, ``robot.urdf`` -> ``robot.overrides.toml``, when present);
    ``max_acceleration`` (rad/s^2) is then the limit of every joint that has none.

    Raises
    ------
    RobotFileError
        When the file is missing, malformed or describes a non-physical robot. The message
        names the file and the field.
    """
    if str(name_or_path).lower().endswith(".urdf"):
        return load_urdf(name_or_path, max_acceleration=max_acceleration)
    text, source, _ = read_named_toml(name_or_path, "ocp.model.robots", "robot", RobotFileError)
    return parse_robot(text, source=source)


def parse_robot(text: str, source: str = "<string>") -> Robot:
    """Parse and validate the TOML text of a robot description (see the module docstring)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"not valid TOML ({' '.join(str(exc).split())})", source=source) from None

    def fail(fld: str, msg: str) -> RobotFileError:
        return RobotFileError(msg, source=source, field=fld)

    _reject_unknown(data, _TOP_KEYS, "", fail)
    name = data.get("name", Path(source).stem if source.endswith(".toml") else "robot")
    if not isinstance(name, str):
        raise fail("name", "must be a string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise fail("description", "must be a string")
    raw_links = data.get("link")
    raw_joints = data.get("joint", [])
    if not isinstance(raw_links, list) or len(raw_links) < 2:
        raise fail("link", "a robot needs at least 2 [[link]] tables (a free base and one more body)")
    if not isinstance(raw_joints, list):
        raise fail("joint", "must be an array of [[joint]] tables")
    for i, raw in enumerate(raw_links):
        if not isinstance(raw, dict):
            raise fail(f"link[{i + 1}]", "must be a table")
    for i, raw in enumerate(raw_joints):
        if not isinstance(raw, dict):
            raise fail(f"joint[{i + 1}]", "must be a table")
    allowed = _allowed_pairs(data.get("allowed_collisions", []), fail)
    tree = any(key in raw for raw in raw_joints for key in ("parent", "child", "at_parent", "at_child"))
    if tree:
        bodies, joints = _tree_specs(raw_links, raw_joints, fail)
    else:
        bodies, joints = _chain_specs(raw_links, raw_joints, fail)
    return assemble_tree(bodies, joints, name, fail, description, source, allowed_collisions=allowed)


def _allowed_pairs(raw: Any, fail) -> list[tuple[str, str]]:
    if not isinstance(raw, list):
        raise fail("allowed_collisions", 'must be a list of link-name pairs, e.g. [["thigh", "body"]]')
    pairs = []
    for k, pair in enumerate(raw):
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(v, str) for v in pair)):
            raise fail(f"allowed_collisions[{k}]", f"must be a pair of link names (got {pair!r})")
        pairs.append((pair[0], pair[1]))
    return pairs


def _mass_inertia(raw: dict, where: str, fail, massless_ok: bool, tree: bool = False) -> tuple[float, np.ndarray, bool]:
    if "mass" not in raw:
        raise fail(f"{where}.mass", "missing; give the link mass in kg")
    mass = number(raw["mass"], f"{where}.mass", fail)
    if mass < 0 or (mass == 0 and not massless_ok):
        hint = "; a massless link is allowed only between joints (it must have a child)" if mass == 0 and tree else ""
        raise fail(f"{where}.mass", f"must be > 0 kg (got {mass}){hint}")
    reflected = raw.get("reflected_rotor_inertia", False)
    if not isinstance(reflected, bool):
        raise fail(f"{where}.reflected_rotor_inertia", "must be true or false")
    if mass == 0 and "inertia" not in raw:
        return 0.0, np.zeros((3, 3)), reflected
    if "inertia" not in raw:
        raise fail(f"{where}.inertia", "missing; give the 3x3 inertia tensor about the CM in kg m^2")
    rows = raw["inertia"]
    if not isinstance(rows, list) or len(rows) != 3:
        raise fail(f"{where}.inertia", "must be a 3x3 matrix (a list of 3 rows of 3 numbers)")
    inertia = np.array([vector(row, 3, f"{where}.inertia[{r}]", fail) for r, row in enumerate(rows)])
    if mass == 0:
        if np.any(inertia != 0):
            raise fail(f"{where}.inertia", "must be all zero for a massless link (mass = 0)")
    else:
        check_inertia(inertia, f"{where}.inertia", fail, rigid=not reflected)
    return mass, inertia, reflected


def _joint_fields(raw: dict, where: str, fail, tree: bool) -> dict:
    """type, axis, limits, rate limits and torque of one [[joint]] table."""
    _reject_unknown(raw, _TREE_JOINT_KEYS if tree else _JOINT_KEYS, f"{where}.", fail)
    kind = raw.get("type", "revolute")
    if not isinstance(kind, str):
        raise fail(f"{where}.type", f"must be a string (got {kind!r})")
    if kind not in JOINT_TYPES:
        raise fail(f"{where}.type", unsupported_type_message(kind))
    if kind == "fixed" and not tree:
        raise fail(f"{where}.type", "a fixed joint needs the tree form (parent, child, at_parent, at_child)")
    out: dict = {"kind": kind, "axis": None, "limits": None}
    if kind == "fixed":
        for key in ("axis", "limits", "max_velocity", "max_acceleration", "max_torque"):
            if key in raw:
                raise fail(f"{where}.{key}", "not allowed on a fixed joint; remove it")
        return out
    if "axis" not in raw:
        raise fail(f"{where}.axis", "missing; give the joint axis as a 3-vector in the parent link's frame")
    axis = vector(raw["axis"], 3, f"{where}.axis", fail)
    scale = float(np.max(np.abs(axis)))
    direction = axis / scale if scale > 0 else axis  # scaled first: huge entries overflow the norm
    length = scale * float(np.linalg.norm(direction))
    if length < 1e-12:
        raise fail(f"{where}.axis", "must be a non-zero vector")
    # a unit axis is kept bit for bit (so that written files read back equal)
    out["axis"] = axis if abs(length - 1.0) <= 4e-16 else direction / np.linalg.norm(direction)
    if "limits" in raw:
        if kind == "continuous":
            raise fail(f"{where}.limits", "a continuous joint has no position limits; remove them or use "
                                          'type = "revolute"')
        lo, hi = vector(raw["limits"], 2, f"{where}.limits", fail)
        if lo >= hi:
            raise fail(f"{where}.limits", f"need lo < hi (got [{lo}, {hi}]); omit the key for a free joint")
        out["limits"] = (float(lo), float(hi))
    for key, unit in (("max_velocity", "rad/s"), ("max_acceleration", "rad/s^2"), ("max_torque", "N m")):
        if key in raw:
            value = number(raw[key], f"{where}.{key}", fail)
            if value <= 0:
                raise fail(f"{where}.{key}", f"must be > 0 {unit} (got {value}); omit the key for no limit")
            out[key] = value
    return out


def _spec(name: str, parent: str, child: str, in_parent: np.ndarray, in_child: np.ndarray, fields: dict,
          where: str) -> JointSpec:
    return JointSpec(name=name, kind=fields["kind"], parent=parent, child=child, in_parent=in_parent,
                     in_child=in_child, rotation=np.eye(3), axis=fields["axis"], limits=fields["limits"],
                     max_velocity=fields.get("max_velocity"), max_acceleration=fields.get("max_acceleration"),
                     max_torque=fields.get("max_torque"), where=where)


def _chain_specs(raw_links: list, raw_joints: list, fail) -> tuple[list[BodySpec], list[JointSpec]]:
    n = len(raw_links)
    if len(raw_joints) != n - 1:
        raise fail("joint", f"{n} links need {n - 1} [[joint]] tables (one between each pair), "
                            f"found {len(raw_joints)}")
    bodies, vectors = [], []
    for i, raw in enumerate(raw_links):
        where = f"link[{i + 1}]"
        _reject_unknown(raw, _LINK_KEYS, f"{where}.", fail)
        mass, inertia, reflected = _mass_inertia(raw, where, fail, massless_ok=False)
        found = {}
        for key, needed, role in (("to_next_joint", i < n - 1, "the last link has no next joint"),
                                  ("to_prev_joint", i > 0, "the first link has no previous joint")):
            if needed and key not in raw:
                raise fail(f"{where}.{key}", "missing; give the vector from this link's CM to the "
                                             f"{'next' if key == 'to_next_joint' else 'previous'} joint (m, link frame)")
            if not needed and key in raw:
                raise fail(f"{where}.{key}", f"not allowed here ({role}); remove it")
            found[key] = vector(raw[key], 3, f"{where}.{key}", fail) if needed else None
        vectors.append(found)
        capsules = parse_capsules(raw.get("capsule", []), f"{where}.capsule", fail)
        # chain files may repeat link names: the assembly keys bodies by position, names come back below
        bodies.append(BodySpec(f"#{i}", mass, np.zeros(3), inertia, capsules, reflected, where=where))
    joints = []
    for k, raw in enumerate(raw_joints):
        where = f"joint[{k + 1}]"
        fields = _joint_fields(raw, where, fail, tree=False)
        joints.append(_spec(str(raw.get("name", f"j{k + 1}")), f"#{k}", f"#{k + 1}", vectors[k]["to_next_joint"],
                            vectors[k + 1]["to_prev_joint"], fields, where))
    names = [str(raw.get("name", f"link{i + 1}")) for i, raw in enumerate(raw_links)]
    return [_renamed(b, names[i]) for i, b in enumerate(bodies)], [_rekeyed(j, names) for j in joints]


def _renamed(body: BodySpec, name: str) -> BodySpec:
    return BodySpec(name, body.mass, body.com, body.inertia, body.capsules, body.reflected_rotor_inertia, body.where)


def _rekeyed(joint: JointSpec, names: list[str]) -> JointSpec:
    values = {f: getattr(joint, f) for f in JointSpec.__dataclass_fields__}
    values["parent"], values["child"] = names[int(joint.parent[1:])], names[int(joint.child[1:])]
    return JointSpec(**values)


def _tree_specs(raw_links: list, raw_joints: list, fail) -> tuple[list[BodySpec], list[JointSpec]]:
    # which links have children decides where a massless link is allowed; checked again after merging
    parents = {raw.get("parent") for raw in raw_joints}
    bodies = []
    for i, raw in enumerate(raw_links):
        where = f"link[{i + 1}]"
        for key in ("to_next_joint", "to_prev_joint"):
            if key in raw:
                raise fail(f"{where}.{key}", "not allowed in the tree form (joints give parent, child, at_parent "
                                             "and at_child); remove it")
        _reject_unknown(raw, _TREE_LINK_KEYS, f"{where}.", fail)
        if "name" not in raw:
            raise fail(f"{where}.name", "missing; in the tree form joints name their parent and child links")
        name = raw["name"]
        if not isinstance(name, str) or not name:
            raise fail(f"{where}.name", f"must be a non-empty string (got {name!r})")
        mass, inertia, reflected = _mass_inertia(raw, where, fail, massless_ok=name in parents, tree=True)
        capsules = parse_capsules(raw.get("capsule", []), f"{where}.capsule", fail)
        bodies.append(BodySpec(name, mass, np.zeros(3), inertia, capsules, reflected, where=where))
    joints = []
    for k, raw in enumerate(raw_joints):
        where = f"joint[{k + 1}]"
        fields = _joint_fields(raw, where, fail, tree=True)
        ends = []
        for key in ("parent", "child"):
            if key not in raw:
                raise fail(f"{where}.{key}", f"missing; in the tree form every joint names its {key} link")
            if not isinstance(raw[key], str):
                raise fail(f"{where}.{key}", f"must be a link name (got {raw[key]!r})")
            ends.append(raw[key])
        vecs = []
        for key, frame in (("at_parent", "parent"), ("at_child", "child")):
            if key not in raw:
                raise fail(f"{where}.{key}", f"missing; give the vector from the {frame} link's CM to the joint "
                                             f"(m, {frame} frame)")
            vecs.append(vector(raw[key], 3, f"{where}.{key}", fail))
        joints.append(_spec(str(raw.get("name", f"j{k + 1}")), ends[0], ends[1], vecs[0], vecs[1], fields, where))
    return bodies, joints


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


def _fmt(value: float) -> str:
    """Shortest text that reads back as the same float (TOML spells inf/nan alike, never needed here)."""
    return repr(float(value))


def _vec(values) -> str:
    return "[" + ", ".join(_fmt(v) for v in values) + "]"


def _mat(m: np.ndarray) -> str:
    return "[" + ", ".join(_vec(row) for row in m) + "]"


def _str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def robot_to_toml(robot: Robot, header: str = "") -> str:
    """The TOML text of ``robot``: the chain form for a serial chain, else the tree form.

    Floats are written with ``repr``, so ``parse_robot(robot_to_toml(robot)) == robot`` exactly
    (names of merged bodies are not kept: the merged link is written as one).

    Parameters
    ----------
    robot : Robot
    header : str
        Comment lines to put first (each written as ``# ...``).
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"name = {_str(robot.name)}"]
    if robot.description:
        lines.append(f"description = {_str(robot.description)}")
    if robot.allowed_collisions:
        pairs = ", ".join(f"[{_str(robot.links[a].name)}, {_str(robot.links[b].name)}]"
                          for a, b in robot.allowed_collisions)
        lines.append(f"allowed_collisions = [{pairs}]")
    chain = robot.is_chain and all(link.mass > 0 for link in robot.links)
    for i, link in enumerate(robot.links):
        lines += ["", "[[link]]", f"name = {_str(link.name)}", f"mass = {_fmt(link.mass)}"]
        if link.merged:
            lines.insert(len(lines) - 2, f"# merged: {', '.join(link.merged)}")
        if link.mass > 0 or np.any(link.inertia != 0):
            lines.append(f"inertia = {_mat(link.inertia)}")
        if link.reflected_rotor_inertia:
            lines.append("reflected_rotor_inertia = true")
        if chain:
            if i < robot.n_links - 1:
                lines.append(f"to_next_joint = {_vec(robot.joints[i].at_parent)}")
            if i > 0:
                lines.append(f"to_prev_joint = {_vec(robot.joints[i - 1].at_child)}")
        for cap in link.capsules:
            lines += ["[[link.capsule]]", f"a = {_vec(cap.a)}", f"b = {_vec(cap.b)}", f"radius = {_fmt(cap.radius)}"]
    for joint in robot.joints:
        lines += ["", "[[joint]]", f"name = {_str(joint.name)}"]
        if not chain:
            lines += [f"parent = {_str(robot.links[joint.parent].name)}", f"child = {_str(robot.links[joint.child].name)}",
                      f"at_parent = {_vec(joint.at_parent)}", f"at_child = {_vec(joint.at_child)}"]
        lines.append(f"axis = {_vec(joint.axis)}")
        if joint.limits is not None:
            lines.append(f"limits = {_vec(joint.limits)}")
        for key in ("max_velocity", "max_acceleration", "max_torque"):
            value = getattr(joint, key)
            if value is not None:
                lines.append(f"{key} = {_fmt(value)}")
    return "\n".join(lines) + "\n"
