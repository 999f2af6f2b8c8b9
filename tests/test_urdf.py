"""URDF out and in, and parameter files: Drake loads the written URDF to the model's dynamics."""

import dataclasses
import json
import re
import warnings

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from rabbit_drake.cli import main
from rabbit_drake.model import RabbitModel
from rabbit_drake.params import ParamsFileError, RabbitParams
from rabbit_drake.urdf import URDF_JOINTS, UrdfWarning, to_urdf, urdf_embedding

SETS = [RabbitParams.wgk2003(), RabbitParams.as_built()]


def drake_plant(text: str) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(text, "urdf")
    plant.Finalize()
    return plant


def single_support_terms(plant: MultibodyPlant, model: RabbitModel, q):
    """D(q) and G(q) of the URDF plant with its left foot pinned at the origin: T' M T and -T' tau_g."""
    idx = [plant.GetJointByName(name).position_start() for name in URDF_JOINTS]
    positions, T = urdf_embedding(model, q)
    x = np.zeros(plant.num_positions())
    x[idx] = positions
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, x)
    M = plant.CalcMassMatrix(context)[np.ix_(idx, idx)]
    return T.T @ M @ T, -T.T @ plant.CalcGravityGeneralizedForces(context)[idx]


def write(tmp_path, text: str, name: str = "robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def set_inertia(text: str, link: str, **moments) -> str:
    """The URDF text with `link`'s <inertia> attributes replaced."""
    pattern = re.compile(rf'(<link name="{link}">.*?<inertia )([^/]*)(/>)', re.S)
    attrs = {"ixx": 0, "ixy": 0, "ixz": 0, "iyy": 0, "iyz": 0, "izz": 0, **moments}
    new = " ".join(f'{k}="{v!r}"' for k, v in attrs.items()) + " "
    out, n = pattern.subn(lambda m: m.group(1) + new + m.group(3), text)
    assert n == 1
    return out


@pytest.mark.parametrize("params", SETS, ids=lambda p: p.name)
def test_drake_parser_loads_the_models_mass_matrix_and_gravity(params):
    model = RabbitModel(params)
    plant = drake_plant(to_urdf(params))
    assert plant.num_positions() == 7 and plant.num_actuators() == 4
    assert [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()] == [
        150.0
    ] * 4
    rng = np.random.default_rng(13)
    for _ in range(6):
        q = rng.uniform(-0.8, 0.8, 5)
        D, G = single_support_terms(plant, model, q)
        D_ref, G_ref = model.mass_matrix(q), model.gravity(q)
        assert np.abs(D - D_ref).max() <= 1e-12 * np.abs(D_ref).max()
        assert np.abs(G - G_ref).max() <= 1e-12 * np.abs(G_ref).max()


@pytest.mark.parametrize(
    "params",
    SETS + [dataclasses.replace(RabbitParams.wgk2003().scaled(torso=1.1, tibia=0.7), gravity=9.8)],
    ids=lambda p: p.name,
)
def test_from_urdf_round_trips_the_parameters_exactly(tmp_path, params):
    path = write(tmp_path, to_urdf(params))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a file we write needs no interpretation
        assert RabbitParams.from_urdf(path, gravity=params.gravity) == params


@pytest.mark.parametrize("suffix", [".json", ".urdf"])
def test_save_and_load_round_trip(tmp_path, suffix):
    p = RabbitParams.as_built().scaled(femur=1.2)
    path = p.save(tmp_path / f"robot{suffix}")
    assert RabbitParams.load(path) == p
    assert RabbitParams.named_or_file(str(path)) == p
    assert RabbitParams.named_or_file("as_built") == RabbitParams.as_built()


def test_json_parameter_file_has_format_tag_and_version(tmp_path):
    data = json.loads(RabbitParams.wgk2003().save(tmp_path / "p.json").read_text())
    assert data["format"] == "rabbit-drake-params" and data["version"] == 1
    assert {
        k: v for k, v in data.items() if k not in ("format", "version")
    } == RabbitParams.wgk2003().to_dict()


@pytest.mark.parametrize(
    "change, message",
    [
        ({"format": "rabbit-drake-gait"}, "not a rabbit-drake parameter file"),
        ({"version": 2}, "unsupported parameter file version 2"),
        ({"legs": 3}, "unknown parameter fields ['legs']"),
        ({"torso_mass": None}, "missing parameter fields ['torso_mass']"),
        ({"tibia_inertia": -1.0}, "tibia_inertia must be positive"),
    ],
)
def test_bad_json_parameter_files_say_what_is_wrong(tmp_path, change, message):
    data = RabbitParams.wgk2003().to_json()
    data.update(change)
    data = {k: v for k, v in data.items() if v is not None}
    path = write(tmp_path, json.dumps(data), "p.json")
    with pytest.raises(ParamsFileError) as err:
        RabbitParams.load(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)


def test_a_json_file_without_name_takes_the_file_name(tmp_path):
    data = RabbitParams.wgk2003().to_json()
    del data["name"]
    assert RabbitParams.load(write(tmp_path, json.dumps(data), "my_robot.json")).name == "my_robot"


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("p.txt", "", "unknown parameter file type '.txt'; use .json or .urdf"),
        ("p.json", "{", "not valid JSON"),
        ("p.urdf", "<robot", "not valid XML"),
        ("p.urdf", "<sdf/>", "not a URDF"),
    ],
)
def test_unreadable_parameter_files(tmp_path, name, text, message):
    with pytest.raises(ParamsFileError, match=re.escape(message)):
        RabbitParams.load(write(tmp_path, text, name))
    with pytest.raises(ParamsFileError, match="cannot read"):
        RabbitParams.load(tmp_path / "missing.urdf")
    with pytest.raises(ParamsFileError, match="unknown parameter set 'rabbit3'"):
        RabbitParams.named_or_file("rabbit3")


@pytest.mark.parametrize("suffix", [".urdf", ".json"])
def test_a_parameter_file_that_is_not_utf8_is_named_in_the_error(tmp_path, suffix):
    # Latin-1 bytes (0xe9, e acute): both readers name the file instead of a bare UnicodeDecodeError.
    path = tmp_path / f"latin1{suffix}"
    path.write_bytes('<robot name="caf\u00e9"/>\n'.encode("latin-1"))
    with pytest.raises(ParamsFileError, match="not UTF-8") as err:
        RabbitParams.load(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    "moments, message",
    [
        # Out-of-plane moments too small for the in-plane one: no rigid body has these.
        ({"ixx": 0.1, "iyy": 2.22, "izz": 0.1}, "violate the triangle inequality 0.1 + 0.1 >= 2.22"),
        ({"ixx": 2.22, "iyy": -2.22, "izz": 2.22}, "must be positive, got -2.22"),
        ({"ixx": 2.22, "iyy": 2.22, "izz": 2.22, "ixy": 0.3}, "not a principal axis"),
    ],
)
def test_from_urdf_rejects_invalid_inertia_naming_link_and_reason(tmp_path, moments, message):
    path = write(tmp_path, set_inertia(to_urdf(RabbitParams.wgk2003()), "torso", **moments))
    with pytest.raises(ParamsFileError) as err:
        RabbitParams.from_urdf(path)
    text = str(err.value)
    assert text.startswith(f"{path}: link 'torso': ") and message in text
    assert "\n" not in text


def test_planar_only_inertia_is_read_as_the_in_plane_moment_with_a_warning(tmp_path):
    """FROST's convention (ixx = izz = 0): Drake would replace it; from_urdf reads iyy and says so."""
    params = RabbitParams.as_built()
    text = to_urdf(params)
    for link in ("torso", "left_femur", "right_femur", "left_tibia", "right_tibia"):
        kind = link.split("_")[-1]
        text = set_inertia(text, link, iyy=getattr(params, f"{kind}_inertia"))
    path = write(tmp_path, text)
    with pytest.warns(UrdfWarning, match="only the in-plane moment of inertia") as record:
        assert RabbitParams.from_urdf(path) == params
    assert len(record) == 1 and "Drake's Parser would replace it" in str(record[0].message)
    # The trap itself: Drake, given that file, no longer has RABBIT's mass matrix.
    model = RabbitModel(params)
    D, _ = single_support_terms(drake_plant(text), model, np.full(5, 0.2))
    assert np.abs(D - model.mass_matrix(np.full(5, 0.2))).max() > 0.1


# A five-link walker written the way FROST writes RABBIT: torso as root, legs named otherwise, link
# frames pointing along +z with the knees at +0.4 m, only iyy given, no foot frames (lengths only in
# the visual cylinders). Written here from the as_built numbers (torso cylinder 0.63 m long).
FROST_STYLE = """<?xml version="1.0"?>
<robot name="walker">
  <link name="body"><inertial><origin xyz="0 0 0.24"/><mass value="12"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="1.33" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="0 0 0.315"/><geometry><cylinder length="0.63" radius="0.02"/></geometry>
    </visual></link>
  {legs}
</robot>"""
FROST_LEG = """<link name="{s}_thigh"><inertial><origin xyz="0 0 0.11"/><mass value="6.8"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0.47" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="0 0 0.2"/><geometry><cylinder length="0.4" radius="0.02"/></geometry></visual></link>
  <link name="{s}_shin"><inertial><origin xyz="0 0 {shin_com}"/><mass value="3.2"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="0 0 0.2"/><geometry><cylinder length="0.4" radius="0.02"/></geometry></visual></link>
  <joint name="hip_{s}" type="continuous"><origin xyz="0 {y} 0"/><axis xyz="0 1 0"/>
    <parent link="body"/><child link="{s}_thigh"/></joint>
  <joint name="knee_{s}" type="continuous"><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <parent link="{s}_thigh"/><child link="{s}_shin"/></joint>"""


def frost_style(shin_com: str = "0.24") -> str:
    legs = "\n".join(FROST_LEG.format(s=s, y=y, shin_com=shin_com) for s, y in (("r", -0.1), ("l", 0.1)))
    return FROST_STYLE.format(legs=legs)


def test_a_frost_style_walker_maps_onto_the_as_built_robot(tmp_path):
    with pytest.warns(UrdfWarning) as record:
        p = RabbitParams.from_urdf(write(tmp_path, frost_style()))
    assert dataclasses.replace(p, torso_length=0.625, name="as_built") == RabbitParams.as_built()
    assert p.torso_length == 0.63 and p.name == "walker"
    messages = [str(r.message) for r in record]
    assert len(messages) == 2
    assert "only the in-plane moment" in messages[0]
    assert (
        "'r_shin' 0.4 m, 'l_shin' 0.4 m, 'body' 0.63 m: their lengths are taken from their visual"
        in messages[1]
    )


def test_unequal_legs_and_bad_structure_are_named(tmp_path):
    text = frost_style().replace(
        '<origin xyz="0 0 0.24"/><mass value="3.2"/>', '<origin xyz="0 0 0.24"/><mass value="3.3"/>', 1
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UrdfWarning)
        with pytest.raises(ParamsFileError, match="differ in tibia_mass"):
            RabbitParams.from_urdf(write(tmp_path, text))
        off_line = to_urdf(RabbitParams.wgk2003()).replace('xyz="0.0 0.0 -0.163"', 'xyz="0.05 0.0 -0.163"')
        with pytest.raises(ParamsFileError, match="centre of mass of 'left_femur'.* off the link's line"):
            RabbitParams.from_urdf(write(tmp_path, off_line))
        one_leg = re.sub(
            r'<link name="right_tibia">.*?</link>', "", to_urdf(RabbitParams.wgk2003()), flags=re.S
        )
        with pytest.raises(ParamsFileError, match="names link 'right_tibia', which is not defined"):
            RabbitParams.from_urdf(write(tmp_path, one_leg))


def test_cli_urdf_writes_what_from_urdf_reads(tmp_path, capsys):
    assert main(["urdf", "--params", "as_built"]) == 0
    path = write(tmp_path, capsys.readouterr().out)
    assert RabbitParams.from_urdf(path) == RabbitParams.as_built()


@pytest.mark.parametrize("command", [["urdf"], ["design", "--speed", "0.5", "--out", "OUT"]])
def test_cli_params_errors_are_one_line(tmp_path, capsys, monkeypatch, command):
    import rabbit_drake.gait_design as gait_design

    monkeypatch.setattr(gait_design, "design_gait", lambda *a, **k: pytest.fail("designed with bad params"))
    command = [str(tmp_path / "g.json") if c == "OUT" else c for c in command]
    bad = write(tmp_path, json.dumps({**RabbitParams.wgk2003().to_json(), "femur_mass": -1}), "bad.json")
    for params, message in (
        (str(bad), f"{bad}: RabbitParams.femur_mass must be positive"),
        ("nope", "unknown parameter set 'nope'; valid: as_built, wgk2003, or a parameter file"),
        (str(tmp_path / "absent.urdf"), "cannot read URDF file"),
    ):
        assert main([*command, "--params", params]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"rabbit-drake {command[0]}: error: ") and message in err
        assert err.count("\n") == 1
