"""The error model of a measured FRF, as typed values: what an estimator knows about its own
random (and leakage) errors, and what a fit needs to weight the lines and to compute its
intervals.

* :class:`WelchErrorModel` -- Welch H1/H2/Hv: segment length, overlap, window (its spectral
  kernel is the leakage the fit models), the averaged spectra and the per-group spectra of
  :class:`SegmentGroups` (the delete-a-group jackknife);
* :class:`LPMErrorModel` -- the local polynomial method: each line a known linear
  combination of the DFT noise (``weights``), the smoothing operator ``kernel`` and the
  estimated noise variance per line;
* :class:`PeriodicErrorModel` -- whole-period DFTs: the period, how many were averaged and
  where the noise level came from.

An FRF without one (read from a UFF or CSV file of another tool) is fitted with the weights
its variances allow and says so.  :func:`write_error_model` / :func:`read_error_model`
persist a model in an HDF5 group ``error_model`` (attribute ``version``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import DataError

__all__ = ["ERROR_MODEL_VERSION", "ErrorModel", "LPMErrorModel", "PeriodicErrorModel",
           "SegmentGroups", "WelchErrorModel", "error_model_from_info", "read_error_model",
           "write_error_model"]

#: version of the HDF5 ``error_model`` group written by :func:`write_error_model`
ERROR_MODEL_VERSION = 1


def _ro(a, dtype=None) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


class _Typed:
    """Shared plumbing: read-only arrays, output-row selection, legacy dict, HDF5."""

    kind: ClassVar[str] = ""
    _PER_OUTPUT: ClassVar[tuple[str, ...]] = ()  # arrays with one row per output

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.type == "np.ndarray":
                object.__setattr__(self, f.name, _ro(v))
            elif f.type in ("int", "float", "str"):
                object.__setattr__(self, f.name, {"int": int, "float": float,
                                                  "str": str}[f.type](v))
            elif f.type == "tuple[int, ...]":
                object.__setattr__(self, f.name, tuple(int(x) for x in v))

    def rows(self, rows: list[int]):
        """The model of a subset of the outputs (``FRF.select(outputs=...)``)."""
        kw = {n: getattr(self, n)[rows] for n in self._PER_OUTPUT}
        return dataclasses.replace(self, **kw)

    def to_info(self) -> dict:
        """The untyped ``FRF.info`` dict of fsms <= 0.2 (deprecated view)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def _save(self, g) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, _Typed):
                v._save(g.create_group(f.name))
            elif v is None:
                continue
            elif isinstance(v, np.ndarray) or isinstance(v, tuple):
                g[f.name] = np.asarray(v)
            else:
                g.attrs[f.name] = v

    @classmethod
    def _load(cls, g) -> Any:
        kw = {}
        for f in dataclasses.fields(cls):
            if f.name in g.attrs:
                v = g.attrs[f.name]
                kw[f.name] = v.decode() if isinstance(v, bytes) else v
            elif f.name in g:
                obj = g[f.name]
                kw[f.name] = (SegmentGroups._load(obj) if f.type.startswith("SegmentGroups")
                              else obj[()])
            elif f.default is dataclasses.MISSING:
                raise KeyError(f"error_model/{f.name}")
        return cls(**kw)


@dataclass(frozen=True, eq=False)
class SegmentGroups(_Typed):
    """Welch spectra summed over ``len(counts)`` contiguous groups of segments (csd scaling,
    unnormalized sums), on the lines ``f`` (Hz): the jackknife deletes one group at a time."""

    counts: np.ndarray
    Gxx: np.ndarray  # (n_groups, n_f)
    Gyy: np.ndarray  # (n_groups, n_out, n_f)
    Gxy: np.ndarray  # (n_groups, n_out, n_f) complex
    f: np.ndarray
    estimator: str = "H1"

    def rows(self, rows: list[int]) -> SegmentGroups:
        return dataclasses.replace(self, Gyy=self.Gyy[:, rows], Gxy=self.Gxy[:, rows])

    def to_info(self) -> dict:
        return {"counts": self.counts, "Gxx": self.Gxx, "Gyy": self.Gyy, "Gxy": self.Gxy,
                "estimator": self.estimator}


@dataclass(frozen=True, eq=False)
class WelchErrorModel(_Typed):
    """Welch averaging: ``n_segments`` windowed segments of ``nperseg`` samples overlapping
    by ``noverlap``; ``Gyy``/``Gxy`` the averaged spectra per output on the full Welch grid;
    ``groups`` the per-group spectra (``None``: no jackknife possible)."""

    kind: ClassVar[str] = "welch"
    _PER_OUTPUT: ClassVar[tuple[str, ...]] = ("Gyy", "Gxy")
    nperseg: int
    noverlap: int
    n_segments: int
    window: np.ndarray
    Gyy: np.ndarray
    Gxy: np.ndarray
    groups: SegmentGroups | None = None

    def rows(self, rows: list[int]) -> WelchErrorModel:
        return dataclasses.replace(self, Gyy=self.Gyy[rows], Gxy=self.Gxy[rows],
                                   groups=None if self.groups is None
                                   else self.groups.rows(rows))

    def to_info(self) -> dict:
        d = {"nperseg": self.nperseg, "noverlap": self.noverlap,
             "n_segments": self.n_segments, "Gyy": self.Gyy, "Gxy": self.Gxy,
             "window": self.window}
        if self.groups is not None:
            d["groups"] = self.groups.to_info()
            d["groups_f"] = self.groups.f
        return d

    def summary(self) -> dict:
        return {"nperseg": self.nperseg, "noverlap": self.noverlap,
                "n_segments": self.n_segments}


@dataclass(frozen=True, eq=False)
class LPMErrorModel(_Typed):
    """Local polynomial method (degree ``order``, windows of ``2 half_width + 1`` lines,
    ``dof`` noise degrees of freedom per line) on ``n_samples`` samples, lines ``df`` Hz
    apart: ``G_k = weights[k] . Y(start_k + r)``; ``E[G_k] = sum_r kernel[k, r]
    G(start_k + r)`` for a model ``G``; ``noise_var`` the smoothed DFT noise variance per
    output and line (``noise_var_raw`` the local residuals'), ``valid`` the lines kept."""

    kind: ClassVar[str] = "lpm"
    _PER_OUTPUT: ClassVar[tuple[str, ...]] = ("noise_var", "noise_var_raw")
    order: int
    half_width: int
    dof: int
    df: float
    n_samples: int
    f: np.ndarray
    k: np.ndarray
    start: np.ndarray
    weights: np.ndarray
    kernel: np.ndarray
    noise_var: np.ndarray
    noise_var_raw: np.ndarray
    valid: np.ndarray
    lines_inflated: int = 0

    def summary(self) -> dict:
        return {"lpm_order": self.order, "lpm_half_width": self.half_width,
                "lpm_dof": self.dof}


@dataclass(frozen=True, eq=False)
class PeriodicErrorModel(_Typed):
    """Whole-period DFTs: ``n_periods`` periods of ``period_samples`` samples; the noise
    level from the spread over periods or (one period) from the unexcited lines."""

    kind: ClassVar[str] = "periodic"
    period_samples: int
    n_periods: int
    noise_from: str
    excited_lines: tuple[int, ...] = ()

    def to_info(self) -> dict:
        d = super().to_info()
        d["excited_lines"] = list(self.excited_lines)
        return d

    def summary(self) -> dict:
        return {"period_samples": self.period_samples, "n_periods": self.n_periods,
                "noise_from": self.noise_from}


ErrorModel = WelchErrorModel | LPMErrorModel | PeriodicErrorModel
_KINDS = {c.kind: c for c in (WelchErrorModel, LPMErrorModel, PeriodicErrorModel)}


def error_model_from_info(info: Any) -> ErrorModel | None:
    """A typed model from an old-style ``FRF.info`` dict (or the ``info["lpm"]`` part), or
    the model itself; ``None`` for an empty / unknown dict."""
    if info is None or isinstance(info, _Typed):
        return info
    info = dict(info)
    if "lpm" in info:
        return LPMErrorModel(**info["lpm"])
    if "weights" in info and "kernel" in info:
        return LPMErrorModel(**info)
    if "period_samples" in info:
        return PeriodicErrorModel(info["period_samples"], info["n_periods"],
                                  info.get("noise_from", ""), info.get("excited_lines", ()))
    if "nperseg" in info and "window" in info:
        g = info.get("groups")
        groups = None if g is None else SegmentGroups(
            g["counts"], g["Gxx"], g["Gyy"], g["Gxy"], info["groups_f"],
            g.get("estimator", "H1"))
        return WelchErrorModel(info["nperseg"], info["noverlap"], info["n_segments"],
                               info["window"], info["Gyy"], info["Gxy"], groups)
    return None


def write_error_model(parent, model: ErrorModel | None) -> None:
    """Store ``model`` in the group ``error_model`` of an open HDF5 file/group (nothing for
    ``None``)."""
    if model is None:
        return
    g = parent.create_group("error_model")
    g.attrs["kind"] = model.kind
    g.attrs["version"] = ERROR_MODEL_VERSION
    model._save(g)


def read_error_model(parent, where: str = "") -> ErrorModel | None:
    """The model in ``parent["error_model"]``, ``None`` when there is none (files written
    before fsms stored it); a one-line :class:`DataError` for an unknown kind or version."""
    if "error_model" not in parent:
        return None
    g = parent["error_model"]
    kind = g.attrs.get("kind", "")
    kind = kind.decode() if isinstance(kind, bytes) else str(kind)
    version = int(g.attrs.get("version", 0))
    if kind not in _KINDS:
        raise DataError(f"{where}unknown FRF error model {kind!r} (expected one of "
                        f"{', '.join(_KINDS)})")
    if not 1 <= version <= ERROR_MODEL_VERSION:
        raise DataError(f"{where}FRF error model version {version} is newer than this fsms "
                        f"reads ({ERROR_MODEL_VERSION}): update fsms")
    try:
        return _KINDS[kind]._load(g)
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{where}damaged FRF error model ({exc})") from None
