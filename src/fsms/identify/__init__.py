"""Experimental identification (paper sections 3 and 5).

Measured data
    :class:`Record`, :func:`read_record`, :func:`write_record` (CSV, HDF5, UFF 58, MAT),
    :func:`read_frf`, :func:`write_frf` (fsms HDF5, UFF 58 type 4, text f + gain/phase or
    re/im), :func:`read_measurement` (a record or an FRF, by the file's content).
Non-parametric FRFs
    :class:`FRF`, :func:`estimate_frf` (H1/H2/Hv, Welch or whole periods),
    :func:`frf_from_record`, :func:`detect_period`; their error models
    :class:`WelchErrorModel`, :class:`LPMErrorModel`, :class:`PeriodicErrorModel`.
Parametric fits
    :func:`fit_tf` (Levy -> Sanathanan-Koerner -> weighted NLS/ML, continuous or discrete,
    stable poles, optional delay) -> :class:`TFFit`; :func:`simulation_fit`;
    :func:`fit_greybox` (any ``params -> LTI`` callable, several FRFs) -> :class:`GreyBoxFit`;
    :func:`fit_physical` (an fsms rig's parameters by dotted path, several sensors)
    -> :class:`PhysicalFit`; :func:`fit_oe` (output-error fit of the simulated output in
    the time domain, continuous or discrete, initial state estimated) -> :class:`TFFit`.
Validation
    :func:`validate_model` -> :class:`Validation` (NRMSE fit on held-out data, residual
    whiteness and input-residual cross-correlation tests), :func:`nrmse_percent`,
    :func:`whiteness_test`, :func:`cross_correlation_test`.
Modes
    :class:`Mode`, :func:`stabilization` -> :class:`StabilizationChart`.
Workflows (CLI)
    :func:`frf_file`, :func:`identify_file`, :func:`damping_file`.
Plots
    :mod:`fsms.identify.plot`: ``plot_frf``, ``plot_decay``, ``plot_stabilization``.
Free decay
    :func:`damping_from_decay` (logdec, hilbert, nls, pencil) -> :class:`DecayFit`,
    :func:`detect_decay_start`.

Frequencies are rad/s in the API; ``fs`` and anything named ``*_hz`` are in Hz.
"""

from importlib import import_module

__all__ = [
    "DECAY_METHODS",
    "DataError",
    "DecayFit",
    "ESTIMATORS",
    "FRF",
    "GreyBoxFit",
    "LPMErrorModel",
    "Mode",
    "PAPER_STRUCTURES",
    "PeriodicErrorModel",
    "PhysicalFit",
    "Record",
    "StabilizationChart",
    "TFFit",
    "Validation",
    "WelchErrorModel",
    "choose_method",
    "cross_correlation_test",
    "damping_file",
    "damping_from_decay",
    "detect_decay_start",
    "detect_period",
    "estimate_frf",
    "fit_greybox",
    "fit_oe",
    "fit_physical",
    "fit_tf",
    "frf_file",
    "frf_from_record",
    "identify_file",
    "modes_from_poles",
    "nrmse_percent",
    "paper_structure",
    "parameter_paths",
    "simulate_tf",
    "simulation_fit",
    "stabilization",
    "validate_model",
    "whiteness_test",
    "read_frf",
    "read_measurement",
    "read_record",
    "write_frf",
    "write_record",
]

# name -> (submodule, name there); loaded on first use (PEP 562), so importing one
# submodule (e.g. the decay fits) does not import them all
_WHERE = {
    "DECAY_METHODS": ("decay", "DECAY_METHODS"),
    "DataError": ("data", "DataError"),
    "DecayFit": ("decay", "DecayFit"),
    "ESTIMATORS": ("frf", "ESTIMATORS"),
    "FRF": ("frf", "FRF"),
    "GreyBoxFit": ("greybox", "GreyBoxFit"),
    "LPMErrorModel": ("frf_error", "LPMErrorModel"),
    "Mode": ("modal", "Mode"),
    "PAPER_STRUCTURES": ("fit", "PAPER_STRUCTURES"),
    "PeriodicErrorModel": ("frf_error", "PeriodicErrorModel"),
    "PhysicalFit": ("physical", "PhysicalFit"),
    "Record": ("data", "Record"),
    "StabilizationChart": ("order", "StabilizationChart"),
    "TFFit": ("fit", "TFFit"),
    "Validation": ("validate", "Validation"),
    "WelchErrorModel": ("frf_error", "WelchErrorModel"),
    "choose_method": ("run", "choose_method"),
    "cross_correlation_test": ("validate", "cross_correlation_test"),
    "damping_file": ("run", "damping_file"),
    "damping_from_decay": ("decay", "damping_from_decay"),
    "detect_decay_start": ("decay", "detect_decay_start"),
    "detect_period": ("frf", "detect_period"),
    "estimate_frf": ("frf", "estimate_frf"),
    "fit_greybox": ("greybox", "fit_greybox"),
    "fit_oe": ("oe", "fit_oe"),
    "fit_physical": ("physical", "fit_physical"),
    "fit_tf": ("fit", "fit_tf"),
    "frf_file": ("run", "frf_file"),
    "frf_from_record": ("frf", "frf_from_record"),
    "identify_file": ("run", "identify_file"),
    "modes_from_poles": ("modal", "modes_from_poles"),
    "nrmse_percent": ("validate", "nrmse_percent"),
    "paper_structure": ("fit", "paper_structure"),
    "parameter_paths": ("physical", "parameter_paths"),
    "read_frf": ("frf", "read_frf"),
    "read_measurement": ("frf", "read_measurement"),
    "read_record": ("data", "read_record"),
    "simulate": ("fit", "simulate"),
    "simulate_tf": ("fit", "simulate_tf"),
    "simulation_fit": ("fit", "simulation_fit"),
    "stabilization": ("order", "stabilization"),
    "validate_model": ("validate", "validate_model"),
    "whiteness_test": ("validate", "whiteness_test"),
    "write_frf": ("frf_io", "write_frf"),
    "write_record": ("data", "write_record"),
}


def __getattr__(name: str):
    if name in _WHERE:
        module, attr = _WHERE[name]
        value = getattr(import_module(f"{__name__}.{module}"), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
