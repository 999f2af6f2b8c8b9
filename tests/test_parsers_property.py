"""Property-based tests: whatever a user types or a gait file holds, a result or a clear error."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rabbit_drake.cli import CliError, _parse_force, _parse_mismatch, join_negative_values, make_parser
from rabbit_drake.gaits import load_gait
from rabbit_drake.supervisor import PiGains, SetpointSchedule
from rabbit_drake.virtual_constraints import Gait, GaitFileError

# derandomize: the same examples on every run (deterministic CI); database=None: no .hypothesis/ directory.
FEW = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
# Text that looks like what users type into these options, and anything else.
NUMBERISH = st.text(alphabet="0123456789-+.,:=eE naiftorsfmubx", max_size=30)
ANY_TEXT = st.one_of(NUMBERISH, st.text(max_size=30))
FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)


def clear(error: Exception) -> bool:
    """A one-line message that says something."""
    text = str(error)
    return bool(text.strip()) and "\n" not in text


@FEW
@given(ANY_TEXT)
def test_force_parser(text):
    try:
        fx, fz = _parse_force(text)
    except CliError as err:
        assert clear(err) and "--force" in str(err)
    else:
        assert math.isfinite(fx) and math.isfinite(fz)


@FEW
@given(FINITE, FINITE)
def test_force_round_trip(fx, fz):
    assert _parse_force(f"{fx!r},{fz!r}") == (fx, fz)
    assert _parse_force(repr(fx)) == (fx, 0.0)


@FEW
@given(ANY_TEXT)
def test_mismatch_parser(text):
    try:
        out = _parse_mismatch(text)
    except CliError as err:
        assert clear(err) and "--mismatch" in str(err) and "scaled(" not in str(err)
    else:
        assert set(out) <= {"torso", "femur", "tibia"}
        assert all(math.isfinite(v) and v > 0 for v in out.values())


@FEW
@given(st.dictionaries(st.sampled_from(["torso", "femur", "tibia"]), st.floats(1e-3, 1e3), min_size=1))
def test_mismatch_round_trip(factors):
    assert _parse_mismatch(",".join(f"{k}={v!r}" for k, v in factors.items())) == factors


@FEW
@given(ANY_TEXT)
def test_gains_parser(text):
    try:
        gains = PiGains.parse(text)
    except ValueError as err:
        assert clear(err)
    else:
        assert all(math.isfinite(g) for g in (gains.Kp, gains.KI, gains.K3))


@FEW
@given(FINITE, FINITE, st.one_of(st.none(), FINITE))
def test_gains_round_trip(kp, ki, k3):
    text = f"{kp!r},{ki!r}" + ("" if k3 is None else f",{k3!r}")
    assert PiGains.parse(text) == PiGains(kp, ki, 0.0 if k3 is None else k3)


@FEW
@given(ANY_TEXT)
def test_setpoint_parser(text):
    try:
        schedule = SetpointSchedule.parse(text)
    except ValueError as err:
        assert clear(err)
    else:
        steps = [k for k, _ in schedule.changes]
        assert steps == sorted(set(steps)) and steps[0] >= 1
        assert all(math.isfinite(v) and v >= 0 for _, v in schedule.changes)


@FEW
@given(
    st.lists(
        st.tuples(st.integers(1, 10_000), st.floats(0, 10)), min_size=1, max_size=6, unique_by=lambda p: p[0]
    )
)
def test_setpoint_round_trip(pairs):
    pairs = sorted(pairs)
    schedule = SetpointSchedule.parse(",".join(f"{k}:{v!r}" for k, v in pairs))
    assert schedule.changes == tuple(pairs)
    for k, v in pairs:
        assert schedule.at(k) == v


@FEW
@given(st.lists(st.one_of(ANY_TEXT, st.sampled_from(["--pi", "--force", "--", "-3,0", "-5,2", "--json"]))))
def test_join_negative_values_only_joins_option_and_negative_value(argv):
    joined = join_negative_values(argv)
    assert "".join(joined).replace("=", "") == "".join(argv).replace("=", "")
    assert len(joined) <= len(argv)


@FEW
@given(st.sampled_from(["--force", "--pi", "--setpoint"]), st.lists(FINITE, min_size=1, max_size=3))
def test_negative_values_reach_the_option(option, values):
    value = ",".join(repr(v) for v in values)
    argv = ["simulate", "--gait", "g", option, value]
    if option != "--pi":
        argv += ["--pi", "5,2"]
    args = make_parser().parse_args(join_negative_values(argv))
    assert getattr(args, option.lstrip("-")) == value


# ---------------------------------------------------------------------------------- gait files
JSON = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), FINITE, st.text(max_size=8)),
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=20,
)


@pytest.fixture(scope="module")
def gait_json():
    return load_gait("wgk2003-0.50").to_json()


def load_or_clear_error(data):
    try:
        return Gait.from_json(data, "g.json")
    except GaitFileError as err:
        assert clear(err) and str(err).startswith("g.json: ")
        return None


@FEW
@given(JSON)
def test_any_json_is_a_gait_or_a_clear_error(data):
    load_or_clear_error(data)


@FEW
@given(st.data())
def test_edited_gait_files_load_or_fail_clearly(gait_json, data):
    """One field of a good gait file replaced by any JSON value, or one alpha entry by any number."""
    edited = json.loads(json.dumps(gait_json))
    key = data.draw(st.sampled_from(sorted(edited) + ["params.torso_mass", "params.name", "alpha[i][j]"]))
    if key == "alpha[i][j]":
        i, j = data.draw(st.integers(0, 3)), data.draw(st.integers(0, 6))
        edited["alpha"][i][j] = data.draw(st.one_of(FINITE, st.integers(-(10**400), 10**400), JSON))
    elif key.startswith("params."):
        edited["params"][key.split(".", 1)[1]] = data.draw(JSON)
    else:
        edited[key] = data.draw(JSON)
    gait = load_or_clear_error(edited)
    if gait is not None:
        assert np.all(np.isfinite(gait.alpha)) and gait.theta_plus < gait.theta_minus


@FEW
@given(st.binary(max_size=200))
def test_any_file_content_is_a_gait_or_a_clear_error(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("gaits") / "g.json"
    path.write_bytes(content)
    try:
        Gait.load(path)
    except GaitFileError as err:
        assert clear(err) and str(path) in str(err)
