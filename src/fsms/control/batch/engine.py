"""Batch closed-loop simulation: many 1-link systems under the coupling-momentum law at once.

:func:`simulate_batch` runs B systems, each with its own plant parameter vector (a
Monte-Carlo draw, :func:`fsms.control.batch.batch_systems`) and its own damping gain, with
the law in the acceleration form (eq. 19) designed on the *design* model, exactly as
:func:`fsms.control.run.closed_loop` runs ``CouplingDamping(form='acceleration',
estimator='ideal')``.  Engines: ``nonlinear`` (:mod:`.nonlinear`: the model's equations and
the law at every stage of fixed-step RK4 at the controller rate), ``linear`` and
``linear-sampled`` (:mod:`.linear`: the closed loop linearised about home and discretised
exactly).

Nothing but summary numbers leaves the kernels (the batch would not fit in memory
otherwise): peaks of joint travel, rate, acceleration and the torque that realises it, the
energy of the first locked mode at start and end, and a log-linear fit of that energy's
decay (zeta = -slope / (2 omega_1)).  The full state of the first ``record`` systems can be
kept for checks.  Systems are independent: contiguous ranges of them run on threads (the
compiled kernels release the GIL), each system's state in registers (measured faster than
a structure-of-arrays sweep for 3-dof models; see docs/decisions.md).  Without numba the
same kernels run as Python, on one thread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...jit import backend as jit
from .kernels.common import FIT_FLOOR
from .linear import LANES, run_linear
from .nonlinear import run_nonlinear
from .ranges import Ranges
from .systems import BatchSystems, batch_limits

__all__ = ["ENGINES", "FIT_FLOOR", "METRICS", "BatchResult", "Ranges", "default_threads",
           "simulate_batch"]

METRICS = ("zeta", "energy_ratio", "peak_joint_rad", "peak_joint_rate", "peak_accel",
           "peak_torque", "finite", "saturated_fraction")

#: engines of :func:`simulate_batch`
ENGINES = ("nonlinear", "linear", "linear-sampled")


@dataclass
class BatchResult:
    """Summary numbers per system (``metrics[name]`` arrays of length B), recorded states."""

    metrics: dict[str, np.ndarray]
    draw: np.ndarray
    gain: np.ndarray
    t: np.ndarray
    states: np.ndarray  # (record, nsteps + 1, 2N)

    def to_dict(self) -> dict:
        return {"metrics": {k: np.asarray(v).tolist() for k, v in self.metrics.items()},
                "draw": np.asarray(self.draw).tolist(), "gain": np.asarray(self.gain).tolist(),
                "t": np.asarray(self.t).tolist(), "states": np.asarray(self.states).tolist()}


def default_threads() -> int:
    """Threads for the batch: numba's thread count (``NUMBA_NUM_THREADS``,
    ``numba.set_num_threads``), or 1 without numba (Python kernels hold the GIL)."""
    numba = jit.numba_module()
    return 1 if numba is None else int(numba.get_num_threads())


def simulate_batch(sys_: BatchSystems, gains, draw=None, *, duration: float = 10.0,
                   dt: float = 1e-3, energy_every: int = 10, record: int = 0,
                   engine: str = "nonlinear", limits=None,
                   threads: int | None = None) -> BatchResult:
    """Run every system (gain ``gains[b]`` on draw ``draw[b]``) for ``duration`` s.

    ``engine='nonlinear'``: the model's equations and the law at every RK4 stage (the law
    acts continuously, as :func:`fsms.control.run.closed_loop` runs it).  ``'linear'``: the
    same closed loop linearised about home and discretised exactly at ``dt``
    (:mod:`fsms.control.batch.linear`), ~30x faster; ``'linear-sampled'``: the linearised
    plant under the law sampled every ``dt`` and held (a digital controller, ZOH).
    ``limits`` (see :func:`batch_limits`) saturate the joint acceleration in every engine.
    ``threads``: default :func:`default_threads` (always 1 without numba).
    """
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {', '.join(ENGINES)} (got {engine!r})")
    gains = np.ascontiguousarray(np.atleast_1d(np.asarray(gains, float)))
    if np.any(~np.isfinite(gains)) or np.any(gains < 0):
        raise InputError("damping gains must be finite and >= 0")
    draw = np.zeros(gains.size, np.int64) if draw is None else \
        np.ascontiguousarray(np.asarray(draw, np.int64))
    if draw.shape != gains.shape or (draw.size and (draw.min() < 0
                                                    or draw.max() >= sys_.n_draws)):
        raise InputError("draw indices must match the gains and lie in 0..n_draws-1")
    if not (dt > 0 and duration > 0):
        raise InputError("dt and duration must be > 0")
    if int(energy_every) < 1:
        raise InputError("energy_every must be >= 1")
    threads = default_threads() if threads is None else int(threads)
    if threads < 1:
        raise InputError(f"threads must be >= 1 (got {threads})")
    if not jit.available():
        threads = 1  # Python kernels hold the GIL
    lim = batch_limits(limits)
    nsteps = int(round(duration / dt))
    n = sys_.model.n
    out = np.zeros((gains.size, len(METRICS)))
    rec = np.zeros((min(int(record), gains.size), nsteps + 1, 2 * n))
    if engine != "nonlinear":
        run_linear(sys_, gains, draw, float(dt), nsteps, int(energy_every), lim, out, rec,
                   Ranges(gains.size, threads, LANES), sampled=engine == "linear-sampled")
    else:
        run_nonlinear(sys_, gains, draw, float(dt), nsteps, int(energy_every), lim, out, rec,
                      Ranges(gains.size, threads))
    return BatchResult({k: out[:, i] for i, k in enumerate(METRICS)}, draw, gains,
                       np.arange(nsteps + 1) * dt, rec)
