"""FRF files: fsms HDF5 (with the typed error model), UFF 58 (function type 4, from any
tool) and text tables of ``f`` + gain/phase or re/im.

The readers return the fields of an :class:`~fsms.identify.frf.FRF` as a dict
(:func:`fsms.identify.frf.read_frf` builds the object); :func:`write_frf` writes one.
:func:`frf_file_kind` tells an FRF file from a time record by its content.

Text tables (``read_table``'s formats; the header, a ``# ...`` line or ``columns`` names the
columns, case-insensitive, unit in brackets):

* frequency: ``f``, ``freq``, ``frequency``, ``f_hz`` (Hz; ``[rad/s]`` is converted),
  ``w``/``omega`` ``[rad/s]``;
* per output ``NAME`` (none for a single output): ``NAME_re`` + ``NAME_im`` (also
  ``real``/``imag``), or ``NAME_gain`` (``mag``, ``magnitude``, ``abs``, ``amp``) +
  ``NAME_phase``; optional ``NAME_coh`` (coherence);
* gain in dB when its unit is ``[dB]`` or its name ends ``_db``, else linear; phase in deg
  or rad from ``[deg]``/``[rad]`` or ``_deg``/``_rad`` -- or the ``gain_unit`` /
  ``phase_unit`` arguments (``--gain-unit``/``--phase-unit``).  A phase without a stated
  unit is an error, not a guess.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import DataError, InputError
from .data import (
    TIME_NAMES,
    file_format,
    pyuff_module,
    read_table,
    read_uff58,
    uff58_dataset,
)
from .frf_error import read_error_model, write_error_model

__all__ = ["FRF_FORMAT_VERSION", "UFF_FUNCTION_TYPES", "frf_file_kind", "read_frf_fields",
           "write_frf"]

#: ``format_version`` of fsms HDF5 FRF files: 2 adds the ``error_model`` group (version 1
#: files, without it, still read: their FRFs have no error model)
FRF_FORMAT_VERSION = 2

#: UFF 58 function types (the names of the UFF standard), for messages
UFF_FUNCTION_TYPES = {
    0: "general or unknown", 1: "time response", 2: "auto spectrum", 3: "cross spectrum",
    4: "frequency response function", 5: "transmissibility", 6: "coherence",
    7: "auto correlation", 8: "cross correlation", 9: "power spectral density",
    10: "energy spectral density", 11: "probability density function", 12: "spectrum",
    13: "cumulative frequency distribution", 14: "peaks valley", 15: "stress/cycles",
    16: "strain/cycles", 17: "orbit", 18: "mode indicator function", 19: "force pattern",
    20: "partial power", 21: "partial coherence", 22: "eigenvalue", 23: "eigenvector",
    24: "shock response spectrum", 25: "finite impulse response filter",
    26: "multiple coherence", 27: "order function"}

_FREQ = {"f", "freq", "frequency", "f_hz", "freq_hz", "frequency_hz"}
_OMEGA = {"w", "omega", "w_rad_s", "omega_rad_s"}
_ROLES = {"re": "re", "real": "re", "im": "im", "imag": "im", "gain": "gain", "mag": "gain",
          "magnitude": "gain", "abs": "gain", "amp": "gain", "amplitude": "gain",
          "phase": "phase", "ph": "phase", "angle": "phase", "coh": "coh",
          "coherence": "coh"}
_FSMS_ID3 = re.compile(r"fsms\s+fs=(?P<fs>[-+0-9.eE]+)")


# ---------------------------------------------------------------- what a file holds


def frf_file_kind(path: str | Path, columns=None) -> str:
    """``'frf'`` if the file holds an FRF (an fsms HDF5 FRF, a UFF whose datasets are no
    time series, a text table without a time column and with a frequency column or
    re/im/gain/phase columns), else ``'record'`` (``columns``: the names of a headerless
    text file)."""
    path = Path(path)
    kind = file_format(path)
    if kind == "hdf5":
        import h5py  # lazy third party: h5py only for HDF5 files

        try:
            with h5py.File(path, "r") as fh:
                fmt = fh.attrs.get("format", "")
        except OSError:
            return "record"  # the record reader reports the damage
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        return "frf" if fmt == "fsms-frf" else "record"
    if kind == "uff":
        types = _uff_types(path)
        return "frf" if types and 1 not in types else "record"
    if kind == "text":
        try:
            names = read_table(path, columns, max_rows=1).names
        except DataError:
            return "record"  # the record reader reports the problem
        low = [n.lower() for n in names]
        if any(n in TIME_NAMES for n in low):
            return "record"  # a time column: a record (whose force may be called 'f')
        if any(n in _FREQ | _OMEGA for n in low) or any(
                _role(n)[1] in ("re", "im", "gain", "phase") for n in low):
            return "frf"
    return "record"


def _uff_types(path: Path) -> set[int]:
    return {int(s.get("func_type", 0)) for s in read_uff58(path)}


def _role(name: str) -> tuple[str, str | None, str | None]:
    """``(prefix, role, unit from the name)`` of a text column name (lowercase)."""
    unit = None
    for suf, u in (("_db", "dB"), ("_deg", "deg"), ("_rad", "rad")):
        if name.endswith(suf):
            name, unit = name[: -len(suf)], u
            break
    if name in _ROLES:
        return "", _ROLES[name], unit
    head, _, tail = name.rpartition("_")
    if head and tail in _ROLES:
        return head, _ROLES[tail], unit
    return name, None, unit


# ---------------------------------------------------------------- readers


def read_frf_fields(path: str | Path, *, gain_unit: str | None = None,
                    phase_unit: str | None = None, columns=None) -> dict:
    """The :class:`~fsms.identify.frf.FRF` fields of an FRF file (HDF5, UFF 58 type 4, or a
    text table); one-line :class:`DataError` otherwise."""
    path = Path(path)
    kind = file_format(path)
    if kind == "hdf5":
        return _read_h5(path)
    if kind == "uff":
        return _read_uff(path)
    if kind == "text":
        return _read_table(path, gain_unit, phase_unit, columns)
    raise DataError(f"{path.name}: a {kind.upper()} file holds no FRF (FRFs: fsms .h5, UFF "
                    "58 function type 4, or a text table of f + gain/phase or re/im)")


def _read_h5(path: Path) -> dict:
    import h5py  # lazy third party: h5py only for HDF5 files

    where = f"{path.name}: "
    try:
        with h5py.File(path, "r") as fh:
            a = fh.attrs
            fmt = a.get("format", "")
            fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
            if fmt != "fsms-frf":
                raise DataError(f"{where}not an fsms FRF file (attribute format is "
                                f"{fmt or 'missing'}, expected 'fsms-frf')")
            version = int(a.get("format_version", 1))
            if version > FRF_FORMAT_VERSION:
                raise DataError(f"{where}FRF file format {version} is newer than this fsms "
                                f"reads ({FRF_FORMAT_VERSION}): update fsms")
            if "f" not in fh:
                raise DataError(f"{where}FRF without frequencies (no dataset 'f')")
            fields = dict(
                f=fh["f"][()], H=fh["H"][()], coherence=fh["coherence"][()],
                variance=fh["variance"][()], fs=float(a["fs"]),
                n_averages=float(a["n_averages"]), estimator=str(a["estimator"]),
                input_name=str(a["input_name"]),
                output_names=tuple(str(x) for x in a["output_names"]),
                input_unit=str(a["input_unit"]),
                output_units=tuple(str(x) for x in a["output_units"]),
                line_correlation=tuple(float(x) for x in a["line_correlation"]),
                Gxx=fh["Gxx"][()] if "Gxx" in fh else None, method=str(a["method"]),
                error_model=read_error_model(fh, where))
    except DataError:
        raise
    except (OSError, KeyError) as exc:
        raise DataError(f"{where}not an fsms FRF file ({' '.join(str(exc).split())})") \
            from None
    _check_f(fields["f"], where)
    return fields


def _read_uff(path: Path) -> dict:
    where = f"{path.name}: "
    sets = read_uff58(path)
    frfs = [s for s in sets if int(s.get("func_type", 0)) == 4]
    if not frfs:
        found = sorted({int(s.get("func_type", 0)) for s in sets})
        names = ", ".join(f"{t} ({UFF_FUNCTION_TYPES.get(t, 'unknown')})" for t in found)
        raise DataError(f"{where}no frequency response function (UFF 58 function type 4) in "
                        f"this file: found function type {names}")
    cohs = {str(s.get("id1", "")).strip(): s for s in sets if int(s.get("func_type", 0)) == 6}
    f = np.real(np.asarray(frfs[0]["x"], dtype=complex))
    _check_f(f, where)
    H, coh, names, units = [], [], [], []
    for s in frfs:
        if len(s["x"]) != f.size or not np.allclose(np.real(s["x"]), f, rtol=1e-9):
            raise DataError(f"{where}FRFs have different frequency axes")
        if s.get("abscissa_spec_data_type") == 19:  # frequency in rad/s (rarely used)
            raise DataError(f"{where}abscissa in rad/s (data type 19): fsms reads Hz")
        key = str(s.get("id1", "")).strip()
        H.append(np.asarray(s["data"], dtype=complex))
        c = cohs.get(key)
        coh.append(np.real(np.asarray(c["data"])) if c is not None else np.full(f.size, np.nan))
        names.append(key.split("/")[0].strip() or str(s.get("rsp_ent_name", "")).strip()
                     or f"y{len(names)}")
        units.append(str(s.get("ordinate_axis_units_lab", "")).strip().strip("-"))
    if len(set(names)) != len(names):  # another tool's ids: node/direction names them
        names = [f"{str(s.get('rsp_node', k))}{'+-'[int(s.get('rsp_dir', 1)) < 0]}"
                 f"{abs(int(s.get('rsp_dir', 1)))}" for k, s in enumerate(frfs)]
    first = frfs[0]
    inp = str(first.get("id1", "")).split("/")[-1].strip() if "/" in str(
        first.get("id1", "")) else (str(first.get("ref_ent_name", "")).strip() or "u")
    m = _FSMS_ID3.search(str(first.get("id3", "")))  # fsms writes its rate there
    est = str(first.get("id2", "")).strip()
    return dict(f=f, H=np.array(H), coherence=np.array(coh),
                variance=np.full((len(H), f.size), np.nan),
                fs=float(m.group("fs")) if m else math.nan, n_averages=math.nan,
                estimator=est if est in ("H1", "H2", "Hv", "LPM") else "H1",
                input_name=inp if inp and inp.upper() != "NONE" else "u",
                output_names=tuple(names), output_units=tuple(units),
                input_unit=str(first.get("orddenom_axis_units_lab", "")).strip().strip("-"),
                method="uff")


def _check_f(f, where: str) -> None:
    f = np.asarray(f, dtype=float)
    if f.ndim != 1 or f.size == 0:
        raise DataError(f"{where}FRF without frequencies")
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise DataError(f"{where}FRF frequencies must be finite and >= 0 Hz")
    if f.size > 1 and np.any(np.diff(f) <= 0):
        k = int(np.argmax(np.diff(f) <= 0))
        raise DataError(f"{where}FRF frequencies must increase (line {k + 1}: {f[k]:.6g} "
                        f"then {f[k + 1]:.6g} Hz)")


def _unit_kind(unit: str) -> str | None:
    u = unit.strip().lower()
    if u == "db":
        return "dB"
    if u in ("deg", "degree", "degrees", "°"):
        return "deg"
    if u in ("rad", "radian", "radians"):
        return "rad"
    return None


def _read_table(path: Path, gain_unit: str | None, phase_unit: str | None, columns) -> dict:
    where = f"{path.name}: "
    if gain_unit is not None and gain_unit.lower() not in ("db", "linear"):
        raise InputError(f"gain unit must be 'dB' or 'linear' (got {gain_unit!r})")
    if phase_unit is not None and phase_unit.lower() not in ("deg", "rad"):
        raise InputError(f"phase unit must be 'deg' or 'rad' (got {phase_unit!r})")
    table = read_table(path, columns)
    f = None
    outputs: dict[str, dict[str, tuple[np.ndarray, str, str | None]]] = {}
    for name, unit, col in zip(table.names, table.units, table.data.T):
        low = name.lower()
        if low in _FREQ or low in _OMEGA:
            if f is not None:
                raise DataError(f"{where}two frequency columns")
            u = unit.strip().lower()
            if u in ("rad/s", "rad s^-1") or (low in _OMEGA and u in ("", "rad/s")):
                f = col / (2 * np.pi)
            elif u in ("", "hz"):
                f = col
            else:
                raise DataError(f"{where}frequency column '{name}' in [{unit}]: expected Hz "
                                "or rad/s")
            continue
        prefix, role, name_unit = _role(low)
        if role is None:
            raise DataError(f"{where}column '{name}' is not an FRF column (expected f, and "
                            "re/im or gain/phase per output, e.g. y_re, y_im)")
        out = outputs.setdefault(prefix, {})
        if role in out:
            raise DataError(f"{where}two {role} columns for output '{prefix or 'y'}'")
        out[role] = (col, unit, name_unit)
    if f is None:
        raise DataError(f"{where}FRF without frequencies: no frequency column (f, freq, "
                        "frequency [Hz] or w [rad/s]) among " + ", ".join(table.names))
    _check_f(f, where)
    if not outputs:
        raise DataError(f"{where}no FRF columns (re/im or gain/phase) beside the frequency")
    H, coh, names, units = [], [], [], []
    for prefix, cols in outputs.items():
        label = prefix or "y"
        if "re" in cols or "im" in cols:
            if not ("re" in cols and "im" in cols) or "gain" in cols or "phase" in cols:
                raise DataError(f"{where}output '{label}': give re and im, or gain and phase")
            h = cols["re"][0] + 1j * cols["im"][0]
            unit = cols["re"][1]
        elif "gain" in cols and "phase" in cols:
            g, gu, gn = cols["gain"]
            p, pu, pn = cols["phase"]
            gk = "dB" if (_unit_kind(gu) == "dB" or gn == "dB") else None
            if gain_unit is not None:
                gk = "dB" if gain_unit.lower() == "db" else "linear"
            pk = _unit_kind(pu) or pn
            if phase_unit is not None:
                pk = phase_unit.lower()
            if pk not in ("deg", "rad"):
                raise DataError(f"{where}phase column of output '{label}' has no unit: name "
                                "it 'phase [deg]' or 'phase [rad]' (or phase_deg), or give "
                                "--phase-unit deg|rad")
            mag = 10 ** (g / 20) if gk == "dB" else g
            if gk != "dB" and np.any(mag < 0):
                raise DataError(f"{where}output '{label}': negative linear gain (a gain in "
                                "dB? name it 'gain [dB]' or give --gain-unit dB)")
            h = mag * np.exp(1j * (np.deg2rad(p) if pk == "deg" else p))
            unit = "" if gk == "dB" or _unit_kind(gu) else gu
        else:
            raise DataError(f"{where}output '{label}': give re and im, or gain and phase "
                            f"(found {', '.join(cols)})")
        if not np.all(np.isfinite(h)):
            k = int(np.argmax(~np.isfinite(h)))
            raise DataError(f"{where}output '{label}': NaN/inf at line {k + 1} of the data")
        H.append(h)
        c = cols.get("coh")
        coh.append(c[0] if c is not None else np.full(f.size, np.nan))
        names.append(label)
        units.append(unit)
    return dict(f=f, H=np.array(H), coherence=np.array(coh),
                variance=np.full((len(H), f.size), np.nan), fs=math.nan,
                n_averages=math.nan, estimator="H1", input_name="u",
                output_names=tuple(names), output_units=tuple(units), method="table")


# ---------------------------------------------------------------- writer


def write_frf(frf, path: str | Path) -> Path:
    """Write an :class:`~fsms.identify.frf.FRF` as UFF 58 (type 4 FRF + type 6 coherence;
    no error model: UFF has no place for it) or HDF5 (everything, the error model in a
    versioned group)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".uff", ".unv"):
        pyuff = pyuff_module()
        if path.exists():
            path.unlink()
        uff = pyuff.UFF(str(path))
        for k, name in enumerate(frf.output_names):
            common = dict(binary=1, rsp_node=k + 1, rsp_dir=1, ref_node=0, ref_dir=1,
                          x=np.asarray(frf.f), abscissa_axis_units_lab="Hz",
                          abscissa_spec_data_type=18, rsp_ent_name=name[:10],
                          ref_ent_name=frf.input_name[:10],
                          id3=f"fsms fs={frf.fs!r}" if math.isfinite(frf.fs) else "NONE")
            uff.write_sets(uff58_dataset(
                pyuff, func_type=4, id1=f"{name}/{frf.input_name}", id2=frf.estimator,
                data=np.asarray(frf.H[k]),
                ordinate_axis_units_lab=(frf.output_units[k] or "-")[:20],
                orddenom_axis_units_lab=(frf.input_unit or "-")[:20],
                **common), mode="add")
            uff.write_sets(uff58_dataset(
                pyuff, func_type=6, id1=f"{name}/{frf.input_name}", id2="coherence",
                data=np.nan_to_num(np.asarray(frf.coherence[k], dtype=float)),
                **common), mode="add")
    elif suffix in (".h5", ".hdf5"):
        import h5py  # lazy third party: h5py only for HDF5 files

        with h5py.File(path, "w") as fh:
            fh.attrs["format"] = "fsms-frf"
            fh.attrs["format_version"] = FRF_FORMAT_VERSION
            for key in ("fs", "n_averages", "estimator", "input_name", "input_unit",
                        "method"):
                fh.attrs[key] = getattr(frf, key)
            fh.attrs["output_names"] = list(frf.output_names)
            fh.attrs["output_units"] = list(frf.output_units)
            fh.attrs["line_correlation"] = list(frf.line_correlation)
            fh["f"] = np.asarray(frf.f)
            fh["f"].attrs["unit"] = "Hz"
            fh["H"] = np.asarray(frf.H)
            fh["coherence"] = np.asarray(frf.coherence)
            fh["variance"] = np.asarray(frf.variance)
            if frf.Gxx is not None:
                fh["Gxx"] = np.asarray(frf.Gxx)
            write_error_model(fh, frf.error_model)
    else:
        raise DataError(f"{path.name}: cannot write an FRF as '{path.suffix}'; use .uff or .h5")
    return path
