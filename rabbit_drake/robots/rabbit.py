"""RABBIT as a `Biped`: one description, two parameter sets (reference notes, sections 1 and 2).

The plant is `model.build_rabbit_plant(params, floating=True)` (the chain rooted at the stance foot on
prismatic x and z joints), its coordinates those of the reference notes, q = (q31, q32, q41, q42, q1),
counter-clockwise positive, and its B, c, H0 and relabelling R those of `model`, so its numbers are
RabbitModel's.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant

from ..model import COORDINATE_NAMES, H0, JOINTS, B, R, build_rabbit_plant, c
from ..params import RABBIT_FRICTION, RABBIT_TORQUE_LIMIT, RabbitParams
from .biped import Biped, Coordinates, Foot
from .sources import CodeSource
from .structure import planar_structure

# A pre-impact posture: straight legs at -+0.2 rad from the vertical, torso leaning 0.1 rad forward.
NOMINAL = (-0.1, 0.3, 0.0, 0.0, -0.1)
_NAMES = {"wgk2003": "rabbit-wgk2003", "as_built": "rabbit-as-built"}


def rabbit_plant(params: RabbitParams, scene_graph: SceneGraph | None = None) -> MultibodyPlant:
    """RABBIT's floating plant (`build_rabbit_plant`), the Biped's plant source."""
    return build_rabbit_plant(params, floating=True, scene_graph=scene_graph)


def rabbit_biped(params: RabbitParams) -> Biped:
    """RABBIT with these parameters; named "rabbit-wgk2003", "rabbit-as-built" or "rabbit-<params.name>"."""
    if not isinstance(params, RabbitParams):
        raise TypeError(f"params must be a RabbitParams, got {type(params).__name__}")
    name = _NAMES.get(params.name, f"rabbit-{params.name}")
    source = CodeSource(rabbit_plant, params, label=name)
    plant = source.build(params.gravity)
    angles = planar_structure(plant, name).angles
    rows = {joint: row for joint, _, _, row in JOINTS}  # plant angle = row q
    T = np.linalg.inv(np.array([rows[a] for a in angles], dtype=float))
    foot = (0.0, 0.0, -params.tibia_length)  # the tibia's lower end, in its frame (at the knee)
    biped = Biped(
        name=name,
        source=source,
        coordinates=Coordinates(COORDINATE_NAMES, angles, T, (0.0,) * len(angles)),
        actuation=B,
        swap=R,
        phase=c,
        outputs=H0,
        feet=(Foot("stance_tibia", foot), Foot("swing_tibia", foot)),
        gravity=params.gravity,
        friction=RABBIT_FRICTION,
        torque_limit=RABBIT_TORQUE_LIMIT,
        swing_foot_may_dip=False,
        nominal=NOMINAL,
        parameters=tuple(params.to_dict().items()),
        summary=f"RABBIT, the five-link planar biped with knees ({params.name} parameters, "
        f"{params.total_mass:g} kg)",
    )
    from .dynamics import BipedModel

    return biped.check(BipedModel(biped, plant))


def rabbit_params(biped: Biped) -> RabbitParams:
    """The RabbitParams of a RABBIT Biped."""
    if not isinstance(biped.source, CodeSource) or not isinstance(biped.source.argument, RabbitParams):
        raise ValueError(f"{biped.name} is not a RABBIT")
    return biped.source.argument
