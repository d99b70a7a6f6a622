"""The robot data model: rigid links joined by revolute joints in a kinematic tree.

This module owns the in-memory description every other part of the package uses
(:class:`Robot`, :class:`Link`, :class:`Joint`, :class:`Capsule`) and the one routine that turns
a description of bodies and joints in *any* frames into it (:func:`assemble_tree`): the URDF
importer, the tree form of the TOML files and :func:`lock_joints` all go through it. It reads
and writes no files (see :mod:`ocp.model.robot` and :mod:`ocp.model.urdf`).

Conventions (SI units, radians)
-------------------------------
* Links are numbered parents first: link 0 is the *root*, the reference body whose attitude the
  planner controls; joint ``k`` (0-based) has child link ``k + 1`` and a parent link with a
  smaller index. A serial chain is the tree in which joint ``k``'s parent is link ``k``.
* Every link frame has its origin at the link's centre of mass, and all link frames are parallel
  when every joint angle is zero. Joint ``k`` turns its child relative to its parent about
  ``axis`` (a unit vector in the parent's frame, equal to it in the child's):
  ``R_child = R_parent @ Rot(axis, +theta_k)`` (right-hand rule).
* ``Joint.at_parent`` points from the parent's CM to the joint (parent frame), ``at_child`` from
  the child's CM to the joint (child frame).
* ``Link.inertia`` is the tensor about the link's CM in the link frame. A *massless* link
  (mass 0, inertia 0) is allowed between joints only: it is the intermediate frame of a
  multi-axis joint built from revolute ones (URDF's usual spherical shoulder or hip).
* Fixed joints, and joints locked at an angle, merge their links into one rigid body: masses
  add, the CM is the mass-weighted mean and the inertia about it follows the parallel-axis
  theorem (:func:`assemble_tree`). The merged link keeps the name of the body nearest the root;
  ``Link.merged`` lists the names it absorbed. Only merged bodies must be physical: a piece with
  a singular or zero inertia (a URDF's placeholder root frame, a massless sensor frame) is fine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from ocp.errors import InputError

__all__ = ["Capsule", "Link", "Joint", "JointPlacement", "Robot", "BodySpec", "JointSpec", "assemble_tree",
           "lock_joints", "robot_specs", "replace_joint", "rotation_about", "check_inertia",
           "unsupported_type_message", "MOVABLE_TYPES", "JOINT_TYPES"]

MOVABLE_TYPES = ("revolute", "continuous")
JOINT_TYPES = MOVABLE_TYPES + ("fixed",)
_UNSUPPORTED = ("prismatic", "floating", "planar")

Fail = Callable[[str, str], InputError]


@dataclass(frozen=True, eq=False)
class Capsule:
    """A capsule: every point within ``radius`` of the segment ``a``-``b``.

    Attributes
    ----------
    a, b : ndarray, shape (3,)
        Segment end points in the link frame (origin at the link's CM), m. ``a == b`` is a sphere.
    radius : float
        m, > 0.
    """

    a: np.ndarray
    b: np.ndarray
    radius: float

    def moved(self, rotation: np.ndarray, offset: np.ndarray) -> "Capsule":
        """The capsule seen from another frame: ``p -> rotation @ p + offset``."""
        return Capsule(rotation @ self.a + offset, rotation @ self.b + offset, self.radius)


@dataclass(frozen=True, eq=False)
class Link:
    """One rigid link.

    Attributes
    ----------
    name : str
    mass : float
        kg, > 0 (0 only for a massless intermediate frame between joints).
    inertia : ndarray, shape (3, 3)
        Inertia tensor about the CM in the link frame, kg m^2.
    capsules : tuple of Capsule
        Collision geometry in the link frame (may be empty).
    merged : tuple of str
        Names of the bodies merged into this link by fixed or locked joints.
    reflected_rotor_inertia : bool
        The tensor includes geared rotor inertia and may break the rigid-body triangle inequality.
    """

    name: str
    mass: float
    inertia: np.ndarray
    capsules: tuple[Capsule, ...] = ()
    merged: tuple[str, ...] = ()
    reflected_rotor_inertia: bool = False

    @property
    def names(self) -> tuple[str, ...]:
        """Its own name and those of the bodies merged into it."""
        return (self.name, *self.merged)


@dataclass(frozen=True, eq=False)
class Joint:
    """One revolute joint of the tree.

    Attributes
    ----------
    name : str
    axis : ndarray, shape (3,)
        Unit axis in the parent link's frame.
    parent, child : int
        0-based link indices (``child`` is the joint's index + 1; ``parent < child``).
    at_parent : ndarray, shape (3,)
        Parent CM -> joint, parent frame, m.
    at_child : ndarray, shape (3,)
        Child CM -> joint, child frame, m.
    limits : tuple of float or None
        (lo, hi) position limits in rad; None when the joint turns freely (continuous).
    max_velocity, max_acceleration : float or None
        rad/s, rad/s^2 (> 0); None when unlimited.
    max_torque : float or None
        N m (> 0), e.g. URDF's ``effort``; None when not given.
    """

    name: str
    axis: np.ndarray
    parent: int
    child: int
    at_parent: np.ndarray
    at_child: np.ndarray
    limits: tuple[float, float] | None = None
    max_velocity: float | None = None
    max_acceleration: float | None = None
    max_torque: float | None = None


@dataclass(frozen=True, eq=False)
class JointPlacement:
    """Where joint ``k`` sits: the two links it connects and its position in each.

    Attributes
    ----------
    parent, child : int
        0-based link indices. Link 0 is the reference body; links are numbered so that joint
        ``k``'s child is link ``k + 1`` and its parent an earlier link (parents first).
    at_parent : ndarray, shape (3,)
        Parent link's CM -> joint, parent link frame, m.
    at_child : ndarray, shape (3,)
        Child link's CM -> joint, child link frame, m.
    """

    parent: int
    child: int
    at_parent: np.ndarray
    at_child: np.ndarray


@dataclass(frozen=True, eq=False)
class Robot:
    """A free-floating tree of ``n`` links and ``j = n - 1`` revolute joints (module docstring).

    Equality and hashing follow the physical parameters and the tree structure (not the names,
    limits or descriptions), so a robot can key a cache of compiled functions.

    Attributes
    ----------
    name, description : str
    links : tuple of Link, length n
    joints : tuple of Joint, length n - 1
    allowed_collisions : tuple of (int, int)
        Link index pairs ``(lo, hi)``, ``lo < hi``, whose capsules may touch.
    source : str
        Where the description came from (not part of equality).
    """

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    description: str = ""
    source: str = field(default="<memory>", compare=False)
    allowed_collisions: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.links)
        if n < 2 or len(self.joints) != n - 1:
            raise InputError(f"a robot needs at least 2 links and one joint fewer than links "
                             f"(got {n} links, {len(self.joints)} joints)", source=self.source, field="joint")
        for k, joint in enumerate(self.joints):
            if joint.child != k + 1 or not 0 <= joint.parent < joint.child:
                raise InputError(f"joints must come parents first: joint {k} ({joint.name}) needs child {k + 1} "
                                 f"and a parent < {k + 1} (got {joint.parent} -> {joint.child})",
                                 source=self.source, field=f"joint[{k + 1}]")
        pairs = tuple(sorted({(min(a, b), max(a, b)) for a, b in self.allowed_collisions}))
        object.__setattr__(self, "allowed_collisions", pairs)

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def topology(self) -> tuple[JointPlacement, ...]:
        """One :class:`JointPlacement` per joint, in joint order."""
        return tuple(JointPlacement(jt.parent, jt.child, jt.at_parent, jt.at_child) for jt in self.joints)

    @property
    def parents(self) -> np.ndarray:
        """Parent link of every link, shape (n,); -1 for the root."""
        return np.array([-1] + [jt.parent for jt in self.joints])

    def tree_path(self, a: int, b: int) -> tuple[list[int], list[int], int]:
        """Links from ``a`` and from ``b`` up to (not including) their meeting link, nearest first,
        and the meeting link (``a`` or ``b`` itself when one is the other's ancestor). Link ``v > 0``
        hangs from joint ``v - 1``, so these lists are also the joints between the two links."""
        parents = self.parents
        up_a, x = [], a
        while x >= 0:
            up_a.append(x)
            x = int(parents[x])
        up_b, x = [], b
        while x not in up_a:
            up_b.append(x)
            x = int(parents[x])
        return up_a[:up_a.index(x)], up_b, x

    @property
    def is_chain(self) -> bool:
        """True when joint ``k`` joins links ``k`` and ``k + 1`` (a serial chain)."""
        return all(jt.parent == k for k, jt in enumerate(self.joints))

    def joints_of(self, link: int) -> list[int]:
        """Indices of the joints at ``link``: its parent joint first (if any), then its children's."""
        own = [link - 1] if link > 0 else []
        return own + [k for k, jt in enumerate(self.joints) if jt.parent == link]

    def subtree(self, joint: int) -> np.ndarray:
        """Boolean mask, shape (n,), of the links that joint ``joint`` moves (its child and below)."""
        moved = np.zeros(self.n_links, bool)
        moved[self.joints[joint].child] = True
        for jt in self.joints[joint + 1:]:  # parents first: one pass finds every descendant
            if moved[jt.parent]:
                moved[jt.child] = True
        return moved

    def link_index(self, name: str) -> int:
        """Index of the link called ``name`` or into which a body of that name was merged."""
        for i, link in enumerate(self.links):
            if name in link.names:
                return i
        raise KeyError(name)

    def joint_index(self, name: str) -> int:
        for k, joint in enumerate(self.joints):
            if joint.name == name:
                return k
        raise KeyError(name)

    @property
    def joint_names(self) -> list[str]:
        return [joint.name for joint in self.joints]

    @property
    def total_mass(self) -> float:
        return float(sum(link.mass for link in self.links))

    @property
    def masses(self) -> np.ndarray:
        """Link masses, shape (n,)."""
        return np.array([link.mass for link in self.links])

    @property
    def axes(self) -> np.ndarray:
        """Joint axes, shape (j, 3)."""
        return np.array([joint.axis for joint in self.joints])

    @property
    def position_limits(self) -> np.ndarray:
        """Position limits, shape (j, 2); +-inf where a joint is unlimited."""
        return np.array([joint.limits if joint.limits is not None else (-np.inf, np.inf)
                         for joint in self.joints], dtype=float).reshape(-1, 2)

    @property
    def velocity_limits(self) -> np.ndarray:
        """Speed limits, shape (j,); inf where unlimited."""
        return np.array([np.inf if joint.max_velocity is None else joint.max_velocity
                         for joint in self.joints], dtype=float)

    @property
    def acceleration_limits(self) -> np.ndarray:
        """Acceleration limits, shape (j,); inf where unlimited."""
        return np.array([np.inf if joint.max_acceleration is None else joint.max_acceleration
                         for joint in self.joints], dtype=float)

    @property
    def torque_limits(self) -> np.ndarray:
        """Torque limits, shape (j,); inf where not given."""
        return np.array([np.inf if joint.max_torque is None else joint.max_torque
                         for joint in self.joints], dtype=float)

    def key(self, geometry: bool = True) -> tuple[float, ...]:
        """Every physical parameter and the tree structure, flattened: the identity used by caches.

        ``geometry=False`` leaves out the collision capsules: the identity of the dynamics alone, for
        caches of results that ignore self-collision (the fastest gait of a lower bound)."""
        values: list[float] = [float(self.n_links)]
        for link in self.links:
            values.append(link.mass)
            values.extend(link.inertia.ravel())
            if not geometry:
                continue
            values.append(float(len(link.capsules)))
            for cap in link.capsules:
                values.extend((*cap.a, *cap.b, cap.radius))
        for joint in self.joints:
            values.extend((float(joint.parent), *joint.axis, *joint.at_parent, *joint.at_child))
        if geometry:
            values.append(float(len(self.allowed_collisions)))
            for pair in self.allowed_collisions:
                values.extend(map(float, pair))
        return tuple(map(float, values))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Robot):
            return NotImplemented
        return self.key() == other.key()

    def __hash__(self) -> int:
        return hash(self.key())

    def with_limits(self, position: np.ndarray | None = None, velocity: np.ndarray | None = None,
                    acceleration: np.ndarray | None = None, torque: np.ndarray | None = None) -> "Robot":
        """A copy with some joint limits replaced (arrays as returned by the properties)."""
        joints = []
        for i, joint in enumerate(self.joints):
            lim = joint.limits
            if position is not None:
                lo, hi = (float(v) for v in position[i])
                lim = None if (math.isinf(lo) and math.isinf(hi)) else (lo, hi)
            vel = joint.max_velocity if velocity is None else _none_if_inf(velocity[i])
            acc = joint.max_acceleration if acceleration is None else _none_if_inf(acceleration[i])
            tq = joint.max_torque if torque is None else _none_if_inf(torque[i])
            joints.append(replace_joint(joint, limits=lim, max_velocity=vel, max_acceleration=acc, max_torque=tq))
        return Robot(self.name, self.links, tuple(joints), self.description, self.source, self.allowed_collisions)


def replace_joint(joint: Joint, **changes) -> Joint:
    """A copy of ``joint`` with some fields changed."""
    values = {f: getattr(joint, f) for f in Joint.__dataclass_fields__}
    values.update(changes)
    return Joint(**values)


def _none_if_inf(value: float) -> float | None:
    return None if math.isinf(float(value)) else float(value)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """``Rot(axis, angle)`` (Rodrigues), shape (3, 3); exactly the identity at angle 0."""
    if angle == 0.0:
        return np.eye(3)
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def check_inertia(inertia: np.ndarray, fld: str, fail: Fail, rigid: bool) -> None:
    """Raise ``fail(fld, ...)`` unless ``inertia`` (3, 3) is symmetric, positive definite and, when
    ``rigid``, satisfies the triangle inequality of its principal moments."""
    scale = float(np.max(np.abs(inertia)))
    if scale == 0.0:
        raise fail(fld, "is all zero; give the inertia tensor about the CM in kg m^2")
    if np.max(np.abs(inertia - inertia.T)) > 1e-9 * scale:
        raise fail(fld, "must be symmetric (I[r][c] == I[c][r])")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if moments[0] <= 1e-12 * scale:
        raise fail(fld, f"must be positive definite (principal moments {moments.tolist()}): no rigid body has it; "
                        "fix the tensor")
    tol = 1e-9 * scale
    if rigid and moments[0] + moments[1] < moments[2] - tol:
        raise fail(fld, "violates the triangle inequality of principal moments "
                        f"({moments[0]:.6g} + {moments[1]:.6g} < {moments[2]:.6g}): no rigid body has "
                        "it; fix the tensor, or set reflected_rotor_inertia = true if it includes "
                        "geared rotor inertia")


# --------------------------------------------------------------------------------------------
# Assembly: bodies and joints in their own frames -> a Robot in ours
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BodySpec:
    """A body in its own frame (any origin, any orientation), as a file describes it.

    Attributes
    ----------
    name : str
    mass : float
        kg (0 for a massless frame).
    com : ndarray, shape (3,)
        CM in the body frame, m.
    inertia : ndarray, shape (3, 3)
        About the CM, body frame, kg m^2.
    capsules : tuple of Capsule
        In the body frame (same origin as ``com``).
    reflected_rotor_inertia : bool
    where : str
        The field that described it, for messages (e.g. ``link[3]``).
    inertial : str
        The field that gave its mass and inertia, for messages (e.g. URDF's ``link[thigh].inertial``);
        empty: ``where``.
    """

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    capsules: tuple[Capsule, ...] = ()
    reflected_rotor_inertia: bool = False
    where: str = ""
    inertial: str = ""


@dataclass(frozen=True, eq=False)
class JointSpec:
    """A joint between two bodies, in the bodies' own frames.

    ``rotation`` is the child body frame's orientation in the parent body frame when the
    angle is zero (URDF's joint origin ``rpy``); ``in_parent`` / ``in_child`` locate the joint
    in each body frame (URDF: the joint origin's ``xyz``, and 0 since a URDF child frame sits at
    its joint); ``axis`` is in the child frame (URDF's convention; equal to the parent frame's
    in ours). ``kind`` is one of :data:`JOINT_TYPES`.
    """

    name: str
    kind: str
    parent: str
    child: str
    in_parent: np.ndarray
    in_child: np.ndarray
    rotation: np.ndarray
    axis: np.ndarray | None
    limits: tuple[float, float] | None = None
    max_velocity: float | None = None
    max_acceleration: float | None = None
    max_torque: float | None = None
    where: str = ""


def assemble_tree(bodies: Sequence[BodySpec], joints: Sequence[JointSpec], name: str, fail: Fail,
                  description: str = "", source: str = "<memory>",
                  locked: Mapping[str, float] | None = None,
                  allowed_collisions: Sequence[tuple[str, str]] = (), hold_massless: bool = False) -> Robot:
    """Build a :class:`Robot` from bodies and joints given in their own frames.

    Steps: check the graph (one root, no cycle, every body reached); place every body in the
    root's frame at the *reference configuration* (movable joints at 0, locked joints at their
    angle); merge the bodies joined by fixed or locked joints (mass, CM, parallel-axis inertia,
    capsules); check each merged body (so a singular or massless piece, such as a URDF root
    frame with a placeholder inertia fixed to the trunk, is fine when the body it belongs to is
    physical); express every link in a frame at its CM parallel to the root's, with joint
    vectors and axes rotated accordingly; order the links parents first, keeping the given joint
    order wherever it already is parents first.

    Parameters
    ----------
    bodies, joints : sequences of BodySpec, JointSpec
    name, description, source : str
    fail : callable ``(field, message) -> InputError``
        Builds the one-line error that names the field.
    locked : mapping of joint name to angle (rad), optional
        Movable joints to hold at an angle; they merge their links like fixed joints.
    allowed_collisions : sequence of (str, str)
        Body names whose links' capsules may touch (names of merged bodies are accepted).
    hold_massless : bool
        Hold every movable joint that moves massless bodies only (no mass and no inertia in its
        child's subtree: it has no dynamics) at rest, at 0 or the limit nearest to it, so that its
        bodies merge into its parent like a locked joint's. Otherwise such a leaf is an error.

    Raises
    ------
    InputError
        (through ``fail``) for an unknown or repeated name, a cycle, a body with two parents,
        more than one root, an unknown locked joint, a massless leaf, a non-physical merged body.
    """
    locked = dict(locked or {})
    index = {}
    for b, body in enumerate(bodies):
        if body.name in index:
            raise fail(f"{body.where}.name", f"link name {body.name!r} is used twice; link names must be unique")
        index[body.name] = b
    joint_names = set()
    parent_joint: dict[int, int] = {}
    for k, jt in enumerate(joints):
        if jt.name in joint_names:
            raise fail(f"{jt.where}.name", f"joint name {jt.name!r} is used twice; joint names must be unique")
        joint_names.add(jt.name)
        for role in ("parent", "child"):
            ref = getattr(jt, role)
            if ref not in index:
                raise fail(f"{jt.where}.{role}", f"unknown link {ref!r}; links are {', '.join(index)}")
        p, c = index[jt.parent], index[jt.child]
        if p == c:
            raise fail(f"{jt.where}.child", f"joint {jt.name!r} joins link {jt.child!r} to itself")
        if c in parent_joint:
            other = joints[parent_joint[c]].name
            raise fail(f"{jt.where}.child", f"link {jt.child!r} is the child of two joints ({other!r} and "
                                            f"{jt.name!r}); in a tree every link but the root has one parent joint")
        parent_joint[c] = k
    for jname in locked:
        if jname not in joint_names:
            raise fail(f"locked.{jname}", f"unknown joint; joints are {', '.join(jt.name for jt in joints)}")
        jt = joints[[j.name for j in joints].index(jname)]
        if jt.kind == "fixed":
            raise fail(f"locked.{jname}", "is a fixed joint already; remove it from locked")
    roots = [b for b in range(len(bodies)) if b not in parent_joint]
    if len(roots) > 1:
        names = ", ".join(repr(bodies[b].name) for b in roots)
        raise fail("joint", f"links {names} are no joint's child: the robot is disconnected (a tree has one "
                            "root); join them with joints or remove the extra links")
    if not roots:
        raise fail("joint", f"the joints form a cycle ({_cycle(joints, index, parent_joint, 0)}); "
                            "a tree has one root link that is no joint's child")
    root = roots[0]

    # parents first, in the given order where possible (stable topological order of the joints)
    placed = {root}
    order: list[int] = []
    pending = list(range(len(joints)))
    while pending:
        for k in pending:
            if index[joints[k].parent] in placed:
                break
        else:
            raise fail("joint", f"the joints form a cycle ({_cycle(joints, index, parent_joint, pending[0])}); "
                                "a tree has one root link that is no joint's child")
        pending.remove(k)
        order.append(k)
        placed.add(index[joints[k].child])
    if hold_massless:
        locked.update(_massless_ends(bodies, joints, index, order, locked))

    # each body in the root frame at the reference configuration: rotation q, frame origin p
    q = {root: np.eye(3)}
    p = {root: np.zeros(3)}
    axis_ref: dict[int, np.ndarray] = {}
    for k in order:
        jt = joints[k]
        a, c = index[jt.parent], index[jt.child]
        turn = np.eye(3)
        if jt.kind != "fixed":
            axis_ref[k] = q[a] @ (jt.rotation @ jt.axis)
            turn = rotation_about(jt.axis, float(locked.get(jt.name, 0.0)))
        q[c] = q[a] @ jt.rotation @ turn
        p[c] = p[a] + q[a] @ jt.in_parent - q[c] @ jt.in_child

    # groups of bodies joined by fixed or locked joints; the group is named by its top body
    group = {root: root}
    for k in order:
        jt = joints[k]
        c = index[jt.child]
        group[c] = group[index[jt.parent]] if (jt.kind == "fixed" or jt.name in locked) else c
    tops = [root] + [index[joints[k].child] for k in order if group[index[joints[k].child]] == index[joints[k].child]]
    members = {t: [b for b in [root] + [index[joints[k].child] for k in order] if group[b] == t] for t in tops}
    movable = [k for k in order if group[index[joints[k].child]] == index[joints[k].child]]
    if not movable:
        raise fail("joint", "no movable joint is left (every joint is fixed or locked); a robot needs at least one")

    # merged mass properties, in the root frame at the reference configuration
    com_w: dict[int, np.ndarray] = {}
    links: dict[int, Link] = {}
    has_children = {group[index[joints[k].parent]] for k in movable}
    for t in tops:
        parts = members[t]
        masses = [bodies[b].mass for b in parts]
        total = float(sum(masses))
        cms = [p[b] + q[b] @ bodies[b].com for b in parts]
        if len(parts) == 1:
            cm = cms[0]
        elif total > 0:
            cm = sum(m * c for m, c in zip(masses, cms)) / total
        else:
            cm = p[t] + q[t] @ bodies[t].com
        inertia = np.zeros((3, 3))
        for b, m, c in zip(parts, masses, cms):
            d = c - cm
            inertia = inertia + q[b] @ bodies[b].inertia @ q[b].T + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
        inertia = 0.5 * (inertia + inertia.T)
        if len(parts) == 1 and np.array_equal(q[t], np.eye(3)):
            inertia = bodies[t].inertia  # untouched: no round-off on bodies already in our frame
        com_w[t] = cm
        capsules = tuple(cap.moved(q[b], p[b] - cm) for b in parts for cap in bodies[b].capsules)
        reflected = any(bodies[b].reflected_rotor_inertia for b in parts)
        where = bodies[t].inertial or bodies[t].where
        merged = "" if len(parts) == 1 else f" (merged with {', '.join(bodies[b].name for b in parts[1:])})"
        if total == 0.0:
            if float(np.max(np.abs(inertia))) > 0.0:
                raise fail(f"{where}.mass{merged}", "must be > 0 kg when the inertia is not zero (got 0.0): a "
                                                    "massless frame has zero inertia")
            if t not in has_children:
                raise fail(f"{where}.mass", f"link {bodies[t].name!r} has no mass and no child link; a massless "
                                            "link is allowed only between joints (give its mass and inertia)")
        else:
            try:
                check_inertia(inertia, f"{where}.inertia{merged}", fail, rigid=not reflected)
            except InputError:
                _name_the_bad_piece([bodies[b] for b in parts[1:]], fail)
                raise
        links[t] = Link(name=bodies[t].name, mass=total, inertia=inertia, capsules=capsules,
                        merged=tuple(bodies[b].name for b in parts[1:]), reflected_rotor_inertia=reflected)

    # number the links parents first and express the joints in link frames (parallel to the root's)
    number = {root: 0}
    for k in movable:
        number[index[joints[k].child]] = len(number)
    out_joints = []
    for k in movable:
        jt = joints[k]
        a, c = index[jt.parent], index[jt.child]
        ga = group[a]
        at_parent = _joint_vector(q[a], jt.in_parent - bodies[a].com, p[a] + q[a] @ bodies[a].com, com_w[ga])
        at_child = _joint_vector(q[c], jt.in_child - bodies[c].com, p[c] + q[c] @ bodies[c].com, com_w[c])
        axis = axis_ref[k]
        if abs(float(np.linalg.norm(axis)) - 1.0) > 4e-16:  # a unit axis is kept bit for bit
            axis = axis / np.linalg.norm(axis)
        out_joints.append(Joint(name=jt.name, axis=axis, parent=number[ga], child=number[c], at_parent=at_parent,
                                at_child=at_child, limits=jt.limits, max_velocity=jt.max_velocity,
                                max_acceleration=jt.max_acceleration, max_torque=jt.max_torque))
    ordered = [links[t] for t in sorted(tops, key=number.__getitem__)]

    pairs = []
    name_to_link = {bodies[b].name: number[group[b]] for b in range(len(bodies))}
    for k, pair in enumerate(allowed_collisions):
        ids = []
        for ref in pair:
            if ref not in name_to_link:
                raise fail(f"allowed_collisions[{k}]", f"unknown link {ref!r}; links are {', '.join(name_to_link)}")
            ids.append(name_to_link[ref])
        if ids[0] != ids[1]:
            pairs.append((ids[0], ids[1]))
    return Robot(name=name, links=tuple(ordered), joints=tuple(out_joints), description=description, source=source,
                 allowed_collisions=tuple(pairs))


def _name_the_bad_piece(pieces: Sequence[BodySpec], fail: Fail) -> None:
    """A merged body is not physical: when one of the pieces merged into it has a clearly negative
    principal moment (a sign typo, not a placeholder's round-off), name that piece instead."""
    for body in pieces:
        moments = np.linalg.eigvalsh(0.5 * (body.inertia + body.inertia.T))
        if moments[0] < -1e-9 * float(np.max(np.abs(moments))):
            raise fail(f"{body.inertial or body.where}.inertia", f"must be positive semi-definite (principal moments "
                                                             f"{moments.tolist()}); fix the tensor")


def _massless_ends(bodies: Sequence[BodySpec], joints: Sequence[JointSpec], index: dict[str, int],
                   order: list[int], locked: Mapping[str, float]) -> dict[str, float]:
    """The movable joints (not locked) whose child's subtree has neither mass nor inertia, each
    with the angle it is held at: 0, or the limit nearest to 0 when 0 is outside its range."""
    empty = {b: bodies[b].mass == 0.0 and not np.any(bodies[b].inertia) for b in range(len(bodies))}
    for k in reversed(order):  # children before parents
        jt = joints[k]
        if not empty[index[jt.child]]:
            empty[index[jt.parent]] = False
    held = {}
    for k in order:
        jt = joints[k]
        if jt.kind != "fixed" and jt.name not in locked and empty[index[jt.child]]:
            lo, hi = jt.limits if jt.limits is not None else (-math.inf, math.inf)
            held[jt.name] = float(min(max(0.0, lo), hi))
    return held


def _joint_vector(rot: np.ndarray, local: np.ndarray, body_cm: np.ndarray, link_cm: np.ndarray) -> np.ndarray:
    """CM -> joint of a link: the body's own vector turned to the reference frame, plus the shift
    from the link's (merged) CM to the body's. Exact when nothing is turned or merged."""
    v = local if np.array_equal(rot, np.eye(3)) else rot @ local
    if body_cm is link_cm or np.array_equal(body_cm, link_cm):
        return v
    return v + (body_cm - link_cm)


def _cycle(joints: Sequence[JointSpec], index: dict[str, int], parent_joint: dict[int, int], start: int) -> str:
    """The names along one cycle reached from joint ``start``'s parent, for the message."""
    names = {v: k for k, v in index.items()}
    seen: list[int] = []
    b = index[joints[start].parent]
    while b not in seen and b in parent_joint:
        seen.append(b)
        b = index[joints[parent_joint[b]].parent]
    loop = seen[seen.index(b):] if b in seen else seen
    return " <- ".join(names[x] for x in loop + loop[:1])


def robot_specs(robot: Robot) -> tuple[list[BodySpec], list[JointSpec]]:
    """The inverse of :func:`assemble_tree` for our own frames: every link a body at its CM."""
    bodies = [BodySpec(link.name, link.mass, np.zeros(3), link.inertia, link.capsules, link.reflected_rotor_inertia,
                       where=f"link[{i + 1}]") for i, link in enumerate(robot.links)]
    joints = [JointSpec(jt.name, "revolute" if jt.limits is not None else "continuous", robot.links[jt.parent].name,
                        robot.links[jt.child].name, jt.at_parent, jt.at_child, np.eye(3), jt.axis, jt.limits,
                        jt.max_velocity, jt.max_acceleration, jt.max_torque, where=f"joint[{k + 1}]")
              for k, jt in enumerate(robot.joints)]
    return bodies, joints


def lock_joints(robot: Robot, angles: Mapping[str, float], source: str | None = None) -> Robot:
    """``robot`` with some joints held at given angles: their links merge into rigid bodies.

    The result's momentum map equals the full robot's with those joints at those angles and
    zero rates. Merged links keep the name of the link nearer the root; a link merged away
    remains addressable by name (:meth:`Robot.link_index`). Angles must lie within the joints'
    limits.

    Parameters
    ----------
    robot : Robot
    angles : mapping of joint name to angle, rad
    source : str, optional
        Names the origin of ``angles`` in messages (default: the robot's source).

    Raises
    ------
    InputError
        For an unknown joint, an angle outside its limits, or when no joint would be left.
    """
    where = source or robot.source

    def fail(fld: str, msg: str) -> InputError:
        return InputError(msg, source=where, field=fld)

    values = {}
    for name, angle in angles.items():
        fld = f"locked.{name}"
        if name not in robot.joint_names:
            raise fail(fld, f"unknown joint; joints are {', '.join(robot.joint_names)}")
        if isinstance(angle, bool) or not isinstance(angle, (int, float)) or not math.isfinite(angle):
            raise fail(fld, f"must be a finite angle in rad (got {angle!r})")
        lim = robot.joints[robot.joint_index(name)].limits
        if lim is not None and not lim[0] <= angle <= lim[1]:
            raise fail(fld, f"{angle:g} rad is outside the joint's limits [{lim[0]:g}, {lim[1]:g}]")
        values[name] = float(angle)
    if not values:
        return robot
    bodies, joints = robot_specs(robot)
    merged_names = {b.name: link.merged for b, link in zip(bodies, robot.links)}
    out = assemble_tree(bodies, joints, robot.name, fail, robot.description, robot.source, locked=values,
                        allowed_collisions=[(robot.links[a].name, robot.links[b].name)
                                            for a, b in robot.allowed_collisions])
    # keep the names of bodies merged earlier
    links = tuple(Link(link.name, link.mass, link.inertia, link.capsules,
                       tuple(n for own in link.names for n in (own, *merged_names.get(own, ())) if n != link.name),
                       link.reflected_rotor_inertia) for link in out.links)
    return Robot(out.name, links, out.joints, out.description, out.source, out.allowed_collisions)


def unsupported_type_message(kind: str) -> str:
    """The one-line reason a joint type is refused (files name the joint in the field)."""
    return (f"joint type {kind!r} is not supported: a free-floating reorientation uses revolute or continuous "
            "joints (fixed joints merge their links); make it revolute, fixed, or lock it")
