"""Procedures made of several real-time runs (the paper's figures on a rig)."""

from __future__ import annotations

from typing import Any

from .experiments import DecayTest
from .laws import builtin_controller
from .supervisor import run

__all__ = ["fig89"]


def fig89(log_off, log_on, *, gain: float = 0.3, law: str = "strain", duration: float = 12.0,
          rate_hz: float = 1000.0, impulse: float = 0.15, rig: str = "unitau",
          **run_options) -> dict[str, Any]:
    """The paper's Figs. 8-9 on a rig: two impulse-decay runs, controller off then on.

    Returns both run results and the damping ratios ``zeta_off``/``zeta_on`` (quick
    log-decrement estimate of ``tip_displacement``; ``fsms damping LOG --signal
    tip_displacement`` for the full one).
    """
    out = {}
    for key, path, ctl_law in (("off", log_off, "off"), ("on", log_on, law)):
        ctrl = builtin_controller(ctl_law, None if ctl_law == "off" else gain, 1.0 / rate_hz)
        res = run(rig=rig, controller=ctrl, rate_hz=rate_hz, duration=duration, log=path,
                  experiment=DecayTest(impulse=impulse), **run_options)
        out[key] = res
        out[f"zeta_{key}"] = res.analysis.get("zeta")
        out[f"f_{key}_hz"] = res.analysis.get("f_hz")
    return out
