"""The result of a simulation: every signal on one time base, with its provenance."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .._jsonable import jsonable
from ..errors import InputError
from ..names import canonical
from . import files
from .files import BASE_NAMES

__all__ = ["BASE_NAMES", "SimulationResult"]


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of a simulation (SI units, rad).

    Attributes
    ----------
    t : (m,) sample times, s
    q, qd, qdd : (m, n) coordinates [q_r1.., q_f1..], rates and accelerations
    u : (m, n_links) joint torques, N m: the input of torque joints, the torque a locked or
        prescribed joint's actuator had to apply (for 'lumped'/'paper': the generalized
        input u of eq. 8)
    base : (m, 5) macro motion (r, rdot, rddot, thdot, thddot)
    energy : (m,) 0.5 qd^T M qd + 0.5 q^T K q, J (the total energy for a base at rest)
    coupling_momentum : (m, n_modes) eq. 10's M_fr qd_r on each mode, kg m/s
    outputs : name -> (m,) the model's output signals (tip_displacement m, strain,
        tip_acceleration m/s^2, joint_angle_j rad, ...)
    dofs : names of q
    status : 'success', 'event' (stopped at a joint limit) or 'failed'
    message : what happened, and where a failed integration stopped
    events : joint-limit events, each {'t', 'joint', 'limit', 'action'}
    metadata : parameters, model spec, method and tolerances, fsms version, counters
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    base: np.ndarray
    energy: np.ndarray
    coupling_momentum: np.ndarray
    outputs: Mapping[str, np.ndarray]
    dofs: tuple[str, ...]
    status: str = "success"
    message: str = ""
    events: tuple[Mapping[str, Any], ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("t", "q", "qd", "qdd", "u", "base", "energy", "coupling_momentum"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        object.__setattr__(self, "outputs",
                           MappingProxyType({k: _ro(v) for k, v in self.outputs.items()}))
        object.__setattr__(self, "dofs", tuple(self.dofs))
        object.__setattr__(self, "events", tuple(MappingProxyType(dict(e))
                                                 for e in self.events))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        m = self.t.shape[0]
        for name in ("q", "qd", "qdd", "u", "base", "energy", "coupling_momentum"):
            if getattr(self, name).shape[0] != m:
                raise InputError(f"{name} has {getattr(self, name).shape[0]} samples, "
                                 f"t has {m}")

    # ----------------------------------------------------------------- conveniences
    @property
    def success(self) -> bool:
        """True unless the integration failed (stopping at a joint limit is a success)."""
        return self.status != "failed"

    @property
    def n_links(self) -> int:
        return self.u.shape[1]

    @property
    def n_modes(self) -> int:
        return self.coupling_momentum.shape[1]

    @property
    def x(self) -> np.ndarray:
        """State [q, qd] at each sample, (m, 2n)."""
        return np.hstack([self.q, self.qd])

    @property
    def energy_drift(self) -> float:
        """max |E(t) - E(0)| / |E(0)| (absolute when E(0) = 0)."""
        if self.energy.size == 0:
            return 0.0
        e0 = float(self.energy[0])
        dev = float(np.max(np.abs(self.energy - e0)))
        return dev / abs(e0) if e0 != 0 else dev

    def columns(self) -> dict[str, np.ndarray]:
        """Every signal as a column named from :mod:`fsms.names` (the CSV and HDF5
        layout)."""
        return files.result_columns(self)

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by name: ``res['tip_displacement']``, ``res['q_f1']``, ``res['t']``
        (a deprecated name such as ``dq_r1`` works, with a DeprecationWarning)."""
        cols = self.columns()
        name = canonical(name)
        if name not in cols:
            raise KeyError(f"no signal {name!r}; available: {', '.join(cols)}")
        return cols[name]

    def summary(self) -> dict[str, Any]:
        """Numbers a script wants: samples, time reached, energy drift, counters."""
        md = dict(self.metadata)
        return {
            "status": self.status, "message": self.message, "samples": int(self.t.size),
            "t_end": float(self.t[-1]) if self.t.size else None,
            "energy_drift": self.energy_drift, "events": [dict(e) for e in self.events],
            **{k: md[k] for k in ("method", "rtol", "atol", "dt", "substeps", "wall_time_s",
                                  "steps", "rejected_steps", "rhs_evaluations", "backend")
               if k in md},
        }

    def to_dict(self) -> dict[str, Any]:
        """Plain data: every column as a list, with the result's description (JSON-ready)."""
        return {"columns": {k: v.tolist() for k, v in self.columns().items()},
                "dofs": list(self.dofs), "outputs": list(self.outputs),
                "n_links": self.n_links, "n_modes": self.n_modes, "status": self.status,
                "message": self.message,
                "events": jsonable([dict(e) for e in self.events], nonfinite="text"),
                "metadata": jsonable(dict(self.metadata), nonfinite="text")}

    # ----------------------------------------------------------------- files
    def to_csv(self, path: str | Path) -> Path:
        return files.write_result_csv(self, path)

    def to_hdf5(self, path: str | Path) -> Path:
        return files.write_result_hdf5(self, path)

    def save(self, path: str | Path) -> Path:
        """Write CSV or HDF5, chosen by the extension (.csv, .h5, .hdf5)."""
        return files.write_result(self, path)

    @classmethod
    def read(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`to_csv` or :meth:`to_hdf5` (also the format-1
        HDF5 layout and CSVs with deprecated column names)."""
        return cls(**files.read_result_fields(path))

    def plot(self, path: str | Path | None = None, *, title: str | None = None):
        """Figure in the style of the paper's Figs. 3-4: modal coordinates q_f(t) above,
        joint angles q_r(t) below.  Saved to ``path`` when given; returns the figure."""
        from .._figures import subplots  # lazy: matplotlib only when plotting

        nl = self.n_links
        fig, axes = subplots(2, 1, figsize=(7.0, 5.5), sharex=True)
        for i in range(nl, len(self.dofs)):
            axes[0].plot(self.t, self.q[:, i], lw=1.0, label=self.dofs[i])
        axes[0].set_ylabel("modal coordinate q_f [m]")
        axes[0].set_title(title or "Flexible link, q_f(t)  (cf. paper Fig. 3)")
        for j in range(nl):
            axes[1].plot(self.t, self.q[:, j], lw=1.0, label=self.dofs[j])
        axes[1].set_ylabel("joint angle q_r [rad]")
        axes[1].set_xlabel("t [s]")
        axes[1].set_title("Micro manipulator joint, q_r(t)  (cf. paper Fig. 4)")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
        if self.status == "failed":
            fig.suptitle(f"partial result: {self.message}", fontsize=8, color="darkred")
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=120)
        return fig
