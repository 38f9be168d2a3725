"""Command-line interface: a thin typer shell over the public API.

Every command parses its options, calls one public function, and prints a table (or JSON with
``--json``).  Bad input of any kind ends with one line on stderr and exit code 2.
"""

from __future__ import annotations

import ast
import json
import math
import operator
import sys
from pathlib import Path
from typing import Any

import typer

try:  # recent typer vendors its own copy of click
    from typer._click import exceptions as _cx
except ImportError:  # pragma: no cover - older typer uses click itself
    from click import exceptions as _cx

from . import __version__
from .errors import InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="fsms: flexible-structure-mounted manipulator systems. SI units, "
                       "radians; frequencies printed in Hz.")


class UserError(InputError):
    """A problem with what the user asked for; reported in one line, exit code 2."""


# ------------------------------------------------------------------ shared option helpers

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.USub: operator.neg, ast.UAdd: operator.pos}


def _eval_angle(text: str) -> float:
    """A number or a tiny arithmetic expression with ``pi`` (e.g. ``pi/3``), in radians."""

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.operand))
        raise ValueError
    try:
        value = ev(ast.parse(text.strip(), mode="eval"))
    except (SyntaxError, ValueError, ZeroDivisionError):
        raise UserError(f"--q0: cannot read {text!r} as an angle in rad (e.g. 0.5 or pi/3)") \
            from None
    if not math.isfinite(value):
        raise UserError(f"--q0: angle must be finite (got {text!r})")
    return value


def parse_q0(values: list[str] | None) -> list[float] | None:
    if not values:
        return None
    out: list[float] = []
    for v in values:
        out += [_eval_angle(part) for part in v.split(",") if part.strip()]
    return out


def load_rig(params: str, modes: int | None = None, basis: str | None = None,
             formulation: str | None = None):
    """Load ``--params`` and apply the [model] overrides given on the command line."""
    from .params import load_params

    p = load_params(params)
    return p.with_model(modes=modes, basis=basis, formulation=formulation)


def emit_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, allow_nan=False))


PARAMS_HELP = "Preset name (see `fsms params`) or path to a rig TOML file."
MODES_HELP = "Number of assumed beam modes, 1..12 (default: the file's [model].modes)."
BASIS_HELP = "Admissible functions: polynomial | clamped-free | junkins (paper eq. 3)."
FORM_HELP = "full (exact planar kinematics) | paper (eqs. 2, 6-9 as printed) | lumped."
Q0_HELP = ("Joint angle(s) in rad of the configuration to evaluate/linearize about; repeat or "
           "separate by commas for several links; 'pi/3' is accepted. Default 0.")

ParamsOpt = typer.Option("table1", "--params", "-p", help=PARAMS_HELP)
ModesOpt = typer.Option(None, "--modes", "-n", help=MODES_HELP)
BasisOpt = typer.Option(None, "--basis", help=BASIS_HELP)
FormOpt = typer.Option(None, "--formulation", help=FORM_HELP)
Q0Opt = typer.Option(None, "--q0", help=Q0_HELP)
JsonOpt = typer.Option(False, "--json", help="Print machine-readable JSON.")


# ------------------------------------------------------------------ commands


@app.command()
def model(params: str = ParamsOpt, modes: int = ModesOpt, basis: str = BasisOpt,
          formulation: str = FormOpt, q0: list[str] = Q0Opt,
          latex: bool = typer.Option(False, "--latex", help="Print the symbolic equations "
                                     "(paper eq. 8 form) as LaTeX."),
          as_json: bool = JsonOpt) -> None:
    """Equations of motion: M(q), K, B (and D) at q0; eq. 9 coefficients for 1 link/1 mode.

    Units: M in kg, kg m, kg m^2 by row/column (rad and m coordinates), K in N/m, B in 1 (joint
    rows) and 1/m (modal rows of the paper formulation).
    """
    from .model.summary import model_summary

    rig = load_rig(params, modes, basis, formulation)
    summary = model_summary(rig, parse_q0(q0))
    if latex:
        typer.echo(summary["latex"])
        return
    summary.pop("latex")
    if as_json:
        emit_json(summary)
        return
    from .report.demo import print_model_summary

    print_model_summary(summary)


@app.command("modes")
def modes_cmd(params: str = ParamsOpt, modes: int = ModesOpt, basis: str = BasisOpt,
              formulation: str = FormOpt, q0: list[str] = Q0Opt,
              joint: str = typer.Option("free", "--joint", help="free | locked: the micro "
                                        "joints' condition for the linear modes."),
              spin: float = typer.Option(0.0, "--spin", help="Constant macro slew rate, rad/s:"
                                         " modes about the steady state in the turning frame "
                                         "(joints held at q0; formulation full)."),
              as_json: bool = JsonOpt) -> None:
    """Natural frequencies (Hz) and damping ratios about q0; rigid-body modes dropped.

    With --spin: frequencies seen in the frame turning with the slew; a negative damping
    ratio means the steady state is unstable.
    """
    from . import build_model
    from . import modes as modal
    from .simulate.scenarios import spin_warning

    rig = load_rig(params, modes, basis, formulation)
    m = build_model(rig)
    res = modal(m, parse_q0(q0), joint, spin=spin)
    if spin:
        _warn_envelope(spin_warning(m, parse_q0(q0), spin))
    data = {"params": rig.name, "formulation": m.spec.formulation, "basis": m.spec.basis,
            "modes": m.n_modes, "joints": joint, "q0": parse_q0(q0) or [0.0] * m.n_links,
            "spin": spin, "frequencies_hz": res.frequencies_hz.tolist(),
            "damping_ratios": res.damping_ratios.tolist()}
    if as_json:
        emit_json(data)
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{rig.name}: {m.spec.formulation}, {m.spec.basis} basis, N = {m.n_modes},"
                    f" joints {joint}, q0 = {data['q0']}"
                    + (f", spin {spin:g} rad/s" if spin else ""))
    t.add_column("mode", justify="right")
    t.add_column("f [Hz]", justify="right")
    t.add_column("zeta", justify="right")
    for k, (f, z) in enumerate(zip(data["frequencies_hz"], data["damping_ratios"]), 1):
        t.add_row(str(k), f"{f:.6g}", f"{z:.4g}")
    Console().print(t)


@app.command("params")
def params_cmd(name: str = typer.Argument(None, help="Preset name or TOML path to print as a "
                                          "complete, commented TOML file.")) -> None:
    """List the presets, or print one as a TOML file to copy and edit."""
    from .params import list_presets, load_params, to_toml

    if name is None:
        for preset, desc in list_presets().items():
            typer.echo(f"{preset:12s} {desc}")
        return
    typer.echo(to_toml(load_params(name)))


@app.command()
def demo(out: Path = typer.Option(Path("fsms-demo.png"), "--out", "-o",
                                  help="Where to write the mode-shape plot (PNG)."),
         as_json: bool = JsonOpt) -> None:
    """Derive the paper's model, print its equations and modes, and plot mode shapes."""
    from .report.demo import run_demo

    data = run_demo(out, quiet=as_json)
    if as_json:
        emit_json(data)


_TF_INPUTS = {"Va": "Va", "torque": "torque", "base": "base_slew", "base-slew": "base_slew",
              "base-radial": "base_radial"}


@app.command()
def tf(params: str = typer.Option("unitau", "--params", "-p", help=PARAMS_HELP),
       input: str = typer.Option("Va", "--input", "-i", help="Va (servo reference, V) | torque "
                                 "(joint 1, N m) | base (slew accel., rad/s^2) | base-radial "
                                 "(m/s^2)."),
       output: str = typer.Option("strain", "--output", "-o", help="pot | acc | gauge (sensor "
                                  "voltages, V) | strain (-) | tip (m) | tip_acceleration "
                                  "(m/s^2) | q_r1 (rad) | torque (N m)."),
       q0: list[str] = Q0Opt, modes: int = ModesOpt,
       bode: Path = typer.Option(None, "--bode", help="Write a Bode plot (PNG)."),
       pzmap: Path = typer.Option(None, "--pzmap", help="Write a pole-zero map (PNG)."),
       symbolic: bool = typer.Option(False, "--symbolic", help="Print the symbolic eqs. "
                                     "13-14 coefficients (1 link, 1 mode) as LaTeX."),
       spin: float = typer.Option(0.0, "--spin", help="Constant macro slew rate, rad/s: "
                                  "about the steady state in the turning frame (joints held "
                                  "at q0; formulation full)."),
       as_json: bool = JsonOpt) -> None:
    """Transfer function of servo + mechanism + sensors about q0: H(s) = k prod(s-z)/prod(s-p).

    s in rad/s; modes printed in Hz.
    """
    from . import build_model
    from .linear import transfer_function

    if input not in _TF_INPUTS:
        raise UserError(f"--input: unknown input {input!r}; expected one of "
                        f"{', '.join(_TF_INPUTS)}")
    rig = load_rig(params, modes)
    if symbolic:
        from .model.transfer import servo_transfer

        typer.echo(servo_transfer().latex())
        return
    m = build_model(rig)
    h = transfer_function(m, _TF_INPUTS[input], output, parse_q0(q0), spin=spin)
    if spin:
        from .simulate.scenarios import spin_warning

        _warn_envelope(spin_warning(m, parse_q0(q0), spin))
    data = {"params": rig.name, "input": input, "output": output, "spin": spin,
            "poles": [[float(p.real), float(p.imag)] for p in h.poles],
            "zeros": [[float(z.real), float(z.imag)] for z in h.zeros],
            "gain": h.gain, "delay": h.delay, "modes": h.modes()}
    try:
        if bode:
            from .report.plots import bode_plot

            bode_plot(h, bode, title=f"{rig.name}: {output} / {input}")
        if pzmap:
            from .report.plots import pole_zero_plot

            pole_zero_plot(h, pzmap, title=f"{rig.name}: {output} / {input}")
    except OSError as exc:
        raise UserError(f"cannot write the plot: {exc}") from None
    if as_json:
        emit_json(data)
        return
    typer.echo(f"{rig.name}: {output} / {input}, gain {h.gain:.6g}, {len(h.zeros)} zeros, "
               f"{len(h.poles)} poles" + (f", delay {h.delay:g} s" if h.delay else ""))
    for md in data["modes"]:
        typer.echo(f"  mode {md['f_hz']:10.4f} Hz   zeta {md['zeta']:.4f}")


# ------------------------------------------------------------------ identification (sec. 3, 5)

DATA_HELP = "Measured data: .csv (header; time column or --fs), .h5, .uff/.unv, .mat."
FS_HELP = "Sampling rate in Hz (when the file has no time column / rate)."


def _print_modes(modes: list[dict], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title)
    for col in ("mode", "f [Hz]", "90% CI f [Hz]", "zeta", "90% CI zeta"):
        t.add_column(col, justify="right")
    for k, m in enumerate(modes, 1):
        fci = m.get("f_ci") or [None, None]
        t.add_row(str(k), f"{m['f_hz']:.6g}",
                  "" if fci[0] is None else f"{fci[0]:.6g} .. {fci[1]:.6g}",
                  f"{m['zeta']:.4g}", f"{m['zeta_ci'][0]:.4g} .. {m['zeta_ci'][1]:.4g}")
    Console().print(t)


@app.command("frf")
def frf_cmd(data: Path = typer.Argument(..., help=DATA_HELP),
            input: str = typer.Option(..., "--input", help="Input (excitation) column."),
            output: list[str] = typer.Option(..., "--output", help="Output column; repeat."),
            fs: float = typer.Option(None, "--fs", help=FS_HELP),
            estimator: str = typer.Option("H1", "--estimator", help="H1 | H2 | Hv (Welch "
                                          "or periodic) | LPM (local polynomial method, "
                                          "random records)."),
            nperseg: int = typer.Option(None, "--nperseg", help="Welch segment length in "
                                        "samples (default min(n, 1024))."),
            periodic: bool = typer.Option(False, "--periodic", help="Whole-period DFTs of a "
                                          "periodic/multisine input (period detected)."),
            period: int = typer.Option(None, "--period", help="Period in samples (implies "
                                       "--periodic; default: detected)."),
            out: Path = typer.Option(None, "--out", help="Write the FRF: .uff or .h5."),
            plot: Path = typer.Option(None, "--plot", help="Write a PNG (magnitude, phase, "
                                      "coherence)."),
            as_json: bool = JsonOpt) -> None:
    """Non-parametric FRFs (H1/H2/Hv) with coherence of outputs against one input (Hz)."""
    from .identify import frf_file

    d = frf_file(data, input, output, fs=fs, estimator=estimator, nperseg=nperseg,
                 periodic=periodic, period=period, out=out, plot=plot)
    if as_json:
        emit_json(d)
        return
    f = d["f_hz"]
    typer.echo(f"{d['estimator']} ({d['method']}): {len(f)} lines {f[0]:.6g}..{f[-1]:.6g} Hz, "
               f"{d['n_averages']:.3g} averages")
    for o in d["outputs"]:
        mag = [abs(complex(a, b)) for a, b in zip(o["re"], o["im"])]
        k = max(range(len(mag)), key=mag.__getitem__)
        coh = [c for c in o["coherence"] if c is not None]
        typer.echo(f"  {o['name']}: peak |H| {mag[k]:.4g} at {f[k]:.6g} Hz, mean coherence "
                   f"{sum(coh) / max(1, len(coh)):.3f}")


@app.command("identify")
def identify_cmd(data: Path = typer.Argument(..., help=DATA_HELP),
                 input: str = typer.Option(..., "--input", help="Input column."),
                 output: str = typer.Option(..., "--output", help="Output column."),
                 poles: int = typer.Option(..., "--poles", help="Denominator order."),
                 zeros: int = typer.Option(..., "--zeros", help="Numerator order."),
                 fs: float = typer.Option(None, "--fs", help=FS_HELP),
                 fmin: float = typer.Option(None, "--fmin", help="Lowest line to fit, Hz."),
                 fmax: float = typer.Option(None, "--fmax", help="Highest line to fit, Hz."),
                 discrete: bool = typer.Option(False, "--discrete", help="Fit B(z)/A(z); "
                                               "--zeros above --poles adds fixed poles at "
                                               "z = 0 (FIR extension)."),
                 estimator: str = typer.Option("auto", "--estimator", help="FRF: auto "
                                               "(whole periods if periodic, else LPM) | "
                                               "LPM (local polynomial method) | H1 | H2 | "
                                               "Hv (Welch)."),
                 nperseg: int = typer.Option(None, "--nperseg", help="Welch segment length "
                                             "(samples); implies Welch for random data."),
                 plot: Path = typer.Option(None, "--plot", help="Write a PNG of the fit."),
                 as_json: bool = JsonOpt) -> None:
    """Fit a rational transfer function; modes (Hz, zeta) with 90 % intervals.

    fit_percent is the time-domain fit of the simulated to the measured output.
    """
    from .identify import identify_file

    d = identify_file(data, input, output, poles, zeros, fs=fs, fmin=fmin, fmax=fmax,
                      discrete=discrete, estimator=estimator, nperseg=nperseg, plot=plot)
    if as_json:
        emit_json(d)
        return
    _print_modes(d["modes"], f"{output}/{input}: {poles} poles, {zeros} zeros, "
                             f"simulation fit {d['fit_percent']:.1f} %")
    for w in d["warnings"]:
        typer.echo(f"warning: {w}")


@app.command("damping")
def damping_cmd(data: Path = typer.Argument(..., help=DATA_HELP),
                signal: str = typer.Option(..., "--signal", help="Column with the decay."),
                fs: float = typer.Option(None, "--fs", help=FS_HELP),
                method: str = typer.Option("nls", "--method", help="logdec | hilbert | nls | "
                                           "pencil (multi-mode)."),
                n_modes: int = typer.Option(1, "--modes", help="Modes to fit (pencil, nls)."),
                plot: Path = typer.Option(None, "--plot", help="Write a PNG of the fit."),
                as_json: bool = JsonOpt) -> None:
    """Frequency (Hz) and damping ratio from a free decay, with 90 % intervals."""
    from .identify import damping_file

    d = damping_file(data, signal, fs=fs, method=method, n_modes=n_modes, plot=plot)
    if as_json:
        emit_json(d)
        return
    _print_modes(d["modes"], f"{signal}: {method}, decay {d['start_s']:.3g}..{d['stop_s']:.3g} s")


@app.command("greybox")
def greybox_cmd(data: Path = typer.Argument(..., help=DATA_HELP),
                params: str = typer.Option("unitau", "--params", "-p", help=PARAMS_HELP),
                input: str = typer.Option("Va", "--input", help="Input column, named as the "
                                          "plant input (Va, torque, ...) or COLUMN=INPUT."),
                output: list[str] = typer.Option(..., "--output", help="Sensor column named "
                                                 "as the plant output (pot, acc, gauge, ...) "
                                                 "or COLUMN=SENSOR; repeat."),
                free: list[str] = typer.Option(..., "--free", help="Parameter to fit, a "
                                               "dotted path of the rig file (beam.EI, "
                                               "servo.tach_gain, micro.links[0].mass), "
                                               "optionally =LO:HI (default: a decade either "
                                               "way); repeat."),
                fs: float = typer.Option(None, "--fs", help=FS_HELP),
                nperseg: int = typer.Option(None, "--nperseg", help="Welch segment length "
                                            "in samples."),
                periodic: bool = typer.Option(False, "--periodic", help="Whole-period DFTs "
                                              "of a periodic/multisine input."),
                fmin: float = typer.Option(None, "--fmin", help="Lowest line to fit, Hz."),
                fmax: float = typer.Option(None, "--fmax", help="Highest line to fit, Hz."),
                sampling: str = typer.Option("zoh", "--sampling", help="zoh (input held "
                                             "between samples, as a DAQ does) | continuous."),
                out: Path = typer.Option(None, "--out", help="Write the fitted rig (TOML)."),
                as_json: bool = JsonOpt) -> None:
    """Fit physical rig parameters jointly to several sensors' FRFs, with 90 % intervals."""
    from .identify.physical import greybox_file

    d = greybox_file(data, params, input, output, free, fs=fs, nperseg=nperseg,
                     periodic=periodic, fmin=fmin, fmax=fmax, sampling=sampling, out=out)
    if as_json:
        emit_json(d)
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{d['rig']}: {', '.join(d['sensors'])} / {d['input']}, "
                    f"{d['n_lines']} lines, {d['covariance']} intervals")
    for col in ("parameter", "initial", "estimate", "90% CI", "change"):
        t.add_column(col, justify="right")
    for name, p in d["parameters"].items():
        lo, hi = (("-" if v is None else f"{v:.5g}") for v in p["ci"])
        t.add_row(name, f"{p['initial']:.5g}", f"{p['value']:.5g}", f"{lo} .. {hi}",
                  f"{100 * (p['value'] / p['initial'] - 1):+.2f} %")
    Console().print(t)
    typer.echo("fit: " + ", ".join(f"{s} NRMSE {v['nrmse']:.3g}"
                                   for s, v in d["sensors"].items())
               + f"; chi2 {d['chi2_reduced']:.3g}")
    for w in d["warnings"]:
        typer.echo(f"warning: {w}")
    if out is not None:
        typer.echo(f"fitted rig written to {out}")


# ------------------------------------------------------------------ simulation (sec. 4)


@app.command("simulate")
def simulate_cmd(
        params: str = ParamsOpt,
        duration: float = typer.Option(..., "--duration", "-T", help="Simulated time, s."),
        modes: int = ModesOpt, basis: str = BasisOpt, formulation: str = FormOpt,
        q0: list[str] = Q0Opt,
        joint: str = typer.Option(None, "--joint", help="free | locked | torque | prescribed "
                                  "| servo (all joints; servo: joint 1 driven by the rig's "
                                  "velocity servo, --excite drives V_a; default torque with "
                                  "--excite/--torque, prescribed with --motion, else free)."),
        tip_impulse: float = typer.Option(None, "--tip-impulse", help="Impulse struck sideways "
                                          "at the beam tip at t = 0, N s."),
        tip_deflection: float = typer.Option(None, "--tip-deflection", help="Initial static "
                                             "tip deflection (released at t = 0), m."),
        base_slew: float = typer.Option(None, "--base-slew", help="Macro-manipulator slew, "
                                        "deg, rest to rest (quintic), starting at t = 0."),
        slew_time: float = typer.Option(1.0, "--slew-time", help="Duration of the slew, s."),
        spin_rate: float = typer.Option(None, "--spin-up", help="Macro-manipulator spin-up: "
                                        "constant angular acceleration from rest to this slew "
                                        "rate, rad/s, over --spin-time, then that rate."),
        spin_time: float = typer.Option(1.0, "--spin-time", help="Duration of the spin-up, s."),
        radial: float = typer.Option(None, "--radial", help="Macro-manipulator radial move, m, "
                                     "rest to rest (quintic), starting at t = 0."),
        radial_time: float = typer.Option(1.0, "--radial-time", help="Duration of the radial "
                                          "move, s."),
        excite: str = typer.Option(None, "--excite", help="random | sweep: excite joint 1 "
                                   "(its torque, or its angle with --joint prescribed)."),
        amplitude: float = typer.Option(None, "--amplitude", help="Excitation amplitude (rms "
                                        "for random): N m for a torque (default 0.01), rad "
                                        "for a prescribed angle (default 0.01)."),
        band: str = typer.Option("0.5,50", "--band", help="Excitation band f_lo,f_hi in Hz."),
        seed: int = typer.Option(0, "--seed", help="Seed of the random excitation."),
        torque_csv: Path = typer.Option(None, "--torque", help="CSV of joint torques: header, "
                                        "t then one column per joint; held between samples."),
        motion_csv: Path = typer.Option(None, "--motion", help="CSV of prescribed joint "
                                        "motion (rad, added to q0): header, t then one column "
                                        "per joint; cubic spline."),
        damping: float = typer.Option(None, "--damping", help="Modal damping ratio of the beam "
                                      "modes (default: the rig's)."),
        method: str = typer.Option("adaptive", "--method", help="adaptive (DOP853) | rk45 | "
                                   "rk4 (fixed step --dt, torque held per step) | stiff "
                                   "(Radau) | bdf | lsoda."),
        dt: float = typer.Option(1e-3, "--dt", help="Sample interval of the result, s; for "
                                 "rk4 the step and zero-order-hold period."),
        substeps: str = typer.Option("auto", "--substeps", help="RK4 steps per sample, or "
                                     "auto (stable for the highest mode)."),
        rtol: float = typer.Option(1e-8, "--rtol", help="Relative tolerance (adaptive)."),
        out: Path = typer.Option(..., "--out", "-o", help="Result file: run.csv or run.h5."),
        plot: Path = typer.Option(None, "--plot", help="Write a Fig. 3-4 style plot (PNG)."),
        as_json: bool = JsonOpt) -> None:
    """Simulate the nonlinear model (eq. 8) and save every signal (CSV or HDF5).

    A failed integration keeps and saves the samples computed so far, says where it
    stopped, and exits with code 1.
    """
    import time

    from . import build_model
    from . import simulate as sim
    from .simulate.scenarios import base_motion_warning, deflection_warning

    t_start = time.perf_counter()
    if out.suffix.lower() not in (".csv", ".h5", ".hdf5"):
        raise UserError(f"--out: use a .csv, .h5 or .hdf5 file name (got {str(out)!r})")
    if tip_impulse is not None and tip_deflection is not None:
        raise UserError("--tip-impulse and --tip-deflection exclude each other")
    if excite is not None and excite not in ("random", "sweep"):
        raise UserError(f"--excite: expected random or sweep (got {excite!r})")
    if sum(v is not None for v in (excite, torque_csv, motion_csv)) > 1:
        raise UserError("give only one of --excite, --torque and --motion")
    try:
        lo, hi = (float(v) for v in band.split(","))
    except ValueError:
        raise UserError(f"--band: expected f_lo,f_hi in Hz (got {band!r})") from None
    if substeps != "auto":
        try:
            substeps = int(substeps)
        except ValueError:
            raise UserError(f"--substeps: expected auto or an integer (got {substeps!r})") \
                from None
    if joint is None:
        joint = ("prescribed" if motion_csv is not None else
                 "torque" if (excite is not None or torque_csv is not None) else "free")
    if base_slew is not None and spin_rate is not None:
        raise UserError("--base-slew and --spin-up exclude each other")
    rig = load_rig(params, modes, basis, formulation)
    m = build_model(rig)
    q = parse_q0(q0)
    if joint == "servo":
        from .simulate.servo import simulate_servo

        if torque_csv is not None or motion_csv is not None or base_slew is not None \
                or spin_rate is not None or radial is not None:
            raise UserError("--joint servo is driven by V_a: use --excite (not --torque, "
                            "--motion, --base-slew, --spin-up or --radial)")
        va_sig = None
        if excite is not None:
            amp = amplitude if amplitude is not None else 0.1
            va_sig = (sim.sweep(amp, lo, hi, duration) if excite == "sweep" else
                      sim.random_signal(amp, (lo, hi), duration, 1.0 / dt, seed=seed,
                                        interp="zoh"))
        x0 = sim.tip_deflection(m, tip_deflection, q0=q) if tip_deflection is not None \
            else None
        res = simulate_servo(m, duration, va_sig, dt=dt, x0=x0, q0=q,
                             tip_impulse=tip_impulse or 0.0, label=rig.name)
        _finish_simulation(res, rig, out, plot, joint, as_json, t_start)
        return
    kw: dict[str, Any] = {"joints": joint}
    if tip_impulse is not None:
        kw["x0"] = sim.tip_impulse(m, tip_impulse, q0=q, joints=joint)
    elif tip_deflection is not None:
        kw["x0"] = sim.tip_deflection(m, tip_deflection, q0=q)
    else:
        kw["q0"] = q
    prescribed_joint = joint == "prescribed"
    if excite is not None:
        if joint not in ("torque", "prescribed"):
            raise UserError(f"--excite drives a torque or a prescribed joint; --joint is {joint}")
        amp = amplitude if amplitude is not None else 0.01
        ramp = min(0.05 * duration, 0.5) if prescribed_joint else 0.0
        if excite == "sweep":
            sig = sim.sweep(amp, lo, hi, duration, ramp=ramp)
        else:
            fs = max(1.0 / dt, 20.0 * hi) if prescribed_joint else 1.0 / dt
            sig = sim.random_signal(amp, (lo, hi), duration, fs, seed=seed, ramp=ramp,
                                    interp="cubic" if prescribed_joint else "zoh")
        sigs = [sig] + [None] * (m.n_links - 1)
        kw["prescribed" if prescribed_joint else "torque"] = sigs if m.n_links > 1 else sig
    if torque_csv is not None:
        kw["torque"] = torque_csv
    if motion_csv is not None:
        from .io import read_signal_csv

        _, sigs = read_signal_csv(motion_csv, interp="cubic")
        if len(sigs) != m.n_links:
            raise UserError(f"--motion: {motion_csv} has {len(sigs)} motion columns, the rig "
                            f"has {m.n_links} joints")
        kw["prescribed"] = sigs if m.n_links > 1 else sigs[0]
    base = _base_motion(base_slew, slew_time, spin_rate, spin_time, radial, radial_time,
                        duration)
    if base is not None:
        kw["base"] = base
        _warn_envelope(base_motion_warning(m, base, duration, q))
    if damping is not None:
        kw["damping"] = damping
    res = sim.simulate(m, duration, method=method, dt=dt, substeps=substeps, rtol=rtol,
                       progress=True, label=f"simulating {rig.name}", **kw)
    if base is not None and "tip_slope" in res.outputs:
        _warn_envelope(deflection_warning(m, res.outputs["tip_slope"], res.q[:, :m.n_links]))
    _finish_simulation(res, rig, out, plot, joint, as_json, t_start)


def _base_motion(slew_deg, slew_time, spin_rate, spin_time, radial, radial_time, duration):
    """The macro motion of ``fsms simulate``'s --base-slew / --spin-up / --radial."""
    from . import simulate as sim

    slew = None
    if slew_deg is not None:
        slew = sim.rest_to_rest(math.radians(slew_deg), slew_time)
    elif spin_rate is not None:
        # held to past the end so the rate does not drop on the last step
        slew = sim.spin_up(spin_rate, spin_time, duration + 1.0)
    r = sim.rest_to_rest(radial, radial_time) if radial is not None else None
    return sim.BaseMotion(slew=slew, radial=r) if slew is not None or r is not None else None


def _warn_envelope(message: str | None) -> None:
    if message:
        typer.echo(f"warning: {message}", err=True)


def _finish_simulation(res, rig, out: Path, plot: Path | None, joint: str, as_json: bool,
                       t_start: float) -> None:
    """Save a simulation result, plot it, print the summary; exit 1 after a failed run."""
    import time

    try:
        res.save(out)
        if plot is not None:
            res.plot(plot, title=f"{rig.name}: {res.metadata['method']}, {joint} joint")
    except OSError as exc:
        raise UserError(f"cannot write {exc.filename or out}: {exc.strerror or exc}") from None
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


# ------------------------------------------------------------------ real-time control (sec. 5)

rt_app = typer.Typer(no_args_is_help=True, help="Real-time digital control (the paper's DACS): "
                     "run the loop on a DAQ back end (virtual rig by default), replay a log.")
app.add_typer(rt_app, name="rt")


@rt_app.command("run")
def rt_run_cmd(
    backend: str = typer.Option("virtual", "--backend", help="virtual (simulated rig) | "
                                "nidaqmx (NI boards; needs --daq-config)."),
    rig: str = typer.Option("unitau", "--rig", help=PARAMS_HELP + " The virtual plant, and "
                            "the sensor gains the estimates use."),
    controller: Path = typer.Option(None, "--controller", help="Controller TOML file "
                                    "(table 'controller': law and gain, or class; see "
                                    "docs/realtime.md)."),
    law: str = typer.Option(None, "--law", help="off | strain | strain-rate (built-in "
                            "placeholders) | coupling (fsms.control's coupling-momentum "
                            "damping). Default off."),
    gain: float = typer.Option(None, "--gain", help="Gain of --law (strain: V/V, strain-rate: "
                               "V s/V, coupling: modal damping gain g in 1/s)."),
    rate: float = typer.Option(1000.0, "--rate", help="Loop rate in Hz (1..20000)."),
    duration: float = typer.Option(..., "--duration", help="Run time in s (then the outputs "
                                   "ramp to zero)."),
    log: Path = typer.Option(..., "--log", help="Run log to write (HDF5, .h5)."),
    experiment: str = typer.Option(None, "--experiment", help="decay (tap, free/controlled "
                                   "decay) | noise (random excitation for identification)."),
    daq_config: Path = typer.Option(None, "--daq-config", help="DAQ TOML: tables 'daq' "
                                    "(nidaqmx channels), 'safety' (limits), 'virtual' "
                                    "(simulated board)."),
    fault: list[str] = typer.Option(None, "--fault", help="Inject a fault (virtual): "
                                    "KIND[:CHANNEL]@T[+DUR][=VALUE], KIND dropout|stuck|spike|"
                                    "late; repeat."),
    monitor: bool = typer.Option(False, "--monitor", help="Serve a live monitor page."),
    monitor_host: str = typer.Option("127.0.0.1", "--monitor-host", help="Monitor address "
                                     "(default loopback only)."),
    monitor_port: int = typer.Option(8765, "--monitor-port", help="Monitor port (0: any)."),
    realtime: str = typer.Option("auto", "--realtime", help="auto | on | off: SCHED_FIFO, CPU "
                                 "pinning, mlockall (auto falls back where refused)."),
    seed: int = typer.Option(None, "--seed", help="Seed of the noise (excitation, virtual "
                             "sensors)."),
    as_json: bool = JsonOpt) -> None:
    """Run the fixed-rate loop: read, estimate, control, write, log.

    Exit code 0 when the run completed (or was stopped from the monitor), 130 after Ctrl-C,
    1 when a limit, fault, watchdog or controller error stopped it, 2 for bad input.
    """
    from .realtime.commands import rt_run

    quiet = as_json

    def on_event(ev: dict) -> None:
        if not quiet and ev.get("kind") in ("stop", "watchdog", "waiting") or \
                ev.get("kind") == "tap" and not ev.get("supported"):
            msg = ev.get("reason") or ("tap the beam now" if ev.get("kind") == "tap"
                                       else ev.get("kind"))
            typer.echo(f"[{ev.get('t') or 0:8.3f} s] {ev.get('kind')}: {msg}", err=True)

    def on_start(info: dict) -> None:
        if info.get("monitor_url"):
            typer.echo(f"monitor: {info['monitor_url']}", err=True)

    last = [-1.0]

    def on_progress(t: float, total: float) -> None:
        if not quiet and sys.stderr.isatty() and t - last[0] >= 1.0:
            last[0] = t
            typer.echo(f"\r  {t:7.1f} / {total:g} s", err=True, nl=False)

    try:
        res = rt_run(backend=backend, rig=rig, controller=controller, law=law, gain=gain,
                     rate=rate, duration=duration, log=log, experiment=experiment,
                     daq_config=daq_config, faults=fault or (), monitor=monitor,
                     monitor_host=monitor_host, monitor_port=monitor_port,
                     realtime=realtime, seed=seed, on_event=on_event,
                     on_progress=on_progress, on_start=on_start)
    except KeyboardInterrupt:
        typer.echo("error: interrupted before the run started (nothing was driven)", err=True)
        raise typer.Exit(code=130) from None
    data = res.to_json()
    if as_json:
        emit_json(data)
    else:
        if sys.stderr.isatty():
            typer.echo("", err=True)
        typer.echo(f"{data['samples']} samples at {rate:g} Hz, {data['overruns']} overruns, "
                   f"period jitter p99 {data['jitter_p99_us']:.1f} µs (max "
                   f"{data['jitter_max_us']:.0f}); stopped: {data['stop_reason']}; log {log}")
        for k, v in (data.get("experiment") or {}).items():
            typer.echo(f"  {k}: {v}")
    reason = data["stop_reason"]
    if reason.startswith("interrupted"):
        raise typer.Exit(code=130)
    if reason not in ("completed", "stop button (monitor)"):
        raise typer.Exit(code=1)


@rt_app.command("replay")
def rt_replay_cmd(log: Path = typer.Argument(..., help="Run log (HDF5) written by `fsms rt "
                                             "run`."),
                  out: Path = typer.Option(None, "--out", "-o", help="PNG to write (default: "
                                           "LOG with .png)."),
                  as_json: bool = JsonOpt) -> None:
    """Plot a run (q_f, q_r, command, loop timing, events) and print its summary."""
    from .realtime.commands import rt_replay

    d = rt_replay(log, out)
    if as_json:
        emit_json(d)
        return
    typer.echo(f"{d['log']}: {d['samples']} samples ({d['duration_s']:.3f} s at "
               f"{d['rate_hz']:g} Hz), {d['overruns']} overruns, stopped: "
               f"{d['stop_reason'] or d['status']}; plot {d['plot']}")
    for ev in d["events"]:
        typer.echo(f"  [{ev.get('t') or 0:8.3f} s] {ev.get('kind')} "
                   f"{ev.get('reason') or ev.get('impulse') or ''}")


# ------------------------------------------------------------------ paper reproduction


@app.command("paper")
def paper_cmd(out: Path = typer.Option(Path("fsms-paper"), "--out", "-o",
                                       help="Directory for report.html, the PNG figures and "
                                            "summary.json (created if needed)."),
              as_json: bool = typer.Option(False, "--json", help="Print summary.json to "
                                           "stdout instead of the progress bar.")) -> None:
    """Reproduce the paper end to end: DIR/report.html (self-contained), figures, summary.json."""
    from .report.paper import paper_report

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out: cannot create {out}: {exc}") from None
    if as_json:
        emit_json(paper_report(out))
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description:<60}"), BarColumn(), TextColumn(
            "{task.completed}/{task.total}"), TimeElapsedColumn(), transient=False) as bar:
        task = bar.add_task("fsms paper", total=1)

        def progress(what: str, done: int, total: int) -> None:
            bar.update(task, description=what[:60], completed=done, total=total)

        summary = paper_report(out, progress=progress)
    rows = summary["paper_vs_fsms"]
    n_done = sum(r["status"] == "computed" for r in rows)
    typer.echo(f"wrote {out / 'report.html'}, {out / 'summary.json'} and "
               f"{sum(len(s['figures']) for s in summary['sections']['done'].values())} figures "
               f"in {summary['timing_s']['total']:.1f} s; {n_done}/{len(rows)} paper numbers "
               "computed")
    for key, why in summary["sections"]["pending"].items():
        typer.echo(f"  not yet in the report: {key} ({why.split(' -> ')[0][:70]}...)")


@app.command("control")
def control_cmd(params: str = typer.Option("unitau", "--params", "-p", help=PARAMS_HELP),
                law: str = typer.Option("coupling", "--law", help="coupling (eqs. 10, 19, 20) "
                                        "| velocity | rns | place | lqr."),
                gain: float = typer.Option(None, "--gain", help="Modal damping gain g, 1/s "
                                           "(coupling laws)."),
                zeta: float = typer.Option(None, "--zeta", help="Target damping ratio of the "
                                           "damped mode (instead of --gain)."),
                poles: list[str] = typer.Option(None, "--poles", help="Closed-loop poles, "
                                                "rad/s, e.g. -2+13j (place; pairs)."),
                q: float = typer.Option(None, "--q", help="LQR weight on vibration energy."),
                r: float = typer.Option(None, "--r", help="LQR weight on the command."),
                design_params: str = typer.Option(None, "--design-params", help="Rig the "
                                                  "controller is designed on (mismatch)."),
                q0: list[str] = Q0Opt,
                duration: float = typer.Option(8.0, "--duration", help="s"),
                tip_impulse: float = typer.Option(0.005, "--tip-impulse", help="N s"),
                rate: float = typer.Option(1000.0, "--rate", help="Controller rate, Hz."),
                out: Path = typer.Option(None, "--out", help="Run CSV."),
                plot: Path = typer.Option(None, "--plot", help="Decay plot (PNG)."),
                as_json: bool = JsonOpt) -> None:
    """Closed-loop vibration damping from a tip impulse, against the same impulse open loop."""
    from .control.workflow import control_run

    try:
        pole_list = [complex(p.replace(" ", "")) for p in (poles or [])]
    except ValueError:
        raise UserError(f"--poles: cannot read {poles!r} as complex numbers (e.g. -2+13j)") \
            from None
    rig = load_rig(params)
    design = load_rig(design_params) if design_params else None
    res = control_run(rig, law, design_params=design, gain=gain, zeta=zeta, poles=pole_list,
                      q=q, r=r, q0=parse_q0(q0), duration=duration, tip_impulse=tip_impulse,
                      rate=rate, out=out, plot=plot)
    if as_json:
        emit_json(res)
        return
    typer.echo(f"{res['law']} on {res['params']} (designed on {res['design_params']}): "
               f"zeta {res['zeta_open']:.4f} -> {res['zeta_closed']:.4f}, "
               f"f {res['f_closed_hz']:.3f} Hz, peak joint {res['peak_joint_rad']:.3g} rad")
    for note in dict.fromkeys(res["statuses"]):  # each once, in order
        typer.echo(f"note: {note}")


@app.command("tune")
def tune_cmd(params: str = typer.Option("table1", "--params", "-p", help=PARAMS_HELP),
             modes: int = ModesOpt, formulation: str = FormOpt,
             law: str = typer.Option("coupling", "--law", help="coupling (eq. 19, "
                                     "acceleration form; the only law tuned so far)."),
             grid: str = typer.Option(None, "--grid", help="Gains, e.g. gain=0:200:11 "
                                      "(start:stop:count) or gain=1,5,20."),
             random: int = typer.Option(None, "--random", help="N random gains, uniform in "
                                        "the --grid range (default 0..200)."),
             uncertainty: str = typer.Option(None, "--uncertainty", help="Relative "
                                             "perturbations, e.g. beam.E=15%,links.0.mass="
                                             "10%:normal (uniform by default)."),
             draws: int = typer.Option(32, "--draws", help="Monte-Carlo draws per gain "
                                       "(with --uncertainty)."),
             constraints: str = typer.Option(None, "--constraints", help="On the worst draw, "
                                             "e.g. peak_joint_rad<=0.2,peak_torque<=0.5."),
             duration: float = typer.Option(10.0, "--duration", help="s"),
             rate: float = typer.Option(1000.0, "--rate", help="Controller rate (the "
                                        "engines' fixed step), Hz."),
             tip_impulse: float = typer.Option(0.005, "--tip-impulse", help="N s"),
             engine: str = typer.Option("linear", "--engine", help="Batch engine: linear "
                                        "(closed loop linearised about home, exact "
                                        "discretisation; fast), nonlinear (the model's "
                                        "equations, RK4) or linear-sampled (law sampled "
                                        "and held)."),
             limits: str = typer.Option(None, "--limits", help="Joint limits, e.g. rate=3,"
                                        "accel=200,torque=0.5 (rad/s, rad/s^2, N m)."),
             workers: int = typer.Option(None, "--workers", help="Local threads."),
             scheduler: str = typer.Option(None, "--scheduler", help="Address of a running "
                                           "Dask scheduler, e.g. tcp://127.0.0.1:8786."),
             seed: int = typer.Option(0, "--seed"),
             out: Path = typer.Option(None, "--out", help="Table CSV (one row per gain)."),
             plot: Path = typer.Option(None, "--plot", help="Damping vs gain (PNG)."),
             as_json: bool = JsonOpt) -> None:
    """Tune the damping gain over gains x parameter draws (batch simulator, local or Dask)."""
    import numpy as np

    from .control.tune import parse_grid, tune

    if law != "coupling":
        raise UserError(f"--law: tune supports 'coupling' only (got {law!r})")
    if grid is None and random is None:
        grid = "gain=0:200:11"
    gains = parse_grid(grid) if grid else np.array([0.0, 200.0])
    if random is not None:
        if random < 1:
            raise UserError(f"--random must be >= 1 (got {random})")
        lo, hi = float(gains.min()), float(gains.max())
        gains = np.sort(np.random.default_rng(seed).uniform(lo, hi, int(random)))
    rig = load_rig(params, modes=modes, formulation=formulation)
    from .jit.backend import available

    if not available():  # the engines still run, as Python
        typer.echo("fsms tune: numba is not in use (not installed, or FSMS_JIT=0): the batch "
                   "engines run as Python, much slower (pip install numba)", err=True)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("fsms tune"), BarColumn(), TextColumn(
            "{task.completed}/{task.total} chunks"), TimeElapsedColumn(),
            transient=True, disable=as_json) as bar:
        task = bar.add_task("tune", total=1)
        res = tune(rig, gains=gains, n_draws=draws, uncertainty=uncertainty,
                   constraints=constraints, duration=duration, rate=rate,
                   tip_impulse=tip_impulse, engine=engine, limits=limits, workers=workers,
                   scheduler=scheduler, seed=seed, out=out, plot=plot,
                   progress=lambda k, n: bar.update(task, completed=k, total=n))
    if as_json:
        emit_json({k: v for k, v in res.items()} | {"table": res["table"]})
        return
    b = res["best"]
    typer.echo(f"{res['systems']} systems ({res['n_gains']} gains x {res['n_draws']} draws) "
               f"on {res['params']}, {res['engine']} engine")
    if b is None:
        typer.echo("no gain meets the constraints")
        return
    typer.echo(f"best gain {b['gain']:.4g} 1/s: zeta median {b['zeta_median']:.4f}, "
               f"worst {b['zeta_worst']:.4f}, peak joint {b['peak_joint_rad']:.3g} rad, "
               f"peak torque {b['peak_torque']:.3g} N m")


@app.callback(invoke_without_command=True)
def _root(version: bool = typer.Option(False, "--version", help="Print the version.")) -> None:
    if version:
        typer.echo(f"fsms {__version__}")
        raise typer.Exit()


# ------------------------------------------------------------------ entry point


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; every user error is one line on stderr and exit code 2."""
    from .params import ParamsError

    command = typer.main.get_command(app)
    args = sys.argv[1:] if argv is None else argv
    try:
        rv = command.main(args=args, prog_name="fsms", standalone_mode=False)
        return rv if isinstance(rv, int) else 0
    except _cx.NoArgsIsHelpError:
        return 0  # the help text has been printed already
    except _cx.UsageError as exc:
        typer.echo(f"error: {exc.format_message()}", err=True)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        return 130
    except (UserError, ParamsError, ValueError) as exc:
        typer.echo(f"error: {' '.join(str(exc).split())}", err=True)
        return 2
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
