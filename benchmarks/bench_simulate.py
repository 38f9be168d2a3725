"""Simulation benchmark: fsms's compiled engine against the sympy.physics.mechanics peer.

    python benchmarks/bench_simulate.py [--repeat N] [--peer-repeat N] [--out FILE.md]

The peer is the same rig built the way a user of sympy.physics.mechanics / PyDy would:
LagrangesMethod, ``lambdify`` of M(q) and F(q, qd, u, base) with common subexpressions
(tests/reference/mechanics_model.py), ``np.linalg.solve`` in a Python right-hand side, and
``scipy.integrate.solve_ivp``.  Everything is measured side by side in this one run; times
are medians of the repetitions (the machine is shared and noisy) and ratios are peer / fsms.

Measured (1 link / 4 modes, preset ``table1``, ``full`` formulation, unless stated):

1. right-hand-side evaluation per call from Python (goal <= 1 us and >= 15x the peer), with
   the back ends considered: numba (chosen), the pure-Python kernels (fallback), and the
   model's generated Python functions + numpy;
2. 10 s of simulated time at rtol 1e-8, atol 1e-10, released 1 cm tip deflection, free
   joint (goal >= 100x the peer's RK45): peer RK45, scipy RK45 on fsms's compiled rhs,
   fsms's compiled RK45 (the peer's algorithm), fsms's compiled DOP853 (the default);
3. fixed-step RK4 at 1 kHz for 10 s (goal <= 20 ms), and the same loop in Python on the
   peer's rhs;
4. numba compile time (empty cache, fresh process) and cached reload, 1 link / 4 modes and
   2 links / 6 modes;
5. energy drift against step size (fixed step) and tolerance (adaptive);
6. stiff integration of 6- and 12-mode models with 2 % modal damping: compiled DOP853,
   compiled ROS34PW2, scipy Radau and LSODA.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

GOAL_RHS_US = 1.0
GOAL_RHS_RATIO = 15.0
GOAL_ADAPTIVE_RATIO = 100.0
GOAL_RK4_MS = 20.0


def _median_time(fn, repeat: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def _per_call_us(fn, number: int, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _load() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


# ------------------------------------------------------------------ compile-time worker


_WORKER = r"""
import json, sys, time
t0 = time.perf_counter()
from fsms import build_model, load_params
from fsms.simulate import simulate, tip_deflection
from fsms.simulate import _backend as be
p = load_params(sys.argv[1]).with_model(n_modes=int(sys.argv[2]))
m = build_model(p)
t1 = time.perf_counter()
be.kernels(m)
t2 = time.perf_counter()
x0 = tip_deflection(m, 0.01)
simulate(m, 0.01, x0=x0, dt=1e-3)
t3 = time.perf_counter()
simulate(m, 0.01, x0=x0, dt=1e-3, method="rk4")
t4 = time.perf_counter()
from fsms.simulate import rhs_function
f = rhs_function(m)
f(0.0, x0)
t5 = time.perf_counter()
print(json.dumps({"build_model": t1 - t0, "kernels_import": t2 - t1, "adaptive_first": t3 - t2,
                  "rk4_first": t4 - t3, "rhs_first": t5 - t4, "total_jit": t5 - t1}))
"""


def compile_times(preset: str, modes: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FSMS_CACHE_DIR=tmp)
        runs = []
        for _ in range(2):  # cold (empty cache), then cached
            out = subprocess.run([sys.executable, "-c", _WORKER, preset, str(modes)], env=env,
                                 capture_output=True, text=True, check=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return {"cold": runs[0], "cached": runs[1]}


# ------------------------------------------------------------------ the benchmark


def run(repeat: int, peer_repeat: int) -> dict:
    from reference.mechanics_model import numeric_model
    from scipy.integrate import solve_ivp

    from fsms import build_model, load_params
    from fsms.jit import backend as jit
    from fsms.simulate import modal_damping, rhs_function, simulate, tip_deflection, tip_impulse

    res: dict = {"date": _dt.datetime.now().isoformat(timespec="seconds"),
                 "platform": platform.platform(), "python": platform.python_version(),
                 "cpus": os.cpu_count(), "backend": jit.backend(), "load_start": _load()}
    import scipy
    import sympy

    res["versions"] = {"numpy": np.__version__, "scipy": scipy.__version__,
                       "sympy": sympy.__version__}

    params = load_params("table1")
    m = build_model(params)
    n = m.n
    t0 = time.perf_counter()
    ref = numeric_model(params)
    res["peer_build_s"] = time.perf_counter() - t0
    u0, b0 = np.zeros(1), np.zeros(5)

    def f_peer(t, x):
        return np.concatenate([x[n:], ref.accelerations(x[:n], x[n:], u0, b0)])

    f = rhs_function(m)
    x0 = tip_deflection(m, 0.01)
    x_probe = x0 + 0.01 * np.random.default_rng(0).normal(size=2 * n)
    f(0.0, x_probe)
    assert np.allclose(f(0.0, x_probe), f_peer(0.0, x_probe), rtol=1e-9, atol=1e-9)

    # 1. rhs per call ------------------------------------------------------------------
    # interleaved rounds, so that load changes hit both sides alike
    ours, into, peers, models = [], [], [], []
    out_buf = np.empty(2 * n)
    f.into(0.0, x_probe, out_buf)
    for _ in range(7):
        ours.append(_per_call_us(lambda: f(0.0, x_probe), 100_000, repeat=1))
        into.append(_per_call_us(lambda: f.into(0.0, x_probe, out_buf), 100_000, repeat=1))
        peers.append(_per_call_us(lambda: f_peer(0.0, x_probe), 3_000, repeat=1))
        models.append(_per_call_us(lambda: m.accelerations(x_probe[:n], x_probe[n:]), 3_000,
                                   repeat=1))
    rhs = {"fsms_numba_us": statistics.median(ours), "fsms_numba_min_us": min(ours),
           "fsms_into_us": statistics.median(into), "fsms_into_min_us": min(into),
           "peer_us": statistics.median(peers), "peer_min_us": min(peers),
           "model_python_numpy_us": statistics.median(models),
           "ratios": [p / o for p, o in zip(peers, ours)]}
    # the pure-Python kernels (the fallback), in a fresh process with FSMS_JIT=0
    code = ("import timeit,numpy as np\nfrom fsms import build_model,load_params\n"
            "from fsms.simulate import rhs_function\nm=build_model(load_params('table1'))\n"
            "f=rhs_function(m);x=np.full(2*m.n,0.01)\n"
            "print(min(timeit.repeat(lambda:f(0.0,x),number=300,repeat=5))/300*1e6)")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, FSMS_JIT="0"),
                         capture_output=True, text=True, check=True)
    rhs["kernels_python_fallback_us"] = float(out.stdout.strip().splitlines()[-1])
    rhs["ratio_peer_over_fsms"] = statistics.median(rhs["ratios"])
    res["rhs"] = rhs

    # 2. adaptive, 10 s ----------------------------------------------------------------
    T, rtol, atol = 10.0, 1e-8, 1e-10
    grid = np.linspace(0.0, T, 10001)
    ad: dict = {}
    fs_res = {}
    for key, method in (("fsms_dop853", "adaptive"), ("fsms_rk45", "rk45")):
        simulate(m, 0.01, x0=x0, method=method)  # compiled and loaded before timing
        runs = []
        for _ in range(repeat):
            r = simulate(m, T, x0=x0, method=method, rtol=rtol, atol=atol)
            runs.append(r.metadata["wall_time_s"])
        fs_res[key] = r
        ad[key] = {"wall_s": statistics.median(runs), "runs_s": runs,
                   "steps": r.metadata["steps"], "rejected": r.metadata["rejected_steps"],
                   "rhs_evaluations": r.metadata["rhs_evaluations"],
                   "integration_s": r.metadata["integration_time_s"]}
    wall, runs = _median_time(lambda: solve_ivp(f, (0, T), x0, method="RK45", rtol=rtol,
                                                atol=atol, t_eval=grid), max(1, repeat // 2))
    sol = solve_ivp(f, (0, T), x0, method="RK45", rtol=rtol, atol=atol, t_eval=grid)
    ad["scipy_rk45_fsms_rhs"] = {"wall_s": wall, "runs_s": runs, "rhs_evaluations": sol.nfev}
    tip_scipy = np.array([m.outputs(y[:n], y[n:])["tip_displacement"] for y in sol.y.T])
    peer_sol = None

    def peer_run():
        nonlocal peer_sol
        peer_sol = solve_ivp(f_peer, (0, T), x0, method="RK45", rtol=rtol, atol=atol,
                             t_eval=grid)
    wall, runs = _median_time(peer_run, peer_repeat)
    ad["peer_rk45"] = {"wall_s": wall, "runs_s": runs, "rhs_evaluations": peer_sol.nfev}
    tip_peer = np.array([m.outputs(y[:n], y[n:])["tip_displacement"] for y in peer_sol.y.T])
    for key, r in fs_res.items():
        ad[key]["max_tip_difference_to_peer_m"] = float(
            np.max(np.abs(r.outputs["tip_displacement"] - tip_peer)))
        ad[key]["ratio_peer_over_fsms"] = ad["peer_rk45"]["wall_s"] / ad[key]["wall_s"]
    ad["scipy_rk45_fsms_rhs"]["max_tip_difference_to_peer_m"] = float(
        np.max(np.abs(tip_scipy - tip_peer)))
    ad["tip_amplitude_m"] = float(np.max(np.abs(tip_peer)))
    res["adaptive"] = ad

    # 3. fixed step RK4, 1 kHz, 10 s ---------------------------------------------------
    fx: dict = {}
    for sub in (1, "auto"):
        simulate(m, 0.01, x0=x0, method="rk4", substeps=sub)
        runs, integ = [], []
        for _ in range(repeat):
            r = simulate(m, T, x0=x0, method="rk4", dt=1e-3, substeps=sub)
            runs.append(r.metadata["wall_time_s"])
            integ.append(r.metadata["integration_time_s"])
        fx[f"fsms_substeps_{sub}"] = {"wall_s": statistics.median(runs),
                                      "integration_s": statistics.median(integ),
                                      "substeps": r.metadata["substeps"],
                                      "energy_drift": r.energy_drift}

    def peer_rk4(T_run):
        h, x = 1e-3, x0.copy()
        for k in range(int(round(T_run / h))):
            t = k * h
            k1 = f_peer(t, x)
            k2 = f_peer(t + h / 2, x + h / 2 * k1)
            k3 = f_peer(t + h / 2, x + h / 2 * k2)
            k4 = f_peer(t + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x
    wall, _ = _median_time(lambda: peer_rk4(T), 1)
    fx["peer_python_rk4_wall_s"] = wall
    res["fixed_step"] = fx

    # 4. compile and cached reload ----------------------------------------------------
    res["compile"] = {"1 link / 4 modes": compile_times("table1", 4),
                      "2 links / 6 modes": compile_times("two-link", 6)}

    # 5. energy drift -------------------------------------------------------------------
    drift: dict = {"rk4": {}, "adaptive": {}}
    scen = {"tip deflection 1 cm, free joint": x0,
            "tip impulse 1 mN s, free joint": tip_impulse(m, 1e-3, joints="free")}
    for name, xs in scen.items():
        drift["rk4"][name] = {}
        for dt in (2e-3, 1e-3, 5e-4, 2.5e-4, 1e-4):
            r = simulate(m, T, x0=xs, method="rk4", dt=dt, substeps=1)
            drift["rk4"][name][f"{dt * 1e3:g} ms"] = (r.energy_drift if r.success
                                                     else "unstable (run fails)")
        drift["adaptive"][name] = {}
        for tol in (1e-6, 1e-8, 1e-10, 1e-12):
            r = simulate(m, T, x0=xs, rtol=tol)
            drift["adaptive"][name][f"{tol:g}"] = {"drift": r.energy_drift,
                                                   "steps": r.metadata["steps"],
                                                   "wall_s": r.metadata["wall_time_s"]}
    res["energy_drift"] = drift

    # 6. stiff ------------------------------------------------------------------------
    st: dict = {}
    for k in (6, 12):
        mk = build_model(params.with_model(n_modes=k))
        from fsms import modes as lin_modes

        fmax = float(lin_modes(mk, None, "free").frequencies_hz[-1])
        D = modal_damping(mk, 0.02)
        xk = tip_deflection(mk, 0.01)
        tight = simulate(mk, 1.0, x0=xk, rtol=1e-12, damping=D)
        row: dict = {"top_mode_hz": fmax}
        for tol_name, (rt, at) in {"rtol 1e-6": (1e-6, None),
                                   "rtol 1e-4, atol 1e-8": (1e-4, 1e-8)}.items():
            for method in ("adaptive", "stiff", "radau", "lsoda"):
                simulate(mk, 0.005, x0=xk, method=method, damping=D)
                walls = []
                for _ in range(3 if method in ("adaptive", "stiff") else 1):
                    r = simulate(mk, 1.0, x0=xk, method=method, rtol=rt, atol=at, damping=D)
                    walls.append(r.metadata["wall_time_s"])
                row[f"{tol_name}|{method}"] = {
                    "wall_s": statistics.median(walls), "steps": r.metadata["steps"],
                    "rhs_evaluations": r.metadata["rhs_evaluations"],
                    "max_tip_error_m": float(np.max(np.abs(
                        r.outputs["tip_displacement"] - tight.outputs["tip_displacement"])))}
        st[f"{k} modes"] = row
    res["stiff"] = st
    res["load_end"] = _load()
    return res


# ------------------------------------------------------------------ report


def _ok(flag: bool) -> str:
    return "met" if flag else "**not met**"


def report(r: dict) -> str:
    rhs, ad, fx = r["rhs"], r["adaptive"], r["fixed_step"]
    L = [
        "# Simulation benchmark",
        "",
        f"`python benchmarks/bench_simulate.py` -- {r['date']}, {r['platform']}, Python "
        f"{r['python']}, {r['cpus']} CPUs, back end {r['backend']}, numpy "
        f"{r['versions']['numpy']}, scipy {r['versions']['scipy']}, sympy "
        f"{r['versions']['sympy']}.  Load average at start / end: {r['load_start']} | "
        f"{r['load_end']} (a shared machine: medians, and ratios measured in the same run).",
        "",
        "Peer: the same rig built with sympy.physics.mechanics (LagrangesMethod, `lambdify` "
        "with cse of M and F, `np.linalg.solve` in a Python right-hand side; "
        f"tests/reference/mechanics_model.py, built in {r['peer_build_s']:.1f} s) and "
        "`scipy.integrate.solve_ivp`.  Model: preset `table1`, 1 link / 4 modes.",
        "",
        "## Right-hand side, per call from Python",
        "",
        "| implementation | us / call |",
        "|---|---:|",
        f"| fsms `rhs_function` (numba, chosen): `f(t, x)` | {rhs['fsms_numba_us']:.2f} (min "
        f"{rhs['fsms_numba_min_us']:.2f}) |",
        f"| fsms `f.into(t, x, out)` (no new array) | {rhs['fsms_into_us']:.2f} (min "
        f"{rhs['fsms_into_min_us']:.2f}) |",
        f"| fsms kernels as plain Python (fallback without numba) | "
        f"{rhs['kernels_python_fallback_us']:.0f} |",
        f"| fsms generated model functions + numpy solve (`NumericModel.accelerations`) | "
        f"{rhs['model_python_numpy_us']:.1f} |",
        f"| peer (lambdify + numpy solve) | {rhs['peer_us']:.1f} (min {rhs['peer_min_us']:.1f}) "
        "|",
        "",
        "Medians of 7 interleaved rounds (min in brackets).  "
        f"Ratio peer / fsms (median of the per-round ratios): "
        f"**{rhs['ratio_peer_over_fsms']:.0f}x** (goal >= "
        f"{GOAL_RHS_RATIO:g}x: {_ok(rhs['ratio_peer_over_fsms'] >= GOAL_RHS_RATIO)}); "
        f"`f(t, x)` {rhs['fsms_numba_us']:.2f} us (goal <= {GOAL_RHS_US:g} us: "
        f"{_ok(rhs['fsms_numba_us'] <= GOAL_RHS_US)} as a median, "
        f"{_ok(rhs['fsms_numba_min_us'] <= GOAL_RHS_US)} in the best round; `f.into` "
        f"{rhs['fsms_into_us']:.2f} us: {_ok(rhs['fsms_into_us'] <= GOAL_RHS_US)}).  "
        "Most of the fsms time is numba's "
        "call overhead (argument checks; `f(t, x)` is a Python function that allocates "
        "the result with np.empty and calls `f.into`, cheaper than numba boxing an array "
        "it returns); "
        "inside the compiled loops one evaluation costs about 0.27 us.",
        "",
        "## 10 s of simulated time, rtol 1e-8, atol 1e-10",
        "",
        "Released 1 cm tip deflection, free joint, output at 1 kHz.",
        "",
        "| integrator | wall [s] | steps | rhs evaluations | peer / this | max tip diff. "
        "to peer [m] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for key, label in (("peer_rk45", "peer: solve_ivp RK45 + lambdify rhs"),
                       ("scipy_rk45_fsms_rhs", "solve_ivp RK45 + fsms compiled rhs"),
                       ("fsms_rk45", "fsms compiled RK45 (same algorithm as the peer)"),
                       ("fsms_dop853", "fsms compiled DOP853 (default `adaptive`)")):
        d = ad[key]
        ratio = ad["peer_rk45"]["wall_s"] / d["wall_s"]
        diff = d.get("max_tip_difference_to_peer_m")
        L.append(f"| {label} | {d['wall_s']:.3g} | {d.get('steps', '-')} | "
                 f"{d['rhs_evaluations']} | {ratio:.0f}x | "
                 f"{'-' if diff is None else format(diff, '.2g')} |")
    best = ad["fsms_dop853"]["ratio_peer_over_fsms"]
    L += ["",
          f"Tip amplitude {ad['tip_amplitude_m']:.3g} m.  Goal >= {GOAL_ADAPTIVE_RATIO:g}x: "
          f"default DOP853 {best:.0f}x ({_ok(best >= GOAL_ADAPTIVE_RATIO)}), compiled RK45 "
          f"{ad['fsms_rk45']['ratio_peer_over_fsms']:.0f}x.  fsms wall times include "
          "post-processing (outputs, energy, coupling momentum at every sample).",
          "",
          "## Fixed-step RK4, 1 kHz, 10 s",
          "",
          "| run | wall [ms] | integration only [ms] | substeps | energy drift |",
          "|---|---:|---:|---:|---:|"]
    for key in ("fsms_substeps_1", "fsms_substeps_auto"):
        d = fx[key]
        L.append(f"| fsms rk4, substeps={key.split('_')[-1]} | {d['wall_s'] * 1e3:.1f} | "
                 f"{d['integration_s'] * 1e3:.1f} | {d['substeps']} | {d['energy_drift']:.2g} |")
    L += [f"| peer rhs in a Python RK4 loop | {fx['peer_python_rk4_wall_s'] * 1e3:.0f} | | 1 | |",
          "",
          f"Goal <= {GOAL_RK4_MS:g} ms: "
          f"{_ok(fx['fsms_substeps_1']['wall_s'] * 1e3 <= GOAL_RK4_MS)} with one step per "
          "sample.  `substeps='auto'` keeps omega_max h <= 2.5 (RK4's stability limit is 2.83); "
          "at 1 kHz the free 4-mode model (372 Hz) needs one.",
          "",
          "## Compile time (numba) and cached reload",
          "",
          "Fresh process each; `total` = kernel module import + first adaptive run + first "
          "RK4 run + first `rhs_function` call (model derivation excluded, shown apart).",
          "",
          "| model | build_model [s] | kernels import [s] | first adaptive [s] | first rk4 [s] "
          "| first rhs [s] | total JIT [s] |",
          "|---|---:|---:|---:|---:|---:|---:|"]
    for name, d in r["compile"].items():
        for kind in ("cold", "cached"):
            c = d[kind]
            L.append(f"| {name}, {kind} | {c['build_model']:.2f} | {c['kernels_import']:.2f} | "
                     f"{c['adaptive_first']:.2f} | {c['rk4_first']:.2f} | {c['rhs_first']:.2f} "
                     f"| {c['total_jit']:.2f} |")
    L += ["", "## Energy drift", "",
          "max |E(t) - E(0)| / E(0) over 10 s, undamped, no input (1 link / 4 modes, free "
          "joint: highest mode 372 Hz).", "",
          "Fixed-step RK4 (one step per sample):", "",
          "| scenario | " + " | ".join(next(iter(r["energy_drift"]["rk4"].values()))) + " |",
          "|---|" + "---:|" * len(next(iter(r["energy_drift"]["rk4"].values())))]
    for name, row in r["energy_drift"]["rk4"].items():
        L.append(f"| {name} | " + " | ".join(f"{v:.2g}" if isinstance(v, float) else v
                                              for v in row.values()) + " |")
    L += ["", "Adaptive DOP853 (atol = rtol * 1e-6):", "",
          "| scenario | rtol | drift | steps | wall [s] |", "|---|---:|---:|---:|---:|"]
    for name, row in r["energy_drift"]["adaptive"].items():
        for tol, d in row.items():
            L.append(f"| {name} | {tol} | {d['drift']:.2g} | {d['steps']} | "
                     f"{d['wall_s']:.3f} |")
    L += ["", "## Stiff models", "",
          "1 s from a released 1 cm tip deflection, free joint, 2 % modal damping; error = max "
          "tip-displacement difference to DOP853 at rtol 1e-12.  `stiff` is fsms's compiled "
          "ROS34PW2 (Rosenbrock-W, order 3, Jacobian by finite differences refreshed every 10 "
          "steps); `radau`, `lsoda` are scipy's on the compiled rhs and Jacobian.", "",
          "| model | top mode [Hz] | tolerances | method | wall [s] | rhs evaluations | "
          "max tip error [m] |",
          "|---|---:|---|---|---:|---:|---:|"]
    for name, row in r["stiff"].items():
        for key, d in row.items():
            if key == "top_mode_hz":
                continue
            tol, method = key.split("|")
            L.append(f"| {name} | {row['top_mode_hz']:.0f} | {tol} | {method} | "
                     f"{d['wall_s']:.3g} | {d['rhs_evaluations']} | "
                     f"{d['max_tip_error_m']:.2g} |")
    return "\n".join(L) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--peer-repeat", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "bench-simulate.md")
    ap.add_argument("--json", type=Path, default=None, help="also write the raw numbers")
    a = ap.parse_args()
    r = run(a.repeat, a.peer_repeat)
    text = report(r)
    a.out.write_text(text)
    if a.json:
        a.json.write_text(json.dumps(r, indent=2, default=str))
    print(text)


if __name__ == "__main__":
    main()
