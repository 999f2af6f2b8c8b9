"""Sphinx configuration of the rabbit-drake documentation site.

Build it as CI does (warnings are errors, nothing fetched from the network):

    pip install '.[docs]'
    python -m sphinx -W --keep-going -b html docs docs/_build/html

The API reference (docs/api/, generated at every build from the package's modules and their
docstrings), the CLI reference (from the argument parsers, by sphinx-argparse) and the tutorial (the
notebook of examples/, executed by MyST-NB) cannot drift from the code.
"""

from __future__ import annotations

import os
import sys
from importlib.metadata import version as installed_version
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

project = "rabbit-drake"
author = "the rabbit-drake developers"
copyright = "2026, the rabbit-drake developers"
release = installed_version("rabbit-drake")
version = release

extensions = [
    "myst_nb",  # MyST Markdown pages and the executed tutorial notebook
    "sphinx.ext.autodoc",
    "sphinxarg.ext",  # the CLI reference from rabbit_drake.cli.make_parser
    "sphinx-mathjax-offline",  # MathJax copied into the site: the pages need no network
    "rabbit_docs",  # docs/_ext/rabbit_docs.py: the API pages and the tutorial's copy
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_ext", "**/.ipynb_checkpoints", "jupyter_execute"]
root_doc = "index"

# Every warning fails the build (sphinx -W); every cross-reference must resolve (nitpicky), except
# those into libraries whose inventories we do not fetch (no intersphinx: the build is offline).
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|matplotlib|pydrake|pandas|pyarrow|dask|distributed|tqdm|PIL)(\..*)?"),
    (r"py:.*", r"(argparse|collections|concurrent|dataclasses|enum|io|os|pathlib|typing|types)\..*"),
    (r"py:.*", r"(Path|Callable|Iterable|Iterator|Sequence|Mapping|Any|Self|TextIO|NamedTuple)"),
    (r"py:.*", r"(NDArray|ArrayLike|AutoDiffXd|Meshcat|Diagram|Context|LeafSystem|Simulator)"),
    (r"py:.*", r"(MultibodyPlant|SceneGraph)"),
]

# "--out" stays two hyphens (in the help texts and the docstrings), quotes stay straight.
smartquotes = False

# Docstrings write `name` for code (as Markdown does): show it as code, not as a title.
default_role = "code"

autodoc_default_options = {"undoc-members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"  # each parameter's and the return's type beside its text
autodoc_typehints_description_target = "all"
autodoc_preserve_defaults = True
autoclass_content = "both"  # a class's docstring and its __init__'s

myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# The tutorial runs at every build, as in the tests (a fresh kernel, a scratch directory); an error
# in any cell fails the build.
os.environ.setdefault("JUPYTER_PREFER_ENV_PATH", "1")  # this environment's kernel, as the tests use
nb_execution_mode = "force"
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_in_temp = True
nb_execution_show_tb = True
nb_merge_streams = True

html_theme = "furo"
html_title = f"rabbit-drake {release}"
html_static_path = ["_static"]
html_show_sourcelink = False
nitpick_ignore_regex.append((r"py:.*", r"rabbit_drake\.(.*\.)?_\w+"))  # private helpers' types
# A dataclass's generated __init__ keeps `from __future__` annotations as text that autodoc cannot
# evaluate in its namespace ('tuple[StepResult, ...]'): the field's own entry links the type.
nitpick_ignore_regex.append((r"py:class", r"'.*"))
