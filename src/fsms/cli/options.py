"""The options every command group shares, as ``Annotated`` types, and their parsers.

One definition per option: the same name, short flag, type, default and help wherever it
appears (``tests/test_cli_options.py`` walks the command tree and checks it). Options whose
default depends on the command (``--duration``, ``--law``, ``--tip-impulse``, ``--seed``)
default to ``None`` here and the command's domain function supplies its own default, which
the help text states.

Nothing here imports more than typer and the standard library: ``fsms --help`` must not
load NumPy's heavier neighbours (SymPy, SciPy, numba, matplotlib, h5py, python-control).
"""

from __future__ import annotations

import ast
import copy
import json
import math
import operator
from pathlib import Path
from typing import Annotated, Any

import typer

from ..errors import InputError

__all__ = [
    "DEFAULT_RIG", "LAWS", "UserError", "check_law", "check_out", "check_run_size",
    "emit_json", "given", "load_rig",
    "parse_complex_list", "parse_list", "parse_q0", "warn",
]

# The one default rig: the lab rig with a velocity servo and sensors, so every command
# (tf, control, rt and greybox need the servo) runs with it; see docs/decisions.md.
DEFAULT_RIG = "unitau"

# The control laws, one vocabulary for every command that chooses a law (control, tune,
# rt run). Each command runs a subset and says so in one line for the others.
LAWS = {
    "off": "no control (zero command)",
    "coupling": "coupling-momentum modal damping, eqs. 10, 19, 20 (gain g in 1/s)",
    "velocity": "coupling law in velocity form for a servoed joint",
    "rns": "reaction null-space damping",
    "place": "state feedback, pole placement (--poles)",
    "lqr": "state feedback, LQR (--q, --r)",
    "strain": "strain feedback (gain in V/V)",
    "strain-rate": "strain-rate feedback (gain in V s/V)",
}


class UserError(InputError):
    """A problem with what the user asked for on the command line (one line, exit 2)."""


# ------------------------------------------------------------------ shared option types

PARAMS_HELP = (f"Rig: a preset name (see `fsms params`) or a rig TOML file. Default "
               f"{DEFAULT_RIG}, the same for every command.")

Params = Annotated[str, typer.Option("--params", "-p", help=PARAMS_HELP)]
Modes = Annotated[int | None, typer.Option(
    "--modes", "-n", help="Number of assumed beam modes, 1..12 (default: the rig file's "
                          "model.modes).")]
Basis = Annotated[str | None, typer.Option(
    "--basis", help="Admissible functions: polynomial | clamped-free | junkins (paper eq. 3).")]
Formulation = Annotated[str | None, typer.Option(
    "--formulation", help="full (exact planar kinematics) | paper (eqs. 2, 6-9 as printed) "
                          "| lumped.")]
Q0 = Annotated[list[str] | None, typer.Option(
    "--q0", help="Joint angle(s), rad, of the configuration to evaluate/linearize about; "
                 "repeat or separate by commas for several links; 'pi/3' is accepted. "
                 "Default 0.")]
Json = Annotated[bool, typer.Option("--json", help="Print the result as machine-readable "
                                                   "JSON on stdout.")]
Out = Annotated[Path | None, typer.Option("--out", "-o", help="Output file.")]
Plot = Annotated[Path | None, typer.Option("--plot", help="Write a plot (PNG).")]
Fs = Annotated[float | None, typer.Option(
    "--fs", help="Sampling rate, Hz (when the file has no time column / rate).")]
Fmin = Annotated[float | None, typer.Option("--fmin", help="Lowest line to fit, Hz.")]
Fmax = Annotated[float | None, typer.Option("--fmax", help="Highest line to fit, Hz.")]
Columns = Annotated[str | None, typer.Option(
    "--columns", help="Names of the columns of a text file without a header line, in order, "
                      "e.g. t,u,y (also renames a header's).")]
GainUnit = Annotated[str | None, typer.Option(
    "--gain-unit", help="FRF text file: the gain column is dB | linear (default: dB when its "
                        "header says [dB] or _db, else linear).")]
PhaseUnit = Annotated[str | None, typer.Option(
    "--phase-unit", help="FRF text file: the phase column is deg | rad (default: from its "
                         "header, [deg]/[rad] or _deg/_rad).")]
Nperseg = Annotated[int | None, typer.Option(
    "--nperseg", help="Welch segment length, samples.")]
Periodic = Annotated[bool, typer.Option(
    "--periodic", help="Whole-period DFTs of a periodic/multisine input.")]
Rate = Annotated[float, typer.Option("--rate", help="Controller / loop rate, Hz.")]
Duration = Annotated[float | None, typer.Option("--duration", "-T", help="Duration, s.")]
Seed = Annotated[int | None, typer.Option("--seed", help="Seed of the random numbers.")]
Spin = Annotated[float, typer.Option(
    "--spin", help="Constant macro slew rate, rad/s: about the steady state in the turning "
                   "frame (joints held at q0; formulation full).")]
TipImpulse = Annotated[float | None, typer.Option(
    "--tip-impulse", help="Impulse struck sideways at the beam tip at t = 0, N s.")]
Law = Annotated[str | None, typer.Option(
    "--law", help="Control law: " + " | ".join(LAWS) + ".")]
Gain = Annotated[float | None, typer.Option(
    "--gain", help="Gain of --law (coupling: modal damping gain g, 1/s; strain: V/V; "
                   "strain-rate: V s/V).")]
Poles = Annotated[list[str] | None, typer.Option(
    "--poles", help="Closed-loop poles, rad/s, e.g. -2+13j; repeat or separate by commas "
                    "(place; conjugate pairs).")]


# the macro-move options fsms move, fsms move-map and fsms rt run --experiment move share
Shaper = Annotated[str | None, typer.Option(
    "--shaper", help="none | zv | zvd | zvdd | ei: input shaper on the beam's locked modes.")]
ShaperModes = Annotated[int, typer.Option(
    "--shaper-modes", help="Locked modes the shaper cancels (convolved), default 1.")]
VTol = Annotated[float, typer.Option(
    "--v-tol", help="EI tolerable residual vibration, fraction (default 0.05).")]
Settle = Annotated[float, typer.Option(
    "--settle", help="Simulated time after the move, s (default 3).")]


def with_help(kind: Any, text: str) -> Any:
    """``kind`` (one of the types above) with a command's own help text: only the text may
    differ between commands, never the name, flag, type or default."""
    info = copy.copy(kind.__metadata__[0])
    info.help = text
    return Annotated[kind.__origin__, info]


# ------------------------------------------------------------------ parsers

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.USub: operator.neg, ast.UAdd: operator.pos}


_MAX_ANGLE_TEXT = 100
_MAX_ANGLE = 1e4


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
        raise UserError("not an angle")
    shown = text if len(text) <= 40 else text[:37] + "..."
    # an angle is short: a long text (a 400-digit number, 5000 nested signs) is refused
    # before the parser, whose recursion it could exhaust
    if len(text) > _MAX_ANGLE_TEXT:
        raise UserError(f"--q0: {shown!r} is too long for an angle in rad "
                        f"(at most {_MAX_ANGLE_TEXT} characters, e.g. 0.5 or pi/3)")
    try:
        value = ev(ast.parse(text.strip(), mode="eval"))
    except (SyntaxError, UserError, ZeroDivisionError, OverflowError, RecursionError,
            MemoryError):
        raise UserError(f"--q0: cannot read {shown!r} as an angle in rad (e.g. 0.5 or pi/3)") \
            from None
    if not math.isfinite(value):
        raise UserError(f"--q0: angle must be finite (got {shown!r})")
    if abs(value) > _MAX_ANGLE:  # cos/sin of such a number is rounding noise
        raise UserError(f"--q0: angle {value:.3g} rad is outside +-{_MAX_ANGLE:g} rad")
    return value


def parse_list(values: list[str] | None) -> list[str]:
    """A repeat-or-comma list option: ``--x a --x b,c`` -> ``[a, b, c]``."""
    return [part.strip() for v in values or () for part in v.split(",") if part.strip()]


def parse_q0(values: list[str] | None) -> list[float] | None:
    items = parse_list(values)
    return [_eval_angle(v) for v in items] if items else None


def parse_complex_list(values: list[str] | None, option: str) -> list[complex]:
    out = []
    for v in parse_list(values):
        try:
            out.append(complex(v.replace(" ", "")))
        except ValueError:
            raise UserError(f"{option}: cannot read {v!r} as a complex number (e.g. -2+13j)") \
                from None
    return out


# A simulated controller runs at most this fast, Hz (the real-time loop's limit too), and
# one run holds at most this many controller samples (about 1.6 h at 20 kHz, some GiB of
# results): beyond that a run would allocate for ever (control --duration 1e9 asked for
# 7 TiB) or never end (--rate 1e7); refused before anything is built.
MAX_RATE_HZ = 20000.0
MAX_RUN_SAMPLES = 1e8


def check_run_size(rate: float, duration: float | None, default_duration: float) -> None:
    """``--rate`` within 0 .. MAX_RATE_HZ and ``--duration`` x ``--rate`` within
    MAX_RUN_SAMPLES (one line naming the option otherwise)."""
    if not (math.isfinite(rate) and 0 < rate <= MAX_RATE_HZ):
        raise UserError(f"--rate must be > 0 and at most {MAX_RATE_HZ:g} Hz (got {rate:g})")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise UserError(f"--duration must be positive and finite in s (got {duration:g})")
    n = (default_duration if duration is None else duration) * rate
    if n > MAX_RUN_SAMPLES:
        raise UserError(f"--duration x --rate is {n:.3g} controller samples (at most "
                        f"{MAX_RUN_SAMPLES:.3g}): use a shorter --duration or a lower --rate")


def check_out(**paths: Path | None) -> None:
    """Output files (``out=``, ``plot=``) must go into an existing directory: said before
    the run, not after a long fit (one line naming the option)."""
    for option, path in paths.items():
        if path is None:
            continue
        parent = Path(path).parent
        if not parent.is_dir():
            raise UserError(f"--{option}: directory {str(parent)!r} does not exist "
                            f"(for {str(path)!r})")
        if Path(path).is_dir():
            raise UserError(f"--{option}: {str(path)!r} is a directory, not a file name")


def given(**kw: Any) -> dict[str, Any]:
    """The keyword arguments the user gave (not ``None``): the domain function's own
    defaults apply to the rest."""
    return {k: v for k, v in kw.items() if v is not None}


def check_law(command: str, law: str, runs: tuple[str, ...]) -> str:
    """``law`` if ``command`` runs it; else one line naming what it does run."""
    if law not in LAWS:
        raise UserError(f"--law: unknown law {law!r}; expected one of {', '.join(LAWS)}")
    if law not in runs:
        raise UserError(f"--law: `fsms {command}` cannot run law {law!r} (it runs "
                        f"{', '.join(runs)})")
    return law


def load_rig(params: str, modes: int | None = None, basis: str | None = None,
             formulation: str | None = None):
    """Load ``--params`` and apply the [model] overrides given on the command line."""
    from ..params import load_params  # lazy: keeps fsms --help free of SymPy/SciPy

    p = load_params(params)
    return p.with_model(n_modes=modes, basis=basis, formulation=formulation)


def emit_json(data: Any) -> None:
    typer.echo(json.dumps(data, indent=2, allow_nan=False))


def warn(message: str | None) -> None:
    """A one-line warning on stderr (nothing for ``None``)."""
    if message:
        typer.echo(f"warning: {' '.join(str(message).split())}", err=True)


def deprecated(old: str, new: str) -> None:
    """The one-line notice of a deprecated spelling (see CHANGELOG.md)."""
    typer.echo(f"warning: {old} is deprecated, use {new} (see CHANGELOG.md)", err=True)
