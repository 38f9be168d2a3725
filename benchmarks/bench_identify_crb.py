"""Damping estimate vs the Cramer-Rao bound (acceptance 2): one damped mode in white noise.

    python benchmarks/bench_identify_crb.py [--seeds 400] [--out docs/bench-identify.md]

Signal ``x_n = A exp(-sigma t_n) cos(w_d t_n + phi) + c + e_n`` with white Gaussian noise
``e_n ~ N(0, s**2)``; ``t_n = n / fs`` over a fixed window (the estimator is given the same
window: ``start=0, stop=N``).  The bound is computed independently of fsms's code from the
Fisher information ``F = J'J / s**2`` of the 5 parameters (A, sigma, w_d, phi, c) --
``var(zeta) >= g' F^-1 g`` with ``g = d zeta / d theta``, ``zeta = sigma / hypot(sigma, w_d)``
-- and checked against the closed form derived in docs/identification.md,
``sd(zeta) ~= 4 (s / A) sqrt(sigma**3 / fs) / w_n`` (long record, many cycles).
Goal: the spread of fsms's estimate within 1.5x of the bound.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

from fsms.identify import damping_from_decay  # noqa: E402


def crb_zeta(A, sigma, wd, phi, fs, n, s):
    t = np.arange(n) / fs
    e = np.exp(-sigma * t)
    c, sn = np.cos(wd * t + phi), np.sin(wd * t + phi)
    J = np.column_stack([e * c, -A * t * e * c, -A * t * e * sn, -A * e * sn, np.ones(n)])
    Finv = np.linalg.inv(J.T @ J / s**2)
    r3 = math.hypot(sigma, wd) ** 3
    g = np.array([0, wd * wd / r3, -sigma * wd / r3, 0, 0])
    return math.sqrt(g @ Finv @ g)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    lines = ["## Damping estimate vs the Cramer-Rao bound (single mode, white noise)", "",
             f"`python benchmarks/bench_identify_crb.py --seeds {a.seeds}` — A = 1, f_n = 2 Hz, "
             "fs = 100 Hz, 20 s window (start of the decay known), noise std s. "
             "CRB from the exact Fisher information (5 parameters incl. offset); closed form "
             "4 (s/A) sqrt(sigma^3/fs)/w_n (docs/identification.md).", "",
             "| zeta | s (SNR) | method | mean zeta | spread sd | CRB sd | closed form | "
             "spread / CRB | time / fit |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    ok = True
    fs, T, fn, A, phi = 100.0, 20.0, 2.0, 1.0, 0.3
    n = int(T * fs)
    t = np.arange(n) / fs
    for zeta in (0.018, 0.038):  # the paper: open loop, with control
        wn = 2 * math.pi * fn
        sigma, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
        clean = A * np.exp(-sigma * t) * np.cos(wd * t + phi)
        for s in (0.02, 0.05):
            snr = 10 * math.log10(np.mean(clean**2) / s**2)
            crb = crb_zeta(A, sigma, wd, phi, fs, n, s)
            closed = 4 * (s / A) * math.sqrt(sigma**3 / fs) / wn
            for method in ("nls", "pencil", "hilbert", "logdec"):
                est = []
                t0 = time.perf_counter()
                for seed in range(a.seeds):
                    x = clean + s * np.random.default_rng(seed).standard_normal(n)
                    try:
                        r = damping_from_decay(x, fs, method=method, start=0, stop=n)
                        est.append(r.modes[0].zeta)
                    except ValueError:
                        est.append(np.nan)
                dt = (time.perf_counter() - t0) / a.seeds
                est = np.array(est)
                sd = float(np.nanstd(est, ddof=1))
                ratio = sd / crb
                if method in ("nls", "pencil"):
                    ok &= ratio <= 1.5
                lines.append(f"| {zeta} | {s} ({snr:.0f} dB) | {method} | {np.nanmean(est):.5f} | "
                             f"{sd:.2e} | {crb:.2e} | {closed:.2e} | {ratio:.2f} | "
                             f"{1e3 * dt:.1f} ms |")
    lines += ["", f"Goal: nls and pencil (pencil is refined by the same multi-mode least "
              f"squares) within 1.5x of the bound — **{'met' if ok else 'NOT met'}**. "
              "logdec and Hilbert use only the peaks / the envelope and are less efficient, "
              "as expected; on this fixed window, which runs far into the noise, the Hilbert "
              "envelope is biased (with the automatic decay stop both are within 5 %, "
              "tests/test_identify_decay.py)."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_identify_crb", text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
