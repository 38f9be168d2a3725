"""The ``fsms rt`` commands as functions: parse files and options, call :func:`run`.

Kept out of ``fsms.cli`` so that the CLI stays a thin shell: every check of the user's
input is here and raises ``ValueError`` with one line, before anything is started.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .._toml import read_toml
from ..errors import InputError
from ..model.compile import build_model
from ..params import load_params
from .daq import BACKENDS
from .daq.virtual import parse_fault
from .experiments import make_experiment
from .laws import builtin_controller, load_controller_file
from .log import read_log
from .monitor import MonitorOptions
from .replay import log_summary, plot_log
from .rtos import RealtimeSettings
from .supervisor import run, validate_rate

__all__ = ["load_daq_config", "rt_replay", "rt_run"]


def load_daq_config(path: str | Path | None) -> dict[str, Any]:
    """The DAQ configuration file: tables ``[daq]``, ``[safety]``, ``[virtual]``."""
    if path is None:
        return {}
    p = Path(path)
    data = read_toml(p, "--daq-config")
    bad = [k for k in data if k not in ("daq", "safety", "virtual")]
    if bad:
        raise InputError(f"--daq-config: {p.name}: " + "; ".join(
            f"unknown table [{k}] (expected [daq], [safety], [virtual])" for k in bad))
    for k, v in data.items():
        if not isinstance(v, dict):
            raise InputError(f"--daq-config: {p.name}: [{k}] must be a table")
    data["_path"] = str(p)
    return data


def rt_run(*, backend: str = "virtual", rig: str = "unitau", controller: str | None = None,
           law: str | None = None, gain: float | None = None, rate: float = 1000.0,
           duration: float = 10.0, log: str | Path = "run.h5", experiment: str | None = None,
           daq_config: str | Path | None = None, faults: Sequence[str] = (),
           monitor: bool = False, monitor_host: str = "127.0.0.1", monitor_port: int = 8765,
           monitor_allow_remote: bool = False, realtime: str = "auto", seed: int | None = None,
           on_event: Callable | None = None, on_progress: Callable | None = None,
           on_start: Callable | None = None, move: Mapping[str, Any] | None = None):
    """``fsms rt run``: validate everything, then :func:`fsms.realtime.supervisor.run`.

    ``move``: options of the ``move`` experiment given on the command line (``slew``,
    ``time``, ``profile``, ``shaper``, ``q0`` ...: :class:`~fsms.realtime.experiments.
    MoveExperiment`); they override the controller file's ``[experiment]`` table."""
    if backend not in BACKENDS:
        raise InputError(f"--backend: unknown DAQ back end {backend!r}; expected one of "
                         f"{', '.join(BACKENDS)}")
    validate_rate(rate, duration)
    dt = 1.0 / rate
    params = load_params(rig)
    exp_options: dict[str, Any] = {}

    def model():
        return build_model(params)

    if controller is not None:
        if law is not None or gain is not None:
            raise InputError("give either --controller FILE or --law/--gain, not both")
        ctrl, rest = load_controller_file(controller, dt, model=model)
        bad = [k for k in rest if k != "experiment"]
        if bad:
            raise InputError(f"--controller: {Path(controller).name}: " + "; ".join(
                f"unknown table [{k}] (expected [controller], [experiment])" for k in bad))
        exp_options = dict(rest.get("experiment", {}))
    else:
        if gain is not None and law is None:
            raise InputError("--gain needs --law (strain, strain-rate or coupling)")
        # a move at --q0: the coupling law is designed there (its home)
        q0 = (move or {}).get("q0")
        home = {"q_home": list(q0)} if law == "coupling" and q0 else {}
        ctrl = builtin_controller(law or "off", gain, dt,
                                  model=model() if law == "coupling" else None, **home)
    cfg = load_daq_config(daq_config)
    path = cfg.pop("_path", None)
    fault_list = [parse_fault(f) for f in faults]
    exp_name = experiment or exp_options.pop("name", None)
    move = {k: v for k, v in (move or {}).items() if v is not None}
    if move:
        if exp_name != "move":
            raise InputError(f"--{next(iter(move)).replace('_', '-')} is an option of "
                             "--experiment move")
        if experiment is not None and exp_options.get("name", "move") != "move":
            exp_options = {}  # the file's table is another experiment's
        exp_options.pop("name", None)
        exp_options.update(move)
    exp = make_experiment(exp_name, exp_options if exp_name else {}, seed=seed)
    mon = None
    if monitor:
        mon = MonitorOptions(host=monitor_host, port=monitor_port,
                             allow_remote=monitor_allow_remote)
    return run(backend=backend, rig=params, controller=ctrl, rate_hz=rate, duration=duration,
               log=log, experiment=exp, daq_config=cfg, faults=fault_list,
               realtime=RealtimeSettings(mode=realtime), monitor=mon, seed=seed,
               on_event=on_event, on_progress=on_progress, on_start=on_start,
               extra_config={"command": {"controller_file": controller, "daq_config": path,
                                         "law": law, "gain": gain, "faults": list(faults)}})


def rt_replay(log: str | Path, out: str | Path | None = None) -> dict[str, Any]:
    """``fsms rt replay``: plot a run log (PNG next to it by default); its summary."""
    p = Path(log)
    if not p.is_file():
        raise InputError(f"LOG: file not found: {p}")
    data = read_log(p)
    target = Path(out) if out is not None else p.with_suffix(".png")
    plot_log(data, target)
    summary = log_summary(data)
    summary["plot"] = str(target)
    return summary
