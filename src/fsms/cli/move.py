"""``fsms move``: a macro slew and how the end point settles after it (issue 20), for
the strategies of :mod:`fsms.control.move` (none / shaping / damping / shaping + damping /
+ end-point compensation).  The scenario, strategies and metrics live there; this module
parses the options and prints.  ``run_move`` stays importable here (the first part's
signature: ``run_move(model, slew, move_time, shaper=..., settle=...)``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from .options import (
    DEFAULT_RIG,
    Q0,
    Basis,
    Json,
    Law,
    Modes,
    Params,
    Plot,
    Settle,
    Shaper,
    ShaperModes,
    UserError,
    VTol,
    check_law,
    check_out,
    emit_json,
    load_rig,
    parse_list,
    parse_q0,
    warn,
    with_help,
)

__all__ = ["move_cmd", "run_move"]

_O = typer.Option
STRATEGIES = ("none", "shaping", "damping", "shaping+damping",
              "shaping+damping+compensation")  # fsms.control.move.STRATEGIES (no import)
MOVE_LAWS = ("coupling", "rns")  # fsms.control.move.LAWS (tests/test_cli_options.py checks)


def run_move(model, slew_or_spec, move_time: float | None = None, *, warn_fn=None,
             progress=None, **options) -> tuple[dict, dict]:
    """:func:`fsms.control.move.run_move` with a :class:`~fsms.control.move.MoveSpec`, or
    with the first part's arguments (``slew`` rad, ``move_time``, ``shaper`` ...: the
    unshaped and, with a shaper, the shaped move)."""
    from ..control import move  # lazy: keeps fsms --help free of NumPy/SciPy

    if isinstance(slew_or_spec, move.MoveSpec):
        spec = slew_or_spec
    else:
        names = {"profile_name": "profile", "tolerances": "tolerances"}
        kw = {names.get(k, k): v for k, v in options.items()}
        shaper = kw.setdefault("shaper", "none")
        kw["tolerances"] = tuple(kw.get("tolerances", (1e-3, 1e-4)))
        kw.setdefault("strategies", ("none",) if shaper == "none" else ("none", "shaping"))
        spec = move.MoveSpec(slew=float(slew_or_spec), move_time=move_time, **kw)
    return move.run_move(model, spec, warn_fn=warn_fn, progress=progress)


def _plot(path: Path, hist: dict, title: str, tols) -> None:
    from .._figures import subplots  # lazy: plotting only when asked

    fig, ax = subplots(figsize=(7, 4), constrained_layout=True)
    for name, (t, err, _) in hist.items():
        ax.semilogy(t, err * 1e3 + 1e-9, lw=0.9, label=name)
    for v in tols:
        ax.axhline(v * 1e3, color="0.5", lw=0.8, ls="--")
    ax.set_ylim(bottom=min(tols) * 1e3 / 100)  # zero crossings would fill decades
    ax.set_xlabel("t (s)")
    ax.set_ylabel("end-point error (mm)")
    ax.set_title(title)
    ax.legend()
    fig.savefig(path, dpi=120)


def _strategies(text: str | None, shaper: str | None, law: str | None,
                compensate: bool) -> tuple[str, ...]:
    if text is not None:
        names = [v.strip() for v in text.split(",") if v.strip()]
        if names == ["all"]:
            return STRATEGIES
        bad = [v for v in names if v not in STRATEGIES]
        if bad or not names:
            raise UserError(f"--strategies: unknown {', '.join(bad) or '(none)'}; expected "
                            f"'all' or some of {', '.join(STRATEGIES)}")
        return tuple(names)
    out = ["none"]
    if shaper not in (None, "none"):
        out.append("shaping")
    if law is not None:
        out.append("damping")
        if "shaping" in out:
            out.append("shaping+damping")
    if compensate:
        if "shaping" not in out:
            raise UserError("--compensate is added to shaping + damping: give --shaper too "
                            "(or --strategies all)")
        if "shaping+damping" not in out:
            out.append("shaping+damping")
        out.append("shaping+damping+compensation")
    return tuple(out)


def move_cmd(
        params: Params = DEFAULT_RIG,
        slew: Annotated[float, _O("--slew", help="Macro slew, deg (default 90).")] = 90.0,
        move_time: Annotated[float | None, _O(
            "--time", help="Duration of the slew profile, s (default 1; with --vmax and "
                           "--amax and no --time: the shortest the limits allow).")] = None,
        profile_name: Annotated[str, _O(
            "--profile", help="quintic | minimum-jerk | cycloidal | trapezoidal.")] = "quintic",
        vmax: Annotated[float | None, _O("--vmax", help="Slew-rate limit, deg/s.")] = None,
        amax: Annotated[float | None, _O("--amax", help="Slew-acceleration limit, "
                                                        "deg/s^2.")] = None,
        shaper: with_help(Shaper, "none | zv | zvd | zvdd | ei: input shaper on the beam's locked "
                             "modes at --q0 (default none; zvd when --strategies asks for "
                             "shaping).") = None,
        shaper_modes: ShaperModes = 1,
        v_tol: VTol = 0.05,
        shaper_from: Annotated[Path | None, _O(
            "--shaper-from", help="Design the shaper on identified modes: the JSON of "
                                  "`fsms identify --json` or `fsms damping --json`.")] = None,
        law: with_help(Law, "Damping law during and after the move: coupling | rns (adds "
                            "the damping strategies; default coupling when --strategies "
                            "asks).") = None,
        zeta: Annotated[float | None, _O(
            "--zeta", help="Target damping ratio of the damped mode (default 0.1).")] = None,
        gain: Annotated[float | None, _O(
            "--gain", help="Modal damping gain g, 1/s (instead of --zeta).")] = None,
        estimator: Annotated[str | None, _O(
            "--estimator", help="State the law acts on: kalman (pot + gauge; default with a "
                                "servo) | ideal (the simulation's true state).")] = None,
        k_home: Annotated[float | None, _O(
            "--k-home", help="Rate of the law's return to q0, 1/s (default the law's, "
                             "0.3).")] = None,
        compensate: Annotated[bool, _O(
            "--compensate", help="Add end-point compensation to shaping + damping: the micro "
                                 "joint holds the end point on the planned path.")] = False,
        strategies: Annotated[str | None, _O(
            "--strategies", help="'all' or a comma list of none, shaping, damping, "
                                 "shaping+damping, shaping+damping+compensation.")] = None,
        joint_limit: Annotated[float, _O(
            "--joint-limit", help="Micro joint angle limit about --q0, deg (default 90; the "
                                  "rig files have none).")] = 90.0,
        rate: Annotated[float, _O("--rate", help="Controller / sampled-plant rate, Hz "
                                                 "(default 1000).")] = 1000.0,
        q0: Q0 = None,
        settle: Settle = 3.0,
        tol: Annotated[list[str] | None, _O(
            "--tol", help="Settling tolerances of the end point, m (default 1e-3,1e-4).")]
        = None,
        modes: Modes = None, basis: Basis = None,
        plot: Plot = None, as_json: Json = False) -> None:
    """Slew the macro manipulator and report how the end point settles, per strategy.

    With a velocity servo the micro joint runs on the sampled plant (servo + sensors; the
    strategies without a law hold it at zero command), without one it is locked or
    prescribed by the law.  Settling times are measured from the start of the move.
    """
    check_out(plot=plot)
    try:
        tols = [float(v) for v in parse_list(tol)] if tol else [1e-3, 1e-4]
    except ValueError:
        raise UserError(f"--tol: expected lengths in m (got {','.join(tol)!r})") from None
    if law is not None:
        law = check_law("move", law, MOVE_LAWS)
    names = _strategies(strategies, shaper, law, compensate)
    if shaper is None:
        shaper = "zvd" if any("shaping" in v for v in names) else "none"
    if law is None:
        law = "coupling"
    if zeta is None and gain is None:
        zeta = 0.1
    if move_time is None and (vmax is None or amax is None):
        move_time = 1.0
    if move_time is not None and (vmax is not None or amax is not None):
        from ..simulate.profiles import peak_rate_acceleration  # lazy: keeps --help light

        # checked here in the user's units (deg); the library checks again in rad
        v, a = peak_rate_acceleration(profile_name, slew, move_time)
        if vmax is not None and v > vmax:
            raise UserError(f"--vmax: the {profile_name} slew of {slew:g} deg in "
                            f"{move_time:g} s peaks at {v:.4g} deg/s, above {vmax:g} deg/s")
        if amax is not None and a > amax:
            raise UserError(f"--amax: the {profile_name} slew of {slew:g} deg in "
                            f"{move_time:g} s peaks at {a:.4g} deg/s^2, above {amax:g} "
                            "deg/s^2")
    from ..control.move import MoveSpec  # lazy: keeps fsms --help free of NumPy/SciPy
    from ..model.compile import build_model  # lazy: as above

    rig = load_rig(params, modes, basis)
    model = build_model(rig)
    spec = MoveSpec(
        slew=math.radians(slew), move_time=move_time, profile=profile_name,
        vmax=None if vmax is None else math.radians(vmax),
        amax=None if amax is None else math.radians(amax), shaper=shaper,
        shaper_modes=shaper_modes, v_tol=v_tol, shaper_from=shaper_from, law=law, zeta=zeta,
        gain=gain, estimator=estimator, k_home=k_home, q0=parse_q0(q0), settle=settle,
        tolerances=tuple(tols), rate_hz=rate, joint_limit=math.radians(joint_limit),
        strategies=names)
    summary, hist = run_move(model, spec, warn_fn=warn,
                             progress=None if as_json else
                             (lambda name: typer.echo(f"running {name} ...", err=True)))
    if plot is not None:
        _plot(plot, hist, f"{rig.name}: {slew:g} deg slew", tols)
        summary["plot"] = str(plot)
    if as_json:
        emit_json(summary)
        return
    for name, r in summary["strategies"].items():
        st = ", ".join(f"{k} m: " + ("not settled" if v is None else f"{v:.3f} s")
                       for k, v in r["settling_time_s"].items())
        typer.echo(f"{rig.name} {name}: move {r['move_time_s']:.3f} s, settling ({st}), "
                   f"residual end point {r['residual_end_point_m'] * 1e3:.4g} mm, peak joint "
                   f"{math.degrees(r['peak_joint_angle_rad']):.3g} deg, "
                   f"{r['peak_joint_torque_nm']:.3g} N m")
