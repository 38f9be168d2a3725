"""Identified modes, fsms vs sdypy-EMA's LSCF on the same synthetic FRFs (acceptance 5).

    python benchmarks/bench_identify_lscf.py [--seeds 20] [--out docs/bench-identify.md]

Synthetic set (analytic, not yet the fsms simulator): the two-mode system of
bench_identify_coverage.py (2 Hz and 26 Hz, zeta = 0.018 each), white-noise input held
between samples, ``scipy.signal.lsim``, 20 dB output noise, fs = 500 Hz, 600 s per seed,
Welch H1 with 50 s Hann segments.  The same FRF (lines up to 60 Hz, fit band 0.3-40 Hz) goes
to

* fsms: ``fit_tf(frf, 4, 4, discrete=True, fmin=0.3, fmax=40)`` (Levy, SK, ML with the
  leakage kernel and variance weights);
* sdypy-EMA: ``Model(frf=H, freq=f, lower=0.3, upper=40, pol_order_high=20,
  frf_form='receptance').get_poles('lscf')``, then at the highest order the pole nearest
  each expected frequency with 0 < zeta < 0.2 (its automatic ``select_closest_poles`` found
  no pole stable to its default 0.1 % / 5 % criteria on these noisy FRFs).

Reported: bias, spread and worst error of f and zeta (relative to the truth) and time per fit.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.signal as sg

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402
from bench_identify_coverage import NAMES, TRUTH, system  # noqa: E402

from fsms.identify import estimate_frf, fit_tf  # noqa: E402


def lscf(frf, targets=(2.0, 26.0)):
    import sdypy.EMA as EMA

    s = frf.f <= 60
    m = EMA.Model(frf=frf.H[:, s], freq=frf.f[s], lower=0.3, upper=40, pol_order_high=20,
                  frf_form="receptance")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m.get_poles(method="lscf", show_progress=False)
    f, z = np.abs(m.pole_freq[-1]), np.abs(m.pole_xi[-1])
    out = []
    for ft in targets:
        ok = (z > 0) & (z < 0.2)
        k = np.argmin(np.where(ok, np.abs(f - ft), np.inf))
        out += [f[k], z[k]]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    num, den = system()
    fs, T = 500.0, 600.0
    t = np.arange(int(T * fs)) / fs
    R = {"fsms fit_tf (ML)": [], "sdypy-EMA LSCF": []}
    tm = {k: [] for k in R}
    for seed in range(a.seeds):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal(t.size)
        y = sg.lsim((num, den), u, t, interp=False)[1]
        y = y + rng.standard_normal(t.size) * np.std(y) / 10
        frf = estimate_frf(u, y, fs, nperseg=int(50 * fs))
        t0 = time.perf_counter()
        fit = fit_tf(frf, 4, 4, fmin=0.3, fmax=40, discrete=True)
        tm["fsms fit_tf (ML)"].append(time.perf_counter() - t0)
        m1, m2 = fit.modes[:2]
        R["fsms fit_tf (ML)"].append([m1.f_hz, m1.zeta, m2.f_hz, m2.zeta])
        t0 = time.perf_counter()
        R["sdypy-EMA LSCF"].append(lscf(frf))
        tm["sdypy-EMA LSCF"].append(time.perf_counter() - t0)
    lines = ["## Modal parameters: fsms vs sdypy-EMA LSCF on the same FRFs", "",
             f"`python benchmarks/bench_identify_lscf.py --seeds {a.seeds}` — analytic "
             "2-mode system (2 / 26 Hz, zeta 0.018), 20 dB output noise, Welch H1; see the "
             "script's docstring. Relative errors (estimate - truth) / truth.", "",
             "| method | parameter | bias | spread | worst | median time / fit |",
             "|---|---|---:|---:|---:|---:|"]
    for k, rows in R.items():
        rel = (np.array(rows) - TRUTH) / TRUTH
        for j, n in enumerate(NAMES):
            lines.append(f"| {k} | {n} | {rel[:, j].mean():+.2e} | {rel[:, j].std(ddof=1):.2e} "
                         f"| {np.abs(rel[:, j]).max():.2e} | "
                         f"{1e3 * np.median(tm[k]):.0f} ms |")
    rz = {k: np.abs(np.mean((np.array(v) - TRUTH) / TRUTH, axis=0)) for k, v in R.items()}
    lines += ["", f"Largest damping bias: fsms {100 * max(rz['fsms fit_tf (ML)'][[1, 3]]):.2f} %, "
              f"LSCF {100 * max(rz['sdypy-EMA LSCF'][[1, 3]]):.2f} % — LSCF fits the Welch FRF "
              "as it is, so the window's leakage (which widens the 2 Hz peak, 0.072 Hz wide, "
              "seen with 0.02 Hz lines) goes into its damping; fsms fits the window-smoothed "
              "model (docs/identification.md). fsms is slower per fit (leakage kernel, ML "
              "iterations, jackknife intervals); LSCF gives no intervals."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_identify_lscf", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
