"""Derivation benchmark: fsms's cold build and cached reload against sympy.physics.mechanics.

    python benchmarks/bench_derive.py [--repeat N] [--cached-repeat N] [--out docs/bench-derive.md]

Measured side by side, each repetition in a fresh Python process (nothing warmed up):

(a) fsms cold: ``fsms.model.compile.build_model(params)`` with ``FSMS_CACHE_DIR`` pointing at
    a fresh, empty directory -- symbolic derivation, code generation (``sympy.cse`` and
    printing), compiling the generated source and binding the rig's numbers.  A separate
    profiling run splits that time into derive / cse / printing / exec.
(b) fsms cached: ``build_model`` again in a fresh process with the cache already filled.
(c) the peer, the same model written with ``sympy.physics.mechanics`` the way a user would
    (tests/reference/mechanics_model.py: frames, points, RigidBody links, beam energies from
    the modal integrals, LagrangesMethod): time to form the equations (setting up the system,
    ``form_lagranges_equations``, ``mass_matrix_full`` and ``forcing_full``), and that plus
    substituting plain symbols and ``lambdify`` of both (the peer's usable numeric model),
    with lambdify's default ``cse=False`` and with ``cse=True``.  Two flavours: the rig's
    numbers written into the equations ("numeric", what the test reference does) and every
    parameter a symbol ("parametric", which is what fsms derives: one model per structure).

Cases: 1 link / 4 modes (preset ``table1``) and 2 links / 6 modes (preset ``two-link``),
``full`` formulation.  Reported: medians over the repetitions and ratios fsms / peer.
Goals (issue): 2 links / 6 modes cold <= 20 s and no slower than the peer; cached <= 0.3 s.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = [("table1", 1, 4), ("two-link", 2, 6)]  # preset, links, modes
GOAL_COLD_S = 20.0
GOAL_CACHED_S = 0.3
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


# ------------------------------------------------------------------ workers (child processes)


def _params(preset: str, modes: int):
    from fsms import load_params

    return load_params(preset).with_model(n_modes=modes, formulation="full")


def _time_eval(fn, *args, n=2000) -> float:
    fn(*args)
    t0 = time.perf_counter()
    for _ in range(n):
        fn(*args)
    return (time.perf_counter() - t0) / n


def _eval_args(n_links: int, n: int):
    import numpy as np

    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(-3, 3, n_links), rng.uniform(-1e-2, 1e-2, n - n_links)])
    return q, rng.normal(size=n), rng.normal(size=n_links), np.array([0.3, 0.1, 0.2, 0.5, 0.4])


def worker_fsms(spec: dict) -> dict:
    """build_model in this (fresh) process; FSMS_CACHE_DIR is set by the parent."""
    t0 = time.perf_counter()
    import fsms.model.compile as fc

    t1 = time.perf_counter()
    params = _params(spec["preset"], spec["modes"])
    t2 = time.perf_counter()
    m = fc.build_model(params, cache=True)
    t3 = time.perf_counter()
    import numpy as np

    q, qd, u, base = _eval_args(m.n_links, m.n)
    ev = _time_eval(lambda: (m.mass_matrix(q), m.velocity_terms(q, qd),
                             m.base_forcing(q, qd, base)))
    # beam_constants' quadrature nodes (an eigvalsh of a 240 x 240 matrix, done on every
    # build): a probe of BLAS thread contention in this process
    gauss = []
    for _ in range(3):
        t = time.perf_counter()
        np.polynomial.legendre.leggauss(240)
        gauss.append(time.perf_counter() - t)
    return {"import": t1 - t0, "params": t2 - t1, "build": t3 - t2, "eval": ev,
            "leggauss": statistics.median(gauss)}


def worker_profile(spec: dict) -> dict:
    """Cold build split into its stages (no cache): derive, cse, printing, exec, binding."""
    import sympy

    import fsms.model.compile as fc
    from fsms.model import codegen
    from fsms.model.derive import derive_uncached

    params = _params(spec["preset"], spec["modes"])
    cse_time = [0.0]
    cse_ops = [0, 0]
    real_cse = sympy.cse

    def timed_cse(exprs, *a, **k):
        t = time.perf_counter()
        out = real_cse(exprs, *a, **k)
        cse_time[0] += time.perf_counter() - t
        return out

    sympy.cse = timed_cse  # fsms.model.codegen looks sympy.cse up at call time
    try:
        t0 = time.perf_counter()
        sm = derive_uncached("full", params.n_links, params.model.modes)
        t1 = time.perf_counter()
        code = codegen.lower(sm)
        source = codegen.array_module(code)
        t2 = time.perf_counter()
    finally:
        sympy.cse = real_cse
    ns: dict = {}
    exec(compile(source, "<bench>", "exec"), ns)  # noqa: S102 - fsms's generated code
    ns["__code__"] = code
    t3 = time.perf_counter()
    fc.NumericModel(params, ns, sm)
    t4 = time.perf_counter()
    terms = list(sm.M) + list(sm.h) + list(sm.f_base)
    cse_ops[0] = int(sympy.count_ops(terms))
    return {"derive": t1 - t0, "generate": t2 - t1, "cse": cse_time[0],
            "print": t2 - t1 - cse_time[0], "exec": t3 - t2, "bind": t4 - t3,
            "ops": cse_ops[0], "source_lines": source.count("\n")}


def worker_peer(spec: dict) -> dict:
    """The same model with sympy.physics.mechanics, formed and lambdified in this process."""
    sys.path.insert(0, str(ROOT / "tests"))
    import sympy as sp
    from reference import mechanics_model as mm

    params = _params(spec["preset"], spec["modes"])
    nl = params.n_links
    if spec["flavour"] == "numeric":
        consts, psyms = mm.constants_from_params(params), []
    else:
        consts, psyms = mm.symbolic_constants(nl, params.model.modes)
    t0 = time.perf_counter()
    lm, q, u, r, theta = mm.build_lagranges_method(consts)
    lm.form_lagranges_equations()
    M_full, F_full = lm.mass_matrix_full, lm.forcing_full
    t1 = time.perf_counter()
    (M_p, F_p), qs, qds, _, base = mm.to_plain([M_full, F_full], q, r, theta)
    f_M = sp.lambdify([qs, psyms], M_p, modules="numpy", cse=spec["cse"])
    f_F = sp.lambdify([qs, qds, u, base, psyms], F_p, modules="numpy", cse=spec["cse"])
    t2 = time.perf_counter()
    qv, qdv, uv, bv = _eval_args(nl, len(q))
    pv = [1.0] * len(psyms)  # evaluation speed only: any numbers do
    ev = _time_eval(lambda: (f_M(qv, pv), f_F(qv, qdv, uv, bv, pv)), n=500)
    return {"form": t1 - t0, "lambdify": t2 - t1, "total": t2 - t0, "eval": ev,
            "ops": int(sp.count_ops(list(F_p)))}


WORKERS = {"fsms": worker_fsms, "profile": worker_profile, "peer": worker_peer}


# ------------------------------------------------------------------ parent


def run_child(spec: dict, cache_dir: str | None = None, timeout: float = 3600,
              extra_env: dict | None = None) -> dict:
    env = dict(os.environ)
    if cache_dir is not None:
        env["FSMS_CACHE_DIR"] = cache_dir
    env.update(extra_env or {})
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker",
                          json.dumps(spec)], env=env, capture_output=True, text=True,
                         timeout=timeout, cwd=ROOT)
    if res.returncode != 0:
        raise RuntimeError(f"worker {spec} failed:\n{res.stdout}\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def median(rows: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def machine_info() -> dict:
    import numpy
    import sympy

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc = str(os.cpu_count())
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                             capture_output=True, text=True).stdout.strip()
    except OSError:
        rev = "?"
    return {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "load_start": _load(),
            "nproc": nproc, "cpu": cpu, "platform": platform.platform(),
            "python": platform.python_version(), "sympy": sympy.__version__,
            "numpy": numpy.__version__, "commit": rev}


def bench(repeat: int, cached_repeat: int, log=print) -> dict:
    results = {}
    for preset, nl, nm in CASES:
        case = f"{nl} link{'s' if nl > 1 else ''} / {nm} modes"
        spec = {"preset": preset, "modes": nm}
        cold, cached, cached1, prof = [], [], [], []
        filled = None
        for k in range(repeat):
            d = tempfile.mkdtemp(prefix="fsms-bench-")
            cold.append(run_child({"kind": "fsms", **spec}, d))
            log(f"[{case}] fsms cold #{k + 1}: {cold[-1]['build']:.3f} s")
            if filled is None:
                filled = d
            else:
                shutil.rmtree(d, ignore_errors=True)
        for k in range(cached_repeat):
            cached.append(run_child({"kind": "fsms", **spec}, filled))
            log(f"[{case}] fsms cached #{k + 1}: {cached[-1]['build'] * 1e3:.1f} ms "
                f"(import fsms {cached[-1]['import']:.3f} s)")
        for k in range(cached_repeat):  # the same with a single BLAS thread (see the notes)
            cached1.append(run_child({"kind": "fsms", **spec}, filled, extra_env=ONE_THREAD))
            log(f"[{case}] fsms cached, 1 BLAS thread #{k + 1}: "
                f"{cached1[-1]['build'] * 1e3:.1f} ms")
        shutil.rmtree(filled, ignore_errors=True)
        for k in range(repeat):
            d = tempfile.mkdtemp(prefix="fsms-bench-")
            prof.append(run_child({"kind": "profile", **spec}, d))
            shutil.rmtree(d, ignore_errors=True)
            log(f"[{case}] fsms profile #{k + 1}: derive {prof[-1]['derive']:.3f} s, "
                f"cse {prof[-1]['cse']:.3f} s, print {prof[-1]['print']:.3f} s")
        peer = {}
        for flavour in ("numeric", "parametric"):
            for cse in (False, True):
                rows = []
                for k in range(repeat):
                    rows.append(run_child({"kind": "peer", "flavour": flavour, "cse": cse,
                                           **spec}))
                    log(f"[{case}] peer {flavour} cse={cse} #{k + 1}: form "
                        f"{rows[-1]['form']:.2f} s, +lambdify {rows[-1]['total']:.2f} s")
                peer[(flavour, cse)] = rows
        results[case] = {"cold": cold, "cached": cached, "cached_1thread": cached1,
                         "profile": prof, "peer": peer,
                         "links": nl, "modes": nm, "preset": preset}
    return results


def _fmt(t: float) -> str:
    return f"{t * 1e3:.0f} ms" if t < 1 else f"{t:.2f} s"


def _spread(rows: list[dict], key: str) -> str:
    vals = [r[key] for r in rows]
    if len(vals) == 1:
        return _fmt(vals[0])
    return f"{_fmt(statistics.median(vals))} ({_fmt(min(vals))}–{_fmt(max(vals))})"


def _over(rows: list[dict], key: str, limit: float) -> str:
    return f"{sum(r[key] > limit for r in rows)}/{len(rows)}"


def markdown(results: dict, info: dict, repeat: int, cached_repeat: int) -> str:
    L = ["## Derivation benchmark (`benchmarks/bench_derive.py`)", "",
         f"Medians of {repeat} repetitions ({cached_repeat} for the cheap cached reloads; "
         "fsms: median (min–max)), each in a fresh Python "
         "process. Full formulation, polynomial basis. *fsms cold* = `build_model` with an "
         "empty `FSMS_CACHE_DIR` (derivation + code generation + compile + binding the rig); "
         "*cached* = `build_model` in a new process with the cache filled (`import fsms`, "
         "which imports SymPy, is listed separately). *Peer* = the same model in "
         "`sympy.physics.mechanics` (`tests/reference/mechanics_model.py`, "
         "LagrangesMethod): *form* = set up the system + `form_lagranges_equations` + "
         "`mass_matrix_full` / `forcing_full`; *+ lambdify* adds `msubs` to plain symbols and "
         "`lambdify` of both (default `cse=False`; in brackets `cse=True`). *numeric* = the "
         "rig's numbers in the equations; *parametric* = every parameter a symbol, which is "
         "what fsms derives (one model per structure, any rig).", "",
         "| model | fsms cold | fsms cached | cached runs > 0.3 s | fsms cached, 1 BLAS "
         "thread | cached runs > 0.3 s, 1 BLAS thread | `import fsms` |",
         "|---|---|---|---|---|---|---|"]
    for case, r in results.items():
        L.append(f"| {case} | {_spread(r['cold'], 'build')} | {_spread(r['cached'], 'build')}"
                 f" | {_over(r['cached'], 'build', GOAL_CACHED_S)}"
                 f" | {_spread(r['cached_1thread'], 'build')}"
                 f" | {_over(r['cached_1thread'], 'build', GOAL_CACHED_S)} | "
                 f"{_fmt(median(r['cached'], 'import'))} |")
    L += ["", "| model | peer form (numeric) | peer form + lambdify (numeric) | "
          "peer form (parametric) | peer form + lambdify (parametric) |",
          "|---|---|---|---|---|"]
    for case, r in results.items():
        p = r["peer"]
        cells = []
        for f in ("numeric", "parametric"):
            cells.append(_fmt(median(p[f, False] + p[f, True], "form")))
            cells.append(f"{_fmt(median(p[f, False], 'total'))} "
                         f"({_fmt(median(p[f, True], 'total'))})")
        L.append(f"| {case} | " + " | ".join(cells) + " |")
    L += ["", "Ratios fsms cold / peer (below 1: fsms faster; *usable* = form + lambdify, the "
          "faster of cse=False / cse=True):", "",
          "| model | / form (numeric) | / usable (numeric) | / form (parametric) | "
          "/ usable (parametric) |", "|---|---|---|---|---|"]
    for case, r in results.items():
        p = r["peer"]
        c = median(r["cold"], "build")
        cells = []
        for f in ("numeric", "parametric"):
            cells.append(f"{c / median(p[f, False] + p[f, True], 'form'):.3f}")
            usable = min(median(p[f, False], "total"), median(p[f, True], "total"))
            cells.append(f"{c / usable:.3f}")
        L.append(f"| {case} | " + " | ".join(cells) + " |")
    L += ["", "Where fsms's cold time goes (separate runs without cache; median):", "",
          "| model | derive | `sympy.cse` | printing | exec of source | bind rig | "
          "ops in M, h, f_base | generated lines |", "|---|---|---|---|---|---|---|---|"]
    for case, r in results.items():
        pr = r["profile"]
        L.append(f"| {case} | {_fmt(median(pr, 'derive'))} | {_fmt(median(pr, 'cse'))} | "
                 f"{_fmt(median(pr, 'print'))} | {_fmt(median(pr, 'exec'))} | "
                 f"{_fmt(median(pr, 'bind'))} | {pr[0]['ops']} | {pr[0]['source_lines']} |")
    L += ["", "One evaluation of the numeric model (fsms: `mass_matrix` + `velocity_terms` + "
          "`base_forcing`; peer: lambdified `mass_matrix_full` + `forcing_full`):", "",
          "| model | fsms | peer numeric | peer numeric, cse | peer parametric | "
          "peer parametric, cse |", "|---|---|---|---|---|---|"]
    for case, r in results.items():
        p = r["peer"]
        us = lambda rows: f"{median(rows, 'eval') * 1e6:.0f} µs"  # noqa: E731
        L.append(f"| {case} | {us(r['cached'])} | {us(p['numeric', False])} | "
                 f"{us(p['numeric', True])} | {us(p['parametric', False])} | "
                 f"{us(p['parametric', True])} |")
    allc = [row for r in results.values() for row in r["cached"]]
    allc1 = [row for r in results.values() for row in r["cached_1thread"]]
    L += ["", "Probe of BLAS thread contention: `numpy.polynomial.legendre.leggauss(240)` (the "
          "quadrature nodes `fsms.model.basis.beam_constants` recomputes on every "
          "`build_model`, an `eigvalsh` of a 240 x 240 matrix), timed in the cached-reload "
          f"processes after the build: default threads median {_fmt(median(allc, 'leggauss'))}"
          f" (max {_fmt(max(r['leggauss'] for r in allc))}); one BLAS thread median "
          f"{_fmt(median(allc1, 'leggauss'))} (max {_fmt(max(r['leggauss'] for r in allc1))})."]
    L += ["", "Note: with other jobs sharing the cores, that `eigvalsh` (OpenBLAS, default "
          "threading) intermittently takes 0.1-0.6 s instead of ~5 ms, worst on the first "
          "call in a process but later calls too (thread contention on busy cores); it is "
          "the whole of a slow cached "
          "`build_model` (cProfile: `eigvalsh` in `leggauss` in `beam_constants`), and shows "
          "up in the *bind rig* and *cached* columns. It never happened with one BLAS "
          "thread. Recomputing the nodes on every build is the only BLAS work of a cached "
          "reload; caching them (or computing them with a tridiagonal solver) would remove "
          "it."]
    last = list(results.values())[-1]
    cold = median(last["cold"], "build")
    cached = max(median(r["cached"], "build") for r in results.values())
    worst = max(max(x["build"] for x in r["cached"]) for r in results.values())
    n_over = sum(sum(x["build"] > GOAL_CACHED_S for x in r["cached"])
                 for r in results.values())
    n_all = sum(len(r["cached"]) for r in results.values())
    peer_fastest = min(median(last["peer"][k], "form") for k in last["peer"])
    ok = lambda b: "met" if b else "**not met**"  # noqa: E731
    L += ["", "Goals (issue), 2 links / 6 modes:", "",
          f"- cold <= {GOAL_COLD_S:g} s: {_fmt(cold)} — {ok(cold <= GOAL_COLD_S)}",
          f"- no slower than the peer (against its fastest variant, only forming the "
          f"equations: {_fmt(peer_fastest)}; ratio {cold / peer_fastest:.3f}): "
          f"{ok(cold <= peer_fastest)}",
          f"- cached <= {GOAL_CACHED_S:g} s (median, slowest case): {_fmt(cached)} — "
          f"{ok(cached <= GOAL_CACHED_S)}; slowest single reload {_fmt(worst)}, "
          f"{n_over}/{n_all} reloads over the goal", "",
          f"Machine: `nproc` = {info['nproc']}, {info['cpu']}, {info['platform']}; Python "
          f"{info['python']}, SymPy {info['sympy']}, NumPy {info['numpy']}; fsms commit "
          f"{info['commit']}; run started {info['date']}, load average "
          f"{info['load_start']} at the start and {info.get('load_end', '?')} at the end.", ""]
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="repetitions per measurement")
    ap.add_argument("--cached-repeat", type=int, default=10,
                    help="repetitions of the (cheap) cached reload")
    ap.add_argument("--out", type=Path, help="write the markdown results here")
    ap.add_argument("--json", type=Path, help="also write the raw timings as JSON")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        spec = json.loads(args.worker)
        print(json.dumps(WORKERS[spec["kind"]](spec)))
        return 0
    if args.repeat < 1 or args.cached_repeat < 1:
        ap.error("--repeat and --cached-repeat must be >= 1")
    info = machine_info()
    results = bench(args.repeat, args.cached_repeat,
                    log=lambda s: print(s, file=sys.stderr, flush=True))
    info["load_end"] = _load()
    text = markdown(results, info, args.repeat, args.cached_repeat)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("# Derivation speed\n\n" + text, encoding="utf-8")
    if args.json:
        raw = {c: {**r, "peer": {f"{f}-cse{int(s)}": v for (f, s), v in r["peer"].items()}}
               for c, r in results.items()}
        args.json.write_text(json.dumps({"machine": info, "results": raw}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
