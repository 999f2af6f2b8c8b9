"""Physical parameters of RABBIT (reference notes, section 2)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from .files import read_json, write_text

LINKS = ("torso", "femur", "tibia")
_LINK_FIELDS = ("mass", "length", "inertia", "com")
PARAMS_FORMAT = "rabbit-drake-params"
PARAMS_VERSION = 1
PARAMS_SUFFIXES = (".json", ".urdf")
RABBIT_TORQUE_LIMIT = 150.0  # N m, RABBIT's actuator limit (the paper's)
RABBIT_FRICTION = 0.6  # the stance foot's friction coefficient: simulation, impacts, gait design
# The parameters of the equations of motion: the RabbitParams fields of each link's mass, central inertia
# and centre of mass, and "leg_link_length", the femur's and the tibia's length, which RabbitParams keeps
# equal (theta = c q needs it) and which change together. The torso's length enters no equation (it only
# draws the torso), nor does anything else but gravity.
MODEL_PARAMETERS = tuple(f"{link}_{field}" for link in LINKS for field in ("mass", "inertia", "com")) + (
    "leg_link_length",
)


class ParamsFileError(ValueError):
    """A parameter file that cannot be used, with the reason."""


@dataclass(frozen=True)
class RabbitParams:
    """Masses (kg), lengths (m), central inertias (kg m^2) and CoM distances (m).

    CoM distances are measured from the hip (torso, upwards; femur,
    downwards) and from the knee (tibia, downwards). Femur and tibia must be
    equally long, because the phase variable theta = c q is the angle of the
    hip-to-stance-foot line only then.
    """

    torso_mass: float
    torso_length: float
    torso_inertia: float
    torso_com: float
    femur_mass: float
    femur_length: float
    femur_inertia: float
    femur_com: float
    tibia_mass: float
    tibia_length: float
    tibia_inertia: float
    tibia_com: float
    gravity: float = 9.81
    name: str = "custom"

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            if field.name == "name":
                if not isinstance(self.name, str):
                    raise ValueError(f"RabbitParams.name must be a string, got {self.name!r}")
                continue
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"RabbitParams.{field.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"RabbitParams.{field.name} must be finite, got {value!r}")
            if field.name.endswith("_com"):
                if value < 0:
                    raise ValueError(f"RabbitParams.{field.name} must be >= 0 (a distance), got {value!r}")
            elif value <= 0:
                raise ValueError(f"RabbitParams.{field.name} must be positive, got {value!r}")
        if self.femur_length != self.tibia_length:
            raise ValueError(
                "RabbitParams.femur_length and tibia_length must be equal "
                f"(theta = c q needs it), got {self.femur_length} and {self.tibia_length}"
            )
        for link in ("femur", "tibia"):
            if getattr(self, f"{link}_com") > getattr(self, f"{link}_length"):
                raise ValueError(
                    f"RabbitParams.{link}_com must lie on the link (<= {link}_length), "
                    f"got {getattr(self, f'{link}_com')}"
                )

    @classmethod
    def wgk2003(cls) -> RabbitParams:
        """The model of Westervelt, Grizzle and Koditschek (2003) used by the paper."""
        return cls(
            torso_mass=20.0,
            torso_length=0.625,
            torso_inertia=2.22,
            torso_com=0.2,
            femur_mass=6.8,
            femur_length=0.4,
            femur_inertia=1.08,
            femur_com=0.163,
            tibia_mass=3.2,
            tibia_length=0.4,
            tibia_inertia=0.93,
            tibia_com=0.128,
            name="wgk2003",
        )

    @classmethod
    def as_built(cls) -> RabbitParams:
        """RABBIT as built (the book's values, 32 kg)."""
        return cls(
            torso_mass=12.0,
            torso_length=0.625,
            torso_inertia=1.33,
            torso_com=0.24,
            femur_mass=6.8,
            femur_length=0.4,
            femur_inertia=0.47,
            femur_com=0.11,
            tibia_mass=3.2,
            tibia_length=0.4,
            tibia_inertia=0.20,
            tibia_com=0.24,
            name="as_built",
        )

    @classmethod
    def named(cls, name: str) -> RabbitParams:
        """The parameter set called `name` ("wgk2003" or "as_built")."""
        factories = _factories(cls)
        if name not in factories:
            raise ValueError(f"unknown parameter set {name!r}; valid: {', '.join(sorted(factories))}")
        return factories[name]()

    @classmethod
    def named_or_file(cls, text: str) -> RabbitParams:
        """A named parameter set, or a parameter file (.json or .urdf) by path (the CLI's --params)."""
        text = str(text)
        if text in _factories(cls):
            return cls.named(text)
        if Path(text).suffix.lower() in PARAMS_SUFFIXES or Path(text).exists():
            return cls.load(text)
        raise ParamsFileError(
            f"unknown parameter set {text!r}; valid: {', '.join(sorted(_factories(cls)))}, "
            "or a parameter file (.json or .urdf)"
        )

    @classmethod
    def load(cls, path) -> RabbitParams:
        """Parameters from a JSON parameter file (see `save`) or a URDF (`from_urdf`), by extension."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".urdf":
            return cls.from_urdf(path)
        if suffix != ".json":
            raise ParamsFileError(f"{path}: unknown parameter file type {path.suffix!r}; use .json or .urdf")
        data = read_json(path, "parameter", ParamsFileError)
        return cls.from_json(data, str(path), default_name=path.stem)

    @classmethod
    def from_json(cls, data, source: str = "parameters", default_name: str = "custom") -> RabbitParams:
        """Parameters from the parsed JSON of a parameter file: format tag, version and the fields."""

        def fail(why):
            raise ParamsFileError(f"{source}: {why}")

        if not isinstance(data, dict):
            fail("not a JSON object")
        if data.get("format") != PARAMS_FORMAT:
            fail(
                f"not a rabbit-drake parameter file (format {data.get('format')!r}, "
                f"expected {PARAMS_FORMAT!r})"
            )
        if data.get("version") != PARAMS_VERSION:
            fail(
                f"unsupported parameter file version {data.get('version')!r}; "
                f"this package reads {PARAMS_VERSION}"
            )
        fields = {k: v for k, v in data.items() if k not in ("format", "version")}
        fields.setdefault("name", default_name)
        try:
            return cls.from_dict(fields)
        except (TypeError, ValueError) as err:
            fail(str(err))

    def to_json(self) -> dict:
        return {"format": PARAMS_FORMAT, "version": PARAMS_VERSION, **self.to_dict()}

    def save(self, path) -> Path:
        """Writes a JSON parameter file (or a URDF, for a .urdf path) that `load` reads back equal."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".urdf":
            from .urdf import to_urdf

            text = to_urdf(self)
        elif suffix == ".json":
            text = json.dumps(self.to_json(), indent=2) + "\n"
        else:
            raise ParamsFileError(f"{path}: unknown parameter file type {path.suffix!r}; use .json or .urdf")
        return write_text(path, text)

    @classmethod
    def from_urdf(cls, path, gravity: float = 9.81) -> RabbitParams:
        """Parameters of a five-link planar walker URDF (torso, two femurs, two tibias).

        The walker is found by its structure, not its link names: five links
        with mass joined by revolute joints about one axis (the plane
        normal), tibia - femur - torso - femur - tibia; the two legs must be
        equal. Lengths are distances between joints and to a massless frame
        fixed at each tibia's end (the foot) and the torso's end; without
        such a frame the end of the link's visual cylinder is taken, with a
        `UrdfWarning`. Every centre of mass must lie on its link's line. The
        inertia is the moment about the plane normal; an inertia that is not
        physically valid raises ParamsFileError saying what is wrong, except
        the planar-only convention (only the in-plane moment given, the
        other two zero, as in FROST's five_link_walker.urdf), which is read
        as that moment with a `UrdfWarning`: its planar meaning is
        unambiguous, but Drake's Parser would silently replace it. The robot's
        name becomes `name`; URDF has no gravity, so it is an argument.
        """
        from .urdf import read_urdf

        return read_urdf(path, gravity)

    @property
    def total_mass(self) -> float:
        return self.torso_mass + 2.0 * (self.femur_mass + self.tibia_mass)

    @property
    def leg_length(self) -> float:
        return self.femur_length + self.tibia_length

    def parameter_value(self, name: str) -> float:
        """The value of one of `MODEL_PARAMETERS` (kg, kg m^2 or m)."""
        if name not in MODEL_PARAMETERS:
            raise ValueError(f"unknown model parameter {name!r}; valid: {', '.join(MODEL_PARAMETERS)}")
        return float(self.femur_length if name == "leg_link_length" else getattr(self, name))

    def with_parameter(self, name: str, value: float) -> RabbitParams:
        """A copy with one of `MODEL_PARAMETERS` set to `value` (leg_link_length: femur and tibia alike)."""
        self.parameter_value(name)  # the name's check
        fields = ("femur_length", "tibia_length") if name == "leg_link_length" else (name,)
        return dataclasses.replace(
            self, **{field: float(value) for field in fields}, name=f"{self.name}[{name}={value:.6g}]"
        )

    def scaled(self, torso: float = 1.0, femur: float = 1.0, tibia: float = 1.0) -> RabbitParams:
        """A copy with mass and inertia of each link multiplied by the given factor."""
        changes = {}
        for link, factor in zip(LINKS, (torso, femur, tibia)):
            if isinstance(factor, bool) or not isinstance(factor, (int, float)):
                raise ValueError(f"scaled({link}=...) must be a real number, got {factor!r}")
            if not math.isfinite(factor) or factor <= 0:
                raise ValueError(f"scaled({link}=...) must be positive and finite, got {factor!r}")
            changes[f"{link}_mass"] = getattr(self, f"{link}_mass") * factor
            changes[f"{link}_inertia"] = getattr(self, f"{link}_inertia") * factor
        label = ",".join(f"{k}={v:g}" for k, v in zip(LINKS, (torso, femur, tibia)) if v != 1.0)
        changes["name"] = f"{self.name}[{label}]" if label else self.name
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> RabbitParams:
        if not isinstance(data, dict):
            raise ValueError(f"parameters must be a mapping, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown parameter fields {sorted(unknown)}; valid: {sorted(names)}")
        missing = {f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING} - set(data)
        if missing:
            raise ValueError(f"missing parameter fields {sorted(missing)}")
        return cls(**data)


def _factories(cls) -> dict:
    return {"wgk2003": cls.wgk2003, "as_built": cls.as_built}
