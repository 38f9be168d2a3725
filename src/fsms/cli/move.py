"""``fsms move``: a macro slew and how the end point settles after it (issue 20, first
part): the nonlinear model with the micro joints locked, the slew planned as a rest-to-rest
profile, unshaped and, with ``--shaper``, input-shaped on the beam's locked modes at the
configuration.  Damping laws during the move and end-point compensation are not in it yet.

The end-point error is the distance of the end effector from where the rigid (undeformed)
system puts it, in the frame turning with the macro slew; its settling time to a tolerance
is the time (from the start of the move) after which the error stays within the
tolerance to the end of the record, for at least one period of the first locked mode
(else "not settled": simulate longer with ``--settle``).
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
    Modes,
    Params,
    Plot,
    UserError,
    check_out,
    emit_json,
    load_rig,
    parse_list,
    parse_q0,
    warn,
)

__all__ = ["move_cmd", "run_move"]

_O = typer.Option
SHAPER_CHOICES = ("none", "zv", "zvd", "zvdd", "ei")


def _settling_time(t, err, tol: float, hold: float):
    """First sample time (s) after which the error stays within ``tol`` to the record's
    end; None unless it then stays there for at least ``hold`` s (one period of the first
    mode: a zero crossing of the vibration near the end is not settling)."""
    import numpy as np  # lazy: keeps fsms --help free of NumPy

    above = np.flatnonzero(err > tol)
    if above.size == 0:
        return 0.0
    if above[-1] == err.size - 1 or t[-1] - t[above[-1] + 1] < hold:
        return None
    return float(t[above[-1] + 1])


def run_move(model, slew: float, move_time: float | None, *, profile_name: str = "quintic",
             vmax: float | None = None, amax: float | None = None, shaper: str = "none",
             shaper_modes: int = 1, v_tol: float = 0.05, shaper_from=None, q0=None,
             settle: float = 3.0,
             tolerances=(1e-3, 1e-4), warn_fn=None) -> tuple[dict, dict]:
    """Simulate the slew (rad) unshaped and, with ``shaper``, shaped (on the model's locked
    modes at ``q0``, or on the modes of ``shaper_from``: an identification result, see
    :func:`fsms.control.shaping.from_identified`); returns (summary,
    histories: strategy -> (t, end-point error m, the SimulationResult))."""
    import numpy as np  # lazy: keeps fsms --help free of NumPy

    from ..control import shaping  # lazy: keeps fsms --help free of SciPy
    from ..errors import InputError  # lazy: as above
    from ..lti.linearization import check_q0  # lazy: as above
    from ..lti.linearization import modes as _modes  # lazy: as above
    from ..simulate import simulate  # lazy: as above
    from ..simulate.profiles import profile  # lazy: as above
    from ..simulate.scenarios import (  # lazy: as above
        BaseMotion,
        base_motion_warning,
        check_move_envelope,
    )

    if not model.has_base_motion:
        raise InputError("fsms move needs a rig with macro motion (formulation 'full')")
    if shaper_from is not None and shaper == "none":
        raise InputError("--shaper-from needs --shaper (zv, zvd, zvdd or ei)")
    if shaper not in SHAPER_CHOICES:
        raise InputError(f"--shaper: expected one of {', '.join(SHAPER_CHOICES)} "
                         f"(got {shaper!r})")
    if int(shaper_modes) < 1:
        raise InputError(f"--shaper-modes must be >= 1 (got {shaper_modes})")
    settle = float(settle)
    if not (math.isfinite(settle) and settle > 0):
        raise InputError(f"--settle must be > 0 s (got {settle:g})")
    tols = [float(v) for v in tolerances]
    if not tols or any(not (math.isfinite(v) and v > 0) for v in tols):
        raise InputError("--tol: tolerances must be positive lengths in m")
    q = check_q0(model, q0)
    joints = q[:model.n_links]
    move = profile(profile_name, slew, move_time, vmax=vmax, amax=amax)
    T = float(move.breakpoints()[-1])
    strategies = {"none": (move, None)}
    if shaper != "none":
        which = tuple(range(int(shaper_modes)))
        if shaper_from is None:
            s = shaping.from_model(shaper, model, joints, modes=which, v_tol=v_tol)
        else:
            s = shaping.from_identified(shaper, shaper_from, modes=which, v_tol=v_tol)
        strategies["shaping"] = (s.shape(move), s)
    period = 1.0 / float(_modes(model, joints, "locked").frequencies_hz[0])
    rigid = model.outputs(np.concatenate([joints, np.zeros(model.n_modes)]),
                          np.zeros(model.n))
    out, hist = {}, {}
    for name, (cmd, sh) in strategies.items():
        t_cmd = T + (sh.duration if sh is not None else 0.0)
        base = BaseMotion(slew=cmd)
        if warn_fn is not None:
            warn_fn(base_motion_warning(model, base, t_cmd, q))
        res = simulate(model, t_cmd + settle, q0=q, joints="locked", base=base, dt=1e-3,
                       rtol=1e-8)
        if res.status == "failed":
            raise InputError(f"the {name} move's simulation failed: {res.message}")
        check_move_envelope(model, base, t_cmd, q, res)  # > 1 % off the exact beam: refuse
        t = res["t"]
        err = np.hypot(res["end_effector_x"] - rigid["end_effector_x"],
                       res["end_effector_y"] - rigid["end_effector_y"])
        after = t >= t_cmd
        _, rate, acc = cmd.derivatives(t)
        out[name] = {
            "move_time_s": t_cmd,
            "settling_time_s": {f"{v:g}": _settling_time(t, err, v, period) for v in tols},
            "residual_end_point_m": float(np.max(err[after])),
            "residual_tip_displacement_m": float(np.max(np.abs(res["tip_displacement"][after]))),
            "peak_end_point_error_m": float(np.max(err)),
            "peak_slew_rate_rad_s": float(np.max(np.abs(rate))),
            "peak_slew_acceleration_rad_s2": float(np.max(np.abs(acc))),
            "shaper": sh.to_dict() if sh is not None else None,
        }
        hist[name] = (t, err, res)
    summary = {"params": model.params.name, "q0": [float(v) for v in joints],
               "shaper_from": None if shaper_from is None else str(shaper_from),
               "slew_deg": math.degrees(slew), "profile": profile_name, "profile_time_s": T,
               "settle_s": settle, "joints": "locked", "strategies": out}
    return summary, hist


def _plot(path: Path, hist: dict, title: str, tols) -> None:
    from .._figures import subplots  # lazy: plotting only when asked

    fig, ax = subplots(figsize=(7, 4), constrained_layout=True)
    for name, (t, err, _) in hist.items():
        ax.semilogy(t, err * 1e3 + 1e-9, label=name)
    for v in tols:
        ax.axhline(v * 1e3, color="0.5", lw=0.8, ls="--")
    ax.set_ylim(bottom=min(tols) * 1e3 / 100)  # zero crossings would fill decades
    ax.set_xlabel("t (s)")
    ax.set_ylabel("end-point error (mm)")
    ax.set_title(title)
    ax.legend()
    fig.savefig(path, dpi=120)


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
        shaper: Annotated[str, _O(
            "--shaper", help="none | zv | zvd | zvdd | ei: input shaper on the beam's locked "
                             "modes at --q0 (compared with the unshaped move).")] = "none",
        shaper_modes: Annotated[int, _O(
            "--shaper-modes", help="Locked modes the shaper cancels (convolved), default "
                                   "1.")] = 1,
        v_tol: Annotated[float, _O("--v-tol", help="EI tolerable residual vibration, "
                                                   "fraction (default 0.05).")] = 0.05,
        shaper_from: Annotated[Path | None, _O(
            "--shaper-from", help="Design the shaper on identified modes: the JSON of "
                                  "`fsms identify --json` or `fsms damping --json`.")] = None,
        q0: Q0 = None,
        settle: Annotated[float, _O("--settle", help="Simulated time after the move, s "
                                                     "(default 3).")] = 3.0,
        tol: Annotated[list[str] | None, _O(
            "--tol", help="Settling tolerances of the end point, m (default 1e-3,1e-4).")]
        = None,
        modes: Modes = None, basis: Basis = None,
        plot: Plot = None, as_json: Json = False) -> None:
    """Slew the macro manipulator and report how the end point settles (shaped or not).

    The micro joints are locked; damping laws during the move and end-point compensation
    are not part of this command yet.
    """
    check_out(plot=plot)
    try:
        tols = [float(v) for v in parse_list(tol)] if tol else [1e-3, 1e-4]
    except ValueError:
        raise UserError(f"--tol: expected lengths in m (got {','.join(tol)!r})") from None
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
    from ..model.compile import build_model  # lazy: keeps fsms --help free of SymPy/SciPy

    rig = load_rig(params, modes, basis)
    model = build_model(rig)
    summary, hist = run_move(
        model, math.radians(slew), move_time, profile_name=profile_name,
        vmax=None if vmax is None else math.radians(vmax),
        amax=None if amax is None else math.radians(amax), shaper=shaper,
        shaper_modes=shaper_modes, v_tol=v_tol, shaper_from=shaper_from, q0=parse_q0(q0),
        settle=settle,
        tolerances=tols, warn_fn=warn)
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
                   f"residual end point {r['residual_end_point_m'] * 1e3:.4g} mm")
