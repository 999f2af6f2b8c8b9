"""Figures outside pyplot: the package's figure code draws on these and never selects a backend.

`new_figure` gives a `matplotlib.figure.Figure` with an Agg canvas of its own: it saves to PNG, PDF,
SVG and the other formats matplotlib writes, draws in a notebook (``display(fig)``), and is not
registered with pyplot, so importing or calling the figure modules leaves the backend the program
chose (or matplotlib's default) alone, and there is no figure to close: it goes with its last
reference.
"""

from __future__ import annotations

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def new_figure(**kwargs) -> Figure:
    """A Figure (``Figure(**kwargs)``: figsize, dpi, layout, ...) drawn by Agg, outside pyplot."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


FIGURE_OPTIONS = ("figsize", "dpi", "facecolor", "edgecolor", "linewidth", "frameon", "layout")


def subplots(nrows: int = 1, ncols: int = 1, **kwargs):
    """(figure, axes) as ``pyplot.subplots`` gives them, on a `new_figure`: the Figure's options
    (`FIGURE_OPTIONS`) go to it, the others (sharex, squeeze, gridspec_kw, ...) to
    ``Figure.subplots``."""
    fig = new_figure(**{k: kwargs.pop(k) for k in FIGURE_OPTIONS if k in kwargs})
    return fig, fig.subplots(nrows, ncols, **kwargs)


__all__ = ["FIGURE_OPTIONS", "new_figure", "subplots"]
