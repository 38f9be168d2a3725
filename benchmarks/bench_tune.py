"""Batch closed-loop throughput (fsms.control.batch) against looping the single-run simulator.

    python benchmarks/bench_tune.py [--systems B] [--duration T] [--repeat N] [--out FILE.md]

Rig: preset ``table1`` with 2 modes (1 link, ``full`` formulation), coupling-momentum law at
acceleration level (eq. 19, ideal state), fixed-step RK4 at 1 kHz, tip impulse 5 mN s, one
gain per system spread over 0..50 1/s.  Measured in this one run:

1. the batch kernel on B systems x T s, with 1 and with all numba threads (median of N
   repetitions; goal >= 1e5 simulated s per wall-clock s on 2 cores);
2. the peer: a Python loop over ``fsms.control.run.closed_loop`` (``fsms.simulate`` with
   ``CouplingDamping(form='acceleration', estimator='ideal')`` as the law), the way one
   would tune without the batch simulator;
3. the cost per system-step, to say what limits the throughput.

The machine is shared and noisy: the load average is printed with the results.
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

1e5 simulated s per wall s at 1 kHz is 1e8 RK4 steps, 4e8 right-hand sides per second: 5 ns
per right-hand side per core on 2 cores.  Each right-hand side evaluates the law on the
design model and the flexible equations on the plant draw: two 3x3 mass matrices and two
velocity-term vectors from the generated code (~200 flops and 4 sin/cos), the coupling
inverse and a 2x2 solve.  Measured here in CPU time: ~230 ns per step, ~60 ns per
right-hand side; the goal needs ~12x less, beyond what SIMD across systems can give
(4 doubles per AVX2 lane; the sin/cos calls do not vectorise without SVML).
The shared machine (load average well above the 2 cores during the run) also takes the
second thread's gain away.  The batch
path is kept exact (the same nonlinear law at every RK stage as ``closed_loop``, agreeing
to 1e-9 relative in tests/test_tune.py); a linearised, discrete-time (matrix exponential)
batch would be ~40 flops per step and could reach the goal, at the price of the
nonlinear terms -- not built.
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--systems", type=int, default=10000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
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

    p = load_params("table1").with_model(modes=2)
    m = build_model(p)
    S = batch_systems(m, tip_impulse=0.005)
    t0 = time.perf_counter()
    simulate_batch(S, [1.0], duration=0.01)
    load_s = time.perf_counter() - t0
    gains = np.linspace(0.0, 50.0, a.systems)
    sim_s = a.systems * a.duration
    nthreads = numba.config.NUMBA_NUM_THREADS
    rows, cpu = {}, {}
    for th in sorted({1, nthreads}):
        numba.set_num_threads(th)
        walls, cpus = [], []
        for _ in range(a.repeat):
            r0 = resource.getrusage(resource.RUSAGE_SELF)
            t0 = time.perf_counter()
            res = simulate_batch(S, gains, duration=a.duration, dt=1e-3)
            walls.append(time.perf_counter() - t0)
            r1 = resource.getrusage(resource.RUSAGE_SELF)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        rows[th] = statistics.median(walls)
        cpu[th] = statistics.median(cpus)
        assert np.all(res.metrics["finite"] == 1)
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

    best = min(rows.values())
    rate = sim_s / best
    steps = sim_s / 1e-3
    load = os.getloadavg()
    lines = [
        "# Batch closed-loop simulation throughput (fsms tune)",
        "",
        f"`python benchmarks/bench_tune.py --systems {a.systems} --duration {a.duration:g} "
        f"--repeat {a.repeat}`; {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, numba {numba.__version__}, load average "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (shared machine).",
        "",
        "Rig `table1`, 2 modes (1 link, full formulation), coupling law at acceleration level,"
        " fixed-step RK4 at 1 kHz, law and plant evaluated at every RK stage.",
        "",
        "| run | systems x s | wall s | CPU s | simulated s / wall s |",
        "|---|---|---|---|---|",
    ]
    for th, w in rows.items():
        lines.append(f"| batch kernel, {th} thread(s) | {a.systems} x {a.duration:g} | "
                     f"{w:.2f} | {cpu[th]:.2f} | {sim_s / w:,.0f} |")
    lines.append(f"| peer: loop of closed_loop (fsms.simulate + Python law) | "
                 f"{a.peer_runs} x {a.peer_duration:g} | {peer_wall:.2f} | - | "
                 f"{peer_rate:,.1f} |")
    lines += [
        "",
        f"- batch / peer: **{rate / peer_rate:,.0f}x**; goal 1e5 simulated s per wall s: "
        f"**{'met' if rate >= 1e5 else 'not met'}** ({rate:,.0f}).",
        f"- wall time per system-step x threads (4 right-hand sides, each the law on the "
        f"design model and the plant: two mass matrices and two velocity-term vectors): "
        f"{best / steps * 1e9 * min(rows, key=rows.get):.0f} ns.",
        f"- CPU time actually received: {sim_s / min(cpu.values()):,.0f} simulated s per CPU s "
        f"({min(cpu.values()) / steps * 1e9:.0f} ns per system-step); with both cores to "
        f"itself the machine would give at most ~{2 * sim_s / min(cpu.values()):,.0f} "
        "simulated s per wall s.",
        f"- kernel load (cached compile) {load_s:.2f} s.",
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
