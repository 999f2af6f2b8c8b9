"""The documentation says what the package does: README is short, every command that README and the
docs name exists and parses, README's quick start is the getting-started page's, and every Python
example of README and of the docs' pages runs.

The site itself (docs/, Sphinx) is built by CI with warnings as errors; this file needs no Sphinx.
"""

import argparse
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from rabbit_drake.cli import join_negative_values, main, make_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
GETTING_STARTED = ROOT / "docs" / "getting-started.md"
# The pages of the site (generated ones, docs/api and the tutorial's copy, are not tracked).
PAGES = sorted(p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.M | re.S)


def blocks(path: Path, language: str) -> list[str]:
    return [body for lang, body in FENCE.findall(path.read_text()) if lang == language]


def commands(path: Path) -> list[list[str]]:
    """Each `rabbit-drake ...` command of the file's bash blocks as its arguments (continuation lines
    joined; comments, redirections and pipes cut; `.venv/bin/rabbit-drake` as `rabbit-drake`)."""
    found = []
    for block in blocks(path, "bash"):
        for line in block.replace("\\\n", " ").splitlines():
            for part in re.split(r"&&|\|\||;", line):
                words = shlex.split(part, comments=True)
                for cut in (">", "|", "2>"):
                    if cut in words:
                        words = words[: words.index(cut)]
                if words and Path(words[0]).name == "rabbit-drake":
                    found.append(words[1:])
    return found


def subcommands() -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in make_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_readme_is_short():
    lines = README.read_text().count("\n")
    assert lines <= 150, f"README.md has {lines} lines; the details belong in docs/"


def test_readme_quick_start_is_the_getting_started_pages():
    quick_start = blocks(README, "bash")[0]
    assert ".venv/bin/rabbit-drake reproduce --out results" in quick_start
    assert ".venv/bin/python -m pytest -q" in quick_start  # the test command .ci/run runs
    assert quick_start in blocks(GETTING_STARTED, "bash")
    assert quick_start in blocks(ROOT / "docs" / "index.md", "bash")


@pytest.mark.parametrize("path", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_command_named_exists_and_parses(path, capsys):
    named = commands(path)
    if path in (README, GETTING_STARTED):
        assert named, f"{path.name} names no rabbit-drake command"
    known = subcommands()
    for argv in named:
        assert argv and argv[0] in known, f"{path.name}: `rabbit-drake {' '.join(argv)}`: no such command"
        if "..." in argv:  # "simulate ... --trajectory walk.csv": the options named must be the command's
            options = {o for a in known[argv[0]]._actions for o in a.option_strings}
            named_options = {w.split("=")[0] for w in argv if w.startswith("--")}
            assert named_options <= options, f"{path.name}: {argv}: {named_options - options}"
            continue
        try:
            make_parser().parse_args(join_negative_values(argv))
        except SystemExit as stop:
            pytest.fail(f"{path.name}: `rabbit-drake {' '.join(argv)}` does not parse (status {stop.code})")
    for command in sorted({argv[0] for argv in named}):
        with pytest.raises(SystemExit) as stop:
            main([command, "--help"])
        assert stop.value.code == 0
    capsys.readouterr()


def test_the_commands_are_found():
    # The parser above sees what a reader sees: the quick start's two lines and the examples' lines.
    assert ["reproduce", "--out", "results"] in commands(README)
    assert ["simulate", "--gait", "wgk2003-0.50", "--steps", "20", "--pi", "5,2", "--setpoint", "0.55"] in (
        commands(README)
    )


EXAMPLES = [(p, i) for p in [README, *PAGES] for i in range(len(blocks(p, "python")))]


@pytest.mark.parametrize(
    ("path", "index"), EXAMPLES, ids=[f"{p.relative_to(ROOT)}:{i + 1}" for p, i in EXAMPLES]
)
def test_the_python_examples_run(path, index, tmp_path):
    """Each Python block of a page is a whole example: it runs as a script of its own, in a fresh
    interpreter and a scratch directory, as a reader would paste it (`__name__` is "__main__", so
    the blocks that start workers under the guard run them)."""
    script = tmp_path / "example.py"
    script.write_text(blocks(path, "python")[index])
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"{path.name}, example {index + 1}:\n{done.stdout}\n{done.stderr}"
    assert done.stdout.strip(), f"{path.name}, example {index + 1} prints nothing"
