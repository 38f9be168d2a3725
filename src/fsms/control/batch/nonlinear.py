"""The nonlinear batch engine: the kernel template :mod:`.kernels.nonlinear` made for one
model structure, and its runner.

The structure's part of the kernel (:func:`interface_source`) is its sizes, the layout of
the work array the model functions use, and the model's mass matrix and velocity terms in
flat-array form (from the model's generated source, :func:`fsms.simulate._backend.
flat_functions`).
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

from ...jit.modules import load_generated
from ...model.compile import NumericModel
from ...simulate._backend import model_functions
from .kernels import instantiate
from .systems import BatchSystems

__all__ = ["interface_source", "kernel", "run_nonlinear"]


def interface_source(model: NumericModel) -> str:
    """The per-structure definitions of the nonlinear kernel template for ``model``."""
    if model.n_links != 1:
        raise ValueError(f"the batch simulator handles 1-link rigs (got {model.n_links} links)")
    n = model.n
    lines = ["import math", "", "from fsms.jit.backend import njit", "", f"N = {n}",
             f"NM = {model.n_modes}", "W_QS = 0", f"W_QDS = {n}", f"W_M = {2 * n}",
             f"W_HV = {2 * n + n * n}", f"NW = {3 * n + n * n}", "", ""]
    funcs = model_functions(model, '@njit(inline="always")')[:2]  # mm_w, vt_w
    return "\n".join(lines) + "\n\n\n".join(funcs) + "\n\n"


def kernel(model: NumericModel) -> ModuleType:
    """The compiled nonlinear kernel module for ``model``'s structure."""
    return load_generated("batch", instantiate(
        "nonlinear", interface_source(model),
        f"nonlinear batch kernel for {model.n_links} link, {model.n_modes} modes"))


def run_nonlinear(s: BatchSystems, gains: np.ndarray, draw: np.ndarray, dt: float,
                  nsteps: int, every: int, lim: np.ndarray, out: np.ndarray, rec: np.ndarray,
                  ranges) -> None:
    """Fill ``out`` and ``rec`` (see ``simulate_batch``), systems ``a:b`` of each range of
    ``ranges`` (a ``engine.Ranges``) on its own thread."""
    mod = kernel(s.model)

    def run(a: int, b: int) -> None:
        mod.run_batch(draw[a:b], gains[a:b], s.p_plant, s.p_design, s.K, s.D, s.B,
                      s.phi_design, s.lam, s.phi_plant, s.omega1, s.x0, s.q_home,
                      float(s.k_home), dt, nsteps, every, lim, out[a:b], rec[a:b])

    ranges.run(run)
