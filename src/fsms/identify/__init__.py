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

from .data import DataError, Record, read_record, write_record
from .decay import DECAY_METHODS, DecayFit, damping_from_decay, detect_decay_start
from .fit import (
                  PAPER_STRUCTURES,
                  TFFit,
                  fit_tf,
                  paper_structure,
                  simulate,  # noqa: F401 - deprecated name of simulate_tf, not in __all__
                  simulate_tf,
                  simulation_fit,
)
from .frf import (
                  ESTIMATORS,
                  FRF,
                  detect_period,
                  estimate_frf,
                  frf_from_record,
                  read_frf,
                  read_measurement,
)
from .frf_error import LPMErrorModel, PeriodicErrorModel, WelchErrorModel
from .frf_io import write_frf
from .greybox import GreyBoxFit, fit_greybox
from .modal import Mode, modes_from_poles
from .oe import fit_oe
from .order import StabilizationChart, stabilization
from .physical import PhysicalFit, fit_physical, parameter_paths
from .run import choose_method, damping_file, frf_file, identify_file
from .validate import (
                       Validation,
                       cross_correlation_test,
                       nrmse_percent,
                       validate_model,
                       whiteness_test,
)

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
