"""Plot a run log: tip displacement, q_r, the command and the loop timing, with the events."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._figures import subplots
from ..errors import InputError
from .log import LogData, read_log

__all__ = ["log_summary", "plot_log"]


def log_summary(log: LogData) -> dict[str, Any]:
    """What a log holds: samples, duration, stop reason, timing, events, analysis."""
    import json

    s = dict(log.summary)
    analysis = log.attrs.get("analysis")
    return {"log": str(log.path), "samples": int(log.t.size), "rate_hz": log.fs,
            "duration_s": log.duration, "status": log.attrs.get("status"),
            "stop_reason": log.stop_reason,
            "overruns": s.get("overruns", int(np.nansum(log.samples.get("overrun", [0])))),
            "jitter_p99_us": s.get("jitter_p99_us"), "jitter_max_us": s.get("jitter_max_us"),
            "controller": log.config.get("controller", {}),
            "experiment": log.config.get("experiment", {}),
            "analysis": json.loads(analysis) if analysis else None,
            "events": list(log.events), "signals": list(log.samples)}


def plot_log(log: LogData | str | Path, out: str | Path, *, title: str | None = None) -> Path:
    """Four stacked plots of a run (PNG): tip displacement [mm], q_r1 [rad], Va [V], timing [µs]."""
    if not isinstance(log, LogData):
        log = read_log(log)
    t = log.t
    fig, ax = subplots(4, 1, sharex=True, figsize=(9, 8), constrained_layout=True)
    T = 1.0 / log.fs if log.fs else 0.0
    rows = [("tip_displacement", 1e3, "tip disp. [mm]"), ("q_r1", 1.0, "q_r1 [rad]"),
            ("Va", 1.0, "Va [V]")]
    for a, (name, scale, label) in zip(ax, rows):
        if name in log.samples:
            a.plot(t, log[name] * scale, lw=0.8)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    if "period" in log.samples:
        ax[3].plot(t, np.abs(log["period"] - T) * 1e6, lw=0.6, color="C3", label="|period - T|")
    if "compute" in log.samples:
        ax[3].plot(t, log["compute"] * 1e6, lw=0.6, color="C0", label="computation")
    ax[3].set_ylabel("timing [µs]")
    ax[3].set_yscale("symlog", linthresh=100)
    ax[3].legend(loc="upper right", fontsize=8)
    ax[3].grid(alpha=0.3)
    ax[3].set_xlabel("t [s]")
    for ev in log.events:
        if ev.get("t") is None:
            continue
        for a in ax:
            a.axvline(ev["t"], color="k" if ev.get("kind") == "tap" else "C3", lw=0.8, ls="--")
    ax[0].set_title(title or f"{log.path.name}: {log.stop_reason or 'running'}")
    out = Path(out)
    try:
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise InputError(f"cannot write the plot {out}: {exc.strerror or exc}") from None
    return out
