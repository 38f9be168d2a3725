"""Batch closed-loop throughput (fsms.control.batch) against looping the single-run simulator.

    python benchmarks/bench_tune.py [--systems B] [--nl-systems B2] [--duration T]
                                    [--repeat N] [--out docs/bench-tune.md]

Rig: preset ``table1`` with 2 modes (1 link, ``full`` formulation), coupling-momentum law at
acceleration level (eq. 19, ideal state) with the slow home term, 1 kHz fixed step, tip
impulse 5 mN s, one gain per system spread over 0..50 1/s.  Measured in this one run:

1. the linear engine (``engine='linear'``, the default of ``fsms tune``: the closed loop
   linearised about home, discretised exactly, stepped every sample through the joint
   limits) on B systems x T s, with 1 and with all numba threads, the per-system matrix
   exponentials included; and ``engine='linear-sampled'`` (law sampled and held);
2. the nonlinear kernel (``engine='nonlinear'``: the model's equations and the law at
   every RK4 stage) on B2 systems x T s, 1 and all threads;
3. the peer: a Python loop over ``fsms.control.run.closed_loop`` (``fsms.simulate`` with
   ``CouplingDamping(form='acceleration', estimator='ideal')`` as the law), the way one
   would tune without the batch simulator;
4. the agreement of the linear engine's summary numbers with the nonlinear kernel's on the
   same systems.

Every timing is the median of N repetitions (wall clock; the CPU time received beside it).
The machine is shared and noisy: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import time

import numpy as np

LIMITS = """## What limits it

The goal, 1e5 simulated s per wall s at 1 kHz, is 1e8 system-steps per second: 5 ns per
step per core on 2 cores.

*Nonlinear kernel.*  1e8 RK4 steps are 4e8 right-hand sides per second.  Each evaluates
the law on the design model and the flexible equations on the plant draw: two 3x3 mass
matrices and two velocity-term vectors from the generated code (~200 flops and 4 sin/cos),
the coupling inverse and a 2x2 solve with two right-hand sides; ~230 ns of CPU per step,
~60 ns per right-hand side.  The goal needs ~12x less, beyond what SIMD across systems can
give (the sin/cos calls do not vectorise without SVML).  It is kept exact (agreeing with
``closed_loop`` to 1e-9 relative, tests/test_tune.py) for large motions.

*Linear engine.*  A step is the law (6 multiply-adds), the torque (6), the limits (a few
min/max), four peaks and the 6x6 update (42): ~60 flops with no transcendental functions.
Systems are stepped in blocks of 16 lanes from one flat work array, so LLVM vectorises
across systems (AVX2, 4 doubles); measured ~4-7 ns per system-step per core, against
~22 ns with one system per thread iteration and its matrices in scalar registers, and
~90-110 ns for batched numpy (``einsum``/``matmul`` over all systems per step, one
thread).  The per-system matrix exponentials (7x7: balancing, scaling and squaring)
cost ~2.5 us per system, ~5 % of a 10 s run.  The shared machine (load average above the
2 cores during the run) takes the second thread's gain away.
"""


def _timed(fn, repeat: int) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--systems", type=int, default=20000)
    ap.add_argument("--nl-systems", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--peer-runs", type=int, default=3)
    ap.add_argument("--peer-duration", type=float, default=2.0)
    ap.add_argument("--out", default=None, help="Markdown file to write the results to")
    a = ap.parse_args()

    import numba

    from fsms.control.batch import batch_systems, simulate_batch
    from fsms.control.laws import CouplingDamping
    from fsms.control.run import closed_loop
    from fsms.model.compile import build_model
    from fsms.params import load_params
    from fsms.simulate import tip_impulse

    load0 = os.getloadavg()
    p = load_params("table1").with_model(n_modes=2)
    m = build_model(p)
    S = batch_systems(m, tip_impulse=0.005)
    loads = {}
    for eng in ("linear", "linear-sampled", "nonlinear"):
        t0 = time.perf_counter()
        simulate_batch(S, [1.0], duration=0.01, engine=eng)
        loads[eng] = time.perf_counter() - t0
    T = a.duration
    nthreads = numba.config.NUMBA_NUM_THREADS
    runs = []  # (label, engine, threads, systems, wall, cpu)
    res = {}
    for eng, nsys in (("linear", a.systems), ("linear-sampled", a.systems),
                      ("nonlinear", a.nl_systems)):
        gains = np.linspace(0.0, 50.0, nsys)
        for th in sorted({1, nthreads}) if eng != "linear-sampled" else [nthreads]:
            numba.set_num_threads(th)

            def run(eng=eng, gains=gains):
                res[eng] = simulate_batch(S, gains, duration=T, dt=1e-3, engine=eng)

            wall, cpu = _timed(run, a.repeat)
            assert np.all(res[eng].metrics["finite"] == 1)
            runs.append((eng, th, nsys, wall, cpu))
    numba.set_num_threads(nthreads)

    # peer: loop the single-run simulator (warm: the first run compiles / loads its kernel)
    x0 = tip_impulse(m, 0.005, q0=[0.0], joints="locked")
    ctl = CouplingDamping(m, 1e-3, 5.0, form="acceleration", estimator="ideal")
    closed_loop(m, ctl, 0.05, x0=x0)
    t0 = time.perf_counter()
    for g in np.linspace(0.0, 50.0, a.peer_runs):
        ctl = CouplingDamping(m, 1e-3, float(g), form="acceleration", estimator="ideal")
        closed_loop(m, ctl, a.peer_duration, x0=x0)
    peer_wall = time.perf_counter() - t0
    peer_rate = a.peer_runs * a.peer_duration / peer_wall

    # agreement on the nonlinear kernel's systems
    nl_gains = np.linspace(0.0, 50.0, a.nl_systems)
    lin = simulate_batch(S, nl_gains, duration=T, engine="linear").metrics
    nl = res["nonlinear"].metrics
    agree = {}
    for k in ("peak_joint_rad", "peak_joint_rate", "peak_accel", "peak_torque", "zeta"):
        ok = np.abs(nl[k]) > 1e-3 * np.max(np.abs(nl[k]))  # g = 0: zero motion, zeta 0
        agree[k] = float(np.max(np.abs(lin[k][ok] / nl[k][ok] - 1)))
    load1 = os.getloadavg()

    def rate(eng, th=None):
        rows = [r for r in runs if r[0] == eng and (th is None or r[1] == th)]
        return max(r[2] * T / r[3] for r in rows)

    best_lin, best_nl = rate("linear"), rate("nonlinear")
    lines = [
        "# Batch closed-loop simulation throughput (fsms tune)",
        "",
        f"`python benchmarks/bench_tune.py --systems {a.systems} --nl-systems {a.nl_systems} "
        f"--duration {T:g} --repeat {a.repeat}`; {platform.processor() or platform.machine()},"
        f" {os.cpu_count()} cores, numba {numba.__version__}; load average "
        f"{load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} before, "
        f"{load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} after (shared machine).",
        "",
        "Rig `table1`, 2 modes (1 link, full formulation), coupling law at acceleration level"
        " with the home term, 1 kHz fixed step, 5 mN s tip impulse, gains 0..50 1/s. "
        f"Medians of {a.repeat} repetitions.",
        "",
        "| run | threads | systems x s | wall s | CPU s | simulated s / wall s |",
        "|---|---|---|---|---|---|",
    ]
    label = {"linear": "linear engine (default of `fsms tune`)",
             "linear-sampled": "linear engine, law sampled and held",
             "nonlinear": "nonlinear kernel (RK4, model equations)"}
    for eng, th, nsys, wall, cpu in runs:
        lines.append(f"| {label[eng]} | {th} | {nsys} x {T:g} | {wall:.2f} | {cpu:.2f} | "
                     f"{nsys * T / wall:,.0f} |")
    lines.append(f"| peer: loop of closed_loop (fsms.simulate + Python law) | 1 | "
                 f"{a.peer_runs} x {a.peer_duration:g} | {peer_wall:.2f} | - | "
                 f"{peer_rate:,.1f} |")
    cpu_lin = min(r[4] for r in runs if r[0] == "linear")
    lines += [
        "",
        f"- goal 1e5 simulated s per wall s (1 link / 2 modes, 1 kHz): "
        f"**{'met' if best_lin >= 1e5 else 'not met'}** by the linear engine "
        f"({best_lin:,.0f}; 1 thread {rate('linear', 1):,.0f}).",
        f"- linear / peer: **{best_lin / peer_rate:,.0f}x**; linear / nonlinear kernel: "
        f"**{best_lin / best_nl:,.0f}x**; nonlinear kernel / peer: {best_nl / peer_rate:,.0f}x.",
        f"- linear engine, CPU time received: {a.systems * T / cpu_lin:,.0f} simulated s per "
        f"CPU s ({cpu_lin / (a.systems * T / 1e-3) * 1e9:.1f} ns per system-step).",
        "- linear vs nonlinear on the same "
        f"{a.nl_systems} systems, largest relative difference: "
        + ", ".join(f"{k} {v:.1e}" for k, v in agree.items())
        + " (zeta: the fit of the mode's energy down to 40 dB, where the law's"
        " linearisation about home matters most).",
        "- first call in the process (kernel load; a compile when the on-disk cache is "
        "cold): " + ", ".join(f"{k} {v:.2f} s"
                                                    for k, v in loads.items()) + ".",
        "",
        LIMITS,
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        with open(a.out, "w", encoding="utf-8") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
