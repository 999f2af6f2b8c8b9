"""The live view: Meshcat on localhost draws the simulated robot while it walks, at no cost to the numbers."""

import logging
import re
import struct
import urllib.request

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from rabbit_drake.animation import LIVE_FPS, start_meshcat
from rabbit_drake.cli import main
from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import build_rabbit_plant

URL_LINE = r"rabbit-drake {}: Meshcat live view at http://localhost:\d+"


def meshcat_pose(meshcat, path: str) -> RigidTransform:
    """The transform Meshcat holds for `path` (msgpack: "matrix" is an array16 of 16 float64, by column)."""
    packed = meshcat._GetPackedTransform(path)
    start = packed.index(b"\xa6matrix\xdc\x00\x10") + 10
    values = [struct.unpack(">d", packed[start + 9 * k + 1 : start + 9 * k + 9])[0] for k in range(16)]
    assert all(packed[start + 9 * k] == 0xCB for k in range(16))
    return RigidTransform(np.array(values).reshape(4, 4, order="F"))


def test_the_live_view_draws_the_robot_where_the_simulation_has_it():
    gait = load_gait("wgk2003-0.50")
    meshcat = start_meshcat()
    assert re.fullmatch(r"http://localhost:\d+", meshcat.web_url())
    page = urllib.request.urlopen(meshcat.web_url(), timeout=10).read()
    assert b"MeshCat" in page
    loop = build_closed_loop(gait, meshcat=meshcat, trajectory=True)
    result = walk(loop, 2)
    assert result.status == "walking"
    # Frames at k / LIVE_FPS: the simulator ends an integrator step (and a logged sample) at each.
    t, positions = result.logs["floating_positions"]
    t_frame = np.floor(t[-1] * LIVE_FPS) / LIVE_FPS
    j = int(np.argmin(np.abs(t - t_frame)))
    assert abs(t[j] - t_frame) < 1e-9
    plant = build_rabbit_plant(gait.params, floating=True, plant=MultibodyPlant(0.0))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, positions[:, j])
    for body in ("torso", "swing_tibia", "stance_femur"):
        expected = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(body))
        drawn = meshcat_pose(meshcat, f"/drake/visualizer/{body}")
        np.testing.assert_allclose(drawn.GetAsMatrix4(), expected.GetAsMatrix4(), atol=1e-12)
    # The view changes the integrator's step ends, not the walk: rates within the integrator's accuracy.
    plain = walk(build_closed_loop(gait), 2)
    np.testing.assert_allclose(result.rates(), plain.rates(), atol=1e-6)


@pytest.mark.parametrize("command", ["simulate", "animate"])
def test_cli_says_where_in_one_line_and_completes(capfd, caplog, tmp_path, command):
    """capfd: Drake's C++ log can reach file descriptor 2; caplog: pydrake sends it to logging."""
    caplog.set_level(logging.INFO, logger="drake")
    argv = [command, "--gait", "wgk2003-0.50", "--steps", "1", "--meshcat"]
    if command == "animate":
        argv += ["--gif", str(tmp_path / "w.gif"), "--html", str(tmp_path / "w.html"), "--fps", "5"]
    code = main(argv)
    out, err = capfd.readouterr()
    assert code == 0 and "status: walking" in out
    assert re.fullmatch(URL_LINE.format(command) + "\n", err), err
    assert not [r for r in caplog.records if "Meshcat listening" in r.getMessage()]
    if command == "animate":
        assert (tmp_path / "w.gif").exists() and (tmp_path / "w.html").exists()
