"""Property tests on random planar bipeds: trees of 3 to 7 links with two identical legs and a random
torso, random masses, lengths and inertias, written as URDF and loaded with `Biped.from_urdf`.

D and G are checked against a Lagrangian of point masses and planar inertias computed here (not the
Biped's plant); energy is conserved in unactuated swing (Drake's Simulator on the pinned dynamics);
the angular momentum about the impact point is conserved through the impact; the leg swap applied twice
is the identity.
"""

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

from rabbit_drake.robots import ROOT_JOINT, Biped

FEW = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
GRAVITY = 9.81


@dataclass
class Link:
    name: str
    parent: int  # index into the links, -1 for the root
    origin: np.ndarray  # (x, z) of its joint in the parent's frame
    sign: float  # its joint turns about sign * (0, 1, 0)
    mass: float
    com: np.ndarray  # (x, z) in its own frame
    inertia: float  # about its CoM, normal to the plane


def random_walker(
    rng: np.random.Generator, leg_links: int, torso_links: int
) -> tuple[list[Link], np.ndarray]:
    """A pelvis (the root), `torso_links` links hanging off it or each other, and two identical legs of
    `leg_links` links from one hip point; returns the links and the foot's offset on the last leg link."""

    def inertial():
        return (
            rng.uniform(0.5, 8.0),
            np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.4, 0.0)]),
            rng.uniform(0.01, 0.5),
        )

    links = [Link("pelvis", -1, np.zeros(2), 1.0, *inertial())]
    for i in range(torso_links):
        m, c, inertia = inertial()
        parent = int(rng.integers(0, len(links)))
        origin = np.array([rng.uniform(-0.2, 0.2), rng.uniform(0.1, 0.5)])
        links.append(Link(f"torso{i}", parent, origin, float(rng.choice([-1, 1])), m, -c, inertia))
    hip = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.1, 0.0)])
    leg = []
    for i in range(leg_links):
        origin = hip if i == 0 else np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.5, -0.2)])
        leg.append((origin, float(rng.choice([-1, 1])), *inertial()))
    foot = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.5, -0.2)])
    for side in ("left", "right"):
        for i, (origin, sign, m, c, inertia) in enumerate(leg):
            parent = 0 if i == 0 else len(links) - 1
            links.append(Link(f"{side}{i}", parent, origin, sign, m, c, inertia))
    return links, foot


def _f(x) -> str:
    return repr(float(x))


def urdf(links: list[Link], foot: np.ndarray, rng: np.random.Generator) -> str:
    """The walker as URDF: a free root, revolute joints named j_<link>; ixx and izz random but valid
    (they do not enter planar motion)."""
    parts = ['<?xml version="1.0"?>\n<robot name="random_walker">']
    for lk in links:
        ixx, izz = lk.inertia * rng.uniform(1.0, 2.0), lk.inertia * rng.uniform(1.0, 2.0)
        com = f"{_f(lk.com[0])} {_f(rng.uniform(-0.1, 0.1))} {_f(lk.com[1])}"  # y offsets do not enter
        parts.append(
            f'<link name="{lk.name}"><inertial><origin xyz="{com}"/><mass value="{_f(lk.mass)}"/>'
            f'<inertia ixx="{_f(ixx)}" iyy="{_f(lk.inertia)}" izz="{_f(izz)}" ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>"
        )
        if lk.parent >= 0:
            parts.append(
                f'<joint name="j_{lk.name}" type="continuous"><parent link="{links[lk.parent].name}"/>'
                f'<child link="{lk.name}"/><origin xyz="{_f(lk.origin[0])} 0 {_f(lk.origin[1])}"/>'
                f'<axis xyz="0 {_f(lk.sign)} 0"/></joint>'
            )
    parts.append("</robot>")
    return "\n".join(parts)


def _rotate(phi: float, p: np.ndarray) -> np.ndarray:
    """A rotation about +y by phi, acting on (x, z)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1]])


def _rotate_dphi(phi: float, p: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([-s * p[0] + c * p[1], -c * p[0] - s * p[1]])


def lagrangian_terms(links, foot, angles: tuple[str, ...], a: np.ndarray, stance: str):
    """D(a) and G(a) = dV/da of the tree pinned at the stance foot, from its point masses and inertias:
    D = sum m J_c' J_c + I w' w, G = sum m g dz_c/da (J_c the CoM's Jacobian, w the link angle's row)."""
    n = len(angles)
    phi, w, origin, J_origin = [], [], [], []
    for lk in links:
        if lk.parent < 0:
            row = np.eye(n)[angles.index(ROOT_JOINT)]
            o, Jo = np.zeros(2), np.zeros((2, n))
        else:
            P = lk.parent
            row = w[P] + lk.sign * np.eye(n)[angles.index(f"j_{lk.name}")]
            o = origin[P] + _rotate(phi[P], lk.origin)
            Jo = J_origin[P] + np.outer(_rotate_dphi(phi[P], lk.origin), w[P])
        phi.append(row @ a)
        w.append(row)
        origin.append(o)
        J_origin.append(Jo)

    def point(i, r):
        return origin[i] + _rotate(phi[i], r), J_origin[i] + np.outer(_rotate_dphi(phi[i], r), w[i])

    i_stance = [lk.name for lk in links].index(stance)
    _, J_foot = point(i_stance, foot)
    D, G = np.zeros((n, n)), np.zeros(n)
    for i, lk in enumerate(links):
        _, J = point(i, lk.com)
        J = J - J_foot
        D += lk.mass * J.T @ J + lk.inertia * np.outer(w[i], w[i])
        G += lk.mass * GRAVITY * J[1]
    return D, G


walkers = st.tuples(st.integers(1, 3), st.integers(0, 4), st.integers(0, 2**32 - 1)).filter(
    lambda t: 3 <= 1 + 2 * t[0] + t[1] <= 7
)


def load(spec, directory: Path) -> tuple[Biped, list[Link], np.ndarray]:
    leg_links, torso_links, seed = spec
    rng = np.random.default_rng(seed)
    links, foot = random_walker(rng, leg_links, torso_links)
    path = directory / f"walker_{seed}.urdf"
    path.write_text(urdf(links, foot, rng))
    last = leg_links - 1
    actuated = [f"j_{lk.name}" for lk in links if lk.parent >= 0]
    feet = [
        {"link": f"{side}{last}", "offset": [float(foot[0]), 0.0, float(foot[1])]}
        for side in ("left", "right")
    ]
    biped = Biped.from_urdf(path, actuated=actuated, feet=feet, phase={ROOT_JOINT: 1.0}, gravity=GRAVITY)
    return biped, links, foot


@FEW
@given(walkers)
def test_random_walkers(spec):
    with tempfile.TemporaryDirectory() as directory:  # the Biped reads its file when it builds a plant
        biped, links, foot = load(spec, Path(directory))
        model = biped.model()
    assume(biped.n >= 3)
    rng = np.random.default_rng(spec[2])
    stance = biped.feet[0].link
    angles = biped.coordinates.angles
    for _ in range(3):
        q, v = rng.uniform(-0.7, 0.7, biped.n), rng.normal(size=biped.n)
        D, G = lagrangian_terms(links, foot, angles, q, stance)
        assert np.abs(model.mass_matrix(q) - D).max() <= 1e-10 * np.abs(D).max()
        assert np.abs(model.gravity(q) - G).max() <= 1e-10 * max(1.0, np.abs(G).max())
        # Momentum about the impact point, through the impact; kinetic energy does not grow.
        result = model.impact(q, v)
        H_minus = model.angular_momentum_about(q, v, model.swing_foot_position(q))
        H_plus = model.angular_momentum_about(result.q_plus, result.v_plus, (0.0, 0.0))
        assert abs(H_plus - H_minus) <= 1e-10 * max(1.0, abs(H_minus))
        assert model.kinetic_energy(result.q_plus, result.v_plus) <= model.kinetic_energy(q, v) * (1 + 1e-12)
        # The leg swap twice is the identity, and once it puts the swing foot where the stance foot was.
        assert np.array_equal(biped.S @ biped.S, np.eye(biped.n))
        assert np.allclose(biped.swap_positions(biped.swap_positions(q)), q, rtol=0, atol=1e-15)
        p2 = model.swing_foot_position(q)
        assert np.abs(model.swing_foot_position(biped.swap_positions(q)) + p2).max() < 1e-12


class UnactuatedSwing(LeafSystem):
    """x = (q, q'), x' = (q', -D^-1 (C q' + G)): the pinned robot with no torques."""

    def __init__(self, model):
        super().__init__()
        self.model = model
        self.DeclareContinuousState(2 * model.n)

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        q, v = x[: self.model.n], x[self.model.n :]
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([v, self.model.forward_dynamics(q, v)]))


@settings(FEW, max_examples=4)
@given(walkers)
def test_energy_is_conserved_in_unactuated_swing(spec):
    with tempfile.TemporaryDirectory() as directory:
        biped, _, _ = load(spec, Path(directory))
        model = biped.model()
    rng = np.random.default_rng(spec[2])
    q, v = rng.uniform(-0.3, 0.3, biped.n), rng.normal(scale=0.5, size=biped.n)
    system = UnactuatedSwing(model)
    simulator = Simulator(system)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    context.SetContinuousState(np.concatenate([q, v]))

    def energy():
        x = context.get_continuous_state_vector().CopyToVector()
        return model.kinetic_energy(x[: biped.n], x[biped.n :]) + model.potential_energy(x[: biped.n])

    E0, K0 = energy(), model.kinetic_energy(q, v)
    simulator.AdvanceTo(0.15)
    assert abs(energy() - E0) <= 1e-6 * max(1.0, K0)
