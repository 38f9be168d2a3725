"""The settling-time map of a macro slew over the workspace (issue 20, acceptance 4).

A grid of micro joint angles q_r (the configuration: it moves the beam's first locked mode,
1.92 -> 2.32 Hz for ``table1`` over [0, pi/2]) times move times: in every cell the same
rest-to-rest macro slew as ``fsms move`` (nonlinear model, micro joints locked), unshaped or
input-shaped on the locked modes at the cell's q_r (a :class:`~fsms.control.shaping.
ModeSchedule` over the map's angles: at the grid's own angles its spline returns the
computed modes, so a cell is exactly ``fsms move --q0 q_r`` of the same scenario).  Per cell:
the end point's settling time to ``tol``, the largest end-point error after the move and
whether the move leaves the model's validity envelope (:func:`fsms.simulate.scenarios.
move_envelope_message`; such cells are computed and marked, not refused).

Cells are independent simulations whose compiled kernels release the GIL: they run on
``threads`` local threads (default the core count), or with a ``scheduler`` address as
tasks on an existing Dask cluster (docs/decisions.md, MAP20-1).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..lti.linearization import check_q0
from ..model.compile import NumericModel, build_model
from ..params import Params
from ..simulate.engine import simulate
from ..simulate.profiles import profile
from ..simulate.scenarios import BaseMotion, move_envelope_message
from .batch.ranges import Ranges
from .move import end_point_error, settling_time
from .shaping import Shaper, schedule
from .tune import connect_scheduler

__all__ = ["MAP_SHAPERS", "MoveCell", "MoveMap", "map_chunk", "move_cell", "plot_map",
           "settling_map"]

#: ``shaper`` choices of the map (as ``fsms move --shaper``)
MAP_SHAPERS = ("none", "zv", "zvd", "zvdd", "ei")

# the simulation settings of ``fsms move`` for a locked joint (a cell must be that command's
# run: fsms.control.move, the rig without a servo; its default rate 1 kHz)
_DT = 1e-3
_RTOL = 1e-8


@dataclass(frozen=True)
class MoveCell:
    """One cell: ``settling_s`` None when not settled within the simulated time."""

    settling_s: float | None
    residual_m: float
    move_s: float  # the commanded move, profile + shaper
    outside: str | None  # why the move leaves the validity envelope, or None


def move_cell(model: NumericModel, q0, slew: float, move_time: float, *, tol: float,
              period: float, shaper: Shaper | None = None, profile_name: str = "quintic",
              settle: float = 3.0) -> MoveCell:
    """The slew of ``slew`` rad in ``move_time`` s from joint angles ``q0`` (locked), shaped
    by ``shaper`` if given, simulated for ``settle`` s after the command ends; settling to
    ``tol`` m held for ``period`` s (one period of the first locked mode)."""
    q = check_q0(model, q0)
    cmd = profile(profile_name, slew, move_time)
    t_cmd = float(cmd.breakpoints()[-1])
    if shaper is not None:
        cmd, t_cmd = shaper.shape(cmd), t_cmd + shaper.duration
    base = BaseMotion(slew=cmd)
    res = simulate(model, t_cmd + settle, q0=q, joints="locked", base=base, dt=_DT,
                   rtol=_RTOL)
    if res.status == "failed":
        raise InputError(f"the move from q_r = {q[0]:g} rad in {move_time:g} s failed: "
                         f"{res.message}")
    t = res["t"]
    err = end_point_error(model, res, q[:model.n_links])
    return MoveCell(settling_time(t, err, tol, period), float(np.max(err[t >= t_cmd])),
                    t_cmd, move_envelope_message(model, base, t_cmd, q, res))


@dataclass(frozen=True)
class MoveMap:
    """Settling times (s, NaN: not settled) on ``q_r`` (rows, rad) x ``move_times``
    (columns: the profile's duration, s)."""

    params: str
    q_r: np.ndarray
    move_times: np.ndarray
    settling_s: np.ndarray
    residual_m: np.ndarray
    move_s: np.ndarray
    outside: np.ndarray  # bool: the cell's move leaves the validity envelope
    first_mode_hz: np.ndarray  # per q_r
    scenario: dict = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float = 0.0
    workers: str = ""

    @property
    def settled(self) -> np.ndarray:
        return np.isfinite(self.settling_s)

    def to_dict(self) -> dict:
        def nan_none(a):
            return [[None if not math.isfinite(v) else float(v) for v in row] for row in a]

        return {"params": self.params, **self.scenario,
                "q_r_rad": self.q_r.tolist(), "move_time_s": self.move_times.tolist(),
                "first_mode_hz": self.first_mode_hz.tolist(),
                "settling_time_s": nan_none(self.settling_s),
                "residual_end_point_m": nan_none(self.residual_m),
                "commanded_move_s": nan_none(self.move_s),
                "outside_envelope": self.outside.tolist(),
                "cells": int(self.settling_s.size), "settled": int(self.settled.sum()),
                "wall_s": self.wall_s, "cpu_s": self.cpu_s, "workers": self.workers}


def _grid(name: str, values, lo: float, hi: float, unit: str) -> np.ndarray:
    a = np.asarray(values, float).ravel()
    if a.size < 1 or not np.all(np.isfinite(a)):
        raise InputError(f"{name}: expected finite values in {unit}")
    if a.size > 1 and np.any(np.diff(a) <= 0):
        raise InputError(f"{name}: values must increase")
    if a[0] < lo or a[-1] > hi:
        raise InputError(f"{name}: values must lie in [{lo:g}, {hi:g}] {unit} "
                         f"(got {a[0]:g} .. {a[-1]:g})")
    return a


def _cells(model: NumericModel, rows: Sequence[int], cols: Sequence[int], q_r, move_times,
           sched, opts: dict) -> list[MoveCell]:
    """The cells (rows[k], cols[k]) of the map."""
    out = []
    rest = list(sched.others)
    for i, j in zip(rows, cols):
        sh = None
        if opts["shaper"] != "none":
            sh = sched.shaper(opts["shaper"], float(q_r[i]), modes=tuple(range(
                opts["shaper_modes"])), v_tol=opts["v_tol"])
        out.append(move_cell(model, [float(q_r[i]), *rest], opts["slew"], float(move_times[j]),
                             tol=opts["tol"], period=1.0 / float(sched.f_hz[i, 0]), shaper=sh,
                             profile_name=opts["profile_name"], settle=opts["settle"]))
    return out


def map_chunk(params: Params, rows, cols, q_r, move_times, opts: dict) -> list[MoveCell]:
    """One chunk of cells on a Dask worker (the model is built, or loaded from the cache,
    there)."""
    model = build_model(params)
    sched = schedule(model, q_r, n_modes=max(1, opts["shaper_modes"]))
    return _cells(model, rows, cols, q_r, move_times, sched, opts)


def settling_map(model: NumericModel, q_r=None, move_times=None, *, slew: float = math.pi / 2,
                 profile_name: str = "quintic", shaper: str = "none", shaper_modes: int = 1,
                 v_tol: float = 0.05, tol: float = 1e-3, settle: float = 3.0,
                 threads: int | None = None, scheduler: str | None = None, client=None,
                 progress: Callable[[int, int], None] | None = None) -> MoveMap:
    """The settling-time map (see the module's docstring).

    ``q_r``: micro joint-1 angles, rad (default 20 in [0, pi/2]); ``move_times``: profile
    durations, s (default 20 in [0.3, 3]); ``slew`` rad; ``tol`` m; ``settle``: simulated
    time after the command, s; ``threads``: local threads (default the core count);
    ``scheduler`` (an address) or ``client`` (a ``dask.distributed.Client``): run chunks of
    cells as tasks there instead.
    """
    if not model.has_base_motion:
        raise InputError("the move map needs a rig with macro motion (formulation 'full')")
    if shaper not in MAP_SHAPERS:
        raise InputError(f"shaper: expected one of {', '.join(MAP_SHAPERS)} (got {shaper!r})")
    if int(shaper_modes) < 1:
        raise InputError(f"shaper_modes must be >= 1 (got {shaper_modes})")
    for name, v in (("tol", tol), ("settle", settle), ("slew", abs(slew))):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise InputError(f"{name} must be > 0 (got {v!r})")
    qg = _grid("q_r", np.linspace(0.0, math.pi / 2, 20) if q_r is None else q_r,
               -2 * math.pi, 2 * math.pi, "rad")
    tg = _grid("move_times", np.linspace(0.3, 3.0, 20) if move_times is None else move_times,
               1e-3, 1e3, "s")
    n_threads = (os.cpu_count() or 1) if threads is None else int(threads)
    if n_threads < 1:
        raise InputError(f"threads must be >= 1 (got {threads})")
    opts = {"slew": float(slew), "profile_name": profile_name, "shaper": shaper,
            "shaper_modes": int(shaper_modes), "v_tol": float(v_tol), "tol": float(tol),
            "settle": float(settle)}
    profile(profile_name, slew, float(tg[0]))  # a bad profile name fails here, once
    # the modes per angle: the shaper's schedule and each row's settling hold; a
    # single angle is scheduled on a tiny interval around it (a schedule needs two)
    sched_q = qg if qg.size > 1 else np.array([qg[0], qg[0] + 1e-9])
    sched = schedule(model, sched_q, n_modes=max(1, int(shaper_modes)))
    nq, nt = qg.size, tg.size
    rows, cols = np.divmod(np.arange(nq * nt), nt)
    cells: list[MoveCell | None] = [None] * (nq * nt)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    done, lock = [0], threading.Lock()

    def record(a: int, b: int, result: list[MoveCell]) -> None:
        with lock:
            cells[a:b] = result
            done[0] += b - a
            if progress:
                progress(done[0], nq * nt)

    own_client = None
    if scheduler is not None and client is None:
        own_client = client = connect_scheduler(scheduler)
    try:
        if client is not None:
            workers = f"dask scheduler {client.scheduler.address}"
            _on_dask(client, model.params, rows, cols, qg, tg, opts, record)
        else:
            workers = f"{n_threads} thread{'s' if n_threads > 1 else ''}"
            # the first cell alone: it loads (or compiles) the kernels once, not per thread
            record(0, 1, _cells(model, rows[:1], cols[:1], qg, tg, sched, opts))
            Ranges(nq * nt - 1, n_threads).run(lambda a, b: record(
                a + 1, b + 1, _cells(model, rows[a + 1:b + 1], cols[a + 1:b + 1], qg, tg,
                                     sched, opts)))
    finally:
        if own_client is not None:
            own_client.close()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0

    def grid(fn) -> np.ndarray:
        return np.array([fn(c) for c in cells], float).reshape(nq, nt)

    return MoveMap(
        params=model.params.name, q_r=qg, move_times=tg,
        settling_s=grid(lambda c: math.nan if c.settling_s is None else c.settling_s),
        residual_m=grid(lambda c: c.residual_m), move_s=grid(lambda c: c.move_s),
        outside=np.array([c.outside is not None for c in cells]).reshape(nq, nt),
        first_mode_hz=sched.f_hz[:nq, 0].copy(),
        scenario={"slew_deg": math.degrees(slew), "profile": profile_name, "shaper": shaper,
                  "shaper_modes": int(shaper_modes), "tol_m": float(tol),
                  "settle_s": float(settle), "joints": "locked"},
        wall_s=wall, cpu_s=cpu, workers=workers)


def _on_dask(client, params: Params, rows, cols, qg, tg, opts, record) -> None:
    from dask.distributed import as_completed  # lazy: optional dependency, only with Dask

    step = max(1, rows.size // (4 * max(1, len(client.scheduler_info().get("workers", {})))))
    futs = {client.submit(map_chunk, params, rows[a:a + step], cols[a:a + step], qg, tg,
                          opts, pure=False): a for a in range(0, rows.size, step)}
    for fut in as_completed(list(futs)):
        a = futs[fut]
        res = fut.result()
        record(a, a + len(res), res)


def plot_map(path, result: MoveMap) -> None:
    """A heat map of settling time over q_r (deg) x move time (s); cells that never settle
    hatched grey, cells outside the validity envelope dotted."""
    from .._figures import subplots  # lazy: plotting only when asked

    fig, ax = subplots(figsize=(7, 4.6), constrained_layout=True)
    t, q = result.move_times, np.degrees(result.q_r)

    def edges(c):
        if c.size == 1:
            return np.array([c[0] - 0.5, c[0] + 0.5])
        mid = 0.5 * (c[1:] + c[:-1])
        return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])

    te, qe = edges(t), edges(q)
    ax.pcolormesh(te, qe, np.where(result.settled, 0, 1), cmap="Greys", vmin=0, vmax=3,
                  shading="flat")
    mesh = ax.pcolormesh(te, qe, np.ma.masked_invalid(result.settling_s), cmap="viridis",
                         shading="flat")
    fig.colorbar(mesh, ax=ax, label=f"settling time to {result.scenario['tol_m'] * 1e3:g} "
                                    "mm (s)")
    tt, qq = np.meshgrid(t, q)
    ns = ~result.settled
    if ns.any():
        ax.plot(tt[ns], qq[ns], "x", color="0.25", ms=5, label="not settled")
    if result.outside.any():
        ax.plot(tt[result.outside], qq[result.outside], ".", color="red", ms=4,
                label="outside validity envelope")
    if ns.any() or result.outside.any():
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    ax.set_xlabel("move time (s)")
    ax.set_ylabel("micro joint q_r (deg)")
    sc = result.scenario
    ax.set_title(f"{result.params}: {sc['slew_deg']:g} deg {sc['profile']} slew, shaper "
                 f"{sc['shaper']}")
    fig.savefig(path, dpi=120)
