"""What every hardware back end does around its driver calls, once: input volts to signals
(``gain * volts + offset``), commands to board volts (non-finite -> 0, the last command
kept), the tap pulse (on at the event, off on the first write after its width) and driver
errors turned into :class:`~fsms.realtime.daq.DAQError`.

A back end mixing in :class:`ScaledIO` has ``cfg`` (the parsed ``[daq]`` table of
:func:`~fsms.realtime.daq.nidaqmx.parse_ni_config`), ``_volts(channel, value)`` (board
volts of a command, clipped), ``_err`` (the driver's exception classes), ``_last`` and
``_tap_off``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

from ...errors import DAQError
from .base import MACRO_RATE_OUTPUT

__all__ = ["ScaledIO"]


class ScaledIO:
    """Mixin of the per-cycle scaling and the tap pulse (see the module docstring)."""

    def _signals(self, ai_volts: Sequence[float]) -> dict[str, float]:
        """The analog input signals from the board volts, in config order."""
        return {c["name"]: c["gain"] * float(v) + c["offset"]
                for c, v in zip(self.cfg["inputs"], ai_volts)}

    def _board_volts(self, values: Mapping[str, float]) -> list[float]:
        """The board volts of every output for the commands ``values`` (missing or
        non-finite: 0); the commands are kept for :meth:`last_output`."""
        volts = []
        for c in self.cfg["outputs"]:
            v = float(values.get(c["name"], 0.0))
            if not math.isfinite(v):
                v = 0.0
            self._last[c["name"]] = v
            volts.append(self._volts(c, v))
        return volts

    def _drive(self, t: float, write: Callable[[list[float]], None], volts: list[float],
               tap_write: Callable[[float], None] | None) -> None:
        """Write ``volts``; end a tap pulse whose width has passed."""
        try:
            write(volts)
            if self._tap_off is not None and t >= self._tap_off:
                tap_write(0.0)
                self._tap_off = None
        except self._err as exc:
            raise DAQError(f"write failed: {exc}") from None

    def _start_tap(self, t: float, tap_write: Callable[[float], None]) -> bool:
        """The tap pulse on (``daq.tap.volts``) until ``t + daq.tap.width``."""
        try:
            tap_write(float(self.cfg["tap"]["volts"]))
        except self._err as exc:
            raise DAQError(f"tap output failed: {exc}") from None
        self._tap_off = t + float(self.cfg["tap"]["width"])
        return True

    @property
    def macro_rate_limit(self) -> float | None:
        """The largest slew rate (rad/s) of the macro output (``base_thetadot``) that its
        board volts ``gain * rate + offset`` reach unclipped (None: no macro output)."""
        for c in self.cfg["outputs"]:
            if c["name"] == MACRO_RATE_OUTPUT:
                # the device's own span once prepare() read it, else the configured range
                span = (getattr(self, "spans", None) or {}).get("ao", {}).get(c["name"])
                lo, hi = span if span else (-c["range"], c["range"])
                return max(min(hi - c["offset"], c["offset"] - lo), 0.0) / abs(c["gain"])
        return None

    def last_output(self) -> dict[str, float]:
        """The last command of every output (what the loop last asked for)."""
        return dict(self._last)
