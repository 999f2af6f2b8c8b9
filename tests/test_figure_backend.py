"""Library manners: the figure modules leave matplotlib's backend to the program that imports them."""

import os
import subprocess
import sys
import textwrap

import pytest

FIGURE_MODULES = ("figures", "gait_figures", "design_figures")

SCRIPT = textwrap.dedent(
    """
    import sys
    from pathlib import Path

    import matplotlib

    if sys.argv[1] == "use":
        matplotlib.use("svg")
    before = matplotlib.get_backend()
    assert before == "svg", before

    from rabbit_drake import design_figures, figures, gait_figures  # noqa: F401

    assert matplotlib.get_backend() == before, matplotlib.get_backend()
    assert "matplotlib.pyplot" not in sys.modules  # no pyplot, so no backend to resolve either
    out = Path(sys.argv[2])
    rows = [
        {"speed": v, "designed": True, "stable": True, "delta_zero_sq": 0.7, "step_length": 0.4 * v,
         "step_time": 0.5, "peak_torque": 40.0 + v}
        for v in (0.3, 0.5)
    ]
    design_figures.family_figure(rows, out / "family.png")
    result = {"gait": "g", "from_step": 2, "without_pi": {"backward": 2.0, "forward": 20.0},
              "with_pi": {"backward": 6.0, "forward": 7.0}}
    figures.hip_force_figure(out / "force.pdf", result)
    assert matplotlib.get_backend() == before
    print("ok")
    """
)


@pytest.mark.parametrize("how", ["use", "environment"])
def test_importing_the_figure_modules_keeps_the_backend_and_figures_still_save(tmp_path, how):
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    if how == "environment":
        env["MPLBACKEND"] = "svg"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, how, str(tmp_path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
    assert (tmp_path / "family.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "force.pdf").read_bytes()[:5] == b"%PDF-"


def test_only_the_cli_selects_a_backend():
    from pathlib import Path

    package = Path(__file__).resolve().parents[1] / "rabbit_drake"
    for path in package.glob("*.py"):
        text = path.read_text()
        if path.name != "cli.py":
            assert "matplotlib.use(" not in text, path.name
        if path.stem in FIGURE_MODULES:
            assert "import matplotlib.pyplot" not in text, path.name
