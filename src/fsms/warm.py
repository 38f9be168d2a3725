"""Warming the caches on purpose: what ``fsms compile`` runs.

A structure's first use derives its equations (SymPy), generates its kernels and has numba
compile them, tens of seconds in all; every later use loads them from the cache
(``FSMS_CACHE_DIR``).  :func:`warm` pays that price when the user chooses to, e.g. right
after installing: for each rig it runs a miniature of each command's default path (a
0.05 s simulation with a tip impulse, a 0.05 s closed loop of the coupling law, a one-gain
tune), which compiles exactly the kernels the full command would use, whatever the
duration.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from .errors import FsmsError, InputError
from .params import Params, list_presets, load_params

__all__ = ["COMMANDS", "warm"]

COMMANDS = ("simulate", "control", "tune")
_SHORT = 0.05  # s simulated per miniature: the kernels compiled do not depend on it


def _simulate(params: Params) -> None:
    from .model.compile import build_model  # lazy: SymPy/numba only when warming
    from .simulate.workflow import simulate_run  # lazy: as above

    simulate_run(build_model(params), _SHORT, tip_impulse=1e-3)


def _control(params: Params) -> None:
    from .control.workflow import control_run  # lazy: as above

    control_run(params, "coupling", duration=_SHORT, tip_impulse=1e-3)


def _tune(params: Params) -> None:
    from .control.tune import tune  # lazy: as above

    tune(params, gains=[1.0], duration=_SHORT, tip_impulse=1e-3)


_RUNS: dict[str, Callable[[Params], None]] = {"simulate": _simulate, "control": _control,
                                               "tune": _tune}


def _rigs(names: Sequence[str | Params]) -> list[Params]:
    out: list[Params] = []
    for n in names:
        if isinstance(n, Params):
            out.append(n)
        elif str(n) == "all":
            out.extend(load_params(p) for p in list_presets())
        else:
            out.append(load_params(n))
    return out


def warm(rigs: Sequence[str | Params], commands: Sequence[str] = COMMANDS, *,
         report: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Compile what ``commands`` use for each rig (a preset name, a TOML path, ``'all'``
    for every preset, or :class:`Params`); returns one entry per (rig, command):
    ``{'params', 'command', 'seconds', 'status': 'ok' | 'not applicable', 'message'}``.
    A command a rig cannot run (e.g. a law the rig does not support) is reported as not
    applicable, not raised; ``report`` is called with each entry as it finishes."""
    unknown = [c for c in commands if c not in _RUNS]
    if unknown:
        raise InputError(f"unknown command {unknown[0]!r} to compile; expected some of "
                         f"{', '.join(COMMANDS)}")
    entries = []
    for p in _rigs(rigs):
        for c in commands:
            t0 = time.perf_counter()
            status, message = "ok", ""
            try:
                _RUNS[c](p)
            except FsmsError as exc:  # the rig cannot run this command: nothing to compile
                status, message = "not applicable", str(exc)
            entry = {"params": p.name, "command": c, "seconds": time.perf_counter() - t0,
                     "status": status, "message": message}
            entries.append(entry)
            if report is not None:
                report(entry)
    return entries
