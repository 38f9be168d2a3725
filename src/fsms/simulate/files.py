"""Files of the simulation layer: results (CSV, HDF5) and input signals (CSV).

Every column of a result CSV and every dataset of its HDF5 carries the same registered
signal name (:mod:`fsms.names`), so ``res['qd_r1']`` is the column ``qd_r1`` of the CSV,
the dataset ``/samples/qd_r1`` of the HDF5 and the ``qd_r1`` a controller reads.

Result CSV layout::

    # fsms simulation result
    # fsms-metadata: {"fsms_version": ..., "params": {...}, ...}   (one JSON line)
    # fsms-result: {"format": 2, "dofs": [...], "status": ..., "events": [...], ...}
    t,q_r1,q_f1,...,qd_r1,...,tip_displacement,strain,...,torque_1,...,energy,...
    0,0,0.001,...

Result HDF5 layout (format 2)::

    /samples/<name>   1-D float64 per signal, the CSV's columns; attrs unit, description
    root attributes   fsms_format, metadata (JSON), result (JSON, as the CSV's line)

Numbers are written with 17 significant digits, so reading a file back gives the same
floats.  Format-1 HDF5 files (2-D datasets ``q``, ``qd``, ... whose columns were only
numbered, ``q/0``) and CSVs with deprecated column names (``dq_r1``) are still read.

Input CSV (joint torques or motion): a header row naming the columns, time in s first,
one column per channel; a missing value or a time that does not increase is an error that
names the line.

This module never imports :mod:`fsms.simulate.result`: the readers return the fields of a
:class:`~fsms.simulate.SimulationResult`, which :meth:`SimulationResult.read` builds.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .. import names as sn
from .._jsonable import jsonable
from ..errors import InputError
from .signals import table

__all__ = ["BASE_NAMES", "read_result_fields", "read_signal_csv", "result_columns",
           "write_result", "write_result_csv", "write_result_hdf5"]

FORMAT = 2
BASE_NAMES = ("base_r", "base_rdot", "base_rddot", "base_thetadot", "base_thetaddot")
_ARRAYS = ("t", "q", "qd", "qdd", "u", "base", "energy", "coupling_momentum")


def _text_jsonable(obj: Any) -> Any:
    return jsonable(obj, nonfinite="text")  # metadata reads back with its NaNs


def result_columns(res) -> dict[str, np.ndarray]:
    """Every signal of a result as a column named from the registry (the file layout)."""
    cols: dict[str, np.ndarray] = {"t": res.t}
    for i, d in enumerate(res.dofs):
        cols[d] = res.q[:, i]
    for i, d in enumerate(res.dofs):
        cols[sn.rate_name(d)] = res.qd[:, i]
    for i, d in enumerate(res.dofs):
        cols[sn.accel_name(d)] = res.qdd[:, i]
    cols.update(res.outputs)
    for j in range(res.u.shape[1]):
        cols[f"torque_{j + 1}"] = res.u[:, j]
    for i, name in enumerate(BASE_NAMES):
        cols[name] = res.base[:, i]
    cols["energy"] = res.energy
    for i in range(res.coupling_momentum.shape[1]):
        cols[f"coupling_momentum_{i + 1}"] = res.coupling_momentum[:, i]
    return cols


def _result_info(res) -> dict[str, Any]:
    return {"format": FORMAT, "dofs": list(res.dofs), "outputs": list(res.outputs),
            "n_links": res.u.shape[1], "n_modes": res.coupling_momentum.shape[1],
            "status": res.status, "message": res.message,
            "events": _text_jsonable([dict(e) for e in res.events])}


def write_result_csv(res, path: str | Path) -> Path:
    """Write a :class:`~fsms.simulate.SimulationResult` as CSV (see module docstring)."""
    path = Path(path)
    cols = result_columns(res)
    names = list(cols)
    data = np.column_stack([cols[k] for k in names]) if res.t.size else np.zeros((0, len(names)))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("# fsms simulation result\n")
        fh.write("# fsms-metadata: " + json.dumps(_text_jsonable(dict(res.metadata))) + "\n")
        fh.write("# fsms-result: " + json.dumps(_result_info(res)) + "\n")
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")
    return path


def write_result_hdf5(res, path: str | Path) -> Path:
    """Write a :class:`~fsms.simulate.SimulationResult` as HDF5 (see module docstring)."""
    import h5py  # optional heavy dependency, only for HDF5 files

    path = Path(path)
    with h5py.File(path, "w") as f:
        g = f.create_group("samples", track_order=True)  # listed in the CSV's order
        for name, v in result_columns(res).items():
            ds = g.create_dataset(name, data=np.asarray(v, float))
            if sn.is_known(name):
                ds.attrs["unit"] = sn.unit(name)
                ds.attrs["description"] = sn.describe(name)
        f.attrs["fsms_format"] = FORMAT
        f.attrs["metadata"] = json.dumps(_text_jsonable(dict(res.metadata)))
        f.attrs["result"] = json.dumps(_result_info(res))
    return path


def write_result(res, path: str | Path) -> Path:
    """Write CSV or HDF5 by extension: .csv, .h5 or .hdf5."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return write_result_csv(res, path)
    if suffix in (".h5", ".hdf5"):
        return write_result_hdf5(res, path)
    raise InputError(f"cannot tell the file format of {str(path)!r}; use .csv, .h5 or .hdf5")


def _fields_from_columns(path: Path, col: dict[str, np.ndarray], info: dict, meta: dict):
    """The SimulationResult fields from named columns (CSV, or HDF5 format 2)."""
    dofs = info["dofs"]
    m = col["t"].shape[0] if "t" in col else 0

    def stack(keys):
        return np.column_stack([col[k] for k in keys]) if keys else np.zeros((m, 0))

    try:
        fields = {
            "t": col["t"], "q": stack(dofs), "qd": stack([sn.rate_name(d) for d in dofs]),
            "qdd": stack([sn.accel_name(d) for d in dofs]),
            "u": stack([f"torque_{j + 1}" for j in range(info["n_links"])]),
            "base": stack(BASE_NAMES), "energy": col["energy"],
            "coupling_momentum": stack([f"coupling_momentum_{i + 1}"
                                        for i in range(info["n_modes"])]),
            "outputs": {sn.canonical(k, warn=False): col[sn.canonical(k, warn=False)]
                        for k in info["outputs"]},
        }
    except KeyError as exc:
        raise InputError(f"{path}: column {exc.args[0]!r} is missing") from None
    return {**fields, "dofs": tuple(dofs), "status": info["status"],
            "message": info["message"], "events": tuple(info["events"]), "metadata": meta}


def _canonical_columns(path: Path, names) -> list[str]:
    out = [sn.canonical(h, warn=False) for h in names]
    old = [h for h, c in zip(names, out) if h != c]
    if old:
        warnings.warn(f"{path}: deprecated signal name(s) {', '.join(old)} read as "
                      f"{', '.join(c for h, c in zip(names, out) if h != c)}",
                      DeprecationWarning, stacklevel=4)
    return out


def _read_csv(path: Path) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    info: dict[str, Any] | None = None
    header: list[str] | None = None
    skip = 0
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            skip += 1
            if line.startswith("# fsms-metadata:"):
                meta = json.loads(line.split(":", 1)[1])
            elif line.startswith("# fsms-result:"):
                info = json.loads(line.split(":", 1)[1])
            elif line.startswith("#"):
                continue
            else:
                header = [h.strip() for h in line.strip().split(",")]
                break
    if info is None or header is None:
        raise InputError(f"{path}: not an fsms simulation result (no '# fsms-result' line)")
    header = _canonical_columns(path, header)
    data = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    col = {name: data[:, i] for i, name in enumerate(header)}
    return _fields_from_columns(path, col, info, meta)


def _read_hdf5(path: Path) -> dict[str, Any]:
    import h5py  # optional heavy dependency, only for HDF5 files

    with h5py.File(path, "r") as f:
        if "result" not in f.attrs:
            raise InputError(f"{path}: not an fsms simulation result")
        info = json.loads(f.attrs["result"])
        meta = json.loads(f.attrs["metadata"])
        if "samples" in f:  # format 2: one dataset per named signal
            g = f["samples"]
            keys = list(g)
            col = dict(zip(_canonical_columns(path, keys), (np.array(g[k]) for k in keys)))
            return _fields_from_columns(path, col, info, meta)
        # format 1: 2-D arrays whose columns had no names (q/0, q/1, ...)
        try:
            arrays = {k: np.array(f[k]) for k in _ARRAYS}
            outputs = {sn.canonical(k, warn=False): np.array(f["outputs"][k])
                       for k in info["outputs"]}
        except KeyError as exc:
            raise InputError(f"{path}: dataset {exc.args[0]!r} is missing") from None
    return {**arrays, "outputs": outputs, "dofs": tuple(info["dofs"]),
            "status": info["status"], "message": info["message"],
            "events": tuple(info["events"]), "metadata": meta}


def read_result_fields(path: str | Path) -> dict[str, Any]:
    """The fields of a result written by :func:`write_result` (CSV or HDF5, by
    extension), as keyword arguments of :class:`~fsms.simulate.SimulationResult`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"result file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path)
    if suffix in (".h5", ".hdf5"):
        return _read_hdf5(path)
    raise InputError(f"cannot tell the file format of {str(path)!r}; use .csv, .h5 or .hdf5")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_signal_csv(path: str | Path, *, interp: str = "zoh"):
    """Read a CSV of input signals: header row, time (s) in the first column, one column
    per channel.  Returns ``(names, signals)`` with one :class:`~fsms.simulate.Signal` per
    column after the time.

    Raises ValueError naming the line of a missing or non-numeric value, or of a time that
    does not increase strictly.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"input CSV not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {path}: {exc}") from None
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))
            if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{path}: empty file")
    first_line, header = rows[0]
    header = [h.strip() for h in header]
    if all(_is_number(h) for h in header):
        raise InputError(f"{path} line {first_line}: expected a header row naming the "
                         "columns (t, then one column per channel)")
    if len(header) < 2:
        raise InputError(f"{path}: need a time column and at least one signal column "
                         f"(header has {len(header)})")
    data = []
    last_t = -math.inf
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise InputError(f"{path} line {line}: {len(row)} values, header has "
                             f"{len(header)} columns")
        vals = []
        for name, cell in zip(header, row):
            cell = cell.strip()
            if cell == "":
                raise InputError(f"{path} line {line}: missing value in column {name!r}")
            try:
                v = float(cell)
            except ValueError:
                raise InputError(f"{path} line {line}: column {name!r} is not a number "
                                 f"({cell!r})") from None
            if not math.isfinite(v):
                raise InputError(f"{path} line {line}: missing value in column {name!r} "
                                 f"({cell})")
            vals.append(v)
        if vals[0] <= last_t:
            raise InputError(f"{path} line {line}: time {vals[0]:g} s is not after the "
                             f"previous {last_t:g} s (times must increase strictly)")
        last_t = vals[0]
        data.append(vals)
    if not data:
        raise InputError(f"{path}: no data rows")
    arr = np.array(data)
    signals = [table(arr[:, 0], arr[:, k], interp) for k in range(1, arr.shape[1])]
    return header[1:], signals
