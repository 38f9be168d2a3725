"""The one code generator: a :class:`SymbolicModel` to Python source, in every form the
kernels need.

:func:`lower` does the SymPy work once per structure: common subexpressions
(``sympy.cse``) and printing (``math`` functions) of each term of the equations, and the
symbolic output Jacobians ``dy/dq, dy/dqd, dy/dqdd``.  The result, :class:`ModelCode`, is
plain data (symbol names and printed expressions), cached as JSON next to the derived model,
so loading a cached model needs no SymPy.  The forms are rendered from it directly:

- :func:`array_module`: functions ``mass_matrix(q, p, out)`` ... writing preallocated
  arrays (what :class:`~fsms.model.compile.NumericModel` calls);
- :func:`flat_function`: one function in flat form, ``mm_w(cf, wk)``, reading its
  arguments at offsets of flat arrays and writing its result at an offset (what the
  compiled kernels inline: no array views, see ``fsms/simulate/kernels``).

Both are assembled from the same printed expressions; nothing re-parses generated text.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = ["DIGEST", "FUNCTIONS", "Function", "ModelCode", "array_module", "flat_function",
           "lower"]

# the terms of the equations, with their array arguments
FUNCTIONS = ("mass_matrix", "velocity_terms", "base_forcing", "stiffness", "input_matrix",
             "outputs", "output_jacobians")
DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:10]  # cache key part


@dataclass(frozen=True)
class Function:
    """One generated function: array arguments -> symbols, CSE temporaries, results.

    ``args``: ``(array name, symbol names)`` (the symbol of entry i of the array);
    ``temps``: ``(name, printed expression)`` in evaluation order; ``results``: printed
    expression of each entry of the result, row-major, of array shape ``shape``.
    """

    name: str
    args: tuple[tuple[str, tuple[str, ...]], ...]
    temps: tuple[tuple[str, str], ...]
    results: tuple[str, ...]
    shape: tuple[int, ...]

    def to_dict(self) -> dict:
        return {"name": self.name, "args": [[a, list(s)] for a, s in self.args],
                "temps": [list(t) for t in self.temps], "results": list(self.results),
                "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, d: dict) -> Function:
        return cls(d["name"], tuple((a, tuple(s)) for a, s in d["args"]),
                   tuple((n, e) for n, e in d["temps"]), tuple(d["results"]),
                   tuple(d["shape"]))


@dataclass(frozen=True)
class ModelCode:
    """Printed code of one model structure (see module docstring)."""

    dofs: tuple[str, ...]
    params: tuple[str, ...]
    outputs: tuple[str, ...]
    formulation: str
    n_links: int
    n_modes: int
    has_base: bool
    functions: dict

    @property
    def n(self) -> int:
        return len(self.dofs)

    def to_json(self) -> str:
        d = {k: getattr(self, k) for k in ("dofs", "params", "outputs", "formulation",
                                            "n_links", "n_modes", "has_base")}
        d["functions"] = {k: f.to_dict() for k, f in self.functions.items()}
        return json.dumps(d)

    @classmethod
    def from_json(cls, text: str) -> ModelCode:
        d = json.loads(text)
        funcs = {k: Function.from_dict(v) for k, v in d["functions"].items()}
        if set(funcs) != set(FUNCTIONS):
            raise InputError("model code lacks functions")
        return cls(tuple(d["dofs"]), tuple(d["params"]), tuple(d["outputs"]),
                   d["formulation"], int(d["n_links"]), int(d["n_modes"]),
                   bool(d["has_base"]), funcs)


def _printer():
    from sympy.printing.pycode import PythonCodePrinter

    return PythonCodePrinter({"fully_qualified_modules": True, "standard": "python3"})


def _lower_function(name: str, args: list[tuple[str, tuple]], exprs: list, shape: tuple,
                    printer) -> Function:
    import sympy as sp

    replacements, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols("_c"),
                                   order="none")
    return Function(name, tuple((a, tuple(s.name for s in syms)) for a, syms in args),
                    tuple((str(s), printer.doprint(e)) for s, e in replacements),
                    tuple(printer.doprint(e) for e in reduced), tuple(shape))


def lower(sm) -> ModelCode:
    """Printed code of every term of ``sm`` and of its output Jacobians (SymPy, slow)."""
    import sympy as sp

    pr = _printer()
    q, qd, qdd, base, par = sm.q, sm.qd, sm.qdd, sm.base, sm.params
    names = list(sm.outputs)
    y = sp.Matrix([sm.outputs[k] for k in names])
    # d y / d [q, qd, qdd]: one row per output, columns q | qd | qdd
    jac = y.jacobian(sp.Matrix(list(q) + list(qd) + list(qdd)))
    state = [("q", q), ("qd", qd), ("qdd", qdd), ("base", base), ("p", par)]
    funcs = [
        _lower_function("mass_matrix", [("q", q), ("p", par)], list(sm.M), sm.M.shape, pr),
        _lower_function("velocity_terms", [("q", q), ("qd", qd), ("p", par)], list(sm.h),
                        (sm.n,), pr),
        _lower_function("base_forcing", [("q", q), ("qd", qd), ("base", base), ("p", par)],
                        list(sm.f_base), (sm.n,), pr),
        _lower_function("stiffness", [("p", par)], list(sm.K), sm.K.shape, pr),
        _lower_function("input_matrix", [("p", par)], list(sm.B), sm.B.shape, pr),
        _lower_function("outputs", state, list(y), (len(names),), pr),
        _lower_function("output_jacobians", state, list(jac), jac.shape, pr),
    ]
    return ModelCode(tuple(sm.dofs), tuple(s.name for s in par), tuple(names),
                     sm.formulation, sm.n_links, sm.n_modes,
                     any(e != 0 for e in sm.f_base), {f.name: f for f in funcs})


def _index(shape: tuple[int, ...], k: int) -> str:
    return str(k) if len(shape) == 1 else f"{k // shape[1]}, {k % shape[1]}"


def _array_function(f: Function) -> str:
    lines = [f"def {f.name}({', '.join(a for a, _ in f.args)}, out):"]
    for arg, syms in f.args:
        lines += [f"    {s} = {arg}[{i}]" for i, s in enumerate(syms)]
    lines += [f"    {n} = {e}" for n, e in f.temps]
    lines += [f"    out[{_index(f.shape, k)}] = {e}" for k, e in enumerate(f.results)]
    lines.append("    return out")
    return "\n".join(lines)


def array_module(code: ModelCode) -> str:
    """Source of a module with the model's functions in array form and its structure."""
    parts = [
        "# generated by fsms.model.codegen from the symbolic model; do not edit",
        "import math",
        f"DOFS = {list(code.dofs)!r}",
        f"PARAMS = {list(code.params)!r}",
        f"OUTPUTS = {list(code.outputs)!r}",
        f"FORMULATION = {code.formulation!r}",
        f"N_LINKS = {code.n_links}",
        f"N_MODES = {code.n_modes}",
        f"HAS_BASE = {code.has_base!r}",
    ] + [_array_function(code.functions[k]) for k in FUNCTIONS]
    return "\n\n\n".join(parts) + "\n"


def flat_function(f: Function, name: str, places: dict[str, tuple[str, str | None]],
                  out: tuple[str, str], decorator: str | None = None) -> str:
    """Source of ``f`` in flat form: ``def name(cf, wk)`` (the arrays of ``places``).

    ``places[arg] = (array, offset name or None)``: entry i of argument ``arg`` is read
    from ``array[offset + i]`` (or ``array[i]``); result entry k (row-major) is written to
    ``out[0][out[1] + k]``.  Returns 0 (numba needs one return type).
    """
    arrays = sorted({a for a, _ in places.values()} | {out[0]})
    lines = [] if decorator is None else [decorator]
    lines.append(f"def {name}({', '.join(arrays)}):")
    for arg, syms in f.args:
        array, offset = places[arg]
        lines += [f"    {s} = {array}[{i if offset is None else f'{offset} + {i}'}]"
                  for i, s in enumerate(syms)]
    lines += [f"    {n} = {e}" for n, e in f.temps]
    lines += [f"    {out[0]}[{out[1]} + {k}] = {e}" for k, e in enumerate(f.results)]
    lines.append("    return 0")
    return "\n".join(lines)
