"""The shipped robots, by name (`Biped.load`, `robots()`)."""

from __future__ import annotations

from pathlib import Path

from ..params import RabbitParams
from .biped import Biped

DATA = Path(__file__).resolve().parent.parent / "data" / "robots"


def three_link() -> Biped:
    """The three-link walker of Westervelt et al. (2007), through the same path as a user's robot."""
    return Biped.from_file(DATA / "three-link.json")


def rabbit_wgk2003() -> Biped:
    from .rabbit import rabbit_biped

    return rabbit_biped(RabbitParams.wgk2003())


def rabbit_as_built() -> Biped:
    from .rabbit import rabbit_biped

    return rabbit_biped(RabbitParams.as_built())


SHIPPED = {"three-link": three_link, "rabbit-wgk2003": rabbit_wgk2003, "rabbit-as-built": rabbit_as_built}
