"""The planar structure of a biped's MultibodyPlant: its base, its angles, its actuators, its leg swap.

A planar biped's plant here is a tree whose only joint to the world is a planar base: a `PlanarJoint`
whose normal is the world's y axis (Drake's URDF ``type="planar"``, as in its compass gait), or two
prismatic joints in the x-z plane followed by a revolute one (the form `build_rabbit_plant` and
`to_urdf` use). Every other joint is a weld or a revolute joint about the plane normal (0, +-1, 0).
A tree with no joint to the world (a free root, which Drake would float in 3-D) is held in the plane
by `hold_in_plane` before the plant is finalised, with a `PlanarJoint` named `ROOT_JOINT`.

The plant's positions are then the base's two translations and n angles (the revolute joints' angles and
the planar base's rotation), named by their joints, with q' = v (no quaternions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, FixedOffsetFrame, PlanarJoint

from ..errors import RobotError

ROOT_JOINT = (
    "floating_base"  # the planar joint that holds a free root in the plane (Drake's compass gait's name)
)
PLANE_NORMAL = np.array([0.0, 1.0, 0.0])  # world y: a planar base's normal, the revolute joints' axis (+-)
# World from the planar joint's frame F: F's x, y span the world's x-z plane and F's z is world +y, so the
# joint's rotation is about +y (clockwise in the x-z plane seen with x to the right and z up), as Drake's
# URDF parser places a planar joint of axis (0 1 0).
X_WF = RigidTransform(RotationMatrix.MakeXRotation(-math.pi / 2), np.zeros(3))
_AXIS_TOL = 1e-9


@dataclass(frozen=True)
class PlanarStructure:
    """Where a planar biped's plant keeps its base translations and angles, and what it actuates.

    translations: the plant position (= velocity) indices of the base's two translations;
    angles: the angle coordinates' names (their joints'), in plant order, at `angle_indices`;
    root: the name of the base's rotation (every other angle is relative, so turning it alone turns
    the whole robot rigidly); actuated: the joint of each of the plant's actuators, in actuator order.
    """

    translations: tuple[int, int]
    angles: tuple[str, ...]
    angle_indices: tuple[int, ...]
    root: str
    actuated: tuple[str, ...]

    @property
    def actuation(self) -> np.ndarray:
        """B_a (angles x actuators): the plant's generalized forces on the angles per actuator effort."""
        B = np.zeros((len(self.angles), len(self.actuated)))
        for k, joint in enumerate(self.actuated):
            B[self.angles.index(joint), k] = 1.0
        return B


def _joints(plant: MultibodyPlant) -> list:
    return [plant.get_joint(i) for i in plant.GetJointIndices()]


def bodies(plant: MultibodyPlant) -> list:
    """The plant's bodies other than the world."""
    return [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]


def _index(body) -> int:
    return int(body.index())


_PLANAR_KINDS = ("weld", "revolute", "planar", "prismatic")


def _refuse_kind(joint, robot: str) -> None:
    kind = joint.type_name().removesuffix("_rpy")
    raise RobotError(
        robot,
        f"joint {joint.name()!r}",
        f"is a {kind} joint, which moves out of the plane; a planar biped has revolute joints about "
        "the plane normal, welds, and a planar base",
    )


def hold_in_plane(plant: MultibodyPlant, robot: str) -> None:
    """Before Finalize: refuses joints of kinds that leave the plane, closed loops and welds to the
    world, and joins a free root to the world with a planar joint (`ROOT_JOINT`), so that Drake does
    not float it in 3-D."""
    world = 0
    joints = _joints(plant)
    for j in joints:
        if j.type_name() not in _PLANAR_KINDS:
            _refuse_kind(j, robot)
    group = {}  # union-find over body indices

    def find(b):
        while group.setdefault(b, b) != b:
            b = group[b]
        return b

    for j in joints:
        p, c = find(_index(j.parent_body())), find(_index(j.child_body()))
        if p == c:
            raise RobotError(
                robot,
                "closed loop:",
                f"joint {j.name()!r} joins {j.parent_body().name()!r} and {j.child_body().name()!r}, which "
                "other joints already connect; a planar biped here is a tree",
            )
        group[c] = p
        if _index(j.parent_body()) == world and j.type_name() == "weld":
            raise RobotError(
                robot,
                f"link {j.child_body().name()!r}",
                "is welded to the world; a biped needs a floating base (no joint to the world, or planar)",
            )
    children = {_index(j.child_body()) for j in joints}
    roots = [b for b in bodies(plant) if _index(b) not in children]
    attached = any(_index(j.parent_body()) == world for j in joints)
    if len(roots) > (0 if attached else 1):
        names = ", ".join(repr(b.name()) for b in roots)
        raise RobotError(robot, "links", f"do not form one tree: {names} have no parent joint")
    if roots:
        (root,) = roots
        # F on the world and M on the root, both turned by X_WF, so that the root's zero pose is upright.
        F = plant.AddFrame(FixedOffsetFrame(f"{ROOT_JOINT}_F", plant.world_frame(), X_WF))
        M = plant.AddFrame(FixedOffsetFrame(f"{ROOT_JOINT}_M", root.body_frame(), X_WF))
        plant.AddJoint(PlanarJoint(ROOT_JOINT, F, M))


def _axis_text(a: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in a + 0.0) + ")"


def planar_structure(plant: MultibodyPlant, robot: str) -> PlanarStructure:
    """The base, angles and actuators of a finalised plant, or a RobotError naming the joint that is not
    planar (see the module docstring)."""
    context = plant.CreateDefaultContext()  # the zero configuration
    world = 0
    translations: list[int] = []
    angles: dict[int, str] = {}
    root = None
    prismatic = []
    for j in _joints(plant):
        kind = j.type_name()
        R_WF = j.frame_on_parent().CalcPoseInWorld(context).rotation().matrix()
        if kind == "weld":
            continue
        if kind == "revolute":
            axis = R_WF @ j.revolute_axis()
            if abs(abs(axis @ PLANE_NORMAL) - 1.0) > _AXIS_TOL:
                raise RobotError(
                    robot,
                    f"joint {j.name()!r}",
                    f"turns about {_axis_text(axis)} in the world, out of the sagittal plane: a planar "
                    "biped's joints turn about the plane normal (0, +-1, 0)",
                )
            angles[j.position_start()] = j.name()
        elif kind == "planar":
            normal = R_WF[:, 2]
            inside = _index(j.parent_body()) != world
            if inside or abs(abs(normal @ PLANE_NORMAL) - 1.0) > _AXIS_TOL:
                where = "inside the robot" if inside else f"of normal {_axis_text(normal)}"
                raise RobotError(
                    robot,
                    f"joint {j.name()!r}",
                    f"is a planar joint {where}: only the base may be planar, in the x-z plane (normal "
                    "(0, 1, 0))",
                )
            if root is not None:
                raise RobotError(robot, f"joint {j.name()!r}", "is a second base; a biped has one")
            start = j.position_start()
            translations += [start, start + 1]
            angles[start + 2] = j.name()
            root = j.name()
        elif kind == "prismatic":
            axis = R_WF @ j.translation_axis()
            if abs(axis @ PLANE_NORMAL) > _AXIS_TOL:
                raise RobotError(
                    robot,
                    f"joint {j.name()!r}",
                    f"slides along {_axis_text(axis)}, out of the sagittal plane (x-z)",
                )
            prismatic.append(j)
        else:
            _refuse_kind(j, robot)
    if prismatic:
        root = _prismatic_base(plant, prismatic, robot, root)
        translations = [j.position_start() for j in prismatic]
    if root is None:
        raise RobotError(robot, "base", "is missing: no planar joint to the world and no free root")
    # q' = v: the plant's positions are its velocities' integrals (no quaternion).
    x = np.arange(1.0, plant.num_velocities() + 1.0)
    if plant.num_positions() != plant.num_velocities() or not np.allclose(
        plant.MapVelocityToQDot(context, x), x
    ):
        raise RobotError(robot, "joints", "have positions that are not the integrals of their velocities")
    actuated = []
    for i in plant.GetJointActuatorIndices():
        joint = plant.get_joint_actuator(i).joint()
        if joint.position_start() not in angles or joint.name() == root:
            raise RobotError(
                robot,
                f"actuator {plant.get_joint_actuator(i).name()!r}",
                f"drives {joint.name()!r}; only the revolute joints between links may be actuated",
            )
        actuated.append(joint.name())
    order = sorted(angles)
    return PlanarStructure(
        translations=tuple(translations),
        angles=tuple(angles[i] for i in order),
        angle_indices=tuple(order),
        root=root,
        actuated=tuple(actuated),
    )


def _prismatic_base(plant: MultibodyPlant, prismatic: list, robot: str, root: str | None) -> str:
    """The revolute joint that follows a base of two prismatic joints (world -> x -> z -> revolute)."""
    first = [j for j in prismatic if _index(j.parent_body()) == 0]
    second = [j for j in prismatic if first and _index(j.parent_body()) == _index(first[0].child_body())]
    if root is not None or len(prismatic) != 2 or not first or not second:
        names = ", ".join(repr(j.name()) for j in prismatic)
        raise RobotError(
            robot,
            f"prismatic joints {names}",
            "are not a planar base (two prismatic joints in a chain from the world, then a revolute one); "
            "only the base may translate",
        )
    context = plant.CreateDefaultContext()
    axes = [
        j.frame_on_parent().CalcPoseInWorld(context).rotation().matrix() @ j.translation_axis()
        for j in first + second
    ]
    if abs(np.cross(axes[0], axes[1]) @ PLANE_NORMAL) < 1e-6:
        raise RobotError(robot, "base", "slides along two parallel directions; it must span the x-z plane")
    tip = _index(second[0].child_body())
    after = [j for j in _joints(plant) if _index(j.parent_body()) == tip]
    if len(after) != 1 or after[0].type_name() != "revolute":
        raise RobotError(robot, "base", "must end in one revolute joint (world -> x -> z -> pitch)")
    return after[0].name()


# ------------------------------------------------------------------ leg swap
def _angle(R: np.ndarray) -> float:
    """The rotation about world +y of a rotation matrix that is one (R_y(phi): z -> (sin phi, 0, cos phi))."""
    return math.atan2(R[0, 2], R[2, 2])


def leg_swap(
    plant: MultibodyPlant, structure: PlanarStructure, feet: tuple[str, str], robot: str
) -> np.ndarray:
    """P (angles x angles) with a+ = P a-: the angles after the legs exchange their roles at impact.

    The rigid groups of links (links welded together) on the path from the stance foot's link to the
    swing foot's exchange their orientations end for end (the stance leg's k-th group takes the swing
    leg's k-th); groups off that path (a torso above the hip) keep theirs. Orientations are linear in the
    angles, so P is the least-squares solution of A P = Pi A, which must be exact.
    """
    context = plant.CreateDefaultContext()
    group_of: dict[int, frozenset] = {
        _index(b): frozenset(_index(w) for w in plant.GetBodiesWeldedTo(b)) for b in bodies(plant)
    }
    parent = {_index(j.child_body()): _index(j.parent_body()) for j in _joints(plant)}

    def ancestors(b: int) -> list[int]:
        chain = [b]
        while chain[-1] in parent:
            chain.append(parent[chain[-1]])
        return chain

    up1, up2 = (ancestors(_index(plant.GetBodyByName(f))) for f in feet)
    common = next(b for b in up1 if b in up2)
    path_bodies = up1[: up1.index(common) + 1] + up2[: up2.index(common)][::-1]
    path: list[frozenset] = []
    for b in path_bodies:
        if not path or group_of[b] != path[-1]:
            path.append(group_of[b])
    groups = sorted(set(group_of.values()), key=min)
    swapped = {g: g for g in groups}
    for g, h in zip(path, path[::-1]):
        swapped[g] = h

    n = len(structure.angles)
    zero = plant.GetPositions(context).copy()

    def orientations(a: np.ndarray) -> np.ndarray:
        x = zero.copy()
        x[list(structure.angle_indices)] = a
        plant.SetPositions(context, x)
        return np.array(
            [
                _angle(
                    plant.EvalBodyPoseInWorld(context, plant.get_body(BodyIndex(min(g)))).rotation().matrix()
                    @ R0[g].T
                )
                for g in groups
            ]
        )

    plant.SetPositions(context, zero)
    R0 = {
        g: plant.EvalBodyPoseInWorld(context, plant.get_body(BodyIndex(min(g)))).rotation().matrix()
        for g in groups
    }
    step = 0.1
    A = np.column_stack([orientations(step * e) / step for e in np.eye(n)])
    Pi = np.array([[1.0 if swapped[g] == h else 0.0 for h in groups] for g in groups])
    if np.linalg.matrix_rank(A) < n:
        raise RobotError(robot, "angles", "include one that turns no link")
    P, *_ = np.linalg.lstsq(A, Pi @ A, rcond=None)
    if np.abs(A @ P - Pi @ A).max() > 1e-9:
        raise RobotError(
            robot,
            "leg swap",
            "cannot exchange the legs: the links from the stance foot to the swing foot do not mirror each "
            "other joint for joint",
        )
    return P
