"""Figures that fsms writes to files, made without pyplot.

A :class:`matplotlib.figure.Figure` draws and saves with the Agg renderer by itself, so
library code neither switches the user's matplotlib backend nor leaves figures in pyplot's
registry (nothing to close).
"""

from __future__ import annotations


def subplots(*args, figsize=None, constrained_layout: bool = False, **kw):
    """``(fig, axes)`` like :func:`matplotlib.pyplot.subplots`, outside pyplot."""
    from matplotlib.figure import Figure  # heavy optional import: only when plotting

    fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(*args, **kw)
