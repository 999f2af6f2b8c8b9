"""Robot descriptions: `Biped` (the only place robot facts live), its model and the shipped robots.

from rabbit_drake.robots import Biped, robots
biped = Biped.load("three-link")          # or "rabbit-wgk2003", "rabbit-as-built", "robot.json"
model = biped.model()                     # D(q), C(q, q'), G(q), impact(q, q')
"""

from .biped import ROBOT_FORMAT, ROBOT_VERSION, Biped, Coordinates, Foot, robots
from .dynamics import BipedModel
from .sources import CodeSource, ModelFile
from .structure import ROOT_JOINT, PlanarStructure

__all__ = [
    "Biped",
    "BipedModel",
    "CodeSource",
    "Coordinates",
    "Foot",
    "ModelFile",
    "PlanarStructure",
    "ROBOT_FORMAT",
    "ROBOT_VERSION",
    "ROOT_JOINT",
    "robots",
]
