"""Per-model compiled kernels and the packed arrays they read.

:func:`kernels` assembles the generated model source, a header of structure constants and
the kernel template (``_kernels.py``) into one module file and imports it through
:mod:`fsms.model.jit`.  :func:`pack` turns a model, joint modes and input signals into the
two flat arrays (``cf`` floats, ``ci`` integers) every kernel takes.
"""

from __future__ import annotations

import hashlib
import re
import time
from importlib import resources
from types import ModuleType

import numpy as np

from ..jit.modules import load_generated
from ..model.compile import NumericModel, generate_source
from ..model.derive import model_key

J_TORQUE, J_LOCKED, J_PRESCRIBED, J_ACCEL, J_TORQUE_EXT = 0, 1, 2, 3, 4
LIM_NONE, LIM_STOP, LIM_LOCK = 0, 1, 2
FLAG_BASE_MOVING = 1
FLAG_DAMPED = 2

_MODULES: dict[str, ModuleType] = {}
_MODEL_DECORATOR = "@njit(inline='always')"
_CALLED_DECORATOR = '@njit(signature="int64(float64[::1], float64[::1])")'
LOAD_TIMES: dict[str, float] = {}


def _array_src(name: str, a: np.ndarray) -> str:
    a = np.asarray(a, dtype=float)
    return f"{name} = np.array({a.tolist()!r}, dtype=np.float64)"


def _tableaus() -> str:
    from scipy.integrate import DOP853, RK45

    lines = [
        _array_src("DOP_A", DOP853.A), _array_src("DOP_B", DOP853.B),
        _array_src("DOP_C", DOP853.C), _array_src("DOP_E3", DOP853.E3),
        _array_src("DOP_E5", DOP853.E5), _array_src("DOP_D", DOP853.D),
        _array_src("DOP_AX", DOP853.A_EXTRA), _array_src("DOP_CX", DOP853.C_EXTRA),
        _array_src("RK_A", RK45.A), _array_src("RK_B", RK45.B), _array_src("RK_C", RK45.C),
        _array_src("RK_E", RK45.E), _array_src("RK_P", RK45.P),
    ]
    return "\n".join(lines)


def _model_source(model: NumericModel) -> str:
    src = model._ns.get("__source__")
    if src is None:
        src = generate_source(model.symbolic)
    return src


# the array arguments of the generated functions and where their numbers live in (cf, wk)
_ARG_PLACES = {"q": "wk[W_QS + {i}]", "qd": "wk[W_QDS + {i}]", "qdd": "wk[W_QDD + {i}]",
               "base": "wk[W_BASE + {i}]", "p": "cf[{i}]"}
_FLAT = {"mass_matrix": ("mm_w", "W_M"), "velocity_terms": ("vt_w", "W_HV"),
         "base_forcing": ("bf_w", "W_FB"), "outputs": ("out_w", "W_Y")}
_ARG_LINE = re.compile(r"^    (\w+) = (q|qd|qdd|base|p)\[(\d+)\]$")
_OUT_LINE = re.compile(r"^    out\[(\d+)(?:, (\d+))?\] = (.*)$")


def flat_functions(source: str, n: int) -> str:
    """The model functions of ``source`` rewritten to read and write flat arrays.

    ``def mass_matrix(q, p, out)`` becomes ``def mm_w(cf, wk)``: argument unpacking
    ``q_r1 = q[0]`` reads ``wk[W_QS + 0]``, ``m_1 = p[0]`` reads ``cf[0]`` and
    ``out[i, j] = ...`` writes ``wk[W_M + i * N + j]``.  Raises ValueError if the generated
    source does not have the expected form (a change in fsms.model.compile)."""
    blocks = source.split("\n\n\n")
    found: dict[str, str] = {}
    for block in blocks:
        lines = block.strip("\n").split("\n")
        head = re.match(r"^def (\w+)\((.*)\):$", lines[0])
        if head is None or head.group(1) not in _FLAT:
            continue
        name = head.group(1)
        new_name, target = _FLAT[name]
        body = [f"def {new_name}(cf, wk):"]
        for ln in lines[1:]:
            m = _ARG_LINE.match(ln)
            if m:
                body.append(f"    {m.group(1)} = " + _ARG_PLACES[m.group(2)].format(i=m.group(3)))
                continue
            m = _OUT_LINE.match(ln)
            if m and re.search(r"\b(q|qd|qdd|base|p|out)\[", m.group(3)):
                raise ValueError(f"unexpected line in generated {name}: {ln!r}")
            if m:
                i, j, expr = m.group(1), m.group(2), m.group(3)
                idx = f"{target} + {int(i) * n + int(j)}" if j is not None else f"{target} + {i}"
                body.append(f"    wk[{idx}] = {expr}")
                continue
            if ln == "    return out":
                body.append("    return 0")
                continue
            if re.search(r"\b(q|qd|qdd|base|p|out)\[", ln):
                raise ValueError(f"unexpected line in generated {name}: {ln!r}")
            body.append(ln)
        found[name] = "\n".join(body)
    missing = set(_FLAT) - set(found)
    if missing:
        raise ValueError(f"generated model source lacks {sorted(missing)}")
    return "\n\n\n".join(found[k] for k in _FLAT)


def kernel_source(model: NumericModel) -> str:
    """The full text of the kernel module of ``model``'s structure."""
    files = resources.files("fsms.simulate")
    template = files.joinpath("_kernels.py").read_text("utf-8")
    signals = files.joinpath("_signals.py").read_text("utf-8")
    # the signal evaluator is imported, but its text is part of the hash of the module
    # file, so a change there never reuses kernels compiled against an older version
    sig_hash = hashlib.sha1(signals.encode()).hexdigest()[:12]
    header = "\n".join([
        "# generated by fsms.simulate._backend from fsms.model.compile's source and",
        "# fsms/simulate/_kernels.py; do not edit",
        "import math",
        "",
        "import numpy as np",
        "",
        "from fsms.jit.backend import njit",
        "from fsms.simulate._signals import eval_channels",
        "",
        f"# _signals.py {sig_hash}",
        f"N = {model.n}",
        f"NL = {model.n_links}",
        f"NM = {model.n_modes}",
        f"NP = {len(model.p)}",
        f"NOUT = {len(model.output_names)}",
        f"HAS_BASE = {bool(model.has_base_motion)!r}",
        _tableaus(),
        "",
    ])
    funcs = flat_functions(_model_source(model), model.n).split("\n\n\n")
    # each model function twice: inlined into the right-hand side (the hot path), and as a
    # called function (suffix _c) for the cold paths, which would otherwise each carry
    # another inlined copy for LLVM to optimise
    called = [f.replace("_w(cf, wk):", "_c(cf, wk):", 1) for f in funcs]
    flat = "\n\n\n".join([_MODEL_DECORATOR + "\n" + f for f in funcs]
                         + [_CALLED_DECORATOR + "\n" + f for f in called])
    marker = "# @@MODEL_FUNCTIONS@@"
    if marker not in template:  # pragma: no cover - a broken template
        raise RuntimeError("kernel template lacks the model-functions marker")
    head, tail = template.split(marker, 1)
    return header + "\n\n" + head + "\n\n" + flat + "\n\n\n" + tail


def kernels(model: NumericModel) -> ModuleType:
    """The compiled kernel module for ``model``'s structure (loaded once per process)."""
    s = model.spec
    key = model_key(s.formulation, s.n_links, s.n_modes)
    mod = _MODULES.get(key)
    if mod is not None:
        return mod
    t0 = time.perf_counter()
    source = kernel_source(model)
    mod = load_generated("simulate", source, label=key)
    _MODULES[key] = mod
    LOAD_TIMES[key] = time.perf_counter() - t0
    return mod


def pack(model: NumericModel, modes: np.ndarray, terms: list[tuple[int, int, np.ndarray]],
         q0_joints: np.ndarray, D: np.ndarray, base_moving: bool) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """Flat (cf, ci) arrays; ``terms`` = [(channel, kind, data), ...]."""
    data = [np.asarray(d, dtype=float).ravel() for _, _, d in terms]
    offs, pos = [], 0
    for d in data:
        offs.append(pos)
        pos += d.size
    sig = np.concatenate(data) if data else np.zeros(0)
    cf = np.concatenate([
        np.asarray(model.p, float), np.asarray(model.K, float).ravel(),
        np.asarray(D, float).ravel(), np.asarray(model.B, float).ravel(),
        np.asarray(model.base_at_rest, float), np.asarray(q0_joints, float), sig])
    nt = len(terms)
    ci = np.concatenate([
        np.asarray(modes, np.int64),
        np.array([(FLAG_BASE_MOVING if base_moving else 0)
                  | (FLAG_DAMPED if np.any(np.asarray(D) != 0) else 0), nt], np.int64),
        np.array([k for _, k, _ in terms], np.int64),
        np.array([c for c, _, _ in terms], np.int64),
        np.array(offs, np.int64)]).astype(np.int64)
    return np.ascontiguousarray(cf), np.ascontiguousarray(ci)
