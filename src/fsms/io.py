"""Readers and writers: simulation results (CSV, HDF5) and input signals (CSV).

Result CSV layout::

    # fsms simulation result
    # fsms-metadata: {"fsms_version": ..., "params": {...}, ...}   (one JSON line)
    # fsms-result: {"dofs": [...], "status": ..., "events": [...], ...}
    t,q_r1,q_f1,...,tip_displacement,strain,tip_acceleration,...,energy,...
    0,0,0.001,...

Numbers are written with 17 significant digits, so reading a file back gives the same
floats.  HDF5 files hold the same arrays as datasets and the JSON as attributes.

Input CSV (joint torques or motion): a header row naming the columns, time in s first,
one column per channel; a missing value or a time that does not increase is an error that
names the line.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["read_result", "read_signal_csv", "write_result", "write_result_csv",
           "write_result_hdf5"]

_FORMAT = 1


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    if hasattr(obj, "items"):
        return _jsonable(dict(obj.items()))
    return str(obj)


def _result_info(res) -> dict[str, Any]:
    return {"format": _FORMAT, "dofs": list(res.dofs), "outputs": list(res.outputs),
            "n_links": res.n_links, "n_modes": res.n_modes, "status": res.status,
            "message": res.message, "events": _jsonable([dict(e) for e in res.events])}


def write_result_csv(res, path: str | Path) -> Path:
    """Write a :class:`~fsms.simulate.SimulationResult` as CSV (see module docstring)."""
    path = Path(path)
    cols = res.columns()
    names = list(cols)
    data = np.column_stack([cols[k] for k in names]) if res.t.size else np.zeros((0, len(names)))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write("# fsms simulation result\n")
        fh.write("# fsms-metadata: " + json.dumps(_jsonable(dict(res.metadata))) + "\n")
        fh.write("# fsms-result: " + json.dumps(_result_info(res)) + "\n")
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")
    return path


def write_result_hdf5(res, path: str | Path) -> Path:
    """Write a :class:`~fsms.simulate.SimulationResult` as HDF5."""
    import h5py

    path = Path(path)
    with h5py.File(path, "w") as f:
        for name in ("t", "q", "qd", "qdd", "u", "base", "energy", "coupling_momentum"):
            f.create_dataset(name, data=getattr(res, name))
        g = f.create_group("outputs")
        for k, v in res.outputs.items():
            g.create_dataset(k, data=v)
        f.attrs["fsms_format"] = _FORMAT
        f.attrs["metadata"] = json.dumps(_jsonable(dict(res.metadata)))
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


def _read_csv(path: Path):
    from .simulate.result import BASE_NAMES, SimulationResult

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
    data = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    col = {name: data[:, i] for i, name in enumerate(header)}
    dofs = info["dofs"]
    try:
        q = np.column_stack([col[d] for d in dofs])
        qd = np.column_stack([col["qd_" + d[2:]] for d in dofs])
        qdd = np.column_stack([col["qdd_" + d[2:]] for d in dofs])
        u = np.column_stack([col[f"torque_{j + 1}"] for j in range(info["n_links"])])
        base = np.column_stack([col[b] for b in BASE_NAMES])
        cm = np.column_stack([col[f"coupling_momentum_{i + 1}"]
                              for i in range(info["n_modes"])])
        outputs = {k: col[k] for k in info["outputs"]}
        energy = col["energy"]
        t = col["t"]
    except KeyError as exc:
        raise InputError(f"{path}: column {exc.args[0]!r} is missing") from None
    return SimulationResult(t=t, q=q, qd=qd, qdd=qdd, u=u, base=base, energy=energy,
                            coupling_momentum=cm, outputs=outputs, dofs=tuple(dofs),
                            status=info["status"], message=info["message"],
                            events=tuple(info["events"]), metadata=meta)


def _read_hdf5(path: Path):
    import h5py

    from .simulate.result import SimulationResult

    with h5py.File(path, "r") as f:
        if "result" not in f.attrs:
            raise InputError(f"{path}: not an fsms simulation result")
        info = json.loads(f.attrs["result"])
        meta = json.loads(f.attrs["metadata"])
        arrays = {k: np.array(f[k]) for k in ("t", "q", "qd", "qdd", "u", "base", "energy",
                                               "coupling_momentum")}
        outputs = {k: np.array(f["outputs"][k]) for k in info["outputs"]}
    return SimulationResult(**arrays, outputs=outputs, dofs=tuple(info["dofs"]),
                            status=info["status"], message=info["message"],
                            events=tuple(info["events"]), metadata=meta)


def read_result(path: str | Path):
    """Read a result written by :func:`write_result` (CSV or HDF5, by extension)."""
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
    from .simulate.signals import table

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
