"""``fsms frf | identify | damping | greybox``: models from measured data (paper sec. 3, 5)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .options import (
    DEFAULT_RIG,
    Columns,
    Fmax,
    Fmin,
    Fs,
    GainUnit,
    Json,
    Modes,
    Nperseg,
    Out,
    Params,
    Periodic,
    PhaseUnit,
    Plot,
    UserError,
    check_out,
    deprecated,
    emit_json,
    given,
    parse_list,
    with_help,
)

__all__ = ["damping_cmd", "frf_cmd", "greybox_cmd", "identify_cmd"]

DATA_HELP = ("Measured data: CSV or text (.csv/.txt/.dat; header, '# t u y' line or "
             "--columns; time column or --fs), .h5, .uff/.unv, .mat.")
Data = Annotated[Path, typer.Argument(help=DATA_HELP)]
FRF_DATA_HELP = (DATA_HELP[:-1] + "; or an FRF file: fsms .h5, UFF 58 function type 4, "
                 "text table of f + gain/phase or re/im (decided by the content).")
FrfData = Annotated[Path, typer.Argument(help=FRF_DATA_HELP)]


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


def frf_cmd(data: Data,
            input: Annotated[str, typer.Option(
                "--input", "-i", help="Input (excitation) column.")],
            output: Annotated[list[str], typer.Option(
                "--output", help="Output column(s); repeat or separate by commas.")],
            fs: Fs = None,
            estimator: Annotated[str | None, typer.Option(
                "--estimator", help="H1 (default) | H2 | Hv (Welch or periodic) | LPM (local "
                                    "polynomial method, random records).")] = None,
            nperseg: with_help(Nperseg, "Welch segment length, samples (default min(n, "
                                        "1024)).") = None,
            periodic: Periodic = False,
            period: Annotated[int | None, typer.Option(
                "--period", help="Period in samples (implies --periodic; default: "
                                 "detected).")] = None,
            fmin: with_help(Fmin, "Lowest line kept, Hz.") = None,
            fmax: with_help(Fmax, "Highest line kept, Hz.") = None,
            columns: Columns = None,
            out: with_help(Out, "Write the FRF: .uff or .h5 (.h5 keeps the error model).") = None,
            plot: with_help(Plot, "Write a PNG (magnitude, phase, coherence).") = None,
            as_json: Json = False) -> None:
    """Non-parametric FRFs (H1/H2/Hv) with coherence of outputs against one input (Hz)."""
    check_out(out=out, plot=plot)
    from ..identify import frf_file  # lazy: keeps fsms --help free of SymPy/SciPy

    d = frf_file(data, input, parse_list(output), fs=fs, nperseg=nperseg, periodic=periodic,
                 period=period, out=out, plot=plot, fmin_hz=fmin, fmax_hz=fmax,
                 columns=columns, **given(estimator=estimator))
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


def identify_cmd(data: FrfData,
                 input: Annotated[str | None, typer.Option(
                     "--input", "-i", help="Input column (of an FRF file: its input; "
                                           "optional).")] = None,
                 output: Annotated[str | None, typer.Option(
                     "--output", help="Output column (of an FRF file: which output; "
                                      "optional with one).")] = None,
                 n_poles: Annotated[int | None, typer.Option(
                     "--n-poles", help="Denominator order (required).")] = None,
                 n_zeros: Annotated[int | None, typer.Option(
                     "--n-zeros", help="Numerator order (required).")] = None,
                 old_poles: Annotated[int | None, typer.Option(
                     "--poles", hidden=True, help="Deprecated: --n-poles.")] = None,
                 old_zeros: Annotated[int | None, typer.Option(
                     "--zeros", hidden=True, help="Deprecated: --n-zeros.")] = None,
                 fs: Fs = None, fmin: Fmin = None, fmax: Fmax = None,
                 discrete: Annotated[bool, typer.Option(
                     "--discrete", help="Fit B(z)/A(z); --n-zeros above --n-poles adds fixed "
                                        "poles at z = 0 (FIR extension).")] = False,
                 estimator: Annotated[str | None, typer.Option(
                     "--estimator", help="FRF: auto (default; whole periods if periodic, "
                                         "else LPM) | LPM (local polynomial method) | H1 | H2 "
                                         "| Hv (Welch).")] = None,
                 nperseg: with_help(Nperseg, "Welch segment length, samples; implies Welch "
                                             "for random data.") = None,
                 columns: Columns = None, gain_unit: GainUnit = None,
                 phase_unit: PhaseUnit = None,
                 method: Annotated[str | None, typer.Option(
                     "--method", help="auto (default: chosen by the record, reported) | "
                                      "frequency (FRF -> rational fit) | oe (output-error "
                                      "fit of the simulated output).")] = None,
                 validate: Annotated[Path | None, typer.Option(
                     "--validate", help="Validate on another record (same channels, same "
                                        "rate): NRMSE fit and residual tests.")] = None,
                 split: Annotated[float | None, typer.Option(
                     "--split", help="Fit this fraction of the record (e.g. 0.5), validate "
                                     "on the rest.")] = None,
                 plot: with_help(Plot, "Write a PNG of the fit.") = None,
                 as_json: Json = False) -> None:
    """Fit a rational transfer function; modes (Hz, zeta) with 90 % intervals.

    fit_percent is the time-domain fit of the simulated to the measured output (its metric
    is printed with it); --validate / --split add the fit on held-out data.
    """
    check_out(plot=plot)
    # --poles is a list of complex poles elsewhere (control): the orders are --n-poles/-zeros
    if old_poles is not None:
        deprecated("`fsms identify --poles N`", "--n-poles N")
        n_poles = old_poles if n_poles is None else n_poles
    if old_zeros is not None:
        deprecated("`fsms identify --zeros N`", "--n-zeros N")
        n_zeros = old_zeros if n_zeros is None else n_zeros
    if n_poles is None or n_zeros is None:
        raise UserError("--n-poles and --n-zeros are required (the model orders)")
    from ..identify import identify_file  # lazy: keeps fsms --help free of SymPy/SciPy

    d = identify_file(data, input, output, n_poles, n_zeros, fs=fs, fmin_hz=fmin, fmax_hz=fmax,
                      discrete=discrete, nperseg=nperseg, plot=plot, columns=columns,
                      gain_unit=gain_unit, phase_unit=phase_unit, validate=validate,
                      split=split, **given(estimator=estimator, method=method))
    if as_json:
        emit_json(d)
        return
    ident = d["identification"]
    typer.echo(f"method: {ident['method']} ({ident['reason']})")
    _print_modes(d["modes"], f"{d['output']}/{d['input']}: {n_poles} poles, {n_zeros} zeros")
    if d["fit_percent"] is not None:
        typer.echo(f"fit: {d['fit_percent']:.1f} % ({d['fit_metric']}, in-sample)")
    else:
        typer.echo(f"fit: {d['frf_fit_percent']:.1f} % (FRF fit; an FRF file: no time-domain "
                   "check)")
    if "steady_state_fit_percent" in d:
        typer.echo(f"fit: {d['steady_state_fit_percent']:.1f} % ({d['steady_state_metric']}, "
                   "in-sample)")
    if "validation" in d:
        _print_validation(d["validation"])
    for n in d.get("notes", ()):
        typer.echo(f"note: {n}")
    for w in d["warnings"]:
        typer.echo(f"warning: {w}")


def _print_validation(v: dict) -> None:
    w, x = v["whiteness"], v["cross_correlation"]
    typer.echo(f"validation on {v['data']} ({v['n_samples']} samples): {v['fit_percent']:.1f} "
               f"% ({v['metric']})")
    typer.echo(f"  residual whiteness: {'white' if w['white'] else 'NOT white'} "
               f"(max |r(k)| {w['max_abs_r']:.3f}, {w['level']:.0%} bound {w['bound']:.3f}, "
               f"{w['n_outside']} lags outside; Ljung-Box p {w['p_value']:.2g})")
    typer.echo(f"  input-residual cross-correlation: "
               f"{'none' if x['independent'] else 'PRESENT (unmodelled dynamics)'} "
               f"(max |r(k)| {x['max_abs_r']:.3f}, {x['level']:.0%} bound {x['bound']:.3f}, "
               f"{x['n_outside']} lags outside)")


def damping_cmd(data: Data,
                signal: Annotated[str, typer.Option("--signal", help="Column with the "
                                                                     "decay.")],
                fs: Fs = None,
                method: Annotated[str | None, typer.Option(
                    "--method", help="logdec | hilbert | nls (default) | pencil "
                                     "(multi-mode).")] = None,
                n_modes: with_help(Modes, "Modes to fit (pencil, nls; default 1).") = None,
                columns: Columns = None,
                plot: with_help(Plot, "Write a PNG of the fit.") = None,
                as_json: Json = False) -> None:
    """Frequency (Hz) and damping ratio from a free decay, with 90 % intervals."""
    check_out(plot=plot)
    from ..identify import damping_file  # lazy: keeps fsms --help free of SymPy/SciPy

    d = damping_file(data, signal, fs=fs, plot=plot, columns=columns,
                     **given(method=method, n_modes=n_modes))
    if as_json:
        emit_json(d)
        return
    _print_modes(d["modes"], f"{signal}: {d.get('method', method)}, decay "
                             f"{d['start_s']:.3g}..{d['stop_s']:.3g} s")


def greybox_cmd(data: FrfData,
                output: Annotated[list[str], typer.Option(
                    "--output", help="Sensor column named as the plant output (pot, acc, "
                                     "gauge, ...) or COLUMN=SENSOR; repeat or separate by "
                                     "commas.")],
                free: Annotated[list[str], typer.Option(
                    "--free", help="Parameter to fit, a dotted path of the rig file (beam.EI, "
                                   "servo.tach_gain, micro.links[0].mass), optionally =LO:HI "
                                   "(default: a decade either way); repeat or separate by "
                                   "commas.")],
                params: Params = DEFAULT_RIG,
                input: Annotated[str, typer.Option(
                    "--input", "-i", help="Input column, named as the plant input (Va, "
                                          "torque, ...) or COLUMN=INPUT.")] = "Va",
                fs: Fs = None, nperseg: Nperseg = None, periodic: Periodic = False,
                fmin: Fmin = None, fmax: Fmax = None,
                sampling: Annotated[str, typer.Option(
                    "--sampling", help="zoh (input held between samples, as a DAQ does) | "
                                       "continuous.")] = "zoh",
                columns: Columns = None, gain_unit: GainUnit = None,
                phase_unit: PhaseUnit = None,
                out: with_help(Out, "Write the fitted rig (TOML).") = None,
                as_json: Json = False) -> None:
    """Fit physical rig parameters jointly to several sensors' FRFs, with 90 % intervals."""
    check_out(out=out)
    from ..identify.physical import greybox_file  # lazy: keeps fsms --help free of SymPy/SciPy

    d = greybox_file(data, params, input, parse_list(output), parse_list(free), fs=fs,
                     nperseg=nperseg, periodic=periodic, fmin_hz=fmin, fmax_hz=fmax,
                     sampling=sampling, out=out, columns=columns, gain_unit=gain_unit,
                     phase_unit=phase_unit)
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
    for n in d.get("notes", ()):
        typer.echo(f"note: {n}")
    for w in d["warnings"]:
        typer.echo(f"warning: {w}")
    if out is not None:
        typer.echo(f"fitted rig written to {out}")
