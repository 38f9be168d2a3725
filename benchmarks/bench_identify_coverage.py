"""Interval calibration study (acceptance 1's statistics machinery, analytic 2-mode system).

    python benchmarks/bench_identify_coverage.py [--seeds 50] [--out docs/bench-identify.md]

Truth: ``G(s) = w1^2 / (s^2 + 2 z1 w1 s + w1^2) + 0.3 w2^2 / (s^2 + 2 z2 w2 s + w2^2)``,
f1 = 2 Hz, f2 = 26 Hz, z1 = z2 = 0.018 (the paper's modes and open-loop damping).  Each
seed: white-noise input, ``scipy.signal.lsim`` of the continuous model, output noise at
20 dB SNR (noise std = std(y) / 10), Welch H1 (50 s Hann segments, half overlap), fit of
4 poles / 2 zeros on 0.3-40 Hz, 90 % intervals from the delete-a-group jackknife over 8
groups of segments (Student t, 7 dof).

Two set-ups:

* ``zoh``: input held between samples (``lsim(..., interp=False)``), fitted in discrete time
  (``fit_tf(..., discrete=True)``, numerator degree 4): the model class contains the truth
  exactly (poles ``exp(p T)``), so the study isolates the estimator's statistics;
* ``foh``: ``lsim``'s default linear interpolation of the input, fitted in continuous time;
  the sampled system then differs from G(jw) by a smooth ~sinc^2(wT/2) factor and aliasing
  (a model error of ~1e-5 in f2), as with real data;
* ``lpm``: the ``zoh`` data through the local polynomial method (whole record, degree 4,
  13-line windows) instead of Welch, discrete fit, intervals from the LPM error covariance
  (normal quantiles).

Reported per parameter: bias, spread, median predicted sd, max |error| (relative) and the
coverage of the 90 % intervals over the seeds (goal: 80-98 %).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.signal as sg

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

from fsms.identify import estimate_frf, fit_tf  # noqa: E402

F1, F2, Z1, Z2 = 2.0, 26.0, 0.018, 0.018
TRUTH = np.array([F1, Z1, F2, Z2])
FIT_KW = {}
NAMES = ["f1 [Hz]", "zeta1", "f2 [Hz]", "zeta2"]


def system():
    w1, w2 = 2 * np.pi * F1, 2 * np.pi * F2
    num = np.polyadd(np.polymul([w1**2], [1, 2 * Z2 * w2, w2**2]),
                     np.polymul([0.3 * w2**2], [1, 2 * Z1 * w1, w1**2]))
    den = np.polymul([1, 2 * Z1 * w1, w1**2], [1, 2 * Z2 * w2, w2**2])
    return num, den


def one(seed: int, setup: str, fs: float, T: float, cov: str = "auto"):
    num, den = system()
    t = np.arange(int(T * fs)) / fs
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(t.size)
    y = sg.lsim((num, den), u, t, interp=(setup == "foh"))[1]
    y = y + rng.standard_normal(t.size) * np.std(y) / 10
    if setup == "lpm":
        frf = estimate_frf(u, y, fs, estimator="LPM", fmin_hz=0.2, fmax_hz=41)
    else:
        frf = estimate_frf(u, y, fs, nperseg=int(50 * fs))
    if setup in ("zoh", "lpm"):
        fit = fit_tf(frf, 4, 4, fmin_hz=0.3, fmax_hz=40, discrete=True, covariance=cov, **FIT_KW)
    else:
        fit = fit_tf(frf, 4, 2, fmin_hz=0.3, fmax_hz=40, covariance=cov)
    m1, m2 = fit.modes[:2]
    est = [m1.f_hz, m1.zeta, m2.f_hz, m2.zeta]
    sd = [m1.omega_std / 2 / np.pi, m1.zeta_std, m2.omega_std / 2 / np.pi, m2.zeta_std]
    ci = [m1.f_ci, m1.zeta_ci, m2.f_ci, m2.zeta_ci]
    return est, sd, ci


def study(setup: str, seeds: int, fs: float, T: float, cov: str = "auto"):
    E, S, C = [], [], []
    for seed in range(seeds):
        e, s, c = one(seed, setup, fs, T, cov)
        E.append(e)
        S.append(s)
        C.append([lo <= tv <= hi for (lo, hi), tv in zip(c, TRUTH)])
    return np.array(E), np.array(S), np.array(C)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--fs", type=float, default=500.0)
    ap.add_argument("--T", type=float, default=600.0)
    ap.add_argument("--setups", default="zoh,foh")
    ap.add_argument("--covariance", default="auto", help="auto (jackknife) | sandwich")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    lines = ["## Interval calibration: 2-mode system, 20 dB SNR, "
             f"{a.seeds} seeds",
             "", f"`python benchmarks/bench_identify_coverage.py --seeds {a.seeds}` — fs = "
             f"{a.fs:g} Hz, T = {a.T:g} s per seed, Welch 50 s segments; truth f = 2 / 26 Hz, "
             "zeta = 0.018 / 0.018. Relative numbers are (estimate - truth) / truth.", ""]
    ok = True
    for setup in a.setups.split(","):
        t0 = time.perf_counter()
        E, S, C = study(setup, a.seeds, a.fs, a.T, a.covariance)
        dt = time.perf_counter() - t0
        rel = (E - TRUTH) / TRUTH
        kind = {"zoh": "discrete fit, exact model class", "foh": "continuous fit",
                "lpm": "LPM FRF, discrete fit, exact model class"}[setup]
        lines += [f"**{setup}** ({kind}; {dt:.0f} s):", "",
                  "| parameter | bias (rel.) | spread (rel.) | median predicted sd (rel.) | "
                  "max abs error (rel.) | 90 % CI coverage |",
                  "|---|---:|---:|---:|---:|---:|"]
        for k, n in enumerate(NAMES):
            cov = C[:, k].mean()
            lines.append(f"| {n} | {rel[:, k].mean():+.2e} | {rel[:, k].std(ddof=1):.2e} | "
                         f"{np.median(S[:, k]) / TRUTH[k]:.2e} | {np.abs(rel[:, k]).max():.2e} | "
                         f"{100 * cov:.0f} % |")
            if setup in ("zoh", "lpm"):
                ok &= 0.80 <= cov <= 0.98
        acc = np.all(np.abs(rel[:, [0, 2]]) < 0.005) and np.all(np.abs(rel[:, [1, 3]]) < 0.10)
        lines += ["", f"All seeds: frequencies within 0.5 % and damping within 10 %: "
                  f"**{'yes' if acc else 'NO'}**.", ""]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_identify_coverage", text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
