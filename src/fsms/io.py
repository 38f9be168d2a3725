"""Readers and writers of fsms files: simulation results (CSV, HDF5) and input signals.

The file formats live with the layer that owns them (:mod:`fsms.simulate.files`); this
module is the public entry point and imports downward only (nothing in
:mod:`fsms.simulate` imports it).  Column and dataset names are the registered signal
names of :mod:`fsms.names`.
"""

from __future__ import annotations

from pathlib import Path

from .simulate.files import read_signal_csv, write_result, write_result_csv, write_result_hdf5
from .simulate.result import SimulationResult

__all__ = ["read_result", "read_signal_csv", "write_result", "write_result_csv",
           "write_result_hdf5"]


def read_result(path: str | Path) -> SimulationResult:
    """Read a result written by :func:`write_result` (CSV or HDF5, by extension; old
    files with deprecated names or the format-1 HDF5 layout too)."""
    return SimulationResult.read(path)
