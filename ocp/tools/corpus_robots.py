"""The robots of the corpus (:mod:`ocp.tools.corpus`): random chains and trees written as URDF,
and the public URDFs taken from example-robot-data.

* :class:`GeneratedRobot`: a URDF described link by link and joint by joint
  (:class:`UrdfLink`, :class:`UrdfJoint`, collision :class:`Cylinder` s), with its text
  (:meth:`~GeneratedRobot.urdf`), its overrides file (:meth:`~GeneratedRobot.overrides`: the
  acceleration limits URDF cannot carry) and an independent check that a shape keeps its
  capsules apart (:meth:`~GeneratedRobot.start_clearance`: our own forward kinematics of the
  file, so that the corpus does not lean on the importer it measures);
* :func:`random_chain_urdf` and :func:`random_tree_urdf`: the seeded generators;
* :data:`PUBLIC_ROBOTS`: the example-robot-data robots, their nominal shapes, and
  :func:`package_robots_dir` to find the installed package. Their overrides files are
  ``ocp/tools/corpus_overrides/NAME.overrides.toml`` (package data).

Pure: no solving, no files written; equal arguments give equal bytes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from ocp.errors import InputError

__all__ = ["Cylinder", "UrdfLink", "UrdfJoint", "GeneratedRobot", "PublicRobot", "PUBLIC_ROBOTS", "MAX_TREE_JOINTS",
           "random_chain_urdf", "random_tree_urdf", "package_robots_dir", "package_version", "overrides_text",
           "urdf_joints", "srdf_state", "fmt_number", "fmt_vector"]

MAX_TREE_JOINTS = 10
"""Most moving joints a random tree gets (limbs' links first, second axes while some are left)."""

# --------------------------------------------------------------------------------------------
# URDF writing
# --------------------------------------------------------------------------------------------

Vec3 = tuple[float, float, float]
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class Cylinder:
    """A collision cylinder that the URDF importer reads as the capsule of segment ``a``-``b``.

    Written as a ``<cylinder>`` of length ``|b - a| - 2 radius`` about the segment's midpoint, its
    z axis along ``b - a``: the importer's capsule of it (the cylinder's axis plus ``radius``)
    spans exactly ``a`` to ``b``. Points in the URDF link frame, m.
    """

    a: Vec3
    b: Vec3
    radius: float


@dataclass(frozen=True)
class UrdfLink:
    """One ``<link>``.

    Attributes
    ----------
    mass : float or None
        kg. None writes no ``<inertial>`` (a massless frame); 0.0 writes ``<mass value="0"/>``
        with a zero tensor (the other way real URDFs write one).
    com : tuple of float, shape (3,)
        CM in the link frame, m.
    inertia : tuple of float, shape (6,)
        ``ixx, ixy, ixz, iyy, iyz, izz`` about the CM, link frame, kg m^2.
    cylinders : tuple of Cylinder
        Collision geometry.
    """

    name: str
    mass: float | None
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: tuple[float, ...] = (0.0,) * 6
    cylinders: tuple[Cylinder, ...] = ()


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>``: ``kind`` is revolute, continuous or fixed; ``xyz``/``rpy`` its origin in the
    parent's frame; ``axis`` in its own frame; ``limits`` (lo, hi) rad for revolute joints;
    ``velocity`` rad/s in the URDF and ``max_acceleration`` rad/s^2 in the overrides file."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (1.0, 0.0, 0.0)
    limits: tuple[float, float] | None = None
    velocity: float | None = None
    max_acceleration: float | None = None


def fmt_number(v: float) -> str:
    v = float(v)
    return "0" if abs(v) < 1e-14 else f"{v:.10g}"


def fmt_vector(v: Iterable[float]) -> str:
    return " ".join(fmt_number(x) for x in v)


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF's ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cx, sx, cy, sy, cz, sz = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _matrix_rpy(m: np.ndarray) -> Vec3:
    """The URDF ``rpy`` of a rotation matrix (the inverse of :func:`_rpy_matrix`)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(m[2, 0]))))
    if abs(m[2, 0]) < 1.0 - 1e-12:
        roll = math.atan2(m[2, 1], m[2, 2])
        yaw = math.atan2(m[1, 0], m[0, 0])
    else:  # gimbal lock: put the whole turn about x
        roll, yaw = math.atan2(-m[1, 2], m[1, 1]), 0.0
    return (roll, pitch, yaw)


def _axis_rotation(axis: Sequence[float], angle: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * kx @ kx


def _z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``direction`` (unit)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class GeneratedRobot:
    """A robot of the corpus written as URDF: links and joints parents first, root first.

    Attributes
    ----------
    name : str
    group : str
        ``"chains"`` or ``"trees"``.
    description : str
        One line, written as a comment at the top of the URDF.
    links : tuple of UrdfLink
    joints : tuple of UrdfJoint
    """

    name: str
    group: str
    description: str
    links: tuple[UrdfLink, ...]
    joints: tuple[UrdfJoint, ...]

    @property
    def moving_joints(self) -> tuple[str, ...]:
        """Names of the revolute and continuous joints, in file order."""
        return tuple(j.name for j in self.joints if j.kind != "fixed")

    @property
    def fixed_joints(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints if j.kind == "fixed")

    @property
    def massless_frames(self) -> tuple[str, ...]:
        """Massless links between two moving joints: the intermediate frames of 2-axis joints."""
        moving_child = {j.child for j in self.joints if j.kind != "fixed"}
        moving_parent = {j.parent for j in self.joints if j.kind != "fixed"}
        return tuple(link.name for link in self.links if not link.mass and link.name in moving_child
                     and link.name in moving_parent)

    def joint(self, name: str) -> UrdfJoint:
        return next(j for j in self.joints if j.name == name)

    def urdf(self) -> str:
        """The URDF text (deterministic: the same robot gives the same bytes)."""
        out = ['<?xml version="1.0"?>', f"<!-- {self.description} -->", f'<robot name="{self.name}">']
        for link in self.links:
            out.append(f'  <link name="{link.name}">')
            if link.mass is not None:
                i = link.inertia
                tensor = " ".join(f'{key}="{fmt_number(v)}"' for key, v in zip(_INERTIA_KEYS, i, strict=True))
                out += ["    <inertial>", f'      <origin xyz="{fmt_vector(link.com)}" rpy="0 0 0"/>',
                        f'      <mass value="{fmt_number(link.mass)}"/>', f"      <inertia {tensor}/>", "    </inertial>"]
            for cyl in link.cylinders:
                a, b = np.asarray(cyl.a, float), np.asarray(cyl.b, float)
                length = float(np.linalg.norm(b - a)) - 2.0 * cyl.radius
                centre, rpy = fmt_vector(0.5 * (a + b)), fmt_vector(_matrix_rpy(_z_to(b - a)))
                shape = f'<cylinder radius="{fmt_number(cyl.radius)}" length="{fmt_number(length)}"/>'
                out += ["    <collision>", f'      <origin xyz="{centre}" rpy="{rpy}"/>',
                        f"      <geometry>{shape}</geometry>", "    </collision>"]
            out.append("  </link>")
        for jt in self.joints:
            out += [f'  <joint name="{jt.name}" type="{jt.kind}">', f'    <parent link="{jt.parent}"/>',
                    f'    <child link="{jt.child}"/>',
                    f'    <origin xyz="{fmt_vector(jt.xyz)}" rpy="{fmt_vector(jt.rpy)}"/>']
            if jt.kind != "fixed":
                out.append(f'    <axis xyz="{fmt_vector(jt.axis)}"/>')
                bounds = f'lower="{fmt_number(jt.limits[0])}" upper="{fmt_number(jt.limits[1])}" ' if jt.limits else ""
                out.append(f'    <limit {bounds}effort="0" velocity="{fmt_number(jt.velocity)}"/>')
            out.append("  </joint>")
        out.append("</robot>")
        return "\n".join(out) + "\n"

    def overrides(self) -> str:
        """The overrides file beside the URDF: each moving joint's acceleration limit."""
        out = [f"# {self.name}: what its URDF cannot say. Acceleration limits (rad/s^2): drawn with the robot,",
               "# uniform in 100-400. effort = 0 in the URDF: no torque limit."]
        for jt in self.joints:
            if jt.kind != "fixed":
                out += ["", f"[joint.{jt.name}]", f"max_acceleration = {fmt_number(jt.max_acceleration)}"]
        return "\n".join(out) + "\n"

    # -- the start shapes' collision check, independent of the planner's model -------------------

    def _poses(self, angles: Mapping[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World rotation and origin of every link frame at these joint angles (root at rest)."""
        poses = {self.links[0].name: (np.eye(3), np.zeros(3))}
        for jt in self.joints:
            rot, pos = poses[jt.parent]
            r = rot @ _rpy_matrix(jt.rpy)
            if jt.kind != "fixed":
                r = r @ _axis_rotation(jt.axis, angles.get(jt.name, 0.0))
            poses[jt.child] = (r, pos + rot @ np.asarray(jt.xyz, float))
        return poses

    def _checked_pairs(self) -> tuple[list[tuple[str, str]], dict[str, str]]:
        """Body pairs whose capsules the planner checks, and each link's body (the first link of the
        group that fixed joints merge). Pairs joined by a joint, or through massless bodies only,
        are left out, as :func:`ocp.model.collision.collision_pairs` does."""
        names = [link.name for link in self.links]
        body_of = {n: n for n in names}
        for jt in self.joints:
            if jt.kind == "fixed":
                body_of[jt.child] = body_of[jt.parent]
        bodies = sorted(set(body_of.values()), key=names.index)
        mass = {b: sum(link.mass or 0.0 for link in self.links if body_of[link.name] == b) for b in bodies}
        parent = {body_of[jt.child]: body_of[jt.parent] for jt in self.joints if jt.kind != "fixed"}
        has = {body_of[link.name] for link in self.links if link.cylinders}

        def up(b: str) -> list[str]:
            out = [b]
            while out[-1] in parent:
                out.append(parent[out[-1]])
            return out

        pairs = []
        for i, a in enumerate(bodies):
            for b in bodies[i + 1:]:
                if a not in has or b not in has:
                    continue
                up_a, up_b = up(a), up(b)
                meet = next(x for x in up_a if x in up_b)
                between = [x for x in up_a[:up_a.index(meet) + 1] + up_b[:up_b.index(meet)] if x not in (a, b)]
                if not all(mass[x] == 0.0 for x in between):
                    pairs.append((a, b))
        return pairs, body_of

    def start_clearance(self, angles: Mapping[str, float]) -> float:
        """Smallest distance between the capsules of checked pairs at these angles, m (inf: none)."""
        from ocp.model.collision import segment_distance

        pairs, body_of = self._checked_pairs()
        if not pairs:
            return math.inf
        poses = self._poses(angles)
        caps: dict[str, list[tuple[np.ndarray, np.ndarray, float]]] = {}
        for link in self.links:
            rot, pos = poses[link.name]
            for cyl in link.cylinders:  # the capsule's segment is the cylinder's axis: a to b inset by the radius
                a, b = np.asarray(cyl.a, float), np.asarray(cyl.b, float)
                inset = cyl.radius * (b - a) / np.linalg.norm(b - a)
                caps.setdefault(body_of[link.name], []).append((pos + rot @ (a + inset), pos + rot @ (b - inset),
                                                                cyl.radius))
        best = math.inf
        for a, b in pairs:
            for p0, p1, r1 in caps[a]:
                for q0, q1, r2 in caps[b]:
                    d = float(segment_distance(p0, p1, q0, q1)[0]) - r1 - r2
                    best = min(best, d)
        return best


def _inertia6(tensor: np.ndarray) -> tuple[float, ...]:
    t = 0.5 * (tensor + tensor.T)
    return (float(t[0, 0]), float(t[0, 1]), float(t[0, 2]), float(t[1, 1]), float(t[1, 2]), float(t[2, 2]))


def _limits(rng: np.random.Generator) -> tuple[str, tuple[float, float] | None, float, float]:
    """Kind, range, speed and acceleration limit of one random joint: about 60 % revolute with a
    range of -(0.6-2.6) to +(0.6-2.6) rad, the rest continuous; 4-12 rad/s; 100-400 rad/s^2."""
    ranged = rng.random() < 0.6
    lo, hi = -rng.uniform(0.6, 2.6), rng.uniform(0.6, 2.6)
    velocity = round(float(rng.uniform(4.0, 12.0)), 1)
    acceleration = float(round(rng.uniform(100.0, 400.0), -1))
    return ("revolute", (round(float(lo), 3), round(float(hi), 3)), velocity, acceleration) if ranged else \
        ("continuous", None, velocity, acceleration)


def random_chain_urdf(n_links: int, seed: int) -> GeneratedRobot:
    """The corpus's random 3D chain of ``n_links`` links as URDF.

    Masses, inertias, joint placements and axes are those of
    :func:`~ocp.model.chains.random_chain` ``(n_links, seed)``; limits and collision cylinders
    come from a generator of their own (module docstring), so the chain's physics is the one
    the scaling study uses. Link frames: the root's at its CM, every other link's at the joint
    with its parent (URDF's convention), all parallel at zero angles.
    """
    from ocp.model.chains import random_chain

    base = random_chain(n_links, seed)
    rng = np.random.default_rng([seed, n_links, 0xC4A1])
    with_capsules = bool(rng.random() < 0.5)
    n = n_links
    com = [np.zeros(3)] + [-np.asarray(base.joints[i - 1].at_child, float) for i in range(1, n)]
    links = []
    for i, link in enumerate(base.links):
        cylinders: tuple[Cylinder, ...] = ()
        if with_capsules:
            if i == 0:
                a, b = com[0], com[0] + base.joints[0].at_parent
            elif i == n - 1:
                a, b = np.zeros(3), 2.0 * com[i]
            else:
                a, b = np.zeros(3), com[i] + base.joints[i].at_parent
            length = float(np.linalg.norm(b - a))
            radius = min(float(rng.uniform(0.01, 0.025)), 0.25 * length)
            cylinders = (Cylinder(tuple(map(float, a)), tuple(map(float, b)), round(radius, 4)),)
        links.append(UrdfLink(f"link{i + 1}", float(link.mass), tuple(map(float, com[i])), _inertia6(link.inertia),
                              cylinders))
    joints = []
    for k, jt in enumerate(base.joints):
        kind, limits, velocity, acceleration = _limits(rng)
        origin = com[k] + np.asarray(jt.at_parent, float)
        joints.append(UrdfJoint(f"j{k + 1}", kind, f"link{k + 1}", f"link{k + 2}", tuple(map(float, origin)),
                                axis=tuple(map(float, jt.axis)), limits=limits, velocity=velocity,
                                max_acceleration=acceleration))
    extra = ", collision cylinders" if with_capsules else ""
    return GeneratedRobot(f"chain{n_links:02d}", "chains",
                          f"reorient corpus: random 3D chain, {n_links} links (random_chain({n_links}, {seed})){extra}",
                          tuple(links), tuple(joints))


def random_tree_urdf(index: int, seed: int) -> GeneratedRobot:
    """The corpus's random tree number ``index`` as URDF (module docstring).

    A root cylinder (2-6 kg, 20-40 cm long along x) with 2-4 limbs of 1-3 links (cylinders of
    8-22 cm, 0.2-1.5 kg) pointing outwards. Limb 0 always, other limbs with probability 1/2,
    hang from a fixed mount frame turned by a random ``rpy`` (no ``<inertial>``); a limb's
    first joint has two axes with probability 0.7 (limb 0: always), later joints with 0.3,
    within :data:`MAX_TREE_JOINTS`; the two axes meet at one point through a massless frame,
    written without ``<inertial>`` in even-numbered trees and as ``<mass value="0"/>`` in
    odd-numbered ones. A limb ends in a fixed 20-60 g foot (probability 0.35), a fixed massless
    tip frame (0.35) or nothing.
    """
    rng = np.random.default_rng([seed, index, 0x7EE5])
    zero_mass = index % 2 == 1
    frame_mass = 0.0 if zero_mass else None
    n_limbs = int(rng.integers(2, 5))
    sizes = [int(rng.integers(1, 4)) for _ in range(n_limbs)]
    spare = MAX_TREE_JOINTS - sum(sizes)   # second axes left to give out
    length, radius = float(rng.uniform(0.2, 0.4)), float(rng.uniform(0.05, 0.1))
    mass = float(rng.uniform(2.0, 6.0))
    axial, transverse = 0.5 * mass * radius ** 2, mass * (3 * radius ** 2 + length ** 2) / 12.0
    links = [UrdfLink("base", round(mass, 4), (0.0, 0.0, 0.0), _inertia6(np.diag([axial, transverse, transverse])),
                      (Cylinder((-0.5 * length, 0.0, 0.0), (0.5 * length, 0.0, 0.0), round(radius, 4)),))]
    joints: list[UrdfJoint] = []
    frames = {"base": (np.eye(3), np.zeros(3))}   # world rotation and origin of each link frame, zero angles

    def local(name: str, point: np.ndarray) -> np.ndarray:
        rot, pos = frames[name]
        return rot.T @ (point - pos)

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.linalg.norm(v)

    def moving(name: str, parent: str, child: str, point: np.ndarray, axis: np.ndarray) -> None:
        kind, limits, velocity, acceleration = _limits(rng)
        joints.append(UrdfJoint(name, kind, parent, child, tuple(map(float, local(parent, point))),
                                axis=tuple(map(float, frames[parent][0].T @ axis)), limits=limits,
                                velocity=velocity, max_acceleration=acceleration))
        frames[child] = (frames[parent][0], point.copy())

    n_two_axis = 0
    for m, size in enumerate(sizes):
        phi = 2.0 * math.pi * m / n_limbs + float(rng.uniform(-0.3, 0.3))
        attach = np.array([float(rng.uniform(-0.4, 0.4)) * length, radius * math.cos(phi), radius * math.sin(phi)])
        outward = unit(np.array([float(rng.uniform(-0.3, 0.3)), math.cos(phi), math.sin(phi)]))
        parent = "base"
        if m == 0 or rng.random() < 0.5:
            rpy = tuple(float(v) for v in rng.uniform(-math.pi, math.pi, size=3))
            mount = f"limb{m}_mount"
            joints.append(UrdfJoint(f"limb{m}_mount_joint", "fixed", "base", mount, tuple(map(float, attach)),
                                    rpy=rpy))
            links.append(UrdfLink(mount, None))
            frames[mount] = (_rpy_matrix(rpy), attach.copy())
            parent = mount
        point = attach
        for j in range(size):
            wanted = rng.random() < (0.7 if j == 0 else 0.3) or (m == 0 and j == 0)
            axis = unit(rng.normal(size=3))
            child = f"limb{m}_link{j}"
            if wanted and spare > 0:
                spare -= 1
                n_two_axis += 1
                frame = f"{child}_frame"
                moving(f"limb{m}_j{j}a", parent, frame, point, axis)
                links.append(UrdfLink(frame, frame_mass))
                second = unit(np.cross(axis, unit(rng.normal(size=3))))
                moving(f"limb{m}_j{j}b", frame, child, point, second)
            else:
                moving(f"limb{m}_j{j}", parent, child, point, axis)
            seg = float(rng.uniform(0.08, 0.22))
            rho = float(rng.uniform(0.015, 0.035))
            link_mass = float(rng.uniform(0.2, 1.5))
            direction = unit(outward + rng.uniform(-0.3, 0.3, size=3))
            cm = point + 0.5 * seg * direction
            basis = _z_to(direction)
            tensor = basis @ np.diag([link_mass * (3 * rho ** 2 + seg ** 2) / 12.0] * 2 + [0.5 * link_mass * rho ** 2]) \
                @ basis.T
            rot = frames[child][0]
            links.append(UrdfLink(child, round(link_mass, 4), tuple(map(float, local(child, cm))),
                                  _inertia6(rot.T @ tensor @ rot),
                                  (Cylinder(tuple(map(float, local(child, point))),
                                            tuple(map(float, local(child, point + seg * direction))), round(rho, 4)),)))
            parent, point = child, point + seg * direction
        end = rng.random()
        if end < 0.35:
            foot_mass = round(float(rng.uniform(0.02, 0.06)), 4)
            moment = 0.4 * foot_mass * 0.02 ** 2
            joints.append(UrdfJoint(f"limb{m}_foot_joint", "fixed", parent, f"limb{m}_foot",
                                    tuple(map(float, local(parent, point)))))
            links.append(UrdfLink(f"limb{m}_foot", foot_mass, (0.0, 0.0, 0.0), (moment, 0.0, 0.0, moment, 0.0, moment)))
        elif end < 0.7:
            joints.append(UrdfJoint(f"limb{m}_tip_joint", "fixed", parent, f"limb{m}_tip",
                                    tuple(map(float, local(parent, point)))))
            links.append(UrdfLink(f"limb{m}_tip", None))
    style = '<mass value="0"/>' if zero_mass else "no <inertial>"
    description = (f"reorient corpus: random tree {index}, {n_limbs} limbs of {'/'.join(map(str, sizes))} links, "
                   f"{n_two_axis} two-axis joint(s) through massless frames ({style}), seed {seed}")
    # a parent must come before its child in the file's joint order for _poses: it does by construction
    return GeneratedRobot(f"tree{index}", "trees", description, tuple(links), tuple(joints))


# --------------------------------------------------------------------------------------------
# Public robots (example-robot-data)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PublicRobot:
    """A public URDF of the corpus.

    Attributes
    ----------
    name : str
        Corpus name; its overrides file is ``corpus_overrides/NAME.overrides.toml``.
    group : str
        ``"quadrupeds"`` or ``"humanoids"``.
    folder : str
        The robot's folder under example-robot-data's ``robots/`` (copied whole, meshes and all).
    urdf : str
        The URDF, relative to ``folder``.
    srdf, state : str, optional
        The SRDF (relative to ``folder``) and its ``group_state`` that gives the nominal shape.
    nominal : mapping of str to float
        Nominal angles (rad) by joint name, on top of the SRDF's; joints in neither start at 0
        (clipped into their range).
    """

    name: str
    group: str
    folder: str
    urdf: str
    srdf: str | None = None
    state: str | None = None
    nominal: Mapping[str, float] = field(default_factory=dict)


_STAR_G1 = {"left_hip_roll_joint": 0.15, "right_hip_roll_joint": -0.15,
            "left_shoulder_roll_joint": 0.3, "right_shoulder_roll_joint": -0.3}
_STAR_TALOS = {"leg_left_2_joint": 0.15, "leg_right_2_joint": -0.15, "arm_left_2_joint": 0.3, "arm_right_2_joint": -0.3}

PUBLIC_ROBOTS = (
    PublicRobot("a1", "quadrupeds", "a1_description", "urdf/a1.urdf", "srdf/a1.srdf", "standing"),
    PublicRobot("go1", "quadrupeds", "go1_description", "urdf/go1.urdf", "srdf/go1.srdf", "standing"),
    PublicRobot("go2", "quadrupeds", "go2_description", "urdf/go2.urdf", "srdf/go2.srdf", "standing"),
    PublicRobot("anymal_c", "quadrupeds", "anymal_c_simple_description", "urdf/anymal.urdf", "srdf/anymal.srdf",
                "standing"),
    PublicRobot("hyq", "quadrupeds", "hyq_description", "robots/hyq_no_sensors.urdf", "srdf/hyq.srdf", "standing"),
    # no SRDF in the package: a standing shape like the A1's (thigh 0.8, calf -1.5 rad; zero is outside the calf range)
    PublicRobot("laikago", "quadrupeds", "laikago_description", "urdf/laikago.urdf",
                nominal={f"{leg}_{j}_joint": v for leg in ("FL", "FR", "RL", "RR")
                         for j, v in (("thigh", 0.8), ("calf", -1.5))}),
    # humanoids: the astronaut-turn's relaxed star (hips 0.15 rad and arms 0.3 rad out to the sides)
    PublicRobot("g1", "humanoids", "g1_description", "urdf/g1_29dof_rev_1_0.urdf", nominal=_STAR_G1),
    PublicRobot("talos", "humanoids", "talos_data", "robots/talos_reduced.urdf", nominal=_STAR_TALOS),
)
"""The public robots: example-robot-data's quadrupeds and two humanoids (all but their shoulders
and hips locked by the overrides file)."""


def package_robots_dir() -> Path | None:
    """example-robot-data's ``robots/`` folder in this environment, or None when not installed."""
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    path = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return path if path.is_dir() else None


def package_version() -> str | None:
    from importlib import metadata

    try:
        return metadata.version("example-robot-data")
    except metadata.PackageNotFoundError:
        return None


def overrides_text(name: str) -> str:
    return (resources.files("ocp.tools") / "corpus_overrides" / f"{name}.overrides.toml").read_text(encoding="utf-8")


def urdf_joints(path: Path) -> list[tuple[str, str, tuple[float, float] | None]]:
    """(name, type, range) of every joint in a URDF file, read with the standard XML parser (not
    the importer under test, so that the corpus does not depend on it)."""
    out = []
    for el in ET.fromstring(path.read_bytes()).findall("joint"):  # not the <joint> inside <transmission>
        limit = el.find("limit")
        bounds = None
        if el.get("type") == "revolute" and limit is not None and limit.get("lower") is not None:
            bounds = (float(limit.get("lower")), float(limit.get("upper")))
        out.append((el.get("name"), el.get("type"), bounds))
    return out


def srdf_state(path: Path, state: str) -> dict[str, float]:
    root = ET.fromstring(path.read_bytes())
    for gs in root.iter("group_state"):
        if gs.get("name") == state:
            return {j.get("name"): float(j.get("value").split()[0]) for j in gs.iter("joint")
                    if len(j.get("value").split()) == 1}
    raise InputError(f"no group_state {state!r} in {path}", field="corpus")
