"""``fsms params | model | modes | tf``: the rig, its equations, modes and transfer functions."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .options import (
    DEFAULT_RIG,
    Q0,
    Basis,
    Formulation,
    Json,
    Modes,
    Params,
    Spin,
    UserError,
    deprecated,
    emit_json,
    load_rig,
    parse_list,
    parse_q0,
    warn,
)

__all__ = ["compile_cmd", "model_cmd", "modes_cmd", "params_cmd", "tf_cmd"]


def params_cmd(name: Annotated[str | None, typer.Argument(
                   help="Preset name or TOML path to print as a complete, commented TOML "
                        "file.")] = None,
               as_json: Json = False) -> None:
    """List the presets, or print one as a TOML file to copy and edit."""
    from ..params import (  # lazy: keeps fsms --help free of SymPy/SciPy
        list_presets,
        load_params,
        to_dict,
        to_toml,
    )

    if name is None:
        presets = list_presets()
        if as_json:
            emit_json({"presets": presets, "default": DEFAULT_RIG})
            return
        for preset, desc in presets.items():
            typer.echo(f"{preset:12s} {desc}" + ("  (default)" if preset == DEFAULT_RIG
                                                 else ""))
        return
    p = load_params(name)
    if as_json:
        emit_json(to_dict(p))
        return
    typer.echo(to_toml(p))


def model_cmd(params: Params = DEFAULT_RIG, modes: Modes = None, basis: Basis = None,
              formulation: Formulation = None, q0: Q0 = None,
              latex: Annotated[bool, typer.Option(
                  "--latex", help="Print the symbolic equations (paper eq. 8 form) as "
                                  "LaTeX.")] = False,
              as_json: Json = False) -> None:
    """Equations of motion: M(q), K, B (and D) at q0; eq. 9 coefficients for 1 link/1 mode.

    Units: M in kg, kg m, kg m^2 by row/column (rad and m coordinates), K in N/m, B in 1 (joint
    rows) and 1/m (modal rows of the paper formulation).
    """
    from ..model.summary import model_summary  # lazy: keeps fsms --help free of SymPy/SciPy

    rig = load_rig(params, modes, basis, formulation)
    summary = model_summary(rig, parse_q0(q0))
    latex_text = summary.pop("latex")
    if latex and as_json:
        emit_json({"latex": latex_text})
        return
    if latex:
        typer.echo(latex_text)
        return
    if as_json:
        emit_json(summary)
        return
    from ..report.demo import print_model_summary  # lazy: keeps fsms --help free of SymPy/SciPy

    print_model_summary(summary)


def modes_cmd(params: Params = DEFAULT_RIG, modes: Modes = None, basis: Basis = None,
              formulation: Formulation = None, q0: Q0 = None,
              joint: Annotated[str, typer.Option(
                  "--joint", help="free | locked: the micro joints' condition for the linear "
                                  "modes.")] = "free",
              spin: Spin = 0.0, as_json: Json = False) -> None:
    """Natural frequencies (Hz) and damping ratios about q0; rigid-body modes dropped.

    With --spin (rad/s): frequencies seen in the frame turning with the slew; a negative
    damping ratio means the steady state is unstable.
    """
    from ..lti.linearization import modes as modal  # lazy: keeps fsms --help free of SymPy/SciPy
    from ..model.compile import build_model  # lazy: keeps fsms --help free of SymPy/SciPy
    from ..simulate.scenarios import spin_warning  # lazy: keeps fsms --help free of SymPy/SciPy

    rig = load_rig(params, modes, basis, formulation)
    m = build_model(rig)
    q = parse_q0(q0)
    res = modal(m, q, joint, spin=spin)
    if spin:
        warn(spin_warning(m, q, spin))
    data = {"params": rig.name, "formulation": m.spec.formulation, "basis": m.spec.basis,
            "modes": m.n_modes, "joints": joint, "q0": q or [0.0] * m.n_links,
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


_TF_INPUTS = {"Va": "Va", "torque": "torque", "base": "base_slew", "base-slew": "base_slew",
              "base-radial": "base_radial"}


def tf_cmd(params: Params = DEFAULT_RIG,
           input: Annotated[str, typer.Option(
               "--input", "-i", help="Va (servo reference, V) | torque (joint 1, N m) | base "
                                     "(slew accel., rad/s^2) | base-radial (m/s^2).")] = "Va",
           output: Annotated[str, typer.Option(
               "--output", help="pot | acc | gauge (sensor voltages, V) | strain (-) | tip (m)"
                                " | tip_acceleration (m/s^2) | q_r1 (rad) | torque (N m)."
                                )] = "strain",
           output_old: Annotated[str | None, typer.Option(
               "-o", hidden=True, help="Deprecated spelling of --output (-o is an output "
                                       "file everywhere).")] = None,
           q0: Q0 = None, modes: Modes = None,
           bode: Annotated[Path | None, typer.Option(
               "--bode", help="Write a Bode plot (PNG).")] = None,
           pzmap: Annotated[Path | None, typer.Option(
               "--pzmap", help="Write a pole-zero map (PNG).")] = None,
           symbolic: Annotated[bool, typer.Option(
               "--symbolic", help="Print the symbolic eqs. 13-14 coefficients (1 link, 1 "
                                  "mode) as LaTeX.")] = False,
           spin: Spin = 0.0, as_json: Json = False) -> None:
    """Transfer function of servo + mechanism + sensors about q0: H(s) = k prod(s-z)/prod(s-p).

    s in rad/s; modes printed in Hz.
    """
    if output_old is not None:
        deprecated("`fsms tf -o SIGNAL`", "--output SIGNAL")
        output = output_old
    if input not in _TF_INPUTS:
        raise UserError(f"--input: unknown input {input!r}; expected one of "
                        f"{', '.join(_TF_INPUTS)}")
    rig = load_rig(params, modes)
    if symbolic:
        from ..lti.symbolic import servo_transfer  # lazy: keeps fsms --help free of SymPy/SciPy

        text = servo_transfer().latex()
        if as_json:
            emit_json({"latex": text})
        else:
            typer.echo(text)
        return
    from ..lti.transfer import transfer_function  # lazy: keeps fsms --help free of SymPy/SciPy
    from ..model.compile import build_model  # lazy: keeps fsms --help free of SymPy/SciPy

    m = build_model(rig)
    q = parse_q0(q0)
    h = transfer_function(m, _TF_INPUTS[input], output, q, spin=spin)
    if spin:
        from ..simulate.scenarios import spin_warning  # lazy: keeps fsms --help free of SymPy/SciPy

        warn(spin_warning(m, q, spin))
    data = {"params": rig.name, "input": input, "output": output, "spin": spin,
            "poles": [[float(p.real), float(p.imag)] for p in h.poles],
            "zeros": [[float(z.real), float(z.imag)] for z in h.zeros],
            "gain": h.gain, "delay": h.delay, "modes": h.modes()}
    if bode or pzmap:
        from ..report.plots import (  # lazy: keeps fsms --help free of SymPy/SciPy
            bode_plot,
            pole_zero_plot,
        )

        if bode:
            bode_plot(h, bode, title=f"{rig.name}: {output} / {input}")
        if pzmap:
            pole_zero_plot(h, pzmap, title=f"{rig.name}: {output} / {input}")
    if as_json:
        emit_json(data)
        return
    typer.echo(f"{rig.name}: {output} / {input}, gain {h.gain:.6g}, {len(h.zeros)} zeros, "
               f"{len(h.poles)} poles" + (f", delay {h.delay:g} s" if h.delay else ""))
    for md in data["modes"]:
        typer.echo(f"  mode {md['f_hz']:10.4f} Hz   zeta {md['zeta']:.4f}")


def compile_cmd(params: Annotated[str, typer.Option(
                    "--params", "-p", help="Rig(s) to compile for: preset names or TOML paths, "
                                           "comma-separated, or 'all' (every preset); "
                                           f"default {DEFAULT_RIG}.")] = DEFAULT_RIG,
                only: Annotated[str | None, typer.Option(
                    "--only", help="Commands to compile for, comma-separated: simulate, "
                                   "control, tune (default: all three).")] = None,
                as_json: Json = False) -> None:
    """Compile the kernels of simulate, control and tune for rigs now: later runs start at once."""
    from ..warm import COMMANDS, warm  # lazy: keeps fsms --help free of SymPy/numba

    rigs = parse_list([params])
    if not rigs:
        raise UserError("--params: name at least one rig")
    commands = tuple(parse_list([only])) if only else COMMANDS

    def tell(e):
        if not as_json:
            note = f" ({e['message']})" if e["status"] != "ok" else ""
            typer.echo(f"{e['params']} {e['command']}: {e['status']}, {e['seconds']:.1f} s{note}")

    entries = warm(rigs, commands, report=tell)
    if as_json:
        emit_json({"compiled": entries})
