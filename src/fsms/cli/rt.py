"""``fsms rt run | replay``: the real-time digital control loop (the paper's DACS)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from .options import (
    DEFAULT_RIG,
    Q0,
    Duration,
    Gain,
    Json,
    Law,
    Out,
    Params,
    Rate,
    Seed,
    UserError,
    check_law,
    check_out,
    deprecated,
    emit_json,
    parse_list,
    parse_q0,
    with_help,
)

__all__ = ["RT_LAWS", "rt_app"]

# the laws of options.LAWS the loop runs (checked against fsms.realtime.laws.LAWS in tests)
RT_LAWS = ("off", "strain", "strain-rate", "coupling")

rt_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None,
                     help="Real-time digital control (the paper's DACS): run the loop on a "
                          "DAQ back end (virtual rig by default), replay a log.")


@rt_app.command("run", short_help="Run the fixed-rate loop: read, estimate, control, "
                                   "write, log.")
def rt_run_cmd(
    backend: Annotated[str, typer.Option(
        "--backend", help="virtual (simulated rig) | nidaqmx (NI boards) | labjack | mcc | "
                          "firmata | serial (the hardware ones need --daq-config; see "
                          "docs/howto/daq-*.md).")] = "virtual",
    params: with_help(Params, "Rig: a preset name (see `fsms params`) or a rig TOML file; "
                              f"the virtual plant, and the sensor gains the estimates use. "
                              f"Default {DEFAULT_RIG}, the same for every command.")
    = DEFAULT_RIG,
    rig_old: Annotated[str | None, typer.Option(
        "--rig", hidden=True, help="Deprecated spelling of --params.")] = None,
    controller: Annotated[Path | None, typer.Option(
        "--controller", help="Controller TOML file (table 'controller': law and gain, or "
                             "class; see docs/realtime.md).")] = None,
    law: with_help(Law, "Control law: off (default) | strain | strain-rate (built-in "
                        "placeholders) | coupling (fsms.control's coupling-momentum damping); "
                        "velocity, rns, place and lqr run in `fsms control`.") = None,
    gain: Gain = None,
    rate: with_help(Rate, "Loop rate, Hz (1..20000).") = 1000.0,
    duration: with_help(Duration, "Run time, s (required; then the outputs ramp to "
                                  "zero).") = None,
    log: Annotated[Path | None, typer.Option(
        "--log", help="Run log to write (HDF5, .h5; required).")] = None,
    experiment: Annotated[str | None, typer.Option(
        "--experiment", help="decay (tap, free/controlled decay) | noise (random excitation "
                             "for identification) | move (a macro slew, fsms move's "
                             "scenario: --slew, --time, --profile, --shaper, --q0).")]
    = None,
    daq_config: Annotated[Path | None, typer.Option(
        "--daq-config", help="DAQ TOML: tables 'daq' (hardware channels), 'safety' (limits), "
                             "'virtual' (simulated board).")] = None,
    fault: Annotated[list[str] | None, typer.Option(
        "--fault", help="Inject a fault (virtual): KIND[:CHANNEL]@T[+DUR][=VALUE], KIND "
                        "dropout|stuck|spike|late; repeat or separate by commas.")] = None,
    monitor: Annotated[bool, typer.Option(
        "--monitor", help="Serve a live monitor page.")] = False,
    monitor_host: Annotated[str, typer.Option(
        "--monitor-host", help="Monitor address (default loopback only).")] = "127.0.0.1",
    monitor_port: Annotated[int, typer.Option(
        "--monitor-port", help="Monitor port (0: any).")] = 8765,
    monitor_allow_remote: Annotated[bool, typer.Option(
        "--monitor-allow-remote", help="Allow a non-loopback --monitor-host (whoever "
                                       "reaches it with the URL can stop the run).")] = False,
    realtime: Annotated[str, typer.Option(
        "--realtime", help="auto | on | off: SCHED_FIFO, CPU pinning, mlockall (auto falls "
                           "back where refused).")] = "auto",
    seed: with_help(Seed, "Seed of the noise (excitation, virtual sensors).") = None,
    slew: Annotated[float, typer.Option(
        "--slew", help="--experiment move: macro slew, deg (default 90).")] = 90.0,
    move_time: Annotated[float | None, typer.Option(
        "--time", help="--experiment move: duration of the slew profile, s (default 1; "
                       "with --vmax and --amax and no --time: the shortest they allow).")]
    = None,
    profile_name: Annotated[str, typer.Option(
        "--profile", help="--experiment move: quintic | minimum-jerk | cycloidal | "
                          "trapezoidal.")] = "quintic",
    vmax: Annotated[float | None, typer.Option(
        "--vmax", help="--experiment move: slew-rate limit, deg/s.")] = None,
    amax: Annotated[float | None, typer.Option(
        "--amax", help="--experiment move: slew-acceleration limit, deg/s^2.")] = None,
    shaper: Annotated[str | None, typer.Option(
        "--shaper", help="--experiment move: none | zv | zvd | zvdd | ei, on the beam's "
                         "locked modes at --q0.")] = None,
    shaper_modes: Annotated[int, typer.Option(
        "--shaper-modes", help="--experiment move: locked modes the shaper cancels "
                               "(default 1).")] = 1,
    q0: with_help(Q0, "--experiment move: the micro joint angles, rad (the virtual rig "
                      "starts there; the shaper is designed there).") = None,
    tol: Annotated[list[str] | None, typer.Option(
        "--tol", help="--experiment move: settling tolerances of the end point, m "
                      "(default 1e-3,1e-4).")] = None,
    compensate: Annotated[bool, typer.Option(
        "--compensate", help="--experiment move with --law coupling: the micro joint also "
                             "holds the end point on the planned path (fsms move's "
                             "compensation).")] = False,
    as_json: Json = False) -> None:
    """Run the fixed-rate loop: read, estimate, control, write, log.

    Exit code 0 when the run completed (or was stopped from the monitor), 130 after Ctrl-C,
    143 after SIGTERM, 1 when a limit, fault, watchdog or controller error stopped it, 2 for
    bad input.
    """
    if rig_old is not None:
        deprecated("`fsms rt run --rig`", "--params")
        params = rig_old
    if law is not None:
        check_law("rt run", law, RT_LAWS)
    if duration is None:
        raise UserError("--duration (-T) is required: the run time, s")
    if log is None:
        raise UserError("--log is required: the run log to write (HDF5, .h5)")
    from ..realtime.commands import rt_run  # lazy: keeps fsms --help free of SymPy/SciPy

    try:
        tols = [float(v) for v in parse_list(tol)] if tol else None
    except ValueError:
        raise UserError(f"--tol: expected lengths in m (got {','.join(tol)!r})") from None
    # the options fsms move shares (same defaults); a default is passed as "not given", so
    # that only a move option the user set asks for --experiment move
    move = {"slew": None if slew == 90.0 else slew, "time": move_time,
            "profile": None if profile_name == "quintic" else profile_name, "vmax": vmax,
            "amax": amax, "shaper": shaper,
            "shaper_modes": None if shaper_modes == 1 else shaper_modes, "q0": parse_q0(q0),
            "tol": tols, "compensate": True if compensate else None}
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
        res = rt_run(backend=backend, rig=params, controller=controller, law=law, gain=gain,
                     rate=rate, duration=duration, log=log, experiment=experiment,
                     daq_config=daq_config, faults=parse_list(fault), monitor=monitor,
                     monitor_host=monitor_host, monitor_port=monitor_port,
                     monitor_allow_remote=monitor_allow_remote,
                     realtime=realtime, seed=seed, on_event=on_event,
                     on_progress=on_progress, on_start=on_start, move=move)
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
        dry = data.get("dry_run") or {}
        if dry.get("compute_p90_us") and dry.get("achievable_rate_hz"):
            typer.echo(f"  dry run: one cycle (read, compute, write) took "
                       f"{dry['compute_p90_us']:.0f} µs (90th percentile): about "
                       f"{dry['achievable_rate_hz']:.0f} Hz achievable with --backend "
                       f"{backend} ({dry.get('timing') or 'simulated'})")
        for k, v in (data.get("experiment") or {}).items():
            typer.echo(f"  {k}: {v}")
    reason = data["stop_reason"]
    if reason.startswith("interrupted"):
        raise typer.Exit(code=130)
    if reason.startswith("terminated"):
        raise typer.Exit(code=143)
    if reason not in ("completed", "stop button (monitor)"):
        raise typer.Exit(code=1)


@rt_app.command("replay", short_help="Plot a run (q_f, q_r, command, loop timing, events) "
                                      "and print its summary.")
def rt_replay_cmd(log: Annotated[Path, typer.Argument(
                      help="Run log (HDF5) written by `fsms rt run`.")],
                  out: with_help(Out, "PNG to write (default: LOG with .png).") = None,
                  as_json: Json = False) -> None:
    """Plot a run (q_f, q_r, command, loop timing, events) and print its summary."""
    check_out(out=out)
    from ..realtime.commands import rt_replay  # lazy: keeps fsms --help free of SymPy/SciPy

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
