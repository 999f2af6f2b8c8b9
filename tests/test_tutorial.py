"""The tutorial notebook runs from top to bottom and shows what it says (so it cannot rot)."""

import base64
import io
import json
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from PIL import Image

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "tutorial.ipynb"


def test_the_committed_notebook_has_no_outputs():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(notebook)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code and all(cell.outputs == [] and cell.execution_count is None for cell in code)
    assert NOTEBOOK.stat().st_size < 40_000


@pytest.fixture(scope="module")
def executed(run_once):
    """The notebook executed in a fresh kernel of this environment, in a scratch directory (once per
    session; the executed notebook is saved there as executed.ipynb and read back)."""

    def execute(where):
        notebook = nbformat.read(NOTEBOOK, as_version=4)
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("JUPYTER_PREFER_ENV_PATH", "1")  # this environment's kernel, not a user's
            NotebookClient(
                notebook, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(where)}}
            ).execute()
        nbformat.write(notebook, where / "executed.ipynb")

    where = run_once("tutorial", execute)
    return nbformat.read(where / "executed.ipynb", as_version=4), where


def outputs(notebook, kind):
    for cell in notebook.cells:
        for out in cell.get("outputs", []):
            if kind == "text" and out.output_type == "stream":
                yield out.text
            elif kind != "text" and kind in out.get("data", {}):
                yield out.data[kind]


def test_the_tutorial_runs_without_errors_or_warnings(executed):
    notebook, _ = executed
    assert not [o for c in notebook.cells for o in c.get("outputs", []) if o.output_type == "error"]
    stderr = [o.text for c in notebook.cells for o in c.get("outputs", []) if o.get("name") == "stderr"]
    assert stderr == []


def test_the_tutorial_shows_its_figures_and_the_animation_inline(executed):
    notebook, where = executed
    pngs = [Image.open(io.BytesIO(base64.b64decode(data))) for data in outputs(notebook, "image/png")]
    # zero dynamics, cobweb of rho, gain region, rates with and without PI, the time series
    assert len(pngs) == 5 and all(min(png.size) > 300 for png in pngs)
    (gif,) = [Image.open(io.BytesIO(base64.b64decode(d))) for d in outputs(notebook, "image/gif")]
    assert gif.n_frames > 20
    for name in ("walk.gif", "gain_region.png", "walk.csv"):
        assert (where / "tutorial_output" / name).stat().st_size > 10_000


def test_the_tutorial_says_what_the_package_computes(executed):
    notebook, where = executed
    text = "".join(outputs(notebook, "text"))
    assert "rate 0.5000 m/s" in text and "exponentially stable = True" in text
    assert "without PI: stopped" in text and "with PI   : walking after 15 steps" in text
    assert "Meshcat: http://localhost:" in text
    # The CSV it wrote is the documented trajectory file, its units in the JSON file beside it.
    header = (where / "tutorial_output" / "walk.csv").read_text().splitlines()[:2]
    assert header[0].startswith("t,q31,") and not header[1].startswith("#")
    sidecar = json.loads((where / "tutorial_output" / "walk.csv.json").read_text())
    assert [c["unit"] for c in sidecar["columns"][:2]] == ["s", "rad"]
