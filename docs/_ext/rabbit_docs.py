"""Sphinx extension of the rabbit-drake site: pages made from the package at every build.

- docs/api/: one page per module of rabbit_drake (autodoc of its public names: `__all__` where the
  module has one, else what it defines), grouped as `GROUPS` says; a module missing from `GROUPS`
  still gets its page, under "More modules", so a new module is never left out of the reference.
  docs/api/index.rst also lists the names `rabbit_drake` itself exports, each linked to its page.
- docs/tutorial.ipynb: a copy of examples/tutorial.ipynb (the notebook the tests execute), which
  MyST-NB executes and renders.

Both are written before Sphinx reads the sources and are not tracked (.gitignore).

The docstrings are written as plain text with Markdown habits (`code`, |F_T| for a magnitude, lists
that start right after a line ending in a colon). `plain_docstring` reads them as such: a bar is a
bar, not a reST substitution, and a list gets the blank lines reST wants around it. The
``pydrake_system`` directive (Drake's own, which the Drake systems' docstrings use to list their
ports) is drawn as a table of the input ports, the system and its output ports.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import html
import importlib
import inspect
import pkgutil
import re
import shutil
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent

# The modules by concept, in reading order (README's "what is in the box").
GROUPS = {
    "The robot and its model": ["robots", "params", "model", "impact", "contact", "urdf"],
    "Gaits and hybrid zero dynamics": [
        "virtual_constraints",
        "zero_dynamics",
        "orbit",
        "speed_band",
        "gaits",
        "gait_design",
        "delta_alpha",
        "family",
    ],
    "Control and the step map": [
        "controller",
        "supervisor",
        "step_map",
        "floquet",
        "parameter_sensitivity",
        "autodiff",
    ],
    "Drake systems and simulation": [
        "walking",
        "plant",
        "compliant",
        "closed_loop",
        "simulation",
        "monitor",
        "lifetimes",
    ],
    "Runs, sweeps and studies": ["scenario", "parallel", "sweep", "envelopes", "experiments", "reproduce"],
    "Figures, files and the command line": [
        "figures",
        "gait_figures",
        "design_figures",
        "animation",
        "canvas",
        "diagrams",
        "trajectory",
        "files",
        "progress",
        "provenance",
        "errors",
        "cli",
    ],
}
SKIP = {"__main__"}


def package_modules() -> list[str]:
    """The modules of rabbit_drake that get an API page (the cli package as one page: its commands
    are in the CLI reference)."""
    import rabbit_drake

    return sorted(m.name for m in pkgutil.iter_modules(rabbit_drake.__path__) if m.name not in SKIP)


def grouped_modules() -> dict[str, list[str]]:
    modules = package_modules()
    groups = {title: [m for m in names if m in modules] for title, names in GROUPS.items()}
    listed = {m for names in groups.values() for m in names}
    more = [m for m in modules if m not in listed]
    if more:
        groups["More modules"] = more
    return groups


def summary_line(obj) -> str:
    doc = inspect.getdoc(obj) or ""
    first = doc.strip().split("\n\n")[0].replace("\n", " ")
    return first


def defined_names(module) -> list[str]:
    """The public names `module` defines, in source order: its ``__all__`` where it has one (less what
    it re-exports from another module of the package, documented there; plus the exceptions it
    defines), else every public function, class and constant assigned at its top level."""
    exported = getattr(module, "__all__", None)
    tree = ast.parse(Path(module.__file__).read_text())
    order = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            order.append(node.name)
        elif isinstance(node, ast.Assign):
            order += [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            order.append(node.target.id)
    if exported is None:
        public = [n for n in dict.fromkeys(order) if not n.startswith("_") and n != "TYPE_CHECKING"]
        return [n for n in public if home(module, n) is None]
    names = [n for n in exported if not n.startswith("_") and home(module, n) is None]
    # An exception the module defines is public even where __all__ leaves it out: its functions
    # raise it to their callers (closed_loop.UnrecordedEnding, say).
    names += [
        n
        for n in order
        if n not in names
        and not n.startswith("_")
        and inspect.isclass(getattr(module, n, None))
        and issubclass(getattr(module, n), BaseException)
        and home(module, n) is None
    ]
    return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


def home(module, name: str) -> str | None:
    """The other module of the package that defines `module.name`, if it is a re-export."""
    where = getattr(getattr(module, name), "__module__", None)
    if inspect.ismodule(getattr(module, name)) or not where or where == module.__name__:
        return None
    # Documented where it is defined, if that module has a page (a top-level module of the package).
    return where if where.count(".") == 1 and where.startswith("rabbit_drake.") else None


def module_page(name: str) -> str:
    full = f"rabbit_drake.{name}"
    module = importlib.import_module(full)
    title = f"``{full}``"
    lines = [title, "=" * len(title), "", f".. automodule:: {full}"]
    names = defined_names(module)
    code = [n for n in names if inspect.isclass(getattr(module, n)) or inspect.isroutine(getattr(module, n))]
    data = [n for n in names if n not in code]
    lines.append(f"   :members: {', '.join(code)}" if code else "   :no-members:")
    for n in data:  # constants: autodoc's module members leave out data without a docstring
        lines += ["", f".. autodata:: {full}.{n}"]
        if len(repr(getattr(module, n))) > 100:
            lines.append("   :no-value:")
    again = [n for n in getattr(module, "__all__", ()) if not n.startswith("_") and home(module, n)]
    if again:
        links = ", ".join(f":py:obj:`{n} <{home(module, n)}.{n}>`" for n in again)
        lines += ["", f"It also exports {links}."]
    return "\n".join(lines) + "\n"


def index_page(groups: dict[str, list[str]]) -> str:
    import rabbit_drake

    lines = [
        "API reference",
        "=============",
        "",
        "Every public name of the package, generated from its docstrings at each build: its",
        "parameters with their types, what it returns and, where it says so, what it raises. The",
        "docstrings cite the paper's equations (*eq. 14*) and Westervelt, Grizzle and Koditschek's",
        "(*WGK*). Units are SI throughout (m, s, kg, N, N m, rad).",
        "",
        "The names ``rabbit_drake`` exports",
        "----------------------------------",
        "",
        "``from rabbit_drake import NAME`` imports any of these (on first use: ``import rabbit_drake``",
        "alone loads no pydrake).",
        "",
        ".. list-table::",
        "   :header-rows: 1",
        "   :widths: 30 70",
        "",
        "   * - name",
        "     - what it is",
    ]
    for name in rabbit_drake.__all__:
        obj = getattr(rabbit_drake, name)
        module = getattr(obj, "__module__", None) or f"rabbit_drake.{rabbit_drake._EXPORTS[name]}"
        if not module.startswith("rabbit_drake."):  # a constant: documented in the module it is in
            module = f"rabbit_drake.{rabbit_drake._EXPORTS[name]}"
        target = f"{module}.{name}"
        what = summary_line(obj) if (inspect.isclass(obj) or callable(obj)) else "a constant"
        lines += [f"   * - :py:obj:`{name} <{target}>`", f"     - {what}"]
    lines.append("")
    for title, modules in groups.items():
        lines += [title, "-" * len(title), "", ".. toctree::", "   :maxdepth: 1", ""]
        lines += [f"   rabbit_drake.{m}" for m in modules]
        lines.append("")
    return "\n".join(lines)


def write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def generate(app) -> None:
    api = DOCS / "api"
    api.mkdir(exist_ok=True)
    groups = grouped_modules()
    wanted = {"index.rst"} | {f"rabbit_drake.{m}.rst" for names in groups.values() for m in names}
    for stale in api.glob("*.rst"):
        if stale.name not in wanted:
            stale.unlink()
    for names in groups.values():
        for m in names:
            write_if_changed(api / f"rabbit_drake.{m}.rst", module_page(m))
    write_if_changed(api / "index.rst", index_page(groups))
    tutorial = DOCS / "tutorial.ipynb"
    source = ROOT / "examples" / "tutorial.ipynb"
    if not tutorial.exists() or tutorial.read_bytes() != source.read_bytes():
        shutil.copyfile(source, tutorial)


_BULLET = re.compile(r"^(\s*)([-*+]|\d+[.)])\s+")
_LITERAL = re.compile(r"(``.+?``|`[^`]+`)")


def _escape_bars(line: str) -> str:
    """|x| as a magnitude, outside the line's literals: a bar, not a substitution reference."""
    parts = _LITERAL.split(line)
    return "".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(parts))


def plain_lines(lines: list[str]) -> list[str]:
    """A docstring's lines with a blank line before each list item that follows text and after each
    list that text follows at a smaller indent; bars escaped; reST directives left as they are."""
    out: list[str] = []
    text_indent = None  # the indent of the current list item's text, inside a list
    in_directive = None
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if in_directive is not None and stripped and indent <= in_directive:
            in_directive = None
        if in_directive is not None:
            out.append(line)
            continue
        if stripped.startswith(".. ") and "::" in stripped:
            in_directive = indent
            text_indent = None
            out.append(line)
            continue
        bullet = _BULLET.match(line)
        previous_blank = not out or not out[-1].strip()
        if bullet:
            if not previous_blank:
                out.append("")
            text_indent = bullet.end()
        elif stripped and text_indent is not None and indent < text_indent:
            if not previous_blank:
                out.append("")
            text_indent = None
        out.append(_escape_bars(line))
    return out


def plain_docstring(app, what, name, obj, options, lines):
    if what in ("data", "attribute") and not inspect.isroutine(obj) and not inspect.isclass(obj):
        # A constant without a docstring of its own gets its type's (dict's, ndarray's): not its text.
        def words(text):
            return " ".join(text.split())

        own = type(obj).__doc__ if isinstance(type(obj).__doc__, str) else ""
        if lines and own and words(inspect.cleandoc(own))[:200] in words("\n".join(lines)):
            lines[:] = []
    generated = (getattr(obj, "__doc__", None) or "") if dataclasses.is_dataclass(obj) else ""
    if what == "class" and generated.startswith(f"{obj.__name__}(") and lines and lines[0] == generated:
        # A dataclass without a docstring: the signature dataclasses wrote (shown above it anyway).
        del lines[0]
    lines[:] = plain_lines(lines)


def cli_parser():
    """`rabbit_drake.cli.make_parser()` as sphinx-argparse reads it: the same commands, options and
    help, with the bars of the help texts (|u|^2) and their URLs' colons escaped, since sphinx-argparse
    reads help as reST."""
    from rabbit_drake.cli import make_parser

    parser = make_parser()

    def plain(text):  # |u|^2 is no substitution, tcp://HOST:PORT no link
        return _escape_bars(text).replace("://", "\\://") if text else text

    def escape(p):
        p.description = plain(p.description)
        p.epilog = plain(p.epilog)
        for action in p._actions:
            if isinstance(action.help, str):
                action.help = plain(action.help)
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    escape(sub)

    escape(parser)
    return parser


class PydrakeSystem(Directive):
    """Drake's ``pydrake_system`` directive: a system's name and its ports (YAML-like: ``name:``,
    ``input_ports:`` and ``output_ports:`` with one ``- port`` a line), drawn as Drake's docs draw it."""

    has_content = True

    def run(self):
        fields: dict[str, list[str]] = {"input_ports": [], "output_ports": []}
        name, key = "", None
        for raw in self.content:
            line = raw.strip()
            if line.startswith("name:"):
                name = line.split(":", 1)[1].strip()
            elif line.rstrip(":") in fields:
                key = line.rstrip(":")
            elif line.startswith("- ") and key:
                fields[key].append(line[2:].strip())
        rows = max(len(fields["input_ports"]), len(fields["output_ports"]), 1)

        def cell(ports, i, side):
            if i >= len(ports):
                return f'<td class="port {side}"></td>'
            return f'<td class="port {side}">{html.escape(ports[i])}</td>'

        body = [
            "<tr>"
            + cell(fields["input_ports"], i, "in")
            + (f'<td class="system" rowspan="{rows}">{html.escape(name)}</td>' if i == 0 else "")
            + cell(fields["output_ports"], i, "out")
            + "</tr>"
            for i in range(rows)
        ]
        table = '<table class="pydrake-system">' + "".join(body) + "</table>"
        text = f"{name}: inputs {', '.join(fields['input_ports']) or '(none)'}; "
        text += f"outputs {', '.join(fields['output_ports']) or '(none)'}"
        return [nodes.raw("", table, format="html"), nodes.raw("", text, format="latex")]


def always_read(app, env, added, changed, removed):
    """The CLI reference is read again at every build: sphinx-argparse records no dependency on the
    parsers' modules, so an incremental build would keep an old parser's options."""
    return ["reference/cli"]


def setup(app):
    app.connect("builder-inited", generate)
    app.connect("env-get-outdated", always_read)
    app.connect("autodoc-process-docstring", plain_docstring)
    app.add_directive("pydrake_system", PydrakeSystem)
    app.add_css_file("rabbit.css")
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
