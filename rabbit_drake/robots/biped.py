"""`Biped`: one description of a planar point-foot biped, the only place where its facts live.

A Biped says where its MultibodyPlant comes from (a URDF or SDFormat file, or code), and what the
plant cannot say: its HZD coordinates q = T a + offset over the plant's angles a (the revolute joints'
angles and the base's rotation, named by their joints; `structure`), the leg swap at impact (a signed
permutation S: q+ = S (q- - offset) + offset), the actuation matrix B (q-coordinates' generalized force
per actuator torque), the two feet (feet[0] is the stance foot of q's convention, each a point on a
link), the phase variable theta = c q, the outputs' matrix H0 (y = H0 q - hd(theta)), gravity, the
friction coefficient, the torque limit, a nominal pre-impact posture and the flags the checks need.
See ../shared/reference/generic-biped-notes.md and the reference notes, sections 1 and 4.

    Biped.load("three-link" | "rabbit-wgk2003" | "rabbit-as-built" | "path/robot.json")
    Biped.from_urdf(path, actuated=[...], feet=[...], coordinates={...}, phase={...})
    Biped.from_file("robot.json")                     # the same, as a small JSON file (`ROBOT_FORMAT`)
    biped.model()                                      # D, C, G and the impact map (`BipedModel`)
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import RobotError
from .sources import CodeSource, ModelFile, collision_sphere_centre

if TYPE_CHECKING:
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.plant import MultibodyPlant

    from .dynamics import BipedModel

ROBOT_FORMAT = "rabbit-drake-robot"
ROBOT_VERSION = 1
Matrix = tuple[tuple[float, ...], ...]
_TOL = 1e-9  # relative, for the checks that hold exactly


@dataclass(frozen=True)
class Foot:
    """A point foot: a link's name and the point's offset in that link's frame (m)."""

    link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", tuple(float(x) for x in self.offset))
        if len(self.offset) != 3 or not all(math.isfinite(x) for x in self.offset):
            raise ValueError(f"Foot.offset must be three finite numbers, got {self.offset}")


@dataclass(frozen=True)
class Coordinates:
    """q = T a + offset: the HZD coordinates (`names`) over the plant's angles (`angles`, their joints'
    names, in the plant's order). T is square and invertible."""

    names: tuple[str, ...]
    angles: tuple[str, ...]
    T: Matrix
    offset: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "angles", tuple(self.angles))
        object.__setattr__(self, "T", _matrix(self.T))
        object.__setattr__(self, "offset", tuple(float(x) for x in self.offset))

    @classmethod
    def identity(cls, angles: Sequence[str]) -> Coordinates:
        """q = a: the plant's own angles."""
        n = len(angles)
        return cls(tuple(angles), tuple(angles), np.eye(n), (0.0,) * n)


def _matrix(A) -> Matrix:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    return tuple(tuple(float(x) + 0.0 for x in row) for row in A)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Biped:
    """A planar point-foot biped with one degree of underactuation (see the module docstring).

    Fields are plain tuples, so a Biped is hashable, comparable and picklable; `T`, `offset`, `S`,
    `B`, `c`, `H0` and `nominal_q` give them as read-only arrays. Constructing one checks what needs no
    plant (shapes, one degree of underactuation, S an involutive signed permutation, H = [H0; c]
    invertible); `check()` (which `load`, `from_urdf` and `from_file` call) checks the rest on the plant.
    """

    name: str
    source: ModelFile | CodeSource
    coordinates: Coordinates
    actuation: Matrix  # B, n x m
    swap: Matrix  # S, n x n
    phase: tuple[float, ...]  # c, n
    outputs: Matrix  # H0, m x n
    feet: tuple[Foot, Foot]
    gravity: float = 9.81
    friction: float = 0.6
    torque_limit: float | None = None  # N m, per actuator; None: unlimited
    swing_foot_may_dip: bool = False  # kneeless legs: the foot-height check applies only near impact
    nominal: tuple[float, ...] | None = None  # a pre-impact posture q- (feet level, swing foot ahead)
    parameters: tuple[tuple[str, Any], ...] = ()
    summary: str = ""

    def __post_init__(self) -> None:
        for name in ("actuation", "swap", "outputs"):
            object.__setattr__(self, name, _matrix(getattr(self, name)))
        object.__setattr__(self, "phase", tuple(float(x) for x in self.phase))
        object.__setattr__(self, "feet", tuple(self.feet))
        object.__setattr__(self, "parameters", tuple((str(k), v) for k, v in self.parameters))
        if self.nominal is not None:
            object.__setattr__(self, "nominal", tuple(float(x) for x in self.nominal))
        self._check_shapes()

    def __getstate__(self) -> dict:
        names = {f.name for f in fields(self)}
        return {k: v for k, v in self.__dict__.items() if k in names}  # cached arrays are rebuilt on use

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    def _fail(self, what: str, why: str):
        raise RobotError(self.name, what, why)

    def _check_shapes(self) -> None:
        n = len(self.coordinates.names)
        T = np.array(self.coordinates.T)
        if T.shape != (n, n) or len(self.coordinates.angles) != n or len(self.coordinates.offset) != n:
            self._fail("coordinates", f"need T ({n} x {n}) and offset ({n}) over {n} angles, got T {T.shape}")
        if abs(np.linalg.det(T)) < _TOL:
            self._fail("coordinates", "are not independent: T is singular")
        B = np.array(self.actuation)
        if B.shape[0] != n:
            self._fail("actuation", f"must have {n} rows (one per coordinate), got {B.shape[0]}")
        if B.shape[1] != n - 1:
            self._fail(
                "actuation",
                f"has {B.shape[1]} actuators for {n} coordinates, which leaves {n - B.shape[1]} degrees of "
                "underactuation; hybrid zero dynamics here need exactly one (n - 1 actuators)",
            )
        if np.linalg.matrix_rank(B) < n - 1:
            self._fail("actuation", "has dependent columns: two actuators act alike")
        S = np.array(self.swap)
        if S.shape != (n, n):
            self._fail("leg swap", f"must be {n} x {n}, got {S.shape}")
        if not _is_signed_permutation(S):
            self._fail("leg swap", "must be a signed permutation (one +-1 in each row and column)")
        if not np.array_equal(S @ S, np.eye(n)):
            self._fail(
                "leg swap", "is not an involution (S S != I): swapping the legs twice must give back q"
            )
        c = np.array(self.phase)
        H0 = np.array(self.outputs)
        if c.shape != (n,) or not np.any(c):
            self._fail("phase", f"must be {n} coefficients, not all zero, got {self.phase}")
        if H0.shape != (n - 1, n):
            self._fail("outputs", f"H0 must be {n - 1} x {n}, got {H0.shape}")
        if abs(np.linalg.det(np.vstack([H0, c]))) < _TOL:
            self._fail(
                "phase",
                "is a combination of the outputs: H = [H0; c] is singular, so (y, theta) do not give q",
            )
        if len(self.feet) != 2 or not all(isinstance(f, Foot) for f in self.feet):
            self._fail("feet", "must be two Foot (stance, swing)")
        if self.feet[0].link == self.feet[1].link:
            self._fail("feet", f"are both on link {self.feet[0].link!r}; each leg has its own")
        for what, value in (("gravity", self.gravity), ("friction", self.friction)):
            if not (math.isfinite(value) and value > 0):
                self._fail(what, f"must be positive, got {value!r}")
        if self.torque_limit is not None and not (math.isfinite(self.torque_limit) and self.torque_limit > 0):
            self._fail("torque_limit", f"must be positive or None, got {self.torque_limit!r}")
        if self.nominal is not None and len(self.nominal) != n:
            self._fail("nominal", f"must be {n} numbers, got {len(self.nominal)}")

    # ------------------------------------------------------------------ arrays
    @property
    def n(self) -> int:
        """The number of coordinates (degrees of freedom in single support)."""
        return len(self.coordinates.names)

    @property
    def m(self) -> int:
        """The number of actuators, n - 1."""
        return self.n - 1

    @cached_property
    def T(self) -> np.ndarray:
        return _frozen(self.coordinates.T)

    @cached_property
    def offset(self) -> np.ndarray:
        return _frozen(self.coordinates.offset)

    @cached_property
    def S(self) -> np.ndarray:
        return _frozen(self.swap)

    @cached_property
    def B(self) -> np.ndarray:
        return _frozen(self.actuation)

    @cached_property
    def c(self) -> np.ndarray:
        return _frozen(self.phase)

    @cached_property
    def H0(self) -> np.ndarray:
        return _frozen(self.outputs)

    @cached_property
    def unactuated(self) -> np.ndarray:
        """b with b' B = 0, its largest entry 1: the unactuated direction, so that xi2 = b' D(q) q' is the
        momentum whose rate is free of the torques (WGK section IV: with B = [I; 0], b = e_n and xi2
        the last row of D times q'; the three-link walker's b = (1, 1, 1), the angular momentum about
        the stance foot)."""
        u, _, _ = np.linalg.svd(self.B)
        b = u[:, -1]
        b = b / b[np.argmax(np.abs(b))]
        b[np.abs(b) < 1e-12] = 0.0
        return _frozen(b)

    @property
    def nominal_q(self) -> np.ndarray | None:
        return None if self.nominal is None else _frozen(self.nominal)

    def theta(self, q) -> float:
        """The phase variable theta = c q."""
        return self.c @ np.asarray(q)

    def swap_positions(self, q) -> np.ndarray:
        """q+ = S (q- - offset) + offset."""
        return self.S @ (np.asarray(q, dtype=float) - self.offset) + self.offset

    @property
    def parameter_dict(self) -> dict[str, Any]:
        return dict(self.parameters)

    def digest(self) -> str:
        """sha256 of the description: its fields and its plant's source (a gait records it)."""
        h = hashlib.sha256(self.source.digest().encode())
        for f in fields(self):
            if f.name not in ("source", "summary"):
                h.update(f"{f.name}={getattr(self, f.name)!r};".encode())
        return h.hexdigest()

    # ------------------------------------------------------------------- plant
    def build_plant(self, scene_graph: SceneGraph | None = None) -> MultibodyPlant:
        """A new finalised MultibodyPlant of the robot, its base free in the plane (with visual
        geometry registered in `scene_graph` when given)."""
        return self.source.build(self.gravity, scene_graph)

    def model(self) -> BipedModel:
        """A new `BipedModel` (D, C, G, the impact map) on a new plant."""
        from .dynamics import BipedModel

        return BipedModel(self)

    # ------------------------------------------------------------------ checks
    def check(self, model: BipedModel | None = None) -> Biped:
        """The checks that need the plant; returns self, or raises RobotError with one line saying which
        check fails and why:

        - the feet are on links of the plant (and the plant's angles are the coordinates');
        - the leg swap maps the robot onto itself: the swing foot of S q is where the stance foot of q
          was, the centre of mass and the extended mass matrix agree (D_e(q+) = L' D_e(q-) L, L the
          velocity relabelling), at two postures: the legs are identical;
        - theta = c q increases when the robot tips forward (clockwise, x forward) about its stance foot;
        - at the nominal posture: the feet are level, the swing foot ahead, and theta(q-) > theta(S q-).
        """
        from .dynamics import BipedModel
        from .structure import bodies, planar_structure

        plant = model.plant if model is not None else self.build_plant()
        for foot in self.feet:
            if not plant.HasBodyNamed(foot.link):
                names = sorted(b.name() for b in bodies(plant))
                self._fail(
                    "feet",
                    f"name link {foot.link!r}, which the robot does not have (its links: {', '.join(names)})",
                )
        structure = planar_structure(plant, self.name)
        if structure.angles != self.coordinates.angles:
            self._fail(
                "coordinates",
                f"are over angles {self.coordinates.angles}, but the plant's are {structure.angles}",
            )
        if model is None:
            model = BipedModel(self, plant, structure)
        rng = np.random.default_rng(0)
        for _ in range(2):
            self._check_swap(model, rng.uniform(-0.4, 0.4, self.n), rng.normal(size=self.n))
        self._check_phase(model, structure)
        if self.nominal is not None:
            self._check_nominal(model)
        return self

    def _check_swap(self, model: BipedModel, q: np.ndarray, v: np.ndarray) -> None:
        n = self.n
        q_plus = self.swap_positions(q)
        p2 = model.swing_foot_position(q)
        scale = 1.0 + float(np.abs(p2).max())
        if np.abs(model.swing_foot_position(q_plus) + p2).max() > _TOL * scale:
            self._fail(
                "leg swap",
                "does not exchange the feet: after it the swing foot is not where the stance foot was "
                "(legs of different lengths, or a swap that does not exchange the legs)",
            )
        if np.abs(model.com_position(q_plus) - (model.com_position(q) - p2)).max() > _TOL * scale:
            self._fail("leg swap", "moves the centre of mass: the two legs' masses differ")
        De_minus, _ = model.extended_terms(q)
        De_plus, _ = model.extended_terms(q_plus)
        L = np.zeros((n + 2, n + 2))  # (q', foot') -> (S q', foot' + J2 q')
        L[:n, :n] = self.S
        L[n:, :n] = model.swing_foot_jacobian(q)
        L[n:, n:] = np.eye(2)
        if np.abs(L.T @ De_plus @ L - De_minus).max() > _TOL * max(1.0, np.abs(De_minus).max()):
            self._fail("leg swap", "changes the mass matrix: the two legs' masses or inertias differ")

    def _check_phase(self, model: BipedModel, structure) -> None:
        # Turning the base's angle alone turns the robot rigidly about its stance foot; its sense is
        # that of the stance foot's link about +y (clockwise, forward for a robot walking towards +x).
        from .structure import _angle

        k = structure.angles.index(structure.root)
        plant = model.plant
        context = plant.CreateDefaultContext()
        body = plant.GetBodyByName(self.feet[0].link)
        x = plant.GetPositions(context).copy()
        R0 = body.EvalPoseInWorld(context).rotation().matrix()
        x[structure.angle_indices[k]] += 0.1
        plant.SetPositions(context, x)
        sense = _angle(body.EvalPoseInWorld(context).rotation().matrix() @ R0.T) / 0.1
        forward = self.T[:, k] * sense
        if self.c @ forward <= _TOL:
            self._fail(
                "phase",
                f"theta = c q does not increase as the robot tips forward about its stance foot (c dq = "
                f"{self.c @ forward:.3g} for a forward rotation dq = {np.round(forward, 6).tolist()}); "
                "flip its sign or choose another",
            )

    def _check_nominal(self, model: BipedModel) -> None:
        q = self.nominal_q
        p2 = model.swing_foot_position(q)
        if abs(p2[1]) > 1e-6 * (1.0 + abs(p2[0])) or p2[0] <= 0:
            self._fail(
                "nominal",
                f"is not a pre-impact posture: the swing foot is at ({p2[0]:.4g}, {p2[1]:.4g}) m; it must be "
                "on the ground (height 0) ahead of the stance foot",
            )
        if self.theta(q) <= self.theta(self.swap_positions(q)):
            self._fail(
                "phase",
                f"does not increase over a step: theta = {self.theta(self.swap_positions(q)):.4g} after the "
                f"impact and {self.theta(q):.4g} before it (at the nominal posture)",
            )

    # ----------------------------------------------------------------- loaders
    @classmethod
    def load(cls, name: str) -> Biped:
        """A shipped robot by name (`robots()`), or a robot file (JSON) by path."""
        from .shipped import SHIPPED

        name = str(name)
        if name in SHIPPED:
            return SHIPPED[name]()
        if name.lower().endswith(".json") or Path(name).is_file():
            return cls.from_file(name)
        raise RobotError(
            name, "robot", f"is neither a shipped robot ({', '.join(SHIPPED)}) nor a robot file (.json)"
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        feet: Sequence[str | Foot | Mapping],
        phase: Mapping[str, float] | Sequence[float],
        actuated: Sequence[str] = (),
        coordinates: Mapping[str, Mapping[str, float]] | None = None,
        offset: Mapping[str, float] | None = None,
        outputs: Sequence[Mapping[str, float] | Sequence[float]] | None = None,
        swap: Sequence[Sequence[float]] | None = None,
        name: str | None = None,
        gravity: float = 9.81,
        friction: float = 0.6,
        torque_limit: float | None = None,
        swing_foot_may_dip: bool = False,
        nominal: Mapping[str, float] | Sequence[float] | None = None,
        gear_ratios: Mapping[str, float] | None = None,
        rotor_inertias: Mapping[str, float] | None = None,
        parameters: Mapping[str, Any] | None = None,
        summary: str = "",
    ) -> Biped:
        """A Biped from a URDF or SDFormat file (a tree rooted at the torso or hip with no joint to the
        world, held in the plane by a planar joint `structure.ROOT_JOINT`; or with a planar joint to the
        world, as Drake's compass gait).

        feet: (stance, swing): a link name (the foot is its one collision sphere's centre, as in the
        compass gait, else the link's origin), a Foot, or {"link": ..., "offset": [x, y, z]}.
        coordinates: {coordinate: {angle: coefficient}} in q's order, over the plant's angles (joint
        names; a held free root's rotation is `ROOT_JOINT`, about +y); default: the angles themselves.
        offset: {coordinate: value} (default 0). phase: theta = c q as {coordinate: coefficient} or n
        numbers. actuated: the actuated joints, when the file has no transmissions. outputs: H0's rows
        (default: the actuated joints' angles). swap: S; default: found from the robot (the legs
        exchange end for end) and, if given, checked against it. gear_ratios, rotor_inertias:
        {joint: value}, the reflected inertia rho^2 I_m (`ModelFile`). nominal: a pre-impact q-.
        """
        from .dynamics import BipedModel
        from .structure import bodies, leg_swap, planar_structure

        path = Path(path).resolve()
        label = name or path.stem
        source = ModelFile(
            str(path),
            tuple(actuated),
            tuple(sorted((gear_ratios or {}).items())),
            tuple(sorted((rotor_inertias or {}).items())),
        )
        plant = source.build(gravity)
        structure = planar_structure(plant, label)
        foot_pair = tuple(_foot(f, str(path), label) for f in feet)
        if len(foot_pair) != 2:
            raise RobotError(label, "feet", f"must be two (stance, swing), got {len(foot_pair)}")
        for foot in foot_pair:
            if not plant.HasBodyNamed(foot.link):
                names = sorted(b.name() for b in bodies(plant))
                raise RobotError(
                    label,
                    "feet",
                    f"name link {foot.link!r}, which the robot does not have (its links: {', '.join(names)})",
                )
        coords = _coordinates(coordinates, offset, structure.angles, label)
        names = coords.names
        T_inv = np.linalg.inv(np.array(coords.T)) if abs(np.linalg.det(np.array(coords.T))) > _TOL else None
        if T_inv is None:
            raise RobotError(label, "coordinates", "are not independent: T is singular")
        B_a = structure.actuation
        n = len(names)
        if B_a.shape[1] != n - 1:
            raise RobotError(
                label,
                "actuated",
                f"{B_a.shape[1]} joints ({', '.join(structure.actuated)}) for {n} coordinates leave "
                f"{n - B_a.shape[1]} degrees of underactuation; hybrid zero dynamics here need exactly one",
            )
        B = T_inv.T @ B_a  # Q_q = (da/dq)' Q_a
        H0 = (
            B_a.T @ T_inv
            if outputs is None
            else np.array([_row(r, names, label, "outputs") for r in outputs])
        )
        P = leg_swap(plant, structure, (foot_pair[0].link, foot_pair[1].link), label)
        S_found = np.array(coords.T) @ P @ T_inv
        S_round = np.round(S_found)
        if np.abs(S_found - S_round).max() > 1e-9 or not _is_signed_permutation(S_round):
            raise RobotError(
                label,
                "leg swap",
                f"in these coordinates is {(np.round(S_found, 4) + 0.0).tolist()}, not a signed permutation: "
                "choose coordinates that the legs' exchange permutes (absolute angles, or angles "
                "relative to the torso)",
            )
        if swap is not None:
            S_given = np.array(swap, dtype=float)
            if (
                S_given.shape == S_round.shape
                and np.array_equal(S_given @ S_given, np.eye(n))
                and not np.array_equal(S_given, S_round)
            ):
                raise RobotError(
                    label,
                    "leg swap",
                    f"{S_given.tolist()} does not exchange the legs; the robot's is {S_round.tolist()}",
                )
        biped = cls(
            name=label,
            source=source,
            coordinates=coords,
            actuation=B,
            swap=S_round + 0.0 if swap is None else swap,
            phase=_row(phase, names, label, "phase"),
            outputs=H0,
            feet=foot_pair,
            gravity=gravity,
            friction=friction,
            torque_limit=torque_limit,
            swing_foot_may_dip=swing_foot_may_dip,
            nominal=None if nominal is None else _row(nominal, names, label, "nominal"),
            parameters=tuple((parameters or {}).items()),
            summary=summary,
        )
        return biped.check(BipedModel(biped, plant, structure))

    @classmethod
    def from_file(cls, path: str | Path) -> Biped:
        """A Biped from a robot file: JSON with "format": `ROBOT_FORMAT`, "version": 1, "model" (the
        URDF's or SDFormat file's path, relative to the robot file) and `from_urdf`'s arguments by name
        ("feet", "phase", "actuated", "coordinates", "offset", "outputs", "swap", "name", "gravity",
        "friction", "torque_limit", "swing_foot_may_dip", "nominal", "gear_ratios", "rotor_inertias",
        "parameters", "summary"). The name defaults to the file's stem."""
        path = Path(path)
        label = path.name
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as err:
            raise RobotError(label, "robot file", f"cannot be read ({err.strerror})") from None
        except json.JSONDecodeError as err:
            raise RobotError(label, "robot file", f"is not JSON ({err})") from None
        if not isinstance(data, dict) or data.get("format") != ROBOT_FORMAT:
            raise RobotError(
                label, "robot file", f"is not a rabbit-drake robot file (format must be {ROBOT_FORMAT!r})"
            )
        if data.get("version") != ROBOT_VERSION:
            raise RobotError(
                label,
                "robot file",
                f"has version {data.get('version')!r}; this package reads {ROBOT_VERSION}",
            )
        args = {k: v for k, v in data.items() if k not in ("format", "version", "model")}
        if "model" not in data:
            raise RobotError(label, "robot file", 'has no "model" (the URDF or SDFormat file)')
        allowed = set(inspect.signature(cls.from_urdf).parameters) - {"path"}
        unknown = sorted(set(args) - allowed)
        if unknown:
            raise RobotError(label, "robot file", f"has unknown fields {unknown}")
        args.setdefault("name", path.stem)
        return cls.from_urdf(path.parent / data["model"], **args)


def robots() -> tuple[str, ...]:
    """The shipped robots' names (`Biped.load`)."""
    from .shipped import SHIPPED

    return tuple(SHIPPED)


def _is_signed_permutation(S: np.ndarray) -> bool:
    """One +-1 in each row and column, zeros elsewhere."""
    A = np.abs(S)
    return bool(np.all(np.isin(S, (-1.0, 0.0, 1.0))) and np.all(A.sum(0) == 1) and np.all(A.sum(1) == 1))


# ------------------------------------------------------------------ parsing helpers
def _foot(spec, path: str, label: str) -> Foot:
    if isinstance(spec, Foot):
        return spec
    if isinstance(spec, str):
        centre = collision_sphere_centre(path, spec)
        return Foot(spec, centre if centre is not None else (0.0, 0.0, 0.0))
    if isinstance(spec, Mapping) and "link" in spec:
        return Foot(str(spec["link"]), tuple(spec.get("offset", (0.0, 0.0, 0.0))))
    raise RobotError(label, "feet", f"must be link names, Foot or {{'link', 'offset'}}, got {spec!r}")


def _coordinates(coordinates, offset, angles: tuple[str, ...], label: str) -> Coordinates:
    if coordinates is None:
        c = Coordinates.identity(angles)
    else:
        names = tuple(coordinates)
        T = np.zeros((len(names), len(angles)))
        for i, nm in enumerate(names):
            for angle, coefficient in coordinates[nm].items():
                if angle not in angles:
                    raise RobotError(
                        label,
                        "coordinates",
                        f"{nm!r} uses {angle!r}, which is not one of the robot's angles {angles}",
                    )
                T[i, angles.index(angle)] = float(coefficient)
        if T.shape[0] != T.shape[1]:
            raise RobotError(
                label,
                "coordinates",
                f"must be {len(angles)} (one per angle: {', '.join(angles)}), got {len(names)}",
            )
        c = Coordinates(names, angles, T, (0.0,) * len(names))
    if offset:
        unknown = set(offset) - set(c.names)
        if unknown:
            raise RobotError(label, "offset", f"names unknown coordinates {sorted(unknown)}")
        c = replace(c, offset=tuple(float(offset.get(nm, 0.0)) for nm in c.names))
    return c


def _row(spec, names: tuple[str, ...], label: str, what: str) -> tuple[float, ...]:
    """n numbers, from a sequence or a {coordinate: coefficient} mapping."""
    if isinstance(spec, Mapping):
        unknown = set(spec) - set(names)
        if unknown:
            raise RobotError(
                label, what, f"names unknown coordinates {sorted(unknown)}; they are {', '.join(names)}"
            )
        return tuple(float(spec.get(nm, 0.0)) for nm in names)
    values = tuple(float(x) for x in spec)
    if len(values) != len(names):
        raise RobotError(label, what, f"must be {len(names)} numbers (one per coordinate), got {len(values)}")
    return values
