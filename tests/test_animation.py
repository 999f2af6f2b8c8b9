"""Animations of a walk: GIF through the planar visualiser, Meshcat HTML, positions rebuilt post hoc."""

import base64
import math
import re

import numpy as np
import pytest
from PIL import Image

from rabbit_drake.animation import GROUND_COLOUR, animate, floating_positions
from rabbit_drake.closed_loop import build_closed_loop, walk
from rabbit_drake.gaits import load_gait
from rabbit_drake.model import LEG_COLOURS

FPS = 20


@pytest.fixture(scope="module")
def two_steps():
    gait = load_gait("wgk2003-0.50")
    result = walk(build_closed_loop(gait, trajectory=True), 2)
    assert result.status == "walking" and len(result.steps) == 2
    return gait, result


@pytest.fixture(scope="module")
def written(two_steps, tmp_path_factory):
    gait, result = two_steps
    out = tmp_path_factory.mktemp("animation")
    files = animate(result, gait.params, gif_path=out / "walk.gif", html_path=out / "walk.html", fps=FPS)
    return result, files


def expected_frames(t_end: float, fps: float = FPS) -> int:
    return math.floor(t_end * fps + 1e-9) + 1


def test_both_files_are_written_with_every_frame(written):
    result, files = written
    assert files.gif.stat().st_size > 10_000 and files.html.stat().st_size > 10_000
    n = expected_frames(result.logs["state"][0][-1])
    assert files.frames == n
    with Image.open(files.gif) as gif:
        assert gif.n_frames == n
        assert gif.info["duration"] == 1000 // FPS


def test_html_is_a_meshcat_animation_with_every_frame(written):
    _, files = written
    html = files.html.read_text()
    assert "meshcat" in html.lower() and "<html" in html.lower()
    commands = [base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", html)]
    animations = [c for c in commands if b"set_animation" in c[:40]]
    assert len(animations) == 1
    ani = animations[0]
    assert b"/drake/visualizer/torso" in ani and b"/drake/visualizer/swing_tibia" in ani
    # Keyframe indices (msgpack positive fixints here): every frame 0 .. n-1 is there.
    keys = {ani[m.end()] for m in re.finditer(rb"\xa4time", ani)}
    assert keys == set(range(files.frames))
    assert any(b"/drake/visualizer/ground" in c for c in commands)


def test_a_frame_shows_the_robot_upright_in_the_sagittal_plane(written):
    _, files = written
    with Image.open(files.gif) as gif:
        gif.seek(gif.n_frames // 2)
        rgb = np.asarray(gif.convert("RGB")).astype(int)
    assert rgb.std() > 20 and len(np.unique(rgb.reshape(-1, 3), axis=0)) >= 4  # not blank

    def near(colour, tol=30):
        target = np.array(colour[:3]) * 255
        return np.all(np.abs(rgb - target) <= tol, axis=-1)

    for leg in ("stance", "swing"):
        assert near(LEG_COLOURS[leg]).sum() > 100, f"{leg} leg colour missing"
    assert near(GROUND_COLOUR)[-3:].mean() > 0.9, "the ground should span the bottom of the picture"
    # x-z plane: the torso is a tall grey bar, over 0.3 of the picture's height (a top-down x-y view
    # would show it as a small disc).
    torso_rows = (near((0.6, 0.6, 0.6), tol=8).sum(axis=1) >= 6).sum()
    assert torso_rows > 0.3 * rgb.shape[0], torso_rows


def test_steps_limits_the_animation_to_the_first_impact(two_steps, tmp_path):
    gait, result = two_steps
    files = animate(result, gait.params, html_path=tmp_path / "one.html", fps=FPS, steps=1)
    assert files.gif is None and files.html.exists()
    assert files.frames == expected_frames(result.steps[0].t_impact)
    assert files.duration == pytest.approx(result.steps[0].t_impact)


def test_positions_follow_the_physical_legs_across_impacts(two_steps):
    gait, result = two_steps
    t, positions = floating_positions(result, gait.params)
    assert np.all(np.diff(t) > 0)
    base = positions[:2]  # prismatic x, z of the floating plant: the foot of one physical leg
    t1, t2 = (s.t_impact for s in result.steps)
    on_ground = t <= t1
    assert np.allclose(base[:, on_ground], 0.0, atol=1e-12)  # leg A stands at the origin during step 1
    swing = (t > t1) & (t <= t2)
    assert base[0, swing].max() > base[0, swing].min() + 0.5  # and swings forward during step 2
    # No jump at the impacts: the floating configuration is continuous.
    assert np.abs(np.diff(positions, axis=1)).max() < 0.1


def test_bad_arguments_are_clear(two_steps):
    gait, result = two_steps
    with pytest.raises(ValueError, match="gif_path and/or html_path"):
        animate(result, gait.params)
    with pytest.raises(ValueError, match="completed only 2 steps"):
        animate(result, gait.params, html_path="x.html", steps=3)
    with pytest.raises(ValueError, match=r"fps must be in \(0, 60\], got 0"):
        animate(result, gait.params, html_path="x.html", fps=0)
    with pytest.raises(ValueError, match="must be a WalkResult"):
        animate(result.to_dict(), gait.params, html_path="x.html")
    with pytest.raises(ValueError, match="RabbitParams"):
        animate(result, "wgk2003", html_path="x.html")
