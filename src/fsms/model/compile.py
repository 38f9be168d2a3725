"""Compile a :class:`SymbolicModel` to numeric code and bind a rig's parameters to it.

The symbolic terms are turned into plain Python source by :mod:`fsms.model.codegen` (one
function per term, common subexpressions eliminated with ``sympy.cse``, ``math`` functions,
results written into a preallocated array); the printed code is cached on disk next to the
derived model and the module is loaded by :func:`fsms.jit.modules.load_generated`.  Loading
a cached model therefore needs neither SymPy's expression trees nor ``lambdify``.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._paths import cache_dir
from ..errors import InputError
from ..jit.modules import load_generated
from ..params import Params
from . import codegen
from .basis import beam_constants
from .damping import modal_damping
from .key import model_key

if TYPE_CHECKING:
    from .derive import SymbolicModel

__all__ = ["NumericModel", "build_model", "generate_source", "parameter_vector"]

def generate_source(sm: SymbolicModel) -> str:
    """Python source of the numeric functions of ``sm`` in array form
    (:func:`fsms.model.codegen.array_module` of :func:`fsms.model.codegen.lower`)."""
    return codegen.array_module(codegen.lower(sm))


def _code_path(formulation: str, n_links: int, n_modes: int) -> Path:
    # the generator's own digest is in the name: editing codegen.py re-lowers every model
    key = model_key(formulation, n_links, n_modes)
    return cache_dir() / f"{key}-{codegen.DIGEST}.code.json"


def _read_code(path: Path) -> codegen.ModelCode | None:
    try:
        return codegen.ModelCode.from_json(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, KeyError, TypeError):
        return None  # absent or damaged: lowered again


def _write_code(path: Path, code: codegen.ModelCode) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(code.to_json())
        os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file
    except OSError:
        pass  # no cache: the next process lowers the model again


def _load_code(formulation: str, n_links: int, n_modes: int,
               cache: bool) -> tuple[dict[str, Any], SymbolicModel | None]:
    """The namespace of the model's array-form module (see :func:`load_generated`)."""
    path = _code_path(formulation, n_links, n_modes)
    sm = None
    code = _read_code(path) if cache else None
    if code is None:
        from .derive import derive  # lazy: SymPy (~0.4 s) only when the model is not cached

        sm = derive(formulation, n_links, n_modes, cache=cache)
        code = codegen.lower(sm)
        if cache:
            _write_code(path, code)
    source = codegen.array_module(code)
    label = f"{formulation} {n_links}-link {n_modes}-mode model"
    mod = load_generated("model", source, label=label, disk=cache)
    namespace = dict(vars(mod))
    namespace["__source__"] = source  # the array form, for kernels that still take text
    namespace["__code__"] = code
    return namespace, sm


def parameter_vector(params: Params, names: list[str]) -> np.ndarray:
    """Numeric values of the model's parameter symbols, in the order ``names``."""
    values: dict[str, float] = {}
    form = params.model.formulation
    if form == "lumped":
        lp = params.lumped
        values.update(M_rr=lp.M_rr, M_rf=lp.M_rf, M_ff=lp.M_ff, K_ff=lp.K_ff, b=lp.b,
                      psi_tip=lp.psi_tip, K_form=lp.strain_per_q)
    else:
        beam = params.beam
        n = params.model.modes
        bc = beam_constants(beam, params.model.basis, n)
        values.update(L_f=beam.length, e_b=beam.thickness)
        for j, link in enumerate(params.links):
            values.update({f"m_{j + 1}": link.mass, f"l_{j + 1}": link.length,
                           f"c_{j + 1}": link.com, f"J_{j + 1}": link.inertia})
        for i in range(n):
            values[f"psiL_{i + 1}"] = bc.psi_tip[i]
            values[f"dpsiL_{i + 1}"] = bc.slope_tip[i]
            values[f"ddpsiG_{i + 1}"] = bc.curvature_gauge[i]
            values[f"S0_{i + 1}"] = bc.first_moment[i]
            values[f"S1_{i + 1}"] = bc.second_moment[i]
            for k in range(n):
                values[f"Mb_{i + 1}_{k + 1}"] = bc.mass[i, k]
                values[f"Kb_{i + 1}_{k + 1}"] = bc.stiffness[i, k]
                # geometric stiffening (full formulation); switched off by zero constants,
                # so both settings share one compiled model
                on = 1.0 if params.model.stiffening else 0.0
                values[f"G_{i + 1}_{k + 1}"] = on * bc.shortening_tip[i, k]
                values[f"P0_{i + 1}_{k + 1}"] = on * bc.shortening_mass[i, k]
                values[f"P1_{i + 1}_{k + 1}"] = on * bc.shortening_moment[i, k]
                for j in range(n):
                    values[f"H{i + 1}_{k + 1}_{j + 1}"] = on * bc.shortening_modal[i, k, j]
    return np.array([values[nm] for nm in names], dtype=float)


@dataclass(frozen=True)
class _Spec:
    formulation: str
    n_links: int
    n_modes: int
    basis: str


class NumericModel:
    """Equations of motion of one rig, evaluated numerically.

    ``M(q) qdd + h(q, qd) + D qd + K q = B u + f_base(q, qd, base)``, with
    ``q = [q_r1.., q_f1..]`` (rad, m) and ``base = (r, rdot, rddot, thdot, thddot)``
    (m, m/s, m/s^2, rad/s, rad/s^2).  Build one with :func:`build_model`.
    """

    def __init__(self, params: Params, namespace: dict[str, Any],
                 symbolic: SymbolicModel | None = None):
        self.params = params
        self._ns = namespace
        self._symbolic = symbolic
        self.spec = _Spec(namespace["FORMULATION"], namespace["N_LINKS"], namespace["N_MODES"],
                          params.model.basis if params.model.formulation != "lumped" else "-")
        self.dofs: tuple[str, ...] = tuple(namespace["DOFS"])
        self.output_names: tuple[str, ...] = tuple(namespace["OUTPUTS"])
        self.code: codegen.ModelCode = namespace["__code__"]
        self.n = len(self.dofs)
        self.n_links = self.spec.n_links
        self.n_modes = self.spec.n_modes
        self.has_base_motion = bool(namespace["HAS_BASE"])
        self.p = parameter_vector(params, namespace["PARAMS"])
        self.K = namespace["stiffness"](self.p, np.zeros((self.n, self.n)))
        self.B = namespace["input_matrix"](self.p, np.zeros((self.n, self.n_links)))
        self.D = self._damping()
        radius = params.macro.radius if params.model.formulation == "full" else 0.0
        self.base_at_rest = np.array([radius, 0.0, 0.0, 0.0, 0.0])
        for a in (self.p, self.K, self.B, self.D, self.base_at_rest):
            a.setflags(write=False)  # the rig's numbers: shared by every user of the model

    def _damping(self) -> np.ndarray:
        """Modal damping: every mode of the beam with the micro joints locked at q = 0 gets
        ``damping_ratio`` (what a user measures on the rig with the arm held still)."""
        p = self.params
        zeta = p.lumped.damping_ratio if p.model.formulation == "lumped" \
            else p.beam.damping_ratio
        if p.model.formulation != "lumped" and not zeta > 0:
            return np.zeros((self.n, self.n))
        return modal_damping(self, zeta)

    # -- terms of the equations -------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        return self._ns["mass_matrix"](np.asarray(q, float), self.p, np.empty((self.n, self.n)))

    def velocity_terms(self, q, qd) -> np.ndarray:
        return self._ns["velocity_terms"](np.asarray(q, float), np.asarray(qd, float), self.p,
                                          np.empty(self.n))

    def base_forcing(self, q, qd, base) -> np.ndarray:
        return self._ns["base_forcing"](np.asarray(q, float), np.asarray(qd, float),
                                        np.asarray(base, float), self.p, np.empty(self.n))

    def accelerations(self, q, qd, u=None, base=None) -> np.ndarray:
        """Solve the equations of motion for qdd."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        rhs = -self.velocity_terms(q, qd) - self.D @ qd - self.K @ q
        if u is not None:
            rhs = rhs + self.B @ np.atleast_1d(np.asarray(u, float))
        if base is not None:
            rhs = rhs + self.base_forcing(q, qd, base)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def energy(self, q, qd) -> float:
        """Kinetic plus strain energy for a base at rest (J)."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        return 0.5 * qd @ self.mass_matrix(q) @ qd + 0.5 * q @ self.K @ q

    def outputs(self, q, qd, qdd=None, base=None) -> dict[str, float]:
        """Output signals (tip displacement m, strain, tip acceleration m/s^2, angles rad...)."""
        qdd = np.zeros(self.n) if qdd is None else np.asarray(qdd, float)
        base = self.base_at_rest if base is None else np.asarray(base, float)
        vals = self._ns["outputs"](np.asarray(q, float), np.asarray(qd, float), qdd, base,
                                   self.p, np.empty(len(self.output_names)))
        return dict(zip(self.output_names, vals.tolist()))

    def output_jacobian_matrix(self, q, qd=None, qdd=None, base=None) -> np.ndarray:
        """Symbolic output Jacobian at (q, qd, qdd, base): row i is output i,
        columns ``[dy/dq | dy/dqd | dy/dqdd]`` (n each)."""
        z = np.zeros(self.n)
        qd = z if qd is None else np.asarray(qd, float)
        qdd = z if qdd is None else np.asarray(qdd, float)
        base = self.base_at_rest if base is None else np.asarray(base, float)
        return self._ns["output_jacobians"](np.asarray(q, float), qd, qdd, base, self.p,
                                            np.empty((len(self.output_names), 3 * self.n)))

    def output_jacobians(self, q, qd=None, qdd=None,
                         base=None) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``name -> (dy/dq, dy/dqd, dy/dqdd)`` of every output (exact: from the symbolic
        model).  ``qd``, ``qdd`` default to zero and ``base`` to the base at rest."""
        J = self.output_jacobian_matrix(q, qd, qdd, base)
        n = self.n
        return {name: (J[i, :n], J[i, n:2 * n], J[i, 2 * n:])
                for i, name in enumerate(self.output_names)}

    def coupling_momentum(self, q, qd) -> np.ndarray:
        """Eq. 10's coupling momentum M_fr qd_r on each mode (kg m/s)."""
        nl = self.n_links
        return self.mass_matrix(q)[nl:, :nl] @ np.asarray(qd, float)[:nl]

    # -- the compiled model itself ---------------------------------------------------
    @property
    def source(self) -> str:
        """Python source of the model's numeric functions in array form (what kernels that
        still take text are built from)."""
        return self._ns["__source__"]

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the parameter symbols, in the order of :attr:`p`."""
        return tuple(self._ns["PARAMS"])

    def with_params(self, params: Params) -> NumericModel:
        """The same compiled model bound to other parameters (another rig of the same
        structure: formulation, links, modes), without deriving or compiling again."""
        s = self.spec
        got = (params.model.formulation, params.n_links, params.model.modes)
        if got != (s.formulation, s.n_links, s.n_modes):
            raise InputError(f"with_params needs a rig of the same structure: this model is "
                             f"{s.formulation} with {s.n_links} links and {s.n_modes} modes, "
                             f"'{params.name}' is {got[0]} with {got[1]} links and {got[2]} "
                             "modes")
        return NumericModel(params, self._ns, self._symbolic)

    # -- symbolic side ----------------------------------------------------------------
    @cached_property
    def symbolic(self) -> SymbolicModel:
        if self._symbolic is None:
            from .derive import derive  # lazy: SymPy only for the symbolic side

            s = self.spec
            self._symbolic = derive(s.formulation, s.n_links, s.n_modes)
        return self._symbolic

    def latex(self) -> str:
        return self.symbolic.latex()

    def __repr__(self) -> str:
        s = self.spec
        return (f"NumericModel({self.params.name!r}, formulation={s.formulation!r}, "
                f"links={s.n_links}, modes={s.n_modes}, basis={s.basis!r})")


def build_model(params: Params, *, cache: bool = True) -> NumericModel:
    """Derive (or load from cache) and compile the model of ``params``."""
    form = params.model.formulation
    namespace, sm = _load_code(form, params.n_links, params.model.modes, cache)
    return NumericModel(params, namespace, sm)
