"""Plots of linear models: Bode and pole-zero maps, written to a file when given a path.

Each returns its :class:`matplotlib.figure.Figure`, made outside pyplot (:mod:`fsms._figures`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._figures import subplots

__all__ = ["bode_plot", "pole_zero_plot"]


def bode_plot(zpk, path: Path | None = None, f_hz: np.ndarray | None = None, title: str = ""):
    """Magnitude and phase of a :class:`fsms.lti.ZPK` over ``f_hz`` (default 0.1-200 Hz)."""
    f = np.logspace(-1, np.log10(200), 800) if f_hz is None else np.asarray(f_hz, float)
    h = zpk(2j * np.pi * f)
    fig, (a1, a2) = subplots(2, 1, sharex=True, figsize=(7, 5.5))
    a1.loglog(f, np.abs(h))
    a1.set_ylabel("|H|")
    a2.semilogx(f, np.degrees(np.unwrap(np.angle(h))))
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [Hz]")
    for m in zpk.modes():
        if not f[0] <= m["f_hz"] <= f[-1]:
            continue
        for ax in (a1, a2):
            ax.axvline(m["f_hz"], color="0.7", lw=0.8, ls="--")
    a1.set_title(title or f"{zpk.output} / {zpk.input}")
    for ax in (a1, a2):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def pole_zero_plot(zpk, path: Path | None = None, title: str = ""):
    """Poles (x) and zeros (o) in the s-plane, rad/s."""
    fig, ax = subplots(figsize=(6, 5))
    ax.plot(zpk.poles.real, zpk.poles.imag, "x", ms=8, label="poles")
    if zpk.zeros.size:
        ax.plot(zpk.zeros.real, zpk.zeros.imag, "o", mfc="none", ms=8, label="zeros")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.axvline(0, color="0.6", lw=0.8)
    ax.set_xlabel("Re s [rad/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.set_title(title or f"{zpk.output} / {zpk.input}")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
