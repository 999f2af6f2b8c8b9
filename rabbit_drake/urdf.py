"""RABBIT as a planar URDF, and RabbitParams read back from a five-link walker URDF.

Written file (`to_urdf`): the torso is the root, on a planar floating base
(prismatic ``base_x`` along world x, prismatic ``base_z`` along world z, both
through massless links, then the revolute ``torso_pitch``); each leg is
``<side>_femur`` on ``<side>_hip`` and ``<side>_tibia`` on ``<side>_knee``,
side = left, right. Every revolute joint turns about the plane normal
(0, -1, 0), so a positive angle is counter-clockwise in the x-z plane seen
with x to the right and z up, as in the package's coordinates. The joints
are URDF ``continuous`` (revolute without position limits); the four leg
joints carry a transmission and an effort limit (the paper's 150 N m).
Massless links ``<side>_foot`` (at the tibia's end) and ``torso_top`` (at the
torso's end) are fixed frames that carry the leg and torso lengths.

The zero configuration is the package's q = 0: torso up, both legs straight
down, hip at the world origin. In single support with the left leg as the
stance leg and the stance foot at the origin, the URDF positions are
(`urdf_embedding`): base = hip position, torso_pitch = q1, left_hip = q31,
left_knee = q41, right_hip = q32, right_knee = q42.

Inertias are written as ixx = iyy = izz = the planar inertia (iyy is the
in-plane moment; the other two do not enter planar motion and equal iyy so
that the tensor is physically valid, as in the package's own plants).
Gravity is not part of URDF: `from_urdf` takes it as an argument.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model import RabbitModel
from .params import RABBIT_TORQUE_LIMIT, ParamsFileError, RabbitParams

TORQUE_LIMIT = RABBIT_TORQUE_LIMIT  # N m
PLANE_NORMAL = (0.0, -1.0, 0.0)  # revolute axis: counter-clockwise positive in the x-z plane
SIDES = ("left", "right")
URDF_JOINTS = ("base_x", "base_z", "torso_pitch", "left_hip", "left_knee", "right_hip", "right_knee")
# Rows over q = (q31, q32, q41, q42, q1) of the URDF's joint angles, the left leg in stance.
_ANGLE_ROWS = {
    "torso_pitch": (0, 0, 0, 0, 1),
    "left_hip": (1, 0, 0, 0, 0),
    "left_knee": (0, 0, 1, 0, 0),
    "right_hip": (0, 1, 0, 0, 0),
    "right_knee": (0, 0, 0, 1, 0),
}
_COLOURS = {"torso": "0.6 0.6 0.6 1", "left": "0.8 0.25 0.2 1", "right": "0.2 0.35 0.8 1"}
_LENGTH_TOL = 1e-9  # m, for points that must coincide or lie on a link's line
_INERTIA_TOL = 1e-9  # relative, for the principal-axis and triangle-inequality tests


class UrdfWarning(UserWarning):
    """A URDF that `from_urdf` can read, but only by an interpretation it states."""


# ------------------------------------------------------------------ writing
def _num(x: float) -> str:
    return repr(float(x))


def _xyz(*v: float) -> str:
    return " ".join(_num(x) for x in v)


def to_urdf(params: RabbitParams, torque_limit: float = TORQUE_LIMIT) -> str:
    """The URDF text of RABBIT with these parameters (see the module docstring for its structure)."""
    if not isinstance(params, RabbitParams):
        raise ValueError(f"params must be a RabbitParams, got {type(params).__name__}")
    if not (math.isfinite(torque_limit) and torque_limit > 0):
        raise ValueError(f"torque_limit must be a positive number, got {torque_limit!r}")
    robot = ET.Element("robot", name=params.name)
    robot.append(
        ET.Comment(
            " RABBIT, a five-link planar biped, written by rabbit-drake (RabbitParams.from_urdf reads it"
            f" back). Gravity {params.gravity!r} m/s^2 is not part of URDF. Angles are counter-clockwise"
            " positive about (0, -1, 0); q = 0 is torso up, legs straight down. "
        )
    )
    ET.SubElement(robot, "link", name="world")
    for name in ("base_x", "base_z"):
        ET.SubElement(robot, "link", name=name)

    def link(name: str, mass: float, com_z: float, inertia: float, length: float, sign: float, colour: str):
        el = ET.SubElement(robot, "link", name=name)
        inertial = ET.SubElement(el, "inertial")
        ET.SubElement(inertial, "origin", xyz=_xyz(0, 0, com_z), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=_num(mass))
        i = _num(inertia)
        ET.SubElement(inertial, "inertia", ixx=i, ixy="0", ixz="0", iyy=i, iyz="0", izz=i)
        visual = ET.SubElement(el, "visual")
        ET.SubElement(visual, "origin", xyz=_xyz(0, 0, sign * length / 2), rpy="0 0 0")
        geometry = ET.SubElement(visual, "geometry")
        ET.SubElement(
            geometry, "cylinder", length=_num(length), radius="0.04" if name == "torso" else "0.025"
        )
        material = ET.SubElement(visual, "material", name=f"{name}_colour")
        ET.SubElement(material, "color", rgba=colour)

    def marker(name: str, parent: str, z: float, colour: str | None):
        el = ET.SubElement(robot, "link", name=name)
        if colour is not None:
            visual = ET.SubElement(el, "visual")
            ET.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(ET.SubElement(visual, "geometry"), "sphere", radius="0.03")
            ET.SubElement(ET.SubElement(visual, "material", name=f"{name}_colour"), "color", rgba=colour)
        joint(f"{name}_fixed", "fixed", parent, name, z)

    def joint(name: str, kind: str, parent: str, child: str, z: float = 0.0, axis=PLANE_NORMAL):
        el = ET.SubElement(robot, "joint", name=name, type=kind)
        ET.SubElement(el, "origin", xyz=_xyz(0, 0, z), rpy="0 0 0")
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=child)
        if kind != "fixed":
            ET.SubElement(el, "axis", xyz=_xyz(*axis))
        if kind == "prismatic":  # URDF requires limits on prismatic joints; these never bind
            ET.SubElement(el, "limit", lower="-1000.0", upper="1000.0", effort="0", velocity="1000.0")
        return el

    p = params
    link("torso", p.torso_mass, p.torso_com, p.torso_inertia, p.torso_length, 1.0, _COLOURS["torso"])
    marker("torso_top", "torso", p.torso_length, None)
    for side in SIDES:
        colour = _COLOURS[side]
        link(f"{side}_femur", p.femur_mass, -p.femur_com, p.femur_inertia, p.femur_length, -1.0, colour)
        link(f"{side}_tibia", p.tibia_mass, -p.tibia_com, p.tibia_inertia, p.tibia_length, -1.0, colour)
        marker(f"{side}_foot", f"{side}_tibia", -p.tibia_length, colour)
    joint("base_x", "prismatic", "world", "base_x", axis=(1.0, 0.0, 0.0))
    joint("base_z", "prismatic", "base_x", "base_z", axis=(0.0, 0.0, 1.0))
    joint("torso_pitch", "continuous", "base_z", "torso")
    for side in SIDES:
        for name, parent, child, z in (
            (f"{side}_hip", "torso", f"{side}_femur", 0.0),
            (f"{side}_knee", f"{side}_femur", f"{side}_tibia", -p.femur_length),
        ):
            el = joint(name, "continuous", parent, child, z)
            ET.SubElement(el, "limit", effort=_num(torque_limit))
    for side in SIDES:
        for part in ("hip", "knee"):
            name = f"{side}_{part}"
            tr = ET.SubElement(robot, "transmission", name=f"{name}_transmission")
            ET.SubElement(tr, "type").text = "transmission_interface/SimpleTransmission"
            j = ET.SubElement(tr, "joint", name=name)
            ET.SubElement(j, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
            a = ET.SubElement(tr, "actuator", name=f"{name}_motor")
            ET.SubElement(a, "mechanicalReduction").text = "1"
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def urdf_embedding(model: RabbitModel, q) -> tuple[np.ndarray, np.ndarray]:
    """URDF positions (in `URDF_JOINTS` order) of the package's q, and their Jacobian d/dq (7 x 5).

    Single support with the left leg as the stance leg and the stance foot at
    the world origin: the base is the hip, the angles are rows of q.
    """
    q = np.asarray(q, dtype=float)
    rows = np.array([_ANGLE_ROWS[name] for name in URDF_JOINTS[2:]], dtype=float)
    positions = np.concatenate([model.hip_position(q), rows @ q])
    jacobian = np.vstack([model.hip_jacobian(q), rows])
    return positions, jacobian


# ------------------------------------------------------------------ reading
def _floats(text: str | None, n: int, what: str, default: str) -> np.ndarray:
    parts = (text if text is not None else default).split()
    try:
        values = np.array([float(x) for x in parts])
    except ValueError:
        raise ValueError(f"{what} must be {n} numbers, got {text!r}") from None
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{what} must be {n} finite numbers, got {text!r}")
    return values


def _float(el, attr: str, what: str) -> float:
    """A number attribute; a missing element or attribute counts as 0 (URDF's default)."""
    return float(_floats(el.get(attr) if el is not None else None, 1, what, "0")[0])


def _rotation(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _origin(el, what: str) -> tuple[np.ndarray, np.ndarray]:
    origin = el.find("origin") if el is not None else None
    if origin is None:
        return np.eye(3), np.zeros(3)
    xyz = _floats(origin.get("xyz"), 3, f"{what} origin xyz", "0 0 0")
    rpy = _floats(origin.get("rpy"), 3, f"{what} origin rpy", "0 0 0")
    return _rotation(rpy), xyz


@dataclass
class _Link:
    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # in the link frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about the CoM, link frame
    moments: tuple = ()  # (ixx, iyy, izz) as written
    cylinder_ends: list = field(default_factory=list)  # visual cylinder end points, link frame
    R: np.ndarray | None = None  # world pose at the zero configuration
    p: np.ndarray | None = None


@dataclass
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    R: np.ndarray
    xyz: np.ndarray
    axis: np.ndarray


def _parse(root) -> tuple[dict[str, _Link], list[_Joint]]:
    links: dict[str, _Link] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ValueError("a <link> has no name")
        lk = _Link(name)
        inertial = el.find("inertial")
        if inertial is not None:
            R, lk.com = _origin(inertial, f"link {name!r} inertial")
            mass = inertial.find("mass")
            lk.mass = _float(mass, "value", f"link {name!r} mass")
            if lk.mass < 0:
                raise ValueError(f"link {name!r}: mass must be >= 0, got {lk.mass}")
            ie = inertial.find("inertia")
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            v = {k: _float(ie, k, f"link {name!r} {k}") for k in keys}
            tensor = np.array(
                [
                    [v["ixx"], v["ixy"], v["ixz"]],
                    [v["ixy"], v["iyy"], v["iyz"]],
                    [v["ixz"], v["iyz"], v["izz"]],
                ]
            )
            lk.inertia = R @ tensor @ R.T
            lk.moments = (v["ixx"], v["iyy"], v["izz"])
        for visual in el.findall("visual"):
            cylinder = visual.find("geometry/cylinder")
            if cylinder is not None:
                R, p = _origin(visual, f"link {name!r} visual")
                half = _float(cylinder, "length", f"link {name!r} cylinder length") / 2
                lk.cylinder_ends += [p + half * R[:, 2], p - half * R[:, 2]]
        if name in links:
            raise ValueError(f"link {name!r} is defined twice")
        links[name] = lk
    joints = []
    for el in root.findall("joint"):
        name, kind = el.get("name", "?"), el.get("type", "?")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise ValueError(f"joint {name!r} needs a <parent> and a <child>")
        pname, cname = parent.get("link"), child.get("link")
        for ln in (pname, cname):
            if ln not in links and ln != "world":
                raise ValueError(f"joint {name!r} names link {ln!r}, which is not defined")
        R, xyz = _origin(el, f"joint {name!r}")
        axis_el = el.find("axis")
        axis = _floats(
            axis_el.get("xyz") if axis_el is not None else None, 3, f"joint {name!r} axis", "1 0 0"
        )
        joints.append(_Joint(name, kind, pname, cname, R, xyz, axis / (np.linalg.norm(axis) or 1.0)))
    links.setdefault("world", _Link("world"))
    return links, joints


def _place(links: dict[str, _Link], joints: list[_Joint]) -> None:
    """World poses of all links at the zero configuration (every joint frame is its child's frame)."""
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    for j in joints:
        if sum(1 for k in joints if k.child == j.child) > 1:
            raise ValueError(f"link {j.child!r} is the child of more than one joint")
    stack = [(n, np.eye(3), np.zeros(3)) for n in roots]
    while stack:
        name, R, p = stack.pop()
        links[name].R, links[name].p = R, p
        for j in joints:
            if j.parent == name:
                stack.append((j.child, R @ j.R, p + R @ j.xyz))
    unplaced = [n for n, lk in links.items() if lk.R is None]
    if unplaced:
        raise ValueError(f"links {unplaced} are on a kinematic loop")


def _planar_inertia(lk: _Link, n: np.ndarray) -> tuple[float, str | None]:
    """The in-plane moment n' I n of a link, and a description when only that moment is given.

    Raises for inertias that are invalid in the plane, or in 3-D other than by
    the planar-only convention (ixx = izz = 0).
    """
    I_W = lk.R @ lk.inertia @ lk.R.T
    i_plane = float(n @ I_W @ n)
    scale = max(np.abs(I_W).max(), 1e-300)
    if not i_plane > 0:
        raise ValueError(
            f"link {lk.name!r}: the moment of inertia about the plane normal must be positive, "
            f"got {i_plane:g}"
        )
    if np.linalg.norm(I_W @ n - i_plane * n) > _INERTIA_TOL * scale:
        raise ValueError(
            f"link {lk.name!r}: the plane normal is not a principal axis of its inertia (non-zero "
            "products of inertia with the normal); RabbitParams models planar links"
        )
    moments = np.sort(np.linalg.eigvalsh(I_W))
    tol = _INERTIA_TOL * scale
    valid = moments[0] >= -tol and moments[0] + moments[1] >= moments[2] - tol
    if valid:
        return i_plane, None
    ixx, iyy, izz = lk.moments
    if np.allclose(I_W, i_plane * np.outer(n, n), rtol=0, atol=tol):
        return i_plane, f"{lk.name!r} ({ixx:g}, {iyy:g}, {izz:g})"
    a, b, c = moments
    why = (
        f"principal moment {a:g} < 0"
        if a < -tol
        else f"principal moments ({a:g}, {b:g}, {c:g}) violate the triangle inequality {a:g} + {b:g} >= {c:g}"
    )
    raise ValueError(
        f"link {lk.name!r}: inertia (ixx, iyy, izz) = ({ixx:g}, {iyy:g}, {izz:g}) is not physically valid: "
        f"{why} (Drake's Parser would silently replace it); give valid moments, "
        f"e.g. ixx = iyy = izz = {i_plane:g}"
    )


def _on_line(what: str, origin: np.ndarray, direction: np.ndarray, point: np.ndarray) -> float:
    """Distance of `point` from `origin` along the unit `direction`; it must lie on that line."""
    d = point - origin
    along = float(d @ direction)
    off = float(np.linalg.norm(d - along * direction))
    if off > _LENGTH_TOL * max(1.0, abs(along)):
        raise ValueError(f"{what} is {off:.3g} m off the link's line; RabbitParams puts it on the line")
    return along


def read_urdf(path, gravity: float = 9.81) -> RabbitParams:
    """RabbitParams of a five-link planar walker URDF; see `RabbitParams.from_urdf`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ParamsFileError(f"{path}: cannot read URDF file ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise ParamsFileError(
            f"{path}: cannot read URDF file (not UTF-8 text: byte 0x{err.object[err.start]:02x} "
            f"at offset {err.start})"
        ) from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise ParamsFileError(f"{path}: not valid XML ({err})") from None
    if root.tag != "robot":
        raise ParamsFileError(f"{path}: not a URDF (root element <{root.tag}>, expected <robot>)")
    notes: list[str] = []
    try:
        params = _read_walker(root, gravity, notes)
    except ValueError as err:
        raise ParamsFileError(f"{path}: {err}") from None
    for note in notes:
        warnings.warn(f"{path}: {note}", UrdfWarning, stacklevel=3)
    return params


def _read_walker(root, gravity: float, notes: list[str]) -> RabbitParams:
    links, joints = _parse(root)
    _place(links, joints)
    massive = [n for n, lk in links.items() if lk.mass > 0]
    if len(massive) != 5:
        raise ValueError(
            f"expected five links with mass (torso, two femurs, two tibias), found {len(massive)}: {massive}"
        )
    # The walker: five massive links joined directly by four revolute joints, in a path.
    bonds = {n: [] for n in massive}
    markers = {n: [] for n in massive}  # massless links fixed to a massive one
    for j in joints:
        pm, cm = j.parent in bonds, j.child in bonds
        if pm and cm:
            if j.kind not in ("revolute", "continuous"):
                raise ValueError(
                    f"joint {j.name!r} between links with mass is {j.kind!r}; the walker's joints must be "
                    "revolute or continuous"
                )
            bonds[j.parent].append((j.child, j))
            bonds[j.child].append((j.parent, j))
        elif pm and j.kind == "fixed":
            markers[j.parent].append(j.child)
        elif cm and j.kind == "fixed" and j.parent != "world":
            markers[j.child].append(j.parent)
    degrees = sorted(len(b) for b in bonds.values())
    if degrees != [1, 1, 2, 2, 2]:
        raise ValueError(
            "the links with mass must form a chain tibia - femur - torso - femur - tibia joined by revolute "
            f"joints; found joints {[(n, [m for m, _ in b]) for n, b in bonds.items()]}"
        )
    (torso,) = [n for n, b in bonds.items() if len(b) == 2 and all(len(bonds[m]) == 2 for m, _ in b)]
    axes = [j for b in bonds.values() for _, j in b]
    n = links[axes[0].child].R @ axes[0].axis
    for j in axes:
        if np.linalg.norm(np.cross(links[j.child].R @ j.axis, n)) > 1e-9:
            raise ValueError(
                f"joint {j.name!r} does not turn about the same axis as {axes[0].name!r}: not planar"
            )

    def world(name: str, local: np.ndarray) -> np.ndarray:
        p = links[name].p + links[name].R @ local
        return p - (p @ n) * n  # projected onto the plane: offsets along the normal do not enter

    def joint_point(j: _Joint) -> np.ndarray:
        return world(j.child, np.zeros(3))

    from_visuals: list[str] = []

    def end_point(name: str, start: np.ndarray, towards: np.ndarray, what: str) -> np.ndarray:
        """The farthest fixed massless frame on the link's line, else the end of its visual cylinders."""
        u = towards / np.linalg.norm(towards)
        frames = [world(m, np.zeros(3)) for m in markers[name]]
        frames = [p for p in frames if (p - start) @ u > _LENGTH_TOL]
        if frames:
            return max(frames, key=lambda p: (p - start) @ u)
        ends = [world(name, e) for e in links[name].cylinder_ends]
        ends = [p for p in ends if (p - start) @ u > _LENGTH_TOL]
        if not ends:
            raise ValueError(
                f"link {name!r} has no {what} frame (a massless link on a fixed joint at its end) and "
                "no visual cylinder to take its length from"
            )
        end = max(ends, key=lambda p: (p - start) @ u)
        from_visuals.append(f"{name!r} {float(np.linalg.norm(end - start)):g} m")
        return end

    hips = {}
    legs = {}
    for femur, j_hip in bonds[torso]:
        (tibia, j_knee) = [(m, j) for m, j in bonds[femur] if m != torso][0]
        hips[femur] = joint_point(j_hip)
        legs[femur] = (tibia, joint_point(j_knee))
    (hip_a, hip_b) = hips.values()
    if np.linalg.norm(hip_a - hip_b) > _LENGTH_TOL:
        raise ValueError(
            f"the two hip joints are {np.linalg.norm(hip_a - hip_b):.3g} m apart; they must coincide"
        )
    hip = hip_a
    values = {}
    inertias = {}
    planar_only = []
    for name in massive:
        inertias[name], note = _planar_inertia(links[name], n)
        if note:
            planar_only.append(note)
    if planar_only:
        notes.append(
            "only the in-plane moment of inertia is given for links (ixx, iyy, izz) = "
            + ", ".join(planar_only)
            + "; that is not a physically valid 3-D inertia and Drake's Parser would replace it (wrong "
            "dynamics); RabbitParams takes the in-plane moment; to load this file in Drake, write "
            "ixx = iyy = izz"
        )
    leg_values = []
    for femur, (tibia, knee) in legs.items():
        lf = float(np.linalg.norm(knee - hip))
        u_f = (knee - hip) / lf
        c_f = _on_line(f"the centre of mass of {femur!r}", hip, u_f, world(femur, links[femur].com))
        tib_com = world(tibia, links[tibia].com)
        foot = end_point(tibia, knee, tib_com - knee if np.linalg.norm(tib_com - knee) > 0 else u_f, "foot")
        lt = float(np.linalg.norm(foot - knee))
        c_t = _on_line(f"the centre of mass of {tibia!r}", knee, (foot - knee) / lt, tib_com)
        leg_values.append(
            {
                "femur_mass": links[femur].mass,
                "femur_length": lf,
                "femur_inertia": inertias[femur],
                "femur_com": c_f,
                "tibia_mass": links[tibia].mass,
                "tibia_length": lt,
                "tibia_inertia": inertias[tibia],
                "tibia_com": c_t,
            }
        )
    (a, b) = leg_values
    names = list(legs) + [legs[f][0] for f in legs]
    for key in a:
        if not math.isclose(a[key], b[key], rel_tol=1e-12, abs_tol=1e-15):
            raise ValueError(
                f"the two legs ({', '.join(names)}) differ in {key} ({a[key]:g} and {b[key]:g}); "
                "RabbitParams models two equal legs"
            )
    values.update(a)
    t_com = world(torso, links[torso].com)
    towards = t_com - hip if np.linalg.norm(t_com - hip) > _LENGTH_TOL else -(legs[next(iter(legs))][1] - hip)
    top = end_point(torso, hip, towards, "top")
    lT = float(np.linalg.norm(top - hip))
    values.update(
        torso_mass=links[torso].mass,
        torso_length=lT,
        torso_inertia=inertias[torso],
        torso_com=_on_line(f"the centre of mass of {torso!r}", hip, (top - hip) / lT, t_com),
    )
    if from_visuals:
        notes.append(
            "no foot or torso-top frame (a massless link on a fixed joint at the link's end) for links "
            + ", ".join(from_visuals)
            + ": their lengths are taken from their visual cylinders"
        )
    return RabbitParams(**values, gravity=gravity, name=root.get("name") or "custom")
