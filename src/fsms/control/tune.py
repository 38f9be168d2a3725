"""Gain tuning of the coupling-momentum law over Monte-Carlo parameter draws.

Every candidate gain runs on every plant draw (the rig's parameters perturbed by
``--uncertainty``) with the batch simulator of :mod:`fsms.control.batch`; the law is always
designed on the nominal rig (the controller does not know the draw).  ``engine`` picks the
batch engine: ``linear`` (default: the closed loop linearised about home and discretised
exactly, ~40x faster), ``nonlinear`` (the model's equations at every RK4 stage) or
``linear-sampled`` (the law sampled and held, a digital controller); ``limits`` saturate
the joint (rate, acceleration, torque) in every engine.  Per gain the draws are summarised
-- median and worst damping ratio, the ``robust_percentile`` percentile (the score), worst
peaks of joint travel, rate, acceleration and torque, the largest saturated fraction --
and the best feasible gain (all ``constraints`` met by the worst draw) is reported.

The batch is cut into chunks; chunks run on the local cores (``workers`` threads, default
numba's thread count) or, with a scheduler address, as tasks on an existing Dask cluster.
Without numba (not installed, or ``FSMS_JIT=0``) the engines run as Python: the same
numbers, some hundred times slower.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._figures import subplots
from ..errors import InputError
from ..model.compile import build_model
from ..params import Params
from .batch import (
    ENGINES,
    LIMITS,
    METRICS,
    BatchSystems,
    batch_limits,
    batch_systems,
    perturbed,
    simulate_batch,
)
from .batch.engine import default_threads
from .run import closed_loop, mode_energy, mode_zeta
from .workflow import GAIN_LAWS, make_controller

__all__ = ["ENGINES_TUNE", "batch_obstacle", "closed_loop_metrics", "connect_scheduler",
           "parse_constraints", "parse_grid", "parse_limits", "parse_uncertainty",
           "run_closed_chunk", "tune"]

#: engines of :func:`tune`: ``auto`` (the linear batch engine where it applies, else
#: ``closed-loop``), the batch engines (1-link rigs, the coupling law in acceleration form
#: on the true state), and ``closed-loop``: one :func:`fsms.control.run.closed_loop` run per
#: system, exactly as ``fsms control`` runs the law (any rig, any gain law, its estimator);
#: slower (the controller is called from Python every sample), the same damping metric
ENGINES_TUNE = ("auto", *ENGINES, "closed-loop")

#: metrics a constraint can bound (on the worst draw)
CONSTRAINED = METRICS[:6] + ("saturated_fraction",)

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_grid(text: str) -> np.ndarray:
    """``gain=0:200:11`` (start:stop:count, inclusive) or ``gain=1,5,20`` -> gains."""
    m = re.fullmatch(r"\s*gain\s*=\s*(.+)", text or "")
    if m is None:
        raise InputError(f"--grid: cannot read {text!r} (use gain=START:STOP:COUNT or "
                         "gain=G1,G2,..)")
    body = m.group(1).strip()
    try:
        if ":" in body:
            a, b, n = body.split(":")
            if int(n) < 1:
                raise InputError
            g = np.linspace(float(a), float(b), int(n))
        else:
            g = np.array([float(v) for v in body.split(",")])
    except ValueError:
        raise InputError(f"--grid: cannot read {text!r} (use gain=START:STOP:COUNT)") from None
    _check_gains(g)
    return g


def _check_gains(g: np.ndarray) -> None:
    if g.size == 0 or not np.all(np.isfinite(g)):
        raise InputError("gains must be finite numbers")
    if np.any(g < 0):
        raise InputError(f"gains must be >= 0 (got {float(g.min()):g})")


def parse_uncertainty(text: str | None) -> list[tuple[str, float, str]]:
    """``beam.E=15%,links.0.mass=10%:normal`` -> [(path, relative size, distribution)].

    Uniform draws lie in [1 - s, 1 + s]; normal draws have standard deviation s (clipped
    at 3 s)."""
    if not text:
        return []
    out = []
    for item in text.split(","):
        m = re.fullmatch(rf"\s*([\w.]+)\s*=\s*({_NUM})\s*(%?)\s*(?::\s*(uniform|normal))?\s*",
                         item)
        if m is None:
            raise InputError(f"--uncertainty: cannot read {item!r} (use e.g. beam.E=15% or "
                             "links.0.mass=10%:normal)")
        s = float(m.group(2)) / (100.0 if m.group(3) else 1.0)
        if not (0 <= s < 1):
            raise InputError(f"--uncertainty: {m.group(1)} must be 0..<100% (got {item!r})")
        out.append((m.group(1), s, m.group(4) or "uniform"))
    return out


def parse_constraints(text: str | None) -> list[tuple[str, str, float]]:
    """``peak_joint_rad<=0.2,peak_torque<=0.5`` -> [(metric, op, bound)] on the worst draw."""
    if not text:
        return []
    out = []
    for item in text.split(","):
        m = re.fullmatch(rf"\s*(\w+)\s*(<=|>=)\s*({_NUM})\s*", item)
        if m is None or m.group(1) not in CONSTRAINED:
            raise InputError(f"--constraints: cannot read {item!r} (use e.g. "
                             f"peak_joint_rad<=0.2; metrics: {', '.join(CONSTRAINED)})")
        out.append((m.group(1), m.group(2), float(m.group(3))))
    return out


def parse_limits(text: str | None) -> dict[str, float]:
    """``rate=3,accel=200,torque=0.5`` (rad/s, rad/s^2, N m) -> joint limits."""
    if not text:
        return {}
    out = {}
    for item in text.split(","):
        m = re.fullmatch(rf"\s*(\w+)\s*=\s*({_NUM})\s*", item)
        if m is None or m.group(1) not in LIMITS:
            raise InputError(f"--limits: cannot read {item!r} (use e.g. rate=3,accel=200,"
                             f"torque=0.5; limits: {', '.join(LIMITS)})")
        out[m.group(1)] = float(m.group(2))
    try:
        batch_limits(out)
    except ValueError as exc:
        raise InputError(f"--limits: {exc}") from None
    return out


def draws(params: Params, spec: list[tuple[str, float, str]], n: int,
          seed: int = 0) -> list[Params]:
    """``n`` perturbed copies of ``params`` (the first is the nominal rig)."""
    rng = np.random.default_rng(seed)
    out = [params]
    for _ in range(max(n, 1) - 1):
        p = params
        for path, s, dist in spec:
            f = 1.0 + (rng.uniform(-s, s) if dist == "uniform"
                       else float(np.clip(rng.normal(0.0, s), -3 * s, 3 * s)))
            p = perturbed(p, path, max(f, 1e-6))
        out.append(p)
    if spec:  # check the paths once even when n == 1
        for path, _, _ in spec:
            perturbed(params, path, 1.0)
    return out


# ------------------------------------------------------------------ execution

_WORKER_SYSTEMS: dict[int, Any] = {}


def _arrays(s: BatchSystems) -> dict[str, Any]:
    return {k: getattr(s, k) for k in ("p_plant", "p_design", "K", "D", "B", "phi_design",
                                       "lam", "phi_plant", "omega1", "x0", "q_home",
                                       "k_home", "M_plant", "M_design")}


def run_chunk(design: Params, arrays: dict[str, Any], gains: np.ndarray, draw: np.ndarray,
              duration: float, dt: float, engine: str = "nonlinear", limits=None) -> np.ndarray:
    """One chunk of systems (a Dask task): metrics as a (len(gains), len(METRICS)) array."""
    model = build_model(design)
    sys_ = BatchSystems(model, **arrays)
    res = simulate_batch(sys_, gains, draw, duration=duration, dt=dt, engine=engine,
                         limits=limits)
    return np.column_stack([res.metrics[k] for k in METRICS])


def connect_scheduler(address: str, timeout: float = 3.0):
    """A ``dask.distributed.Client`` of the scheduler at ``address`` (one-line errors)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask[distributed] (pip install fsms[distributed])") \
            from None
    if not re.fullmatch(r"(tcp://|tls://|inproc://)?[\w.\-]+(:\d+)?(/[\w\-/]*)?", address):
        raise InputError(f"cannot reach scheduler {address} (not an address)")
    try:
        return Client(address, timeout=timeout)
    except Exception:  # noqa: BLE001 - OSError, TimeoutError, ValueError from comm
        raise InputError(f"cannot reach scheduler {address}") from None


def batch_obstacle(design, law: str, q_home) -> str | None:
    """Why the batch engines cannot run ``law`` on ``design`` (None when they can)."""
    if law != "coupling":
        return f"the batch engines run the coupling law only (law {law!r})"
    if design.n_links != 1:
        return f"the batch engines run 1-link rigs ({design.n_links} links)"
    if np.size(q_home) != 1:
        return "the batch engines take one home angle"
    if np.any(np.asarray(design.B)[1:, 0] != 0.0):
        return (f"the batch engines drive the beam through the joint's acceleration only, "
                f"and formulation '{design.params.model.formulation}' has joint torque "
                "acting on the beam directly (B_f != 0)")
    return None


def closed_loop_metrics(plant, run, q_home) -> np.ndarray:
    """The batch engines' :data:`METRICS` of one closed-loop run (``fsms control``'s
    :func:`~fsms.control.run.closed_loop`), the damping by the same energy fit."""
    sim, nl = run.sim, plant.n_links
    qh = np.resize(np.asarray(q_home, float), nl)
    out = dict.fromkeys(METRICS, 0.0)
    ok = sim.status != "failed" and sim.t.size > 1 and bool(
        np.all(np.isfinite(sim.q)) and np.all(np.isfinite(sim.qd)))
    if not ok:
        out.update(zeta=math.nan, energy_ratio=math.inf, peak_joint_rad=math.inf,
                   peak_joint_rate=math.inf, peak_accel=math.inf, peak_torque=math.inf)
        return np.array([out[k] for k in METRICS])
    e, _ = mode_energy(plant, sim.q[[0, -1]], sim.qd[[0, -1]], q_home=qh)
    cmd = next(iter(run.commands.values()), np.zeros(0))
    limit = plant.params.servo.voltage_limit if (plant.params.servo is not None and
                                                 "Va" in run.commands) else math.inf
    out.update(zeta=mode_zeta(plant, sim.t, sim.q, sim.qd, q_home=qh),
               energy_ratio=float(e[-1] / e[0]) if e[0] > 0 else math.inf,
               peak_joint_rad=float(np.max(np.abs(sim.q[:, :nl] - qh))),
               peak_joint_rate=float(np.max(np.abs(sim.qd[:, :nl]))),
               peak_accel=float(np.max(np.abs(sim.qdd[:, :nl]))),
               peak_torque=float(np.max(np.abs(sim.u))) if sim.u.size else 0.0,
               finite=1.0,
               saturated_fraction=float(np.mean(np.abs(cmd) >= limit * (1 - 1e-9)))
               if math.isfinite(limit) and cmd.size else 0.0)
    return np.array([out[k] for k in METRICS])


def run_closed_chunk(design: Params, plants: list[Params], gains: np.ndarray,
                     draw: np.ndarray, duration: float, dt: float, law: str = "coupling",
                     q_home=0.0, tip_impulse: float = 0.005, estimator: str | None = None,
                     progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """Systems (``gains[b]`` on plant draw ``draw[b]``) by the closed-loop engine (a Dask
    task, or the local loop): metrics as a (len(gains), len(METRICS)) array."""
    model = build_model(design)
    models: dict[int, Any] = {}
    # one angle for every joint, as fsms control reads a short --q0
    qh = [float(v) for v in np.resize(np.asarray(q_home, float), model.n_links)]
    out = np.zeros((len(gains), len(METRICS)))
    for b, (g, d) in enumerate(zip(gains, draw)):
        d = int(d)
        if d not in models:
            models[d] = model if plants[d] is design else model.with_params(plants[d])
        ctrl = make_controller(law, model, dt, gain=float(g), q0=qh, estimator=estimator)
        with np.errstate(all="ignore"):  # a blow-up is scored (not stable), not raised
            run = closed_loop(models[d], ctrl, duration, q0=qh, tip_impulse=tip_impulse)
        out[b] = closed_loop_metrics(models[d], run, qh)
        if progress:
            progress(b + 1, len(gains))
    return out


def tune(params: Params, *, gains, n_draws: int = 1, uncertainty: str | None = None,
         constraints: str | None = None, duration: float = 10.0, rate: float = 1000.0,
         tip_impulse: float = 0.005, robust_percentile: float = 10.0, seed: int = 0,
         engine: str = "auto", limits: str | dict | None = None,
         q_home=0.0, law: str = "coupling", estimator: str | None = None,
         workers: int | None = None, scheduler: str | None = None, client=None,
         chunk: int = 2048, out: Path | None = None, plot: Path | None = None,
         progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Evaluate every gain on every draw; the table per gain and the best gain.

    ``law``: one of the gain laws (coupling, velocity, rns), designed on the nominal rig at
    each gain; ``engine='auto'`` runs the linear batch engine where it applies (the coupling
    law on a 1-link rig whose joint drives the beam through its acceleration) and the
    closed-loop engine otherwise (``engine_note`` says why); ``estimator`` is the
    closed-loop engine's (as ``fsms control --estimator``)."""
    gains = np.atleast_1d(np.asarray(gains, float))
    _check_gains(gains)
    if not (rate > 0 and math.isfinite(rate)):
        raise InputError(f"--rate must be > 0 (got {rate})")
    if not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"--duration must be > 0 (got {duration})")
    if n_draws < 1:
        raise InputError(f"number of draws must be >= 1 (got {n_draws})")
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be >= 1 (got {workers})")
    if engine not in ENGINES_TUNE:
        raise InputError(f"--engine must be one of {', '.join(ENGINES_TUNE)} "
                         f"(got {engine!r})")
    if law not in GAIN_LAWS:
        raise InputError(f"--law: fsms tune tunes the gain laws {', '.join(GAIN_LAWS)} "
                         f"(got {law!r})")
    lims = parse_limits(limits) if isinstance(limits, str) or limits is None else \
        dict(limits)
    batch_limits(lims)
    spec = parse_uncertainty(uncertainty)
    cons = parse_constraints(constraints)
    if n_draws > 1 and not spec:
        n_draws = 1  # no uncertainty: every draw would be the nominal rig
    plants = draws(params, spec, n_draws, seed)
    design = build_model(params)
    qh = np.atleast_1d(np.asarray(q_home, float))
    if not np.all(np.isfinite(qh)):
        raise InputError(f"--q0 must be finite (got {q_home})")
    if qh.size not in (1, design.n_links):
        raise InputError(f"--q0: give one angle or {design.n_links} (got {qh.size})")
    obstacle = batch_obstacle(design, law, qh)
    note = ""
    if engine == "auto":
        engine = "linear" if obstacle is None else "closed-loop"
        note = obstacle or ""
    elif engine != "closed-loop" and obstacle is not None:
        raise InputError(f"--engine {engine}: {obstacle}; use --engine closed-loop (or auto)")
    if engine == "closed-loop" and lims:
        raise InputError("--limits: the closed-loop engine runs the law as fsms control "
                         "does (no joint limits); use a batch engine")
    if engine != "closed-loop" and estimator not in (None, "ideal"):
        raise InputError(f"--estimator {estimator}: the batch engines run the law on the "
                         "true state; use --engine closed-loop")
    ng, nd = gains.size, len(plants)
    g_all = np.repeat(gains, nd)
    d_all = np.tile(np.arange(nd, dtype=np.int64), ng)
    dt = 1.0 / rate
    results = np.zeros((g_all.size, len(METRICS)))
    own_client = None
    if scheduler is not None and client is None:
        own_client = client = connect_scheduler(scheduler)
    try:
        if engine == "closed-loop":
            _tune_closed(params, plants, g_all, d_all, duration, dt, law, qh, tip_impulse,
                         estimator, client, results, progress)
        else:
            sys_ = batch_systems(design, plants, tip_impulse=tip_impulse,
                                 q_home=float(qh[0]))
            _tune_batch(params, sys_, g_all, d_all, duration, dt, engine, lims, workers,
                        chunk, client, results, progress)
    finally:
        if own_client is not None:
            own_client.close()
    table = _summarise(gains, results.reshape(ng, nd, len(METRICS)), cons, robust_percentile)
    feas = [i for i, r in enumerate(table) if r["feasible"]]
    i_best = max(feas, key=lambda i: table[i]["score"]) if feas else None
    if out is not None:
        _write_csv(out, table)
    if plot is not None:
        _plot(plot, table, params.name)
    # plain data: unstable gains' infinities become None (JSON has no inf)
    table = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
              for k, v in row.items()} for row in table]
    best = table[i_best] if i_best is not None else None
    return {"params": params.name, "n_gains": ng, "n_draws": nd,
            "systems": int(g_all.size), "simulated_s": float(g_all.size * duration),
            "engine": engine, "engine_note": note, "law": law,
            "q_home": float(qh[0]) if qh.size == 1 else qh.tolist(),
            "limits": {k: (float(v) if math.isfinite(v) else None) for k, v in lims.items()},
            "uncertainty": uncertainty or "", "constraints": constraints or "",
            "best": best, "table": table, "out": str(out) if out else None,
            "plot": str(plot) if plot else None}


def _tune_batch(params, sys_, g_all, d_all, duration, dt, engine, lims, workers, chunk,
                client, results, progress) -> None:
    bounds = list(range(0, g_all.size, max(int(chunk), 1))) + [g_all.size]
    pieces = list(zip(bounds[:-1], bounds[1:]))
    if client is not None:
        arrays = _arrays(sys_)
        [a_f] = client.scatter([arrays], broadcast=True)
        futs = {client.submit(run_chunk, params, a_f, g_all[a:b], d_all[a:b], duration,
                              dt, engine, lims, pure=False): (a, b) for a, b in pieces}
        from dask.distributed import as_completed

        for k, fut in enumerate(as_completed(list(futs)), 1):
            a, b = futs[fut]
            results[a:b] = fut.result()
            if progress:
                progress(k, len(pieces))
        return
    threads = default_threads() if not workers else int(workers)
    for k, (a, b) in enumerate(pieces, 1):
        res = simulate_batch(sys_, g_all[a:b], d_all[a:b], duration=duration, dt=dt,
                             engine=engine, limits=lims, threads=threads)
        results[a:b] = np.column_stack([res.metrics[m] for m in METRICS])
        if progress:
            progress(k, len(pieces))


def _tune_closed(params, plants, g_all, d_all, duration, dt, law, qh, tip_impulse,
                 estimator, client, results, progress) -> None:
    """The closed-loop engine: one task per system on a Dask cluster, else one by one."""
    if client is None:
        results[:] = run_closed_chunk(params, plants, g_all, d_all, duration, dt, law, qh,
                                      tip_impulse, estimator, progress)
        return
    [p_f] = client.scatter([plants], broadcast=True)
    futs = {client.submit(run_closed_chunk, params, p_f, g_all[b:b + 1], d_all[b:b + 1],
                          duration, dt, law, qh, tip_impulse, estimator, pure=False): b
            for b in range(g_all.size)}
    from dask.distributed import as_completed

    for k, fut in enumerate(as_completed(list(futs)), 1):
        results[futs[fut]] = fut.result()[0]
        if progress:
            progress(k, len(futs))


def _summarise(gains, r, cons, pct) -> list[dict[str, Any]]:
    idx = {k: i for i, k in enumerate(METRICS)}
    rows = []
    for i, g in enumerate(gains):
        m = r[i]
        z = m[:, idx["zeta"]]
        finite = bool(np.all(m[:, idx["finite"]] > 0))
        zz = np.where(np.isfinite(z), z, -np.inf)
        row = {"gain": float(g), "zeta_median": float(np.median(zz)),
               "zeta_worst": float(np.min(zz)), f"zeta_p{pct:g}": float(np.percentile(zz, pct))
               if np.all(np.isfinite(zz)) else -math.inf,
               "energy_ratio_worst": float(np.nanmax(m[:, idx["energy_ratio"]]))
               if finite else math.inf}
        for k in ("peak_joint_rad", "peak_joint_rate", "peak_accel", "peak_torque",
                  "saturated_fraction"):
            row[k] = float(np.max(m[:, idx[k]]))
        ok = finite
        for name, op, bound in cons:
            v = row[name] if name != "zeta" else row["zeta_worst"]
            if name == "energy_ratio":
                v = row["energy_ratio_worst"]
            ok = ok and (v <= bound if op == "<=" else v >= bound)
        row["stable"] = finite
        row["feasible"] = bool(ok)
        row["score"] = row[f"zeta_p{pct:g}"] if finite else -math.inf
        rows.append(row)
    return rows


def _write_csv(path: Path, table) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        for row in table:
            w.writerow(row)


def _plot(path: Path, table, name: str) -> None:
    g = [r["gain"] for r in table]
    fig, ax = subplots(figsize=(6, 3.5))
    ax.plot(g, [r["zeta_median"] for r in table], "o-", label="median over draws")
    ax.plot(g, [r["zeta_worst"] for r in table], "s--", label="worst draw")
    ax.set_xlabel("gain g [1/s]")
    ax.set_ylabel("damping ratio of mode 1 [-]")
    ax.set_title(f"gain tuning on {name}")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
