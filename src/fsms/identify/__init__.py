"""Experimental identification (paper sections 3 and 5).

Measured data
    :class:`Record`, :func:`read_record`, :func:`write_record` (CSV, HDF5, UFF 58, MAT),
    :func:`read_frf`, :func:`write_frf`.
Non-parametric FRFs
    :class:`FRF`, :func:`estimate_frf` (H1/H2/Hv, Welch or whole periods),
    :func:`frf_from_record`, :func:`detect_period`.
Parametric fits
    :func:`fit_tf` (Levy -> Sanathanan-Koerner -> weighted NLS/ML, continuous or discrete,
    stable poles, optional delay) -> :class:`TFFit`; :func:`simulation_fit`;
    :func:`fit_greybox` (any ``params -> LTI`` callable, several FRFs) -> :class:`GreyBoxFit`.
Modes
    :class:`Mode`, :func:`stabilization` -> :class:`StabilizationChart`.
Free decay
    :func:`damping_from_decay` (logdec, hilbert, nls, pencil) -> :class:`DecayFit`,
    :func:`detect_decay_start`.

Frequencies are rad/s in the API; ``fs`` and anything named ``*_hz`` are in Hz.
"""

from .data import DataError, Record, read_frf, read_record, write_frf, write_record
from .frf import ESTIMATORS, FRF, detect_period, estimate_frf, frf_from_record

__all__ = [
    "DataError",
    "ESTIMATORS",
    "FRF",
    "Record",
    "detect_period",
    "estimate_frf",
    "frf_from_record",
    "read_frf",
    "read_record",
    "write_frf",
    "write_record",
]
