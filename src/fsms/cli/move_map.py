"""``fsms move-map``: the settling-time map of ``fsms move``'s slew over micro joint angles
q_r x move times (issue 20, acceptance 4); the cells on local threads or, with
``--scheduler``, on a Dask cluster."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Annotated

import typer

from .options import (
    DEFAULT_RIG,
    Basis,
    Json,
    Modes,
    Out,
    Params,
    Plot,
    Settle,
    Shaper,
    ShaperModes,
    UserError,
    VTol,
    check_out,
    emit_json,
    load_rig,
    parse_list,
    parse_q0,
    with_help,
)

__all__ = ["move_map_cmd", "parse_range"]

_O = typer.Option


def parse_range(option: str, text: str, *, angles: bool = False) -> list[float]:
    """``lo:hi:n`` (n evenly spaced values, both ends included) or one value; angles may
    use ``pi`` (``0:pi/2:20``)."""
    parts = text.split(":")
    try:
        if angles:
            ends = parse_q0(parts[:2]) or []
        else:
            ends = [float(v) for v in parts[:2]]
        n = int(parts[2]) if len(parts) == 3 else 1
    except (ValueError, UserError):
        raise UserError(f"{option}: expected lo:hi:n or one number (got {text!r})") from None
    if len(parts) not in (1, 3) or n < 1 or n > 1000 or not all(map(math.isfinite, ends)):
        raise UserError(f"{option}: expected lo:hi:n with 1 <= n <= 1000, or one number "
                        f"(got {text!r})")
    if len(parts) == 1:
        return ends[:1]
    lo, hi = ends
    if n > 1 and not hi > lo:
        raise UserError(f"{option}: hi must be above lo (got {text!r})")
    return [lo + (hi - lo) * k / (n - 1) for k in range(n)] if n > 1 else [lo]


def _write_csv(path: Path, res) -> None:
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["q_r_rad", "move_time_s", "settling_time_s", "residual_end_point_m",
                    "commanded_move_s", "outside_envelope"])
        for i, q in enumerate(res.q_r):
            for j, t in enumerate(res.move_times):
                s = res.settling_s[i, j]
                w.writerow([f"{q:.6g}", f"{t:.6g}", "" if not math.isfinite(s) else f"{s:.4f}",
                            f"{res.residual_m[i, j]:.6g}", f"{res.move_s[i, j]:.4f}",
                            int(res.outside[i, j])])


def move_map_cmd(
        params: Params = DEFAULT_RIG,
        q_r: Annotated[str, _O(
            "--q-r", help="Micro joint angles, rad: lo:hi:n (default 0:pi/2:20).")]
        = "0:pi/2:20",
        times: Annotated[str, _O(
            "--times", help="Move times (the profile's duration), s: lo:hi:n (default "
                            "0.3:3:20).")] = "0.3:3:20",
        slew: Annotated[float, _O("--slew", help="Macro slew, deg (default 90).")] = 90.0,
        profile_name: Annotated[str, _O(
            "--profile", help="quintic | minimum-jerk | cycloidal | trapezoidal.")] = "quintic",
        shaper: with_help(Shaper, "none | zv | zvd | zvdd | ei: input shaper on the beam's locked "
                             "modes, scheduled over q_r (default none).") = None,
        shaper_modes: ShaperModes = 1,
        v_tol: VTol = 0.05,
        settle: Settle = 3.0,
        tol: Annotated[list[str] | None, _O(
            "--tol", help="Settling tolerance of the end point, m (default 1e-3).")] = None,
        workers: Annotated[int | None, _O("--workers", help="Local threads.")] = None,
        scheduler: Annotated[str | None, _O(
            "--scheduler", help="Address of a running Dask scheduler, e.g. "
                                "tcp://127.0.0.1:8786.")] = None,
        modes: Modes = None, basis: Basis = None,
        out: with_help(Out, "The map as CSV (one row per cell).") = None,
        plot: with_help(Plot, "Heat map of settling time (PNG).") = None,
        as_json: Json = False) -> None:
    """Map the end point's settling time after a macro slew over q_r x move time.

    Each cell is `fsms move --q0 Q_R --time T` of the same slew (micro joints locked); cells
    whose move leaves the model's validity envelope are computed and marked.
    """
    check_out(out=out, plot=plot)
    shaper = shaper or "none"
    qs = parse_range("--q-r", q_r, angles=True)
    ts = parse_range("--times", times)
    try:
        tols = [float(v) for v in parse_list(tol)] if tol else [1e-3]
    except ValueError:
        raise UserError(f"--tol: expected a length in m (got {','.join(tol)!r})") from None
    if len(tols) != 1:
        raise UserError(f"--tol: the map takes one tolerance (got {len(tols)})")
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1 (got {workers})")
    from ..control.move_map import plot_map, settling_map  # lazy: keeps --help light
    from ..model.compile import build_model  # lazy: as above

    rig = load_rig(params, modes, basis)
    model = build_model(rig)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("fsms move-map"), BarColumn(), TextColumn(
            "{task.completed}/{task.total} cells"), TimeElapsedColumn(),
            transient=True, disable=as_json) as bar:
        task = bar.add_task("map", total=len(qs) * len(ts))
        res = settling_map(model, qs, ts, slew=math.radians(slew), profile_name=profile_name,
                           shaper=shaper, shaper_modes=shaper_modes, v_tol=v_tol,
                           tol=tols[0], settle=settle, threads=workers, scheduler=scheduler,
                           progress=lambda k, n: bar.update(task, completed=k, total=n))
    summary = res.to_dict()
    if out is not None:
        _write_csv(out, res)
        summary["out"] = str(out)
    if plot is not None:
        plot_map(plot, res)
        summary["plot"] = str(plot)
    if as_json:
        emit_json(summary)
        return
    n = res.settling_s.size
    typer.echo(f"{rig.name}: {n} cells ({len(qs)} q_r x {len(ts)} move times), "
               f"{slew:g} deg {profile_name} slew, shaper {shaper}: {summary['settled']} "
               f"settled to {tols[0]:g} m, {int(res.outside.sum())} outside the validity "
               f"envelope; {res.wall_s:.1f} s wall, {res.cpu_s:.1f} s CPU on {res.workers}")
    finite = res.settling_s[res.settled]
    if finite.size:
        typer.echo(f"settling time {finite.min():.3f} .. {finite.max():.3f} s")
