"""Animations of a finished walk: a GIF (Drake's planar visualiser) and a self-contained Meshcat HTML page.

The closed loop simulates the pinned model, whose stance foot is the origin
and whose legs swap names at every impact. The animation rebuilds the
floating-base configuration at each logged time from the step record
(stance-foot position and step count) through `RabbitPlant`'s
``floating_positions`` output, which keeps the floating plant rooted at the
same physical leg, so each leg keeps its colour for the whole walk. The
positions are then played back through Drake: a TrajectorySource of a
first-order hold, MultibodyPositionToGeometryPose and SceneGraph, with a
PlanarSceneGraphVisualizer (the sagittal x-z plane) recording the GIF and a
MeshcatVisualizer recording the HTML.
"""

from __future__ import annotations

import gc
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .params import RabbitParams

# World to view for the planar visualiser: view x = world x, view y = world z (the sagittal plane).
SAGITTAL_T_VW = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
SCENE_HEIGHT = 1.5  # m, from just below the ground to above the torso
GROUND_SHOWN = 0.06  # m of ground below z = 0 when the robot is shorter than the scene
GROUND_DEPTH = 0.1  # m, thickness of the ground box (its top is z = 0)
GROUND_COLOUR = (0.55, 0.60, 0.50, 1.0)
MARGIN = 0.35  # m left and right of the robot's extent
PIXELS_PER_METRE = 160.0
MAX_WIDTH_PX = 1200
TITLE_BAND_PX = 26  # room above the scene for the visualiser's "t = ... s" title
FOLLOW_WIDTH = 4.0  # m: walks wider than this are shown by a camera that follows the hip
TICK_SPACING = 0.5  # m between the marks on the ground (so a following camera shows the motion)
TICK_SIZE = (0.02, 0.03)  # m, width and height of a mark, standing on the ground
TICK_COLOUR = (0.25, 0.25, 0.25, 1.0)
LIVE_FPS = 30.0  # frames per second of simulated time drawn by the live view
LIVE_GROUND = (-1.0, 40.0)  # m of ground drawn by the live view (about 100 steps of 0.4 m)


@dataclass(frozen=True)
class AnimationFiles:
    """What `animate` wrote and what it showed."""

    gif: Path | None
    html: Path | None
    frames: int
    fps: float
    duration: float  # s of walk shown
    xlim: tuple[float, float]  # m, the robot's extent over the whole walk (with margins)
    ylim: tuple[float, float]
    following: bool = False  # the GIF's camera follows the hip in a FOLLOW_WIDTH window


def _end_time(result, steps: int | None) -> float:
    logs = getattr(result, "logs", None)
    if not isinstance(logs, dict) or not {"state", "floating_positions"} <= set(logs):
        raise ValueError(
            "result must be a WalkResult of closed_loop.walk on a loop built with trajectory=True "
            "(it needs the state and floating_positions logs)"
        )
    t_state = logs["state"][0]
    if steps is None:
        return float(t_state[-1])
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1 or None, got {steps!r}")
    if steps > len(result.steps):
        raise ValueError(f"steps = {steps} but the walk completed only {len(result.steps)} steps")
    return float(result.steps[steps - 1].t_impact)


def floating_positions(result, params: RabbitParams, steps: int | None = None):
    """(times, positions): the floating plant's 7 positions at each logged time up to the end of `steps`.

    The closed loop logs the plant's ``floating_positions`` output (rooted at
    one physical leg, so the legs keep their colours). Samples closer than
    1e-7 s to the previous one are dropped (a first-order hold needs
    increasing times).
    """
    if not isinstance(params, RabbitParams):
        raise ValueError(f"params must be the simulated robot's RabbitParams, got {type(params).__name__}")
    t_end = _end_time(result, steps)
    t_p, p = result.logs["floating_positions"]
    keep = np.flatnonzero(t_p <= t_end + 1e-12)
    keep = keep[np.concatenate([[True], np.diff(t_p[keep]) > 1e-7])]
    return t_p[keep], p[:, keep]


def _scene_limits(params: RabbitParams, times, positions):
    """x over the robot's extent during the walk (both feet, hip, torso top); z a 1.5 m tall band
    from just below the ground to just above the highest torso top; and the hip's x over time
    (at up to 200 samples) for a camera that follows it."""
    from pydrake.multibody.plant import MultibodyPlant

    from .model import build_rabbit_plant

    plant = build_rabbit_plant(params, floating=True, plant=MultibodyPlant(0.0))
    context = plant.CreateDefaultContext()
    points = [
        ("stance_tibia", [0.0, 0.0, -params.tibia_length]),
        ("swing_tibia", [0.0, 0.0, -params.tibia_length]),
        ("torso", [0.0, 0.0, 0.0]),
        ("torso", [0.0, 0.0, params.torso_length]),
    ]
    frames = [(plant.GetBodyByName(body).body_frame(), np.array(p)[:, None]) for body, p in points]
    xz = []
    columns = np.unique(np.linspace(0, positions.shape[1] - 1, 200).astype(int))
    for col in columns:
        plant.SetPositions(context, positions[:, col])
        for frame, p in frames:
            xz.append(plant.CalcPointsPositions(context, frame, p, plant.world_frame())[[0, 2], 0])
    xz = np.array(xz)
    xlim = (float(xz[:, 0].min() - MARGIN), float(xz[:, 0].max() + MARGIN))
    top = max(float(xz[:, 1].max()) + 0.02, SCENE_HEIGHT - GROUND_SHOWN)
    hip_x = xz[2 :: len(points), 0]  # the torso frame's origin is the hip
    return xlim, (top - SCENE_HEIGHT, top), (times[columns], hip_x)


MAX_FPS = 60.0  # frames per second: more than a screen shows


def check_animation(gif_path=None, html_path=None, fps: float = 25) -> float:
    """`fps` as `animate` uses it, or ArgumentError naming what is wrong: `fps` in (0, MAX_FPS], at
    least one file to write, a GIF path ending in .gif."""
    if (
        isinstance(fps, bool)
        or not isinstance(fps, (int, float))
        or not (math.isfinite(fps) and 0 < fps <= MAX_FPS)
    ):
        raise ArgumentError("fps", f"must be in (0, {MAX_FPS:g}], got {fps!r}")
    if gif_path is None and html_path is None:
        raise ArgumentError("gif_path", "and/or html_path must be given")
    if gif_path is not None and Path(gif_path).suffix.lower() != ".gif":
        raise ArgumentError("gif_path", f"{gif_path}: give a file name ending in .gif")
    return float(fps)


def animate(
    result,
    params: RabbitParams,
    gif_path=None,
    html_path=None,
    fps: float = 25,
    steps: int | None = None,
) -> AnimationFiles:
    """Writes a GIF and/or a self-contained Meshcat HTML animation of a finished walk.

    `result` is a `WalkResult` of `rabbit_drake.closed_loop.walk` (its state and
    step-record logs), `params` the simulated robot's parameters, `steps` the
    number of steps to show (default: the whole run). Frames are at t = k / fps.
    Meshcat serves on localhost only, one instance per call, closed on return.
    """
    fps = check_animation(gif_path, html_path, fps)
    times, positions = floating_positions(result, params, steps)
    if len(times) < 2:
        raise ValueError("the walk has fewer than two logged samples: nothing to animate")
    t0, t_end = float(times[0]), float(times[-1])
    n_frames = int(math.floor((t_end - t0) * fps + 1e-9)) + 1
    # A hair after k / fps: Meshcat files a frame under floor(t * fps), and 29 / 25 * 25 < 29.
    frame_times = t0 + (np.arange(n_frames) + 1e-6) / fps
    xlim, ylim, hip_track = _scene_limits(params, times, positions)
    camera = _following_camera(xlim, hip_track)
    gif = Path(gif_path) if gif_path is not None else None
    html = Path(html_path) if html_path is not None else None
    try:
        _play(params, times, positions, frame_times, fps, xlim, ylim, gif, html, camera)
    finally:
        # The diagram sits in reference cycles: collect them so the Meshcat server and its port are
        # released now, not at interpreter exit.
        gc.collect()
    return AnimationFiles(gif, html, n_frames, fps, t_end - t0, xlim, ylim, following=camera is not None)


def _following_camera(xlim, hip_track):
    """(times, window centres) for walks wider than FOLLOW_WIDTH, else None (one fixed view).

    The window is centred on the hip, but never past the ends of the walk's extent.
    """
    if xlim[1] - xlim[0] <= FOLLOW_WIDTH:
        return None
    t, hip_x = hip_track
    half = 0.5 * FOLLOW_WIDTH
    return t, np.clip(hip_x, xlim[0] + half, xlim[1] - half)


def _play(
    params, times, positions, frame_times, fps, xlim, ylim, gif: Path | None, html: Path | None, camera
):
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, positions)))
    scene_graph = add_scene(builder, source.get_output_port(), params, xlim)

    planar = _add_planar(builder, scene_graph, fps, xlim, ylim, camera) if gif is not None else None
    meshcat = visualizer = None
    if html is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        meshcat = start_meshcat()
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1.0 / fps)
        )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    if planar is not None:
        planar.start_recording()
    if visualizer is not None:
        visualizer.StartRecording(set_transforms_while_recording=False)
    for t in frame_times:
        context.SetTime(float(t))
        diagram.ForcedPublish(context)
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        centre = 0.5 * (xlim[0] + xlim[1])
        meshcat.SetCameraPose(np.array([centre, -4.0, 1.0]), np.array([centre, 0.0, 0.6]))
        html.write_text(meshcat.StaticHtml(), encoding="utf-8")
    if planar is not None:
        _save_gif(planar, gif, fps)


def add_scene(builder, positions_port, params: RabbitParams, x_range: tuple[float, float]):
    """Adds the scene of the animations to `builder`, posed from `positions_port`; returns its SceneGraph.

    `positions_port` gives the 7 positions of the floating plant
    (`build_rabbit_plant(params, floating=True)`): a TrajectorySource when a finished walk is
    played back, the closed loop's ``floating_positions`` for the live view. The ground (its top
    at z = 0) with a mark every TICK_SPACING m spans `x_range` (m) and a metre more on each side.
    """
    from pydrake.geometry import Box, SceneGraph
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    from .model import build_rabbit_plant

    x_lo, x_hi = (float(x) for x in x_range)
    scene_graph = builder.AddSystem(SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    plant.RegisterVisualGeometry(
        plant.world_body(),
        RigidTransform([0.5 * (x_lo + x_hi), 0.0, -0.5 * GROUND_DEPTH]),
        Box(x_hi - x_lo + 2.0, 0.8, GROUND_DEPTH),
        "ground",
        np.array(GROUND_COLOUR),
    )
    first = TICK_SPACING * math.ceil((x_lo - 1.0) / TICK_SPACING)
    for j, x in enumerate(np.arange(first, x_hi + 1.0, TICK_SPACING)):
        plant.RegisterVisualGeometry(
            plant.world_body(),
            RigidTransform([float(x), 0.0, 0.5 * TICK_SIZE[1]]),
            Box(TICK_SIZE[0], 0.8, TICK_SIZE[1]),
            f"ground_mark_{j}",
            np.array(TICK_COLOUR),
        )
    build_rabbit_plant(params, floating=True, scene_graph=scene_graph, plant=plant)
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
    builder.Connect(positions_port, to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    return scene_graph


def start_meshcat():
    """A Meshcat server on localhost, without Drake's "Meshcat listening for connections at ..." line.

    pydrake sends the C++ log to Python's "drake" logger (its level also sets spdlog's); that
    INFO line is only for interactive use: callers that show the view say where themselves
    (`meshcat.web_url()`). Warnings still show.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(logging.WARNING, logger.getEffectiveLevel()))
    try:
        return Meshcat(MeshcatParams(host="localhost", show_stats_plot=False))
    finally:
        logger.setLevel(level)


def add_live_view(builder, positions_port, params: RabbitParams, meshcat, fps: float = LIVE_FPS):
    """Draws the simulated robot in `meshcat` while the diagram of `builder` simulates.

    `positions_port` is the walker's ``floating_positions`` output (7). The MeshcatVisualizer
    publishes every 1 / `fps` s of simulated time, as fast as the simulation runs (no real-time
    pacing): the simulator ends an integrator step at each of those times, so the run's numbers
    agree with a run without the view to the integrator's accuracy, not to the last digit.
    The ground spans LIVE_GROUND; the camera looks at the start from the side. Returns the
    visualiser (for `StartRecording` / `PublishRecording`).
    """
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    scene_graph = add_scene(builder, positions_port, params, LIVE_GROUND)
    meshcat.SetCameraPose(np.array([0.5, -4.0, 1.0]), np.array([0.5, 0.0, 0.6]))
    return MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1.0 / fps)
    )


def _add_planar(builder, scene_graph, fps, xlim, ylim, camera):
    from matplotlib.figure import Figure
    from pydrake.systems.planar_scenegraph_visualizer import PlanarSceneGraphVisualizer

    class Planar(PlanarSceneGraphVisualizer):
        """Drake's planar visualiser with the time's unit in the title and an optional moving view."""

        def draw(self, context):
            super().draw(context)
            t = context.get_time()
            self.ax.set_title(f"t = {t:.2f} s")
            if camera is not None:
                centre = float(np.interp(t, *camera))
                self.ax.set_xlim(centre - 0.5 * FOLLOW_WIDTH, centre + 0.5 * FOLLOW_WIDTH)

    if camera is not None:
        centre = float(camera[1][0])
        xlim = (centre - 0.5 * FOLLOW_WIDTH, centre + 0.5 * FOLLOW_WIDTH)
    width_m, height_m = xlim[1] - xlim[0], ylim[1] - ylim[0]
    scale = min(PIXELS_PER_METRE, MAX_WIDTH_PX / width_m)
    dpi = 100.0
    w_px, scene_px = width_m * scale, height_m * scale
    h_px = scene_px + TITLE_BAND_PX
    figure = Figure(figsize=(w_px / dpi, h_px / dpi), dpi=dpi, facecolor="white")
    ax = figure.add_axes([0.0, 0.0, 1.0, scene_px / h_px])
    planar = builder.AddSystem(
        Planar(
            scene_graph, draw_period=1.0 / fps, T_VW=SAGITTAL_T_VW, xlim=xlim, ylim=ylim, ax=ax, show=False
        )
    )
    # The visualiser resizes the figure to matplotlib's default width; restore the chosen size.
    figure.set_size_inches(w_px / dpi, h_px / dpi)
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)
    builder.Connect(scene_graph.get_query_output_port(), planar.get_geometry_query_input_port())
    return planar


def _save_gif(planar, path: Path, fps: float) -> None:
    from matplotlib.animation import PillowWriter

    animation = planar.get_recording_as_animation(repeat=False)
    animation.save(str(path), writer=PillowWriter(fps=fps))


__all__ = [
    "AnimationFiles",
    "LIVE_FPS",
    "SAGITTAL_T_VW",
    "add_live_view",
    "add_scene",
    "animate",
    "floating_positions",
    "start_meshcat",
]
