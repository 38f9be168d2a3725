"""Signal conditioning: what the loop estimates from the raw sensor voltages each cycle.

* ``q_r1`` (rad) = (pot - pot_offset) / pot_gain, or from the encoder when there is one;
* ``qd_r1`` (rad/s): the joint angle differentiated through a first-order low-pass at
  ``rate_cutoff_hz`` (the paper: "the potentiometer signal was digitally derived");
* ``strain`` (-) = gauge / gauge_gain;
* ``tip_displacement`` (m): the beam's flexible motion estimated from the strain gauge as
  in the paper's eq. 12, expressed as the tip displacement of the first beam mode (arm
  locked) that produces this strain: ``tip_displacement = strain * tip_1 / strain_1``
  with (tip_1, strain_1) the first locked mode's tip displacement and strain.  (Called
  ``q_f`` before 0.2.0; that is the name of a modal coordinate, see :mod:`fsms.names`.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..lti.linearization import modes
from ..names import unit as signal_unit
from ..rig.sensors import gauge_strain, pot_angle
from .log import ESTIMATES

__all__ = ["Estimator", "tip_per_strain"]


def tip_per_strain(model) -> float:
    """Tip displacement (m) per unit strain at the gauge in the first locked beam mode."""
    md = modes(model, joints="locked")
    shape = np.zeros(model.n)
    shape[model.n_links:] = md.shapes[:, 0]
    out = model.outputs(shape, np.zeros(model.n))
    if out["strain"] == 0:
        return math.nan
    return float(out["tip_displacement"] / out["strain"])


class Estimator:
    """Per-cycle estimates (see module docstring); ``update`` returns a new dict."""

    names = ESTIMATES
    units = {name: signal_unit(name) for name in ESTIMATES}

    def __init__(self, sensors, rate_hz: float, tip_ratio: float = math.nan, *,
                 rate_cutoff_hz: float = 50.0, counts_per_rev: int = 0):
        self.pot_gain = sensors.pot_gain
        self.pot_offset = sensors.pot_offset
        self.gauge_gain = sensors.gauge_gain
        self.dt = 1.0 / rate_hz
        self._log_a = -2 * math.pi * rate_cutoff_hz * self.dt
        self.a = math.exp(self._log_a)
        self.tip_ratio = tip_ratio
        self.cpr = int(counts_per_rev)
        self.reset()

    def reset(self) -> None:
        self._q = None
        self._qd = 0.0

    def update(self, y: Mapping[str, float], elapsed: float | None = None) -> dict[str, float]:
        """Estimates from this cycle's inputs; ``elapsed`` is the measured time since the
        previous sample (default: one period) — after a stall the rate stays right."""
        if self.cpr > 0 and "enc" in y:
            q = y["enc"] * 2 * math.pi / self.cpr
        else:
            q = pot_angle(y["pot"], self.pot_gain, self.pot_offset)
        if self._q is None or not math.isfinite(self._q):
            qd = 0.0
        else:
            h = self.dt if elapsed is None else max(elapsed, 0.5 * self.dt)
            a = self.a if h == self.dt else math.exp(self._log_a * h / self.dt)
            qd = a * self._qd + (1 - a) * (q - self._q) / h
        if math.isfinite(q):
            self._q, self._qd = q, qd
        strain = gauge_strain(y["gauge"], self.gauge_gain)
        return {"q_r1": q, "qd_r1": qd, "strain": strain,
                "tip_displacement": strain * self.tip_ratio if math.isfinite(self.tip_ratio)
                else math.nan}
