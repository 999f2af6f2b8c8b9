"""`rabbit-drake animate`: walk as `simulate` does and write a GIF and a Meshcat HTML animation."""

from __future__ import annotations

from .common import CliError, check_output_file, use_file_backend
from .run_options import (
    MESHCAT_HELP,
    add_run_options,
    build_run,
    failed,
    live_view,
    run_with_progress,
    status_line,
)

OPTIONS = {"gif_path": "--gif", "html_path": "--html"}  # the options of animate's arguments


def add_parser(sub) -> None:
    p = sub.add_parser("animate", help="walk as `simulate` does and write a GIF and a Meshcat HTML animation")
    add_run_options(p)
    p.add_argument("--gif", default="walk.gif", help="GIF file to write (default walk.gif)")
    p.add_argument("--html", default="walk.html", help="self-contained Meshcat HTML file (default walk.html)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    p.add_argument("--meshcat", action="store_true", help=MESHCAT_HELP)
    p.set_defaults(func=run, options=OPTIONS)


def run(args) -> int:
    from ..animation import animate, check_animation

    use_file_backend()
    check_animation(args.gif, args.html, args.fps)  # before the run
    check_output_file("--gif", args.gif)
    check_output_file("--html", args.html)
    scenario = build_run(args)
    run = run_with_progress(args, scenario, trajectory=True, meshcat=live_view(args, "animate"))
    result, loop = run.walk, run.loop
    if failed(result):
        return 1
    if not result.steps:
        raise CliError(f"nothing to animate: the run ended before its first step ({result.reason})")
    files = animate(result, loop.plant.model.params, gif_path=args.gif, html_path=args.html, fps=args.fps)
    print(
        f"status: {status_line(result)}; {len(result.steps)} steps, {files.frames} frames at "
        f"{files.fps:g} fps"
    )
    for path in (files.gif, files.html):
        if path is not None:
            print(f"wrote {path}")
    return 0
