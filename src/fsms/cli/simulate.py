"""``fsms simulate``: the nonlinear model in time; the scenario is
:func:`fsms.simulate.workflow.simulate_run` (its defaults are the ones stated here)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Annotated

import typer

from .options import (
    DEFAULT_RIG,
    Q0,
    Basis,
    Duration,
    Formulation,
    Json,
    Modes,
    Out,
    Params,
    Plot,
    Seed,
    TipImpulse,
    UserError,
    check_out,
    emit_json,
    given,
    load_rig,
    parse_list,
    parse_q0,
    warn,
    with_help,
)

__all__ = ["simulate_cmd"]

_S = typer.Option  # the options only `fsms simulate` has


def simulate_cmd(
        params: Params = DEFAULT_RIG,
        duration: with_help(Duration, "Simulated time, s (required).") = None,
        modes: Modes = None, basis: Basis = None, formulation: Formulation = None,
        q0: Q0 = None,
        joint: Annotated[str | None, _S(
            "--joint", help="free | locked | torque | prescribed | servo (all joints; servo: "
                            "joint 1 driven by the rig's velocity servo, --excite drives V_a; "
                            "default torque with --excite/--torque, prescribed with --motion, "
                            "else free).")] = None,
        tip_impulse: TipImpulse = None,
        tip_deflection: Annotated[float | None, _S(
            "--tip-deflection", help="Initial static tip deflection (released at t = 0), "
                                     "m.")] = None,
        base_slew: Annotated[float | None, _S(
            "--base-slew", help="Macro-manipulator slew, deg, rest to rest (quintic), "
                                "starting at t = 0.")] = None,
        slew_time: Annotated[float | None, _S(
            "--slew-time", help="Duration of the slew, s (default 1).")] = None,
        spin_up: Annotated[float | None, _S(
            "--spin-up", help="Macro-manipulator spin-up: constant angular acceleration from "
                              "rest to this slew rate, rad/s, over --spin-time, then that "
                              "rate.")] = None,
        spin_time: Annotated[float | None, _S(
            "--spin-time", help="Duration of the spin-up, s (default 1).")] = None,
        radial: Annotated[float | None, _S(
            "--radial", help="Macro-manipulator radial move, m, rest to rest (quintic), "
                             "starting at t = 0.")] = None,
        radial_time: Annotated[float | None, _S(
            "--radial-time", help="Duration of the radial move, s (default 1).")] = None,
        excite: Annotated[str | None, _S(
            "--excite", help="random | sweep: excite joint 1 (its torque, its angle with "
                             "--joint prescribed, V_a with --joint servo).")] = None,
        amplitude: Annotated[float | None, _S(
            "--amplitude", help="Excitation amplitude (rms for random): N m for a torque "
                                "(default 0.01), rad for a prescribed angle (default 0.01), "
                                "V for the servo reference (default 0.1).")] = None,
        band: Annotated[list[str] | None, _S(
            "--band", help="Excitation band f_lo,f_hi in Hz (default 0.5,50).")] = None,
        seed: with_help(Seed, "Seed of the random excitation (default 0).") = None,
        torque_csv: Annotated[Path | None, _S(
            "--torque", help="CSV of joint torques: header, t then one column per joint; "
                             "held between samples.")] = None,
        motion_csv: Annotated[Path | None, _S(
            "--motion", help="CSV of prescribed joint motion (rad, added to q0): header, t "
                             "then one column per joint; cubic spline.")] = None,
        damping: Annotated[float | None, _S(
            "--damping", help="Modal damping ratio of the beam modes (default: the "
                              "rig's).")] = None,
        method: Annotated[str | None, _S(
            "--method", help="adaptive (DOP853, default) | rk45 | rk4 (fixed step --dt, "
                             "torque held per step) | stiff (Radau) | bdf | lsoda.")] = None,
        dt: Annotated[float | None, _S(
            "--dt", help="Sample interval of the result, s (default 1e-3); for rk4 the step "
                         "and zero-order-hold period.")] = None,
        substeps: Annotated[str | None, _S(
            "--substeps", help="RK4 steps per sample, or auto (default: stable for the "
                               "highest mode).")] = None,
        rtol: Annotated[float | None, _S(
            "--rtol", help="Relative tolerance (adaptive; default 1e-8).")] = None,
        out: with_help(Out, "Result file: run.csv or run.h5 (required).") = None,
        plot: with_help(Plot, "Write a Fig. 3-4 style plot (PNG).") = None,
        as_json: Json = False) -> None:
    """Simulate the nonlinear model (eq. 8) and save every signal (CSV or HDF5).

    A failed integration keeps and saves the samples computed so far, says where it
    stopped, and exits with code 1.
    """
    check_out(out=out, plot=plot)
    t_start = time.perf_counter()
    if duration is None:
        raise UserError("--duration (-T) is required: the simulated time, s")
    if out is None:
        raise UserError("--out (-o) is required: a .csv or .h5 result file")
    if out.suffix.lower() not in (".csv", ".h5", ".hdf5"):
        raise UserError(f"--out: use a .csv, .h5 or .hdf5 file name (got {str(out)!r})")
    if excite is not None and excite not in ("random", "sweep"):
        raise UserError(f"--excite: expected random or sweep (got {excite!r})")
    band_hz = None
    if band is not None:
        try:
            band_hz = tuple(float(v) for v in parse_list(band))
        except ValueError:
            band_hz = ()
        if len(band_hz) != 2:
            raise UserError(f"--band: expected f_lo,f_hi in Hz (got {','.join(band)!r})")
    if substeps is not None and substeps != "auto":
        try:
            substeps = int(substeps)
        except ValueError:
            raise UserError(f"--substeps: expected auto or an integer (got {substeps!r})") \
                from None
    from ..model.compile import build_model  # lazy: keeps fsms --help free of SymPy/SciPy
    from ..simulate.workflow import (  # lazy: keeps fsms --help free of SymPy/SciPy
        default_joint,
        simulate_run,
    )

    rig = load_rig(params, modes, basis, formulation)
    m = build_model(rig)
    res = simulate_run(
        m, duration, joint=joint, q0=parse_q0(q0), tip_impulse=tip_impulse,
        tip_deflection=tip_deflection, torque=torque_csv, motion=motion_csv, excite=excite,
        progress=True, warn=warn,
        base_slew=None if base_slew is None else math.radians(base_slew),
        **given(slew_time=slew_time, spin_up=spin_up, spin_time=spin_time, radial=radial,
                radial_time=radial_time, amplitude=amplitude, band_hz=band_hz, seed=seed,
                damping=damping, method=method, dt=dt, substeps=substeps, rtol=rtol))
    joint_used = joint or default_joint(excite, torque_csv, motion_csv)
    res.save(out)
    if plot is not None:
        res.plot(plot, title=f"{rig.name}: {res.metadata['method']}, {joint_used} joint")
    summary = res.summary()
    summary.update({"params": rig.name, "out": str(out), "plot": str(plot) if plot else None,
                    "total_time_s": time.perf_counter() - t_start})
    if as_json:
        emit_json(summary)
    else:
        typer.echo(f"{rig.name}: {summary['samples']} samples to t = {summary['t_end']:.6g} s, "
                   f"{res.metadata['method']}, energy drift {summary['energy_drift']:.3g}, "
                   f"{summary['wall_time_s']:.3g} s; saved {out}")
    if res.status == "failed":
        typer.echo(f"error: {res.message}; partial result saved to {out}", err=True)
        raise typer.Exit(code=1)
