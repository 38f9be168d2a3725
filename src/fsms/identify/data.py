"""Measured-data containers and readers/writers: CSV, fsms HDF5, UFF 58, MATLAB ``.mat``.

A :class:`Record` is a set of equally sampled channels (``fs`` in Hz) that carry their names,
units and calibration gains.  :func:`read_record` picks a reader from the file's content
(:func:`file_format`; text tables through :func:`read_table`: CSV, whitespace-separated,
headerless with given column names, ``#`` header lines); :func:`write_record` writes CSV,
HDF5, UFF 58 or MAT (FRF files: :mod:`fsms.identify.frf_io`).  Every problem with a file
(a missing column, NaN samples, non-uniform time stamps, a corrupted file) raises
:class:`DataError`, a ``ValueError`` whose message is one line naming the file and the
problem.

Calibration: ``Record.signal(name)`` returns ``raw * gain`` in the channel's ``unit``; the raw
samples are kept so that a gain can be corrected later (``with_gains``).
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ..errors import DataError, InputError
from ..names import canonical

__all__ = [
    "DataError",
    "Record",
    "Table",
    "check_fs",
    "file_format",
    "parse_columns",
    "pyuff_module",
    "read_record",
    "read_table",
    "read_uff58",
    "uff58_dataset",
    "write_record",
]

TIME_NAMES = ("t", "time", "time_s", "t_s", "time [s]", "t [s]")
_UNIT_RE = re.compile(r"^\s*(?P<name>.*?)\s*[\[(](?P<unit>[^\])]*)[\])]\s*$")
_UNIFORM_RTOL = 1e-3  # time steps may vary by 0.1 % (rounding of printed time stamps)


def check_fs(fs: Any, name: str = "fs") -> float:
    """The sampling rate as a positive finite float (Hz), or a one-line ``ValueError``."""
    try:
        value = float(fs)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number in Hz (got {fs!r})") from None
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be positive and finite in Hz (got {fs!r})")
    return value


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Record:
    """Equally sampled measured channels.

    Parameters
    ----------
    fs : float
        Sampling rate in Hz.
    channels : mapping of str to 1-D array
        Raw samples per channel (all the same length), stored read-only.
    units : mapping of str to str
        Physical unit of each channel *after* calibration (``""`` if unknown).
    gains : mapping of str to float
        Calibration gain per channel: ``signal = raw * gain`` (default 1).
    t0 : float
        Time of the first sample in s.
    source : str
        Where the record came from (a file name), for messages.
    """

    fs: float
    channels: Mapping[str, np.ndarray]
    units: Mapping[str, str] = field(default_factory=dict)
    gains: Mapping[str, float] = field(default_factory=dict)
    t0: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        fs = check_fs(self.fs)
        if not self.channels:
            raise DataError(f"{self._where()}no data channels")
        chans = {str(k): _ro(np.ravel(v)) for k, v in self.channels.items()}
        lengths = {k: v.size for k, v in chans.items()}
        if len(set(lengths.values())) != 1:
            raise DataError(f"{self._where()}channels have different lengths: "
                            + ", ".join(f"{k}={n}" for k, n in lengths.items()))
        for k, v in chans.items():
            bad = ~np.isfinite(v)
            if bad.any():
                raise DataError(f"{self._where()}channel '{k}' has {int(bad.sum())} NaN/inf "
                                f"samples (first at sample {int(np.argmax(bad))})")
        unknown = (set(self.units) | set(self.gains)) - set(chans)
        if unknown:
            raise DataError(f"{self._where()}units/gains given for unknown channels: "
                            f"{', '.join(sorted(unknown))}")
        gains = {k: float(self.gains.get(k, 1.0)) for k in chans}
        for k, g in gains.items():
            if not (math.isfinite(g) and g != 0):
                raise DataError(f"{self._where()}gain of channel '{k}' must be finite and "
                                f"non-zero (got {g})")
        object.__setattr__(self, "fs", fs)
        object.__setattr__(self, "channels", MappingProxyType(chans))
        object.__setattr__(self, "units",
                           MappingProxyType({k: str(self.units.get(k, "")) for k in chans}))
        object.__setattr__(self, "gains", MappingProxyType(gains))

    def _where(self) -> str:
        return f"{self.source}: " if self.source else ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.channels)

    @property
    def n_samples(self) -> int:
        return next(iter(self.channels.values())).size

    @property
    def t(self) -> np.ndarray:
        """Sample times in s."""
        return self.t0 + np.arange(self.n_samples) / self.fs

    def raw(self, name: str) -> np.ndarray:
        return self.channels[self._check_name(name)]

    def signal(self, name: str) -> np.ndarray:
        """Calibrated samples ``raw * gain`` of channel ``name`` (in ``units[name]``)."""
        name = self._check_name(name)
        g = self.gains[name]
        return self.channels[name] if g == 1.0 else self.channels[name] * g

    def _check_name(self, name: str) -> str:
        if name not in self.channels and canonical(name, warn=False) in self.channels:
            return canonical(name)  # a renamed signal (q_f of old run logs): warns
        if name not in self.channels:
            raise DataError(f"{self._where()}column '{name}' not found; available: "
                            f"{', '.join(self.channels)}")
        return name

    def with_gains(self, **gains: float) -> Record:
        """A copy with some calibration gains replaced."""
        for k in gains:
            self._check_name(k)
        return replace(self, gains={**self.gains, **gains})

    def with_units(self, **units: str) -> Record:
        for k in units:
            self._check_name(k)
        return replace(self, units={**self.units, **units})


# ---------------------------------------------------------------- helpers


def _fs_from_time(t: np.ndarray, where: str, column: str) -> tuple[float, float]:
    if t.size < 2:
        raise DataError(f"{where}time column '{column}' needs at least 2 samples")
    if not np.all(np.isfinite(t)):
        raise DataError(f"{where}time column '{column}' has NaN/inf entries")
    dt = np.diff(t)
    step = float(np.median(dt))
    if not step > 0:
        raise DataError(f"{where}time column '{column}' is not increasing")
    dev = float(np.max(np.abs(dt - step)) / step)
    if dev > _UNIFORM_RTOL:
        k = int(np.argmax(np.abs(dt - step)))
        raise DataError(f"{where}time column '{column}' is not uniformly sampled: step "
                        f"{dt[k]:.6g} s at sample {k} vs median {step:.6g} s (resample first)")
    return 1.0 / float((t[-1] - t[0]) / (t.size - 1)), float(t[0])


def _split_unit(header: str) -> tuple[str, str]:
    m = _UNIT_RE.match(header)
    if m and m.group("name"):
        return m.group("name"), m.group("unit").strip()
    return header.strip(), ""


def _pick_time(names: list[str], time_column: str | None) -> str | None:
    if time_column is not None:
        return time_column
    for n in names:
        if n.lower() in TIME_NAMES:
            return n
    return None


def _finish(channels: dict[str, np.ndarray], units: dict[str, str], fs: float | None,
            time: np.ndarray | None, time_name: str | None, where: str, source: str,
            gains: Mapping[str, float] | None = None, t0: float = 0.0) -> Record:
    if time is not None:
        fs_t, t0 = _fs_from_time(time, where, time_name or "t")
        if fs is not None and abs(check_fs(fs) - fs_t) > 1e-6 * fs_t:
            raise DataError(f"{where}--fs {fs} Hz disagrees with the time column "
                            f"({fs_t:.6g} Hz)")
        fs = fs_t
    if fs is None:
        raise DataError(f"{where}no time column and no sampling rate: give fs (--fs HZ)")
    return Record(check_fs(fs), channels, units, gains or {}, t0, source)


# ---------------------------------------------------------------- CSV and text tables


@dataclass(frozen=True)
class Table:
    """A numeric text table: column names and units (from the header, ``# name`` comment
    line or ``columns``) and the data, one column per name."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    data: np.ndarray  # (n_rows, n_columns)

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.names.index(name)]


def _delimiter(line: str) -> str | None:
    """The field separator of a data line: ',', ';' or tab if present, else runs of
    whitespace (``None``)."""
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None


def _fields(line: str, delim: str | None) -> list[str]:
    return [v.strip() for v in line.split(delim)] if delim else line.split()


def _header_fields(line: str, delim: str | None) -> list[str]:
    parts = [p.strip("\"'") for p in _fields(line, delim)]
    if delim is None:  # "t [s] u [V]": a bracketed unit belongs to the name before it
        merged: list[str] = []
        for p in parts:
            if merged and p[:1] in "[(" and p[-1:] in "])":
                merged[-1] += " " + p
            else:
                merged.append(p)
        parts = merged
    return parts


def _is_numeric(parts: list[str]) -> bool:
    try:
        [float(v) for v in parts if v]
    except ValueError:
        return False
    return bool(parts)


def parse_columns(columns: str | Sequence[str] | None) -> tuple[str, ...] | None:
    """Column names given as ``"t,u,y"`` or a sequence (``None``: none given)."""
    if columns is None:
        return None
    items = columns.split(",") if isinstance(columns, str) else list(columns)
    names = tuple(str(c).strip() for c in items if str(c).strip())
    if not names:
        raise InputError("columns: give at least one column name (e.g. t,u,y)")
    return names


def read_table(path: str | Path, columns: str | Sequence[str] | None = None, *,
               max_rows: int | None = None) -> Table:
    """Read a numeric text table (CSV, ``.txt``, ``.dat``).

    Fields are separated by commas, semicolons, tabs or runs of whitespace (read from the
    first data line).  Lines starting with ``#`` are comments; the first other line is
    the header (``name`` or ``name [unit]`` per column) unless it is numbers: then the
    names come from ``columns`` or from the last ``#`` comment line before the data with
    one name per column (``# t u y``).  ``columns`` also renames the columns of a file with
    a header.  ``max_rows`` stops after that many data rows (to look at the columns).
    Errors are one :class:`DataError` line naming the file, line and column.
    """
    path = Path(path)
    where = f"{path.name}: "
    given = parse_columns(columns)
    try:
        with open(path, newline="", encoding="utf-8", errors="replace") as fh:
            raw_lines = fh.read().splitlines()
    except OSError as exc:
        raise DataError(f"{where}cannot read file ({' '.join(str(exc).split())})") from None
    comment = None
    first = None
    for i, ln in enumerate(raw_lines):
        st = ln.strip()
        if not st:
            continue
        if st.startswith("#"):
            comment = st.lstrip("#").strip() or comment
            continue
        first = i
        break
    if first is None:
        raise DataError(f"{where}empty file")
    body_from = first
    # the separator from the first data line (a header may hold spaces: "t [s]")
    data_line = next((ln for ln in raw_lines[first + 1:] if ln.strip()
                      and not ln.lstrip().startswith("#")), raw_lines[first])
    if _is_numeric(_fields(raw_lines[first], _delimiter(raw_lines[first]))):
        data_line = raw_lines[first]
    delim = _delimiter(data_line)
    head_parts = _header_fields(raw_lines[first], delim)
    if _is_numeric(_fields(raw_lines[first], delim)):  # no header line
        n_fields = len(_fields(raw_lines[first], delim))
        if given is not None:
            header = list(given)
        elif comment is not None and len(_header_fields(comment, delim)) == n_fields \
                and not _is_numeric(_header_fields(comment, delim)):
            header = _header_fields(comment, delim)
        else:
            raise DataError(f"{where}first line must be a header naming the columns (line "
                            f"{first + 1} is numbers): give the names with --columns "
                            f"(columns=), e.g. --columns " + ",".join(
                                ["t", "u", "y", "y2", "y3"][:n_fields] if n_fields <= 5
                                else ["t", "u", "y", "..."]))
    else:
        header = head_parts
        body_from = first + 1
        if given is not None:
            if len(given) != len(header):
                raise DataError(f"{where}--columns names {len(given)} columns, the header "
                                f"has {len(header)}")
            header = list(given)
    parsed = [_split_unit(h) for h in header]
    names = [p[0] for p in parsed]
    if len(set(names)) != len(names):
        raise DataError(f"{where}duplicate column names in header: {header}")
    body = [ln for ln in raw_lines[body_from:] if ln.strip() and not ln.lstrip().startswith("#")]
    if max_rows is None and body:
        # fast path: numpy's C parser; on any problem the loop below finds and names it
        try:
            data = np.loadtxt(io.StringIO("\n".join(body)), delimiter=delim, ndmin=2,
                              dtype=float)
        except ValueError:
            data = None
        if data is not None and data.shape[1] == len(names):
            return Table(tuple(names), tuple(p[1] for p in parsed), data)
    rows = []
    for i in range(body_from, len(raw_lines)):
        if max_rows is not None and len(rows) >= max_rows:
            break
        st = raw_lines[i].strip()
        if not st or st.startswith("#"):
            continue
        row = _fields(st, delim)
        if len(row) != len(names):
            raise DataError(f"{where}line {i + 1} has {len(row)} fields, header has "
                            f"{len(names)}")
        vals = []
        for j, v in enumerate(row):
            try:
                vals.append(float(v) if v else math.nan)
            except ValueError:
                raise DataError(f"{where}line {i + 1}, column {j + 1} ('{names[j]}'): "
                                f"cannot read {v[:30]!r} as a number") from None
        rows.append(vals)
    if not rows:
        raise DataError(f"{where}no data rows")
    return Table(tuple(names), tuple(p[1] for p in parsed), np.array(rows, dtype=float))


def _read_csv(path: Path, fs: float | None, time_column: str | None,
              columns: Sequence[str] | None = None) -> Record:
    where = f"{path.name}: "
    table = read_table(path, columns)
    names = list(table.names)
    tname = _pick_time(names, time_column)
    if tname is not None and tname not in names:
        raise DataError(f"{where}time column '{tname}' not found; available: "
                        f"{', '.join(names)}")
    chans, units, time = {}, {}, None
    for j, (n, u) in enumerate(zip(table.names, table.units)):
        if n == tname:
            time = table.data[:, j]
        else:
            chans[n], units[n] = table.data[:, j], u
    return _finish(chans, units, fs, time, tname, where, path.name)


def _write_csv(rec: Record, path: Path) -> None:
    cols = ["t [s]"] + [f"{n} [{rec.units[n]}]" if rec.units[n] else n for n in rec.names]
    data = np.column_stack([rec.t] + [rec.signal(n) for n in rec.names])
    with open(path, "w", newline="") as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")


# ---------------------------------------------------------------- HDF5


def _attr_rate(attrs: Any, where: str) -> list[float]:
    """The sampling rates, Hz, an HDF5 object's attributes state (``fs``/``sample_rate``/
    ``sampling_rate`` in Hz, ``dt`` in s); one line for a value that is not a rate."""
    rates = []
    for key in ("fs", "sample_rate", "sampling_rate", "dt"):
        if key not in attrs:
            continue
        raw = attrs[key]
        try:
            value = float(np.ravel(raw)[0])
        except (IndexError, TypeError, ValueError):
            raise DataError(f"{where}attribute {key!r} must be a number "
                            f"(got {np.ravel(raw).tolist()!r:.60})") from None
        if not math.isfinite(value) or value <= 0:
            unit = "s" if key == "dt" else "Hz"
            raise DataError(f"{where}attribute {key!r} must be positive and finite in {unit} "
                            f"(got {value:g})")
        rates.append(1.0 / value if key == "dt" else value)
    return rates


def _read_h5(path: Path, fs: float | None, time_column: str | None) -> Record:
    """Generic HDF5: every 1-D numeric dataset of the common length is a channel.

    Sampling rate from a root/group attribute ``fs`` (Hz), ``dt`` (s), or a time dataset
    (``t``/``time``); units from dataset attributes ``unit``/``units``; gains from ``gain``.
    fsms run files and simulation result files are read this way, without importing their
    writers.
    """
    import h5py

    where = f"{path.name}: "
    found: dict[str, Any] = {}
    attrs_fs: list[float] = []
    try:
        with h5py.File(path, "r") as fh:
            fmt = fh.attrs.get("format", "")
            if (fmt.decode() if isinstance(fmt, bytes) else str(fmt)) == "fsms-frf":
                raise DataError(f"{where}holds an FRF, not a time record (read it with "
                                "read_frf; `fsms identify`/`greybox` take it as it is)")

            def visit(name: str, obj: Any) -> None:
                if isinstance(obj, h5py.Dataset):
                    if obj.ndim == 1 and obj.dtype.kind in "fiu":
                        found[name] = (np.asarray(obj[()], dtype=float), dict(obj.attrs))
                    elif obj.ndim == 2 and obj.dtype.kind in "fiu" and min(obj.shape) > 1:
                        arr = np.asarray(obj[()], dtype=float)
                        labels = obj.attrs.get("columns", obj.attrs.get("names"))
                        if arr.shape[0] < arr.shape[1]:
                            arr = arr.T
                        for j in range(arr.shape[1]):
                            lab = (labels[j].decode() if isinstance(labels[j], bytes)
                                   else str(labels[j])) if labels is not None else f"{j}"
                            found[f"{name}/{lab}" if labels is None else lab] = (
                                arr[:, j], {})
                attrs_fs.extend(_attr_rate(obj.attrs, f"{where}{name}: "))
            attrs_fs.extend(_attr_rate(fh.attrs, where))
            fh.visititems(visit)
    except OSError as exc:
        raise DataError(f"{where}cannot read HDF5 file ({' '.join(str(exc).split())})") \
            from None
    if not found:
        raise DataError(f"{where}no 1-D numeric datasets")
    short = {}
    for full, val in found.items():  # use the last path component when unambiguous
        leaf = full.rsplit("/", 1)[-1]
        short[leaf if sum(f.rsplit("/", 1)[-1] == leaf for f in found) == 1 else full] = val
    tname = _pick_time(list(short), time_column)
    if time_column is not None and tname not in short:
        raise DataError(f"{where}time column '{tname}' not found; available: "
                        f"{', '.join(short)}")
    time = short.pop(tname)[0] if tname in short else None
    length = time.size if time is not None else max(v[0].size for v in short.values())
    chans = {k: v[0] for k, v in short.items() if v[0].size == length}
    units = {k: str(v[1].get("unit", v[1].get("units", ""))) for k, v in short.items()
             if k in chans}
    units = {k: (u.decode() if isinstance(u, bytes) else u) for k, u in units.items()}
    gains = {}
    for k, v in short.items():
        if k in chans and "gain" in v[1]:
            try:
                gains[k] = float(np.ravel(v[1]["gain"])[0])
            except (IndexError, TypeError, ValueError):
                raise DataError(f"{where}{k}: attribute 'gain' must be a number") from None
    if fs is None and time is None and attrs_fs:
        fs = attrs_fs[0]
    return _finish(chans, units, fs, time, tname, where, path.name, gains)


def _write_h5(rec: Record, path: Path) -> None:
    import h5py

    with h5py.File(path, "w") as fh:
        fh.attrs["format"] = "fsms-record"
        fh.attrs["fs"] = rec.fs
        fh.attrs["t0"] = rec.t0
        g = fh.create_group("channels")
        for n in rec.names:
            ds = g.create_dataset(n, data=np.asarray(rec.raw(n)))
            ds.attrs["unit"] = rec.units[n]
            ds.attrs["gain"] = rec.gains[n]


# ---------------------------------------------------------------- UFF 58


def pyuff_module():
    """The ``pyuff`` module, or a one-line :class:`DataError` saying how to install it."""
    try:
        import pyuff
    except ImportError:  # pragma: no cover - depends on the environment
        raise DataError("reading/writing UFF files needs pyuff: pip install 'fsms[uff]'") \
            from None
    return pyuff


def uff58_dataset(pyuff, **kw) -> dict:
    """A complete dataset-58 dict for ``pyuff.UFF.write_sets``: pyuff's writer needs every
    field, unused ones zero."""
    d = pyuff.prepare_58(return_full_dict=True, **kw)
    for k, v in d.items():
        if v is None:
            d[k] = "NONE" if k.startswith("id") or k.endswith(("_name", "_lab")) else 0
    return d


def read_uff58(path: Path) -> list[dict]:
    """All type-58 datasets of a UFF file (pyuff dicts), or a one-line :class:`DataError`."""
    pyuff = pyuff_module()
    where = f"{Path(path).name}: "
    _check_uff_end(Path(path), where)
    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
        if 58 not in [int(t) for t in types]:
            raise DataError(f"{where}no UFF 58 datasets (found types {sorted(set(types))})")
        sets = uff.read_sets()
    except DataError:
        raise
    except Exception as exc:  # pyuff raises anything on a corrupted file
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise DataError(f"{where}cannot read UFF file ({msg[:120]})") from None
    if isinstance(sets, dict):
        sets = [sets]
    sets = [s for s in sets if int(s.get("type", 0)) == 58]
    for s in sets:
        if "data" not in s or "x" not in s or len(s["data"]) != len(s["x"]):
            raise DataError(f"{where}cannot read UFF file (incomplete dataset 58)")
    return sets


def _check_uff_end(path: Path, where: str) -> None:
    """A UFF file ends with the ``-1`` line that closes its last dataset; pyuff silently drops
    a dataset cut short, so a file truncated after a whole dataset would read as fewer
    channels ("column 'y' not found") instead of as damaged."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            fh.seek(max(0, fh.tell() - 64))
            tail = fh.read().rstrip()
    except OSError:
        return  # pyuff reports a missing / unreadable file
    if tail and not tail.endswith(b"-1"):
        raise DataError(f"{where}cannot read UFF file (it ends inside a dataset: truncated "
                        "or damaged)")


def _read_uff(path: Path, fs: float | None, time_column: str | None) -> Record:
    where = f"{path.name}: "
    sets = [s for s in read_uff58(path) if int(s.get("func_type", 0)) == 1]
    if not sets:
        raise DataError(f"{where}no UFF 58 time series (function type 1); for FRFs use "
                        f"read_frf")
    chans, units, gains = {}, {}, {}
    x0 = np.asarray(sets[0]["x"], dtype=float)
    for s in sets:
        name = str(s.get("id1", "")).strip() or f"ch{len(chans) + 1}"
        data = np.real(np.asarray(s["data"]))
        chans[name] = data
        units[name] = str(s.get("ordinate_axis_units_lab", "")).strip()
    return _finish(chans, units, fs, x0, "x", where, path.name, gains)


def _write_uff(rec: Record, path: Path) -> None:
    pyuff = pyuff_module()
    if path.exists():
        path.unlink()
    uff = pyuff.UFF(str(path))
    t = rec.t
    for k, n in enumerate(rec.names, 1):
        uff.write_sets(uff58_dataset(
            pyuff, binary=1, func_type=1, id1=n, rsp_node=k, rsp_dir=1, ref_node=0, ref_dir=0,
            data=np.asarray(rec.signal(n), dtype=float), x=t, abscissa_axis_units_lab="s",
            ordinate_axis_units_lab=rec.units[n] or "-", abscissa_spec_data_type=17,
            ordinate_spec_data_type=0), mode="add")


# ---------------------------------------------------------------- MAT


def _read_mat(path: Path, fs: float | None, time_column: str | None) -> Record:
    """MATLAB v5 (scipy.io) or v7.3 (HDF5, via h5py): vectors become channels.

    ``fs``/``Fs`` (Hz) or ``dt``/``Ts`` (s) scalars give the rate; a ``t``/``time`` vector
    is the time axis; an N x k matrix becomes channels ``name_1 .. name_k``.
    """
    import h5py

    where = f"{path.name}: "
    variables: dict[str, np.ndarray] = {}
    if h5py.is_hdf5(path):
        try:
            with h5py.File(path, "r") as fh:
                for k, ds in fh.items():
                    if isinstance(ds, h5py.Dataset) and ds.dtype.kind in "fiu":
                        # MATLAB is column-major
                        variables[k] = np.asarray(ds[()], dtype=float).T
        except OSError as exc:  # a truncated or damaged v7.3 (HDF5) file
            raise DataError(f"{where}cannot read MAT v7.3 file ({' '.join(str(exc).split())})"
                            ) from None
    else:
        from scipy.io import loadmat
        try:
            raw = loadmat(path, squeeze_me=False)
        except Exception as exc:
            raise DataError(f"{where}cannot read MAT file ({' '.join(str(exc).split())})") \
                from None
        for k, v in raw.items():
            if not k.startswith("__") and isinstance(v, np.ndarray) and v.dtype.kind in "fiu":
                variables[k] = np.asarray(v, dtype=float)
    scal = {k: float(v.ravel()[0]) for k, v in variables.items() if v.size == 1}
    if fs is None:
        for k in ("fs", "Fs", "FS", "sample_rate"):
            if k in scal:
                fs = scal[k]
                break
        else:
            for k in ("dt", "Ts", "ts"):
                if k in scal and scal[k] > 0:
                    fs = 1.0 / scal[k]
                    break
    chans: dict[str, np.ndarray] = {}
    for k, v in variables.items():
        if v.size <= 1:
            continue
        if v.ndim == 1 or min(v.shape) == 1:
            chans[k] = v.ravel()
        elif v.ndim == 2:
            m = v if v.shape[0] >= v.shape[1] else v.T
            for j in range(m.shape[1]):
                chans[f"{k}_{j + 1}"] = m[:, j]
    if not chans:
        raise DataError(f"{where}no vector variables")
    tname = _pick_time(list(chans), time_column)
    if time_column is not None and tname not in chans:
        raise DataError(f"{where}time column '{tname}' not found; available: "
                        f"{', '.join(chans)}")
    time = chans.pop(tname) if tname in chans else None
    n = time.size if time is not None else max(v.size for v in chans.values())
    chans = {k: v for k, v in chans.items() if v.size == n}
    return _finish(chans, {}, fs, time, tname, where, path.name)


def _write_mat(rec: Record, path: Path) -> None:
    from scipy.io import savemat

    savemat(path, {"fs": rec.fs, "t": rec.t, **{n: rec.signal(n) for n in rec.names}})


# ---------------------------------------------------------------- dispatch

_READERS = {".csv": _read_csv, ".txt": _read_csv, ".dat": _read_csv, ".asc": _read_csv,
            ".h5": _read_h5, ".hdf5": _read_h5, ".uff": _read_uff, ".unv": _read_uff,
            ".mat": _read_mat}
_WRITERS = {".csv": _write_csv, ".h5": _write_h5, ".hdf5": _write_h5, ".uff": _write_uff,
            ".unv": _write_uff, ".mat": _write_mat}


def file_format(path: str | Path) -> str:
    """What a data file holds, from its first bytes (not its name): ``'hdf5'`` (also MATLAB
    v7.3), ``'mat'`` (MATLAB v5), ``'uff'`` (a UFF file opens with a ``-1`` line) or
    ``'text'``; a one-line :class:`DataError` for a missing file or binary data of another
    kind."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    with open(path, "rb") as fh:
        head = fh.read(512)
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "mat" if path.suffix.lower() == ".mat" else "hdf5"
    if head.startswith(b"MATLAB 5.0"):
        return "mat"
    first = head.lstrip().split(b"\n", 1)[0].strip()
    if first == b"-1":
        return "uff"
    if b"\x00" in head:
        raise DataError(f"{path.name}: binary data of an unknown format (expected CSV/text, "
                        "HDF5, UFF 58 or MAT)")
    return "text"


_BY_CONTENT = {"hdf5": _read_h5, "mat": _read_mat, "uff": _read_uff, "text": _read_csv}


def read_record(path: str | Path, fs: float | None = None, *, time_column: str | None = None,
                gains: Mapping[str, float] | None = None,
                units: Mapping[str, str] | None = None,
                columns: str | Sequence[str] | None = None) -> Record:
    """Read measured channels from CSV/text, HDF5 (``.h5``), UFF 58 (``.uff``/``.unv``) or MAT.

    Parameters
    ----------
    path : path
        The file; its first bytes select the reader (HDF5, MAT v5, UFF, else a text table:
        comma/semicolon/tab/whitespace separated, ``.csv``, ``.txt``, ``.dat``, ...).
    fs : float, optional
        Sampling rate in Hz, needed when the file has no time column / rate attribute.
    time_column : str, optional
        Name of the time column (default: one named ``t``/``time``/``time_s`` if present).
    gains, units : mapping, optional
        Calibration gains and units to apply (override what the file says).
    columns : str or sequence of str, optional
        Text files: the column names (``"t,u,y"``) of a file without a header line, or new
        names for the header's.

    Returns
    -------
    Record
    """
    path = Path(path)
    reader = _READERS.get(path.suffix.lower())
    if reader is None and not path.is_file():
        raise DataError(f"{path.name}: unknown data format '{path.suffix}'; expected one of "
                        f"{', '.join(sorted(_READERS))} (or any text table)")
    kind = file_format(path)
    if reader is None or reader is not _BY_CONTENT[kind] and not (
            kind == "hdf5" and reader is _read_mat):
        reader = _BY_CONTENT[kind]
    if fs is not None:
        fs = check_fs(fs)
    if columns is not None:
        if reader is not _read_csv:
            raise DataError(f"{path.name}: --columns names the columns of a text file; this "
                            f"is a {kind.upper()} file")
        rec = _read_csv(path, fs, time_column, parse_columns(columns))
    else:
        rec = reader(path, fs, time_column)
    if gains:
        rec = rec.with_gains(**gains)
    if units:
        rec = rec.with_units(**units)
    return rec


def write_record(record: Record, path: str | Path) -> Path:
    """Write a record as CSV, HDF5, UFF 58 (time series, function type 1) or MAT (v5)."""
    path = Path(path)
    writer = _WRITERS.get(path.suffix.lower())
    if writer is None:
        raise DataError(f"{path.name}: cannot write format '{path.suffix}'; expected one of "
                        f"{', '.join(sorted(_WRITERS))}")
    writer(record, path)
    return path
