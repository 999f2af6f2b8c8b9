"""Where a biped's MultibodyPlant comes from: a model file (URDF or SDFormat) or code.

Either way `build` returns a finalised continuous plant in which the robot is held to the sagittal
plane (see `structure`); gravity is the Biped's.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from ..errors import RobotError
from .structure import hold_in_plane

MODEL_SUFFIXES = (".urdf", ".sdf")


@dataclass(frozen=True)
class ModelFile:
    """A URDF or SDFormat file, with what the file may not say about its actuators.

    actuated: the joints that carry an actuator, in actuator order (the columns of the Biped's B).
    A file with transmissions (URDF) or actuators (SDFormat) already has them: then `actuated` must
    name the same joints, or be empty to take the file's. gear_ratios, rotor_inertias: (joint, value)
    pairs; a URDF transmission's ``mechanicalReduction`` is read as the gear ratio (MultibodyPlant
    itself ignores it, with a warning) and Drake's ``drake:rotor_inertia`` as the motor inertia, and
    these pairs override both. Drake adds the reflected inertia rho^2 I_m of each actuator to the
    mass matrix (and to the inverse dynamics); the actuation input stays the joint's torque.
    Drake's SDFormat parser gives every revolute joint whose effort limit is not zero an actuator, so
    an SDFormat file's unactuated joints need ``<effort>0</effort>``.
    """

    path: str
    actuated: tuple[str, ...] = ()
    gear_ratios: tuple[tuple[str, float], ...] = ()
    rotor_inertias: tuple[tuple[str, float], ...] = ()

    @property
    def label(self) -> str:
        return Path(self.path).name

    def digest(self) -> str:
        """sha256 of the file's bytes and the actuator data (part of the Biped's description hash)."""
        h = hashlib.sha256(Path(self.path).read_bytes())
        h.update(repr((self.actuated, self.gear_ratios, self.rotor_inertias)).encode())
        return h.hexdigest()

    def build(self, gravity: float, scene_graph: SceneGraph | None = None) -> MultibodyPlant:
        path = Path(self.path)
        if path.suffix.lower() not in MODEL_SUFFIXES:
            raise RobotError(
                self.label, "model file", f"must be a URDF (.urdf) or SDFormat (.sdf) file, got {path}"
            )
        if not path.is_file():
            raise RobotError(self.label, "model file", f"{path} does not exist")
        reductions = _urdf_reductions(path) if path.suffix.lower() == ".urdf" else {}
        plant = MultibodyPlant(0.0)
        if scene_graph is not None:
            plant.RegisterAsSourceForSceneGraph(scene_graph)
        try:
            (instance, *more) = Parser(plant).AddModels(str(path))
        except Exception as err:  # Drake's parser says what is wrong, in several lines
            raise RobotError(
                self.label, "model file", f"cannot be parsed: {str(err).splitlines()[0]}"
            ) from None
        if more:
            raise RobotError(self.label, "model file", f"holds {1 + len(more)} models; a biped is one")
        hold_in_plane(plant, self.label)
        self._actuate(plant, instance, reductions)
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -gravity])
        plant.Finalize()
        return plant

    def _actuate(self, plant: MultibodyPlant, instance, reductions: dict[str, float]) -> None:
        existing = {plant.get_joint_actuator(i).joint().name(): i for i in plant.GetJointActuatorIndices()}
        if existing and self.actuated and set(existing) != set(self.actuated):
            raise RobotError(
                self.label,
                "actuated",
                f"names {sorted(self.actuated)}, but the file's transmissions drive {sorted(existing)}",
            )
        if not existing and not self.actuated:
            raise RobotError(
                self.label, "actuated", "is empty and the file has no transmissions: name the actuated joints"
            )
        for name in self.actuated:
            if not plant.HasJointNamed(name, instance):
                raise RobotError(
                    self.label, "actuated", f"names joint {name!r}, which the file does not have"
                )
            if name not in existing:
                joint = plant.GetJointByName(name, instance)
                existing[name] = plant.AddJointActuator(f"{name}_actuator", joint).index()
        gear = {**reductions, **dict(self.gear_ratios)}
        for name in {**gear, **dict(self.rotor_inertias)}:
            if name not in existing:
                raise RobotError(self.label, "transmission", f"of joint {name!r}: that joint has no actuator")
        for name, ratio in gear.items():
            plant.get_joint_actuator(existing[name]).set_default_gear_ratio(float(ratio))
        for name, inertia in dict(self.rotor_inertias).items():
            plant.get_joint_actuator(existing[name]).set_default_rotor_inertia(float(inertia))


def _urdf_reductions(path: Path) -> dict[str, float]:
    """Each URDF transmission's joint and ``mechanicalReduction`` (where not 1); refuses a link that is
    the child of two joints (a closed loop, which URDF cannot say)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise RobotError(path.name, "model file", f"is not valid XML ({err})") from None
    parents: dict[str, str] = {}
    for joint in root.iter("joint"):
        child = joint.find("child")
        if child is None:
            continue
        name = child.get("link")
        if name in parents:
            raise RobotError(
                path.name,
                "closed loop:",
                f"link {name!r} is the child of joints {parents[name]!r} and {joint.get('name')!r}; "
                "a planar biped here is a tree",
            )
        parents[name] = joint.get("name")
    reductions = {}
    for tr in root.iter("transmission"):
        joint = tr.find("joint")
        reduction = tr.find("actuator/mechanicalReduction")
        if joint is not None and reduction is not None and reduction.text:
            value = float(reduction.text)
            if value != 1.0:
                reductions[joint.get("name")] = value
    return reductions


def collision_sphere_centre(path: str, link: str) -> tuple[float, float, float] | None:
    """The centre, in the link's frame, of the one collision sphere of a URDF link (a compass gait's
    foot), or None if it has not exactly one."""
    if Path(path).suffix.lower() != ".urdf":
        return None
    root = ET.parse(path).getroot()
    for el in root.iter("link"):
        if el.get("name") == link:
            spheres = [c for c in el.findall("collision") if c.find("geometry/sphere") is not None]
            if len(spheres) != 1:
                return None
            origin = spheres[0].find("origin")  # a sphere's centre does not depend on its rpy
            xyz = origin.get("xyz", "0 0 0") if origin is not None else "0 0 0"
            return tuple(float(x) for x in xyz.split())
    return None


@dataclass(frozen=True)
class CodeSource:
    """A plant built in code: ``builder(argument, scene_graph)`` returns the finalised, held plant
    (RABBIT's: `build_rabbit_plant` with floating=True). `argument` is hashable (RabbitParams)."""

    builder: Callable[..., MultibodyPlant]
    argument: object
    label: str = "code"

    def digest(self) -> str:
        """sha256 of the builder's name and its argument (the description, not the code)."""
        text = f"{self.builder.__module__}.{self.builder.__qualname__}({self.argument!r})"
        return hashlib.sha256(text.encode()).hexdigest()

    def build(self, gravity: float, scene_graph: SceneGraph | None = None) -> MultibodyPlant:
        plant = self.builder(self.argument, scene_graph)
        g = plant.gravity_field().gravity_vector()
        if abs(g[2] + gravity) > 1e-12 or abs(g[0]) + abs(g[1]) > 0:
            raise RobotError(self.label, "gravity", f"of the plant {tuple(g)} is not the Biped's {gravity}")
        return plant
