"""Biped descriptions: the shipped robots against RabbitModel and the book's equations, user URDFs in
both published forms, the robot file, and one-line errors for bad robots."""

import json
import pickle
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from rabbit_drake.errors import ArgumentError, RobotError
from rabbit_drake.impact import rigid_impact
from rabbit_drake.model import R, RabbitModel
from rabbit_drake.params import RabbitParams
from rabbit_drake.robots import ROOT_JOINT, Biped, Foot, robots
from rabbit_drake.robots.rabbit import rabbit_biped, rabbit_params
from rabbit_drake.robots.shipped import DATA
from rabbit_drake.robots.structure import leg_swap, planar_structure

DATA_DIR = Path(__file__).parent / "data"
COMPASS = DATA_DIR / "compass_gait.urdf"
THREE_LINK = DATA / "three-link.urdf"
RNG = np.random.default_rng(29)


def compass_gait(path=COMPASS, **changes) -> Biped:
    """Drake's compass gait as published (a planar joint to the world), its hip as the actuated joint
    and its feet the collision spheres at its leg ends; absolute leg angles, clockwise positive."""
    args = dict(
        actuated=["hip_pin"],
        feet=["left_leg", "right_leg"],
        coordinates={"stance": {"floating_base": 1}, "swing": {"floating_base": 1, "hip_pin": 1}},
        phase={"stance": 1},
        nominal={"stance": 0.3, "swing": -0.3},
        swing_foot_may_dip=True,
    )
    return Biped.from_urdf(path, **{**args, **changes})


def three_link_args(**changes) -> dict:
    data = json.loads((DATA / "three-link.json").read_text())
    args = {k: v for k, v in data.items() if k not in ("format", "version", "model")}
    return {**args, **changes}


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text and text.strip()
    return text


# ---------------------------------------------------------------- shipped robots
def test_shipped_robots_load_and_are_values():
    assert robots() == ("three-link", "rabbit-wgk2003", "rabbit-as-built")
    for name in robots():
        biped = Biped.load(name)
        assert biped.name == name and biped.m == biped.n - 1
        again = pickle.loads(pickle.dumps(biped))
        assert again == biped and hash(again) == hash(biped) and again.digest() == biped.digest()
        assert np.array_equal(biped.S @ biped.S, np.eye(biped.n))
    assert Biped.load("rabbit-wgk2003").digest() != Biped.load("rabbit-as-built").digest()
    assert rabbit_params(Biped.load("rabbit-as-built")) == RabbitParams.as_built()
    assert Biped.load(str(DATA / "three-link.json")) == Biped.load("three-link")
    with pytest.raises(RobotError) as err:
        Biped.load("four-link")
    assert "neither a shipped robot" in one_line(err)


@pytest.mark.parametrize("params", [RabbitParams.wgk2003(), RabbitParams.as_built()], ids=lambda p: p.name)
def test_rabbit_biped_matches_rabbit_model(params):
    """The generic model on RABBIT's description gives RabbitModel's and rigid_impact's numbers."""
    biped = rabbit_biped(params)
    model, reference = biped.model(), RabbitModel(params)
    assert np.array_equal(biped.S, R)  # and the swap found from the plant is RABBIT's R:
    plant = biped.build_plant()
    structure = planar_structure(plant, biped.name)
    P = leg_swap(plant, structure, ("stance_tibia", "swing_tibia"), biped.name)
    assert np.allclose(biped.T @ P @ np.linalg.inv(biped.T), R, atol=1e-12)
    worst = {}
    for _ in range(8):
        q, v = RNG.uniform(-0.8, 0.8, 5), RNG.normal(size=5)
        pairs = {
            "D": (model.mass_matrix(q), reference.mass_matrix(q)),
            "Cv": (model.coriolis(q, v) @ v, reference.bias(q, v)),
            "G": (model.gravity(q), reference.gravity(q)),
            "p2": (model.swing_foot_position(q), reference.swing_foot_position(q)),
        }
        mine, theirs = model.impact(q, v), rigid_impact(reference, q, v)
        pairs.update(
            q_plus=(mine.q_plus, theirs.q_plus),
            v_plus=(mine.v_plus, theirs.v_plus),
            impulse=(mine.impulse, theirs.impulse),
        )
        assert mine.valid == theirs.valid
        for key, (a, b) in pairs.items():
            worst[key] = max(worst.get(key, 0.0), float(np.abs(a - b).max() / max(1.0, np.abs(b).max())))
    assert max(worst.values()) < 1e-12, worst
    # AutoDiffXd: values and derivatives alike.
    q = RNG.uniform(-0.5, 0.5, 5)
    qa = InitializeAutoDiff(q).reshape(-1)
    for a, b in (
        (model.mass_matrix(qa), reference.mass_matrix(qa)),
        (model.gravity(qa), reference.gravity(qa)),
    ):
        a, b = a.reshape(-1), b.reshape(-1)
        assert np.abs(ExtractValue(a) - ExtractValue(b)).max() < 1e-12
        assert np.abs(ExtractGradient(a) - ExtractGradient(b)).max() < 1e-12
    v = RNG.normal(size=5)
    a, b = model.impact(qa, v).v_plus, rigid_impact(reference, qa, v).v_plus
    assert np.abs(ExtractGradient(a) - ExtractGradient(b)).max() < 1e-12


# ----------------------------------------------- the three-link walker and the book
R_LEG, M_LEG, M_HIP, M_TORSO, L_TORSO, GRAVITY = 1.0, 5.0, 15.0, 10.0, 0.5, 9.8


def book_single_support(q, v, Mt=M_TORSO):
    """D, C, G of the three-link walker (Westervelt et al. 2007, ch. 6; generic-biped-notes)."""
    t1, t2, t3 = q
    d1, d2, d3 = v
    r, m, Mh, L, g = R_LEG, M_LEG, M_HIP, L_TORSO, GRAVITY
    D = np.array(
        [
            [(5 / 4 * m + Mh + Mt) * r**2, -m * r**2 * np.cos(t1 - t2) / 2, Mt * r * L * np.cos(t1 - t3)],
            [-m * r**2 * np.cos(t1 - t2) / 2, m * r**2 / 4, 0.0],
            [Mt * r * L * np.cos(t1 - t3), 0.0, Mt * L**2],
        ]
    )
    C = np.array(
        [
            [0.0, -m * r**2 * np.sin(t1 - t2) * d2 / 2, Mt * r * L * np.sin(t1 - t3) * d3],
            [m * r**2 * np.sin(t1 - t2) * d1 / 2, 0.0, 0.0],
            [-Mt * r * L * np.sin(t1 - t3) * d1, 0.0, 0.0],
        ]
    )
    G = np.array(
        [-(3 / 2 * m + Mh + Mt) * g * r * np.sin(t1), m * g * r * np.sin(t2) / 2, -Mt * g * L * np.sin(t3)]
    )
    return D, C, G


def book_impact(q, v, Mt=M_TORSO):
    """The impact in extended coordinates qe = (theta1, theta2, theta3, stance foot x, z), derived here:
    the point masses' Jacobians, De = sum m J'J, E = d(swing foot)/d qe; De (qe+ - qe-) = E' F, E qe+ = 0;
    then the legs swap (theta1 <-> theta2)."""
    t1, t2, t3 = q
    r, m, Mh, L = R_LEG, M_LEG, M_HIP, L_TORSO
    s1, c1, s2, c2, s3, c3 = np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2), np.sin(t3), np.cos(t3)
    J_hip = np.array([[r * c1, 0, 0, 1, 0], [-r * s1, 0, 0, 0, 1]])
    J_stance_mass = np.array([[r * c1 / 2, 0, 0, 1, 0], [-r * s1 / 2, 0, 0, 0, 1]])
    J_swing_mass = J_hip + np.array([[0, -r * c2 / 2, 0, 0, 0], [0, r * s2 / 2, 0, 0, 0]])
    J_torso = J_hip + np.array([[0, 0, L * c3, 0, 0], [0, 0, -L * s3, 0, 0]])
    E = J_hip + np.array([[0, -r * c2, 0, 0, 0], [0, r * s2, 0, 0, 0]])
    De = sum(
        mass * J.T @ J for mass, J in ((Mh, J_hip), (m, J_stance_mass), (m, J_swing_mass), (Mt, J_torso))
    )
    A = np.block([[De, -E.T], [E, np.zeros((2, 2))]])
    sol = np.linalg.solve(A, np.concatenate([De @ np.concatenate([v, [0.0, 0.0]]), [0.0, 0.0]]))
    swap = [1, 0, 2]
    return np.asarray(q)[swap], sol[:3][swap], sol[5:]


def test_three_link_equals_the_books_equations():
    biped = Biped.load("three-link")
    model = biped.model()
    assert biped.coordinates.names == ("theta1", "theta2", "theta3")
    assert np.array_equal(biped.B, [[-1, 0], [0, -1], [1, 1]])  # the book's B, from the URDF's hips
    assert np.array_equal(biped.S, [[0, 1, 0], [1, 0, 0], [0, 0, 1]])  # found, not declared
    assert biped.swing_foot_may_dip and biped.gravity == GRAVITY
    worst = dict.fromkeys(("D", "C", "G", "q_plus", "v_plus", "impulse"), 0.0)
    for _ in range(10):
        q, v = RNG.uniform(-1.0, 1.0, 3), RNG.normal(size=3)
        D, C, G = book_single_support(q, v)
        q_plus, v_plus, F = book_impact(q, v)
        got = model.impact(q, v)
        for key, a, b in (
            ("D", model.mass_matrix(q), D),
            ("C", model.coriolis(q, v), C),
            ("G", model.gravity(q), G),
            ("q_plus", got.q_plus, q_plus),
            ("v_plus", got.v_plus, v_plus),
            ("impulse", got.impulse, F),
        ):
            worst[key] = max(worst[key], float(np.abs(a - b).max()))
        hip = R_LEG * np.array([np.sin(q[0]), np.cos(q[0])])
        foot = hip - R_LEG * np.array([np.sin(q[1]), np.cos(q[1])])
        assert np.abs(model.swing_foot_position(q) - foot).max() < 1e-12
    assert max(worst.values()) < 1e-8, worst


@pytest.mark.parametrize("name", ["three-link", "rabbit-wgk2003"])
def test_coriolis_is_christoffel(name):
    """C q' is the bias and D' - 2C is skew-symmetric (D' by AutoDiffXd along q')."""
    model = Biped.load(name).model()
    n = model.n
    q, v = RNG.uniform(-0.6, 0.6, n), RNG.normal(size=n)
    C = model.coriolis(q, v)
    assert np.abs(C @ v - model.bias(q, v)).max() < 1e-12 * max(1.0, np.abs(model.bias(q, v)).max())
    D_ad = model.mass_matrix(InitializeAutoDiff(q).reshape(-1))
    D_dot = (ExtractGradient(D_ad.reshape(-1)) @ v).reshape(n, n)
    N = D_dot - 2 * C
    assert np.abs(N + N.T).max() < 1e-10


def test_three_link_zero_dynamics_facts():
    """theta = theta1 increases over the book's step, from -pi/8 to pi/8."""
    biped = Biped.load("three-link")
    q_minus = biped.nominal_q
    assert biped.theta(q_minus) == pytest.approx(np.pi / 8)
    assert biped.theta(biped.swap_positions(q_minus)) == pytest.approx(-np.pi / 8)
    p2 = biped.model().swing_foot_position(q_minus)
    assert abs(p2[1]) < 1e-12 and p2[0] == pytest.approx(2 * np.sin(np.pi / 8))


# ------------------------------------------------------------- a user's URDF
def test_compass_gait_as_published():
    """Drake's compass gait form (planar joint to the world, welded left leg, collision-sphere feet):
    its D and G as derived below, B between the legs, the legs' swap found, momentum through impact."""
    biped = compass_gait()
    model = biped.model()
    assert biped.feet == (Foot("left_leg", (0, 0, -1)), Foot("right_leg", (0, 0, -1)))
    assert np.array_equal(biped.B, [[-1], [1]]) and np.array_equal(biped.S, [[0, 1], [1, 0]])
    for _ in range(5):
        q, v = RNG.uniform(-1, 1, 2), RNG.normal(size=2)
        D, G = _compass(q)
        assert np.abs(model.mass_matrix(q) - D).max() < 1e-12
        assert np.abs(model.gravity(q) - G).max() < 1e-11
        q_plus, v_plus, _, valid, _ = model.impact(q, v)
        assert np.array_equal(q_plus, q[::-1])
        H_minus = model.angular_momentum_about(q, v, model.swing_foot_position(q))
        assert model.angular_momentum_about(q_plus, v_plus, (0, 0)) == pytest.approx(H_minus, abs=1e-12)


def _compass(q, m=5.0, mh=10.0, a=0.5, length=1.0, g=9.81):
    """D, G of the compass gait in absolute leg angles from the upward vertical, clockwise positive:
    hip mass mh, each leg's mass m at a from its foot (b = length - a from the hip); T = 1/2 (mh + m)
    |v_hip|^2 + ... gives D11 = m a^2 + (m + mh) l^2, D12 = -m l b cos(t1 - t2), D22 = m b^2."""
    t1, t2 = q
    b = length - a
    D12 = -m * length * b * np.cos(t1 - t2)
    D = np.array([[m * a**2 + (m + mh) * length**2, D12], [D12, m * b**2]])
    G = np.array([-(m * a + (m + mh) * length) * g * np.sin(t1), m * b * g * np.sin(t2)])
    return D, G


def test_free_root_and_planar_joint_give_one_robot(tmp_path):
    """The same compass gait as a tree rooted at the hip with no joint to the world (held in the plane
    by the Biped) has the same dynamics."""
    text = COMPASS.read_text()
    text = re.sub(r'<link name="world"/>\s*', "", text)
    text = re.sub(r'<joint name="floating_base".*?</joint>\s*', "", text, flags=re.S)
    free = tmp_path / "free_compass.urdf"
    free.write_text(text)
    a, b = compass_gait(), compass_gait(free)
    assert b.coordinates.angles == a.coordinates.angles == (ROOT_JOINT, "hip_pin")
    ma, mb = a.model(), b.model()
    for _ in range(3):
        q, v = RNG.uniform(-1, 1, 2), RNG.normal(size=2)
        assert np.abs(ma.mass_matrix(q) - mb.mass_matrix(q)).max() < 1e-12
        assert np.abs(ma.bias(q, v) - mb.bias(q, v)).max() < 1e-12
        assert np.abs(ma.impact(q, v).v_plus - mb.impact(q, v).v_plus).max() < 1e-12


def test_transmission_reflects_rotor_inertia(tmp_path):
    """A transmission's reduction (which MultibodyPlant ignores) and motor inertia add rho^2 I_m to the
    mass matrix on the actuated joint's angle."""
    text = THREE_LINK.read_text()
    for side in ("left", "right"):  # both legs alike, or the leg swap would not be a symmetry
        text = text.replace(
            f'<actuator name="{side}_hip_motor"><mechanicalReduction>1</mechanicalReduction>',
            f'<actuator name="{side}_hip_motor"><mechanicalReduction>50</mechanicalReduction>'
            '<drake:rotor_inertia value="3.32e-4"/>',
        )
    text = text.replace(
        '<robot name="three-link">', '<robot name="three-link" xmlns:drake="http://drake.mit.edu">'
    )
    geared = tmp_path / "three-link.urdf"
    geared.write_text(text)
    plain, biped = Biped.load("three-link").model(), Biped.from_urdf(geared, **three_link_args()).model()
    by_argument = Biped.from_urdf(
        THREE_LINK,
        **three_link_args(
            gear_ratios={"left_hip": 50.0, "right_hip": 50.0},
            rotor_inertias={"left_hip": 3.32e-4, "right_hip": 3.32e-4},
        ),
    ).model()
    q = RNG.uniform(-1, 1, 3)
    rows = np.array([[-1.0, 0.0, 1.0], [0.0, -1.0, 1.0]])  # left_hip = theta3 - theta1, right_hip = ...
    expected = plain.mass_matrix(q) + 50.0**2 * 3.32e-4 * rows.T @ rows
    assert np.abs(biped.mass_matrix(q) - expected).max() < 1e-12
    assert np.abs(by_argument.mass_matrix(q) - expected).max() < 1e-12


def test_robot_file_is_from_urdf(tmp_path):
    shutil.copy(COMPASS, tmp_path / "compass_gait.urdf")
    spec = {
        "format": "rabbit-drake-robot",
        "version": 1,
        "model": "compass_gait.urdf",
        "actuated": ["hip_pin"],
        "feet": ["left_leg", {"link": "right_leg", "offset": [0, 0, -1]}],
        "coordinates": {"stance": {"floating_base": 1}, "swing": {"floating_base": 1, "hip_pin": 1}},
        "phase": {"stance": 1},
        "nominal": {"stance": 0.3, "swing": -0.3},
        "swing_foot_may_dip": True,
    }
    path = tmp_path / "compass_gait.json"
    path.write_text(json.dumps(spec))
    from_file = Biped.from_file(path)
    direct = compass_gait(tmp_path / "compass_gait.urdf")
    assert from_file == direct and from_file.name == "compass_gait"
    for bad, why in (
        ({**spec, "version": 2}, "version 2"),
        ({**spec, "format": "x"}, "not a rabbit-drake robot file"),
        ({**spec, "wheels": 2}, "unknown fields ['wheels']"),
        ({k: v for k, v in spec.items() if k != "model"}, 'no "model"'),
    ):
        path.write_text(json.dumps(bad))
        with pytest.raises(RobotError) as err:
            Biped.from_file(path)
        assert why in one_line(err)


# ---------------------------------------------------------------- bad robots
def _variant(tmp_path, old, new, name="bad.urdf"):
    text = THREE_LINK.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


LEFT_HIP_AXIS = '<child link="left_leg"/>\n    <axis xyz="0 -1 0"/>'
_text = THREE_LINK.read_text()
_start = _text.index('<transmission name="right_hip_transmission">')
RIGHT_TRANSMISSION = _text[_start : _text.index("</transmission>", _start) + len("</transmission>")]
BAD_URDFS = {
    "out of plane": (
        LEFT_HIP_AXIS,
        '<child link="left_leg"/>\n    <axis xyz="1 0 0"/>',
        r"joint 'left_hip' turns about \(1, 0, 0\).*out of the sagittal plane",
    ),
    "closed loop": (
        "</robot>",
        '<joint name="tie" type="continuous"><parent link="left_leg"/><child link="right_leg"/>'
        '<axis xyz="0 1 0"/></joint></robot>',
        r"closed loop: link 'right_leg' is the child of joints 'right_hip' and 'tie'",
    ),
    "sliding leg": (
        '<joint name="left_hip" type="continuous">\n    <parent link="hip"/>\n    <child link="left_leg"/>\n'
        '    <axis xyz="0 -1 0"/>',
        '<joint name="left_hip" type="prismatic">\n    <parent link="hip"/>\n    <child link="left_leg"/>\n'
        '    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>',
        r"prismatic joints 'left_hip' are not a planar base.*only the base may translate",
    ),
    "too few actuators": (
        RIGHT_TRANSMISSION,
        "",
        r"actuated 1 joints \(left_hip\) for 3 coordinates leave 2 degrees of underactuation",
    ),
    "legs differ": (
        '<origin xyz="0 0 -0.5"/>\n      <mass value="5"/>',
        '<origin xyz="0 0 -0.5"/>\n      <mass value="6"/>',
        r"leg swap moves the centre of mass: the two legs' masses differ",
    ),
    "legs of different lengths": (
        '<origin xyz="0 0 -0.5"/>\n      <mass value="5"/>',
        '<origin xyz="0 0 -0.6"/>\n      <mass value="5"/>',
        r"leg swap moves the centre of mass",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_gets_one_line(tmp_path, case):
    old, new, why = BAD_URDFS[case]
    path = _variant(tmp_path, old, new)
    with pytest.raises(RobotError) as err:
        Biped.from_urdf(path, **three_link_args())
    assert re.search(why, one_line(err)), str(err.value)
    assert isinstance(err.value, ArgumentError)


@pytest.mark.parametrize(
    "changes, why",
    [
        ({"feet": ["left_leg", "left_foot"]}, r"feet name link 'left_foot', which the robot does not have"),
        ({"phase": {"theta1": -1}}, r"phase theta = c q does not increase as the robot tips forward"),
        (
            {"phase": {"theta3": 1}, "outputs": [{"theta1": 1}, {"theta2": 1}]},
            r"phase does not increase over a step",
        ),
        ({"swap": [[0, 1, 0], [0, 0, 1], [1, 0, 0]]}, r"leg swap is not an involution"),
        ({"swap": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"does not exchange the legs"),
        ({"coordinates": {"theta1": {"knee": 1}}}, r"uses 'knee', which is not one of the robot's angles"),
        ({"outputs": [{"theta1": 1}, {"theta1": 2}]}, r"H = \[H0; c\] is singular"),
        ({"nominal": {"theta1": 0.4, "theta2": 0.4}}, r"nominal is not a pre-impact posture"),
    ],
)
def test_bad_description_gets_one_line(changes, why):
    with pytest.raises(RobotError) as err:
        Biped.from_urdf(THREE_LINK, **three_link_args(**changes))
    assert re.search(why, one_line(err)), str(err.value)


def test_coordinates_the_swap_does_not_permute():
    """The compass gait in its plant's own angles (the base's and the hip pin's): the legs' exchange is
    (a1, a2) -> (a1 + a2, -a2), not a signed permutation."""
    with pytest.raises(RobotError) as err:
        compass_gait(coordinates=None, phase={ROOT_JOINT: 1}, nominal=None)
    assert "leg swap in these coordinates is [[1.0, 1.0], [0.0, -1.0]], not a signed permutation" in one_line(
        err
    )


def test_actuators_must_be_named_or_in_the_file():
    with pytest.raises(RobotError) as err:
        compass_gait(actuated=[])
    assert "name the actuated joints" in one_line(err)
    with pytest.raises(RobotError) as err:
        compass_gait(actuated=["ankle"])
    assert "names joint 'ankle', which the file does not have" in one_line(err)


def sdf_three_link(path=DATA_DIR / "three_link.sdf") -> Biped:
    feet = [{"link": side, "offset": [0, 0, -1]} for side in ("left_leg", "right_leg")]
    return Biped.from_urdf(path, **three_link_args(feet=feet, actuated=["left_hip", "right_hip"]))


def test_sdformat_is_the_same_robot():
    """The three-link walker written in SDFormat (free root, actuators named) has the URDF's dynamics."""
    sdf, urdf = sdf_three_link(), Biped.load("three-link")
    assert np.array_equal(sdf.B, urdf.B) and np.array_equal(sdf.S, urdf.S)
    a, b = sdf.model(), urdf.model()
    for _ in range(3):
        q, v = RNG.uniform(-1, 1, 3), RNG.normal(size=3)
        assert np.abs(a.mass_matrix(q) - b.mass_matrix(q)).max() < 1e-12
        assert np.abs(a.coriolis(q, v) - b.coriolis(q, v)).max() < 1e-12
        assert np.abs(a.gravity(q) - b.gravity(q)).max() < 1e-12
        assert np.abs(a.impact(q, v).impulse - b.impact(q, v).impulse).max() < 1e-12


def test_ball_joint_is_out_of_plane(tmp_path):
    text = (DATA_DIR / "three_link.sdf").read_text()
    path = tmp_path / "ball.sdf"
    path.write_text(
        text.replace('<joint name="left_hip" type="revolute">', '<joint name="left_hip" type="ball">')
    )
    with pytest.raises(RobotError) as err:
        sdf_three_link(path)
    assert "joint 'left_hip' is a ball joint, which moves out of the plane" in one_line(err)


@pytest.mark.parametrize("name", ["three-link", "rabbit-as-built"])
def test_plant_state_puts_the_stance_foot_where_asked(name):
    biped = Biped.load(name)
    model = biped.model()
    plant = biped.build_plant()
    context = plant.CreateDefaultContext()
    q, v = RNG.uniform(-0.5, 0.5, biped.n), RNG.normal(size=biped.n)
    plant.SetPositionsAndVelocities(context, model.plant_state(q, v, stance_foot=(1.5, 0.25)))
    for foot, where in zip(biped.feet, ((1.5, 0.25), (1.5, 0.25) + model.swing_foot_position(q))):
        frame = plant.GetBodyByName(foot.link).body_frame()
        p = plant.CalcPointsPositions(context, frame, np.reshape(foot.offset, (3, 1)), plant.world_frame())
        assert np.abs(p[[0, 2], 0] - where).max() < 1e-12
    assert plant.CalcKineticEnergy(context) == pytest.approx(model.kinetic_energy(q, v), rel=1e-12)


def test_unactuated_direction():
    """b' B = 0: RABBIT's is e5 (the last row of D), the three-link walker's (1, 1, 1), whose b' D q' is
    the angular momentum about the stance foot (clockwise, about +y)."""
    assert np.array_equal(Biped.load("rabbit-wgk2003").unactuated, [0, 0, 0, 0, 1])
    biped = Biped.load("three-link")
    assert np.allclose(biped.unactuated, [1, 1, 1], rtol=0, atol=1e-15)
    model = biped.model()
    q, v = RNG.uniform(-1, 1, 3), RNG.normal(size=3)
    xi2 = biped.unactuated @ model.mass_matrix(q) @ v
    assert xi2 == pytest.approx(model.angular_momentum_about(q, v, (0.0, 0.0)), rel=1e-12)
