"""How large may the excitation of acceptance 1 be before the simulator's nonlinearity shows?

    python benchmarks/bench_identify_amplitude.py [--seeds 12] [--first-seed 900]
        [--amplitudes 0.3 0.1 0.03 0.01] [--cache DIR] [--out docs/bench-identify-unitau.md]

The truth of acceptance 1 is the small-signal (linearized) model; the simulator integrates
the nonlinear equations of motion, so a record at V_a rms ``A`` is identified as the plant's
best linear approximation at that level, which departs from the small-signal model by terms
of order ``A**2``.  This study measures that departure in the unit that matters for interval
coverage, the estimate's own predicted standard deviation: per seed, the same input and the
same output noise go once through the simulator (:func:`bench_identify_unitau.simulate`) and
once through the exact linear discretization (:func:`simulate_linear`), both are identified
identically, and ``d = (estimate_sim - estimate_lin) / sd`` is the shift the nonlinearity
causes (the noise cancels in the pair).  Seeds 900 and up are not those of the acceptance
study.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_identify_unitau as U  # noqa: E402
from _report import write_section  # noqa: E402

FS, T = 500.0, 300.0


def _job(args):
    seed, amp, cache = args
    va, ys, _, _ = U.record(seed, FS, T, cache, "virtual", amp)
    _, yl, _ = U.simulate_linear(seed, FS, T, amp)
    dep = float(np.linalg.norm(ys - yl) / np.linalg.norm(yl))
    es, _, _ = U.identify(seed, va, ys, FS)
    el, sl, _ = U.identify(seed, va, yl, FS)
    return amp, seed, dep, (np.array(es) - np.array(el)) / np.array(sl)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=900)
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[0.3, 0.1, 0.03, 0.01])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default="")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify-unitau.md"))
    a = ap.parse_args(argv)
    cache = Path(a.cache) if a.cache else None
    seeds = range(a.first_seed, a.first_seed + a.seeds)
    tasks = [(s, amp, cache) for amp in a.amplitudes for s in seeds]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as ex:
        res = list(ex.map(_job, tasks))
    total = time.perf_counter() - t0
    lines = ["## Excitation level: the simulator against its linearization", "",
             f"`python benchmarks/bench_identify_amplitude.py --seeds {a.seeds}` — seeds "
             f"{seeds.start}-{seeds.stop - 1}, each record identified twice with the same "
             "input and noise (simulator, exact linear plant), the acceptance-1 pipeline "
             f"(T = {T:g} s, fs = {FS:g} Hz, 20 dB); d = (sim - lin) / predicted sd. "
             f"{total:.0f} s with {a.jobs} processes.", "",
             "| V_a rms [V] | output departure rms(y_sim - y_lin) / rms(y_lin) | "
             + " | ".join(f"d {n}: mean (sd)" for n in U.NAMES) + " |",
             "|---:|---:|" + "---:|" * len(U.NAMES)]
    for amp in a.amplitudes:
        rows = [r for r in res if r[0] == amp]
        dep = np.median([r[2] for r in rows])
        D = np.array([r[3] for r in rows])
        lines.append(f"| {amp:g} | {dep:.1e} | " + " | ".join(
            f"{D[:, k].mean():+.3f} ({D[:, k].std(ddof=1):.3f})" for k in range(D.shape[1]))
            + " |")
    lines += ["", "A shift |d| of 0.1 lowers a 90 % interval's coverage by 0.2 % "
              "(1.645 sd half-width); 0.5 lowers it by 4 %, 1 by 16 %."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_identify_amplitude", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
