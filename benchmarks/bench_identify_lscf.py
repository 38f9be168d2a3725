"""Identified modes, fsms vs sdypy-EMA's LSCF on the same synthetic FRFs (acceptance 5).

    python benchmarks/bench_identify_lscf.py [--seeds 20] [--set unitau|analytic]
        [--cache DIR] [--out docs/bench-identify.md]

``--set unitau`` (default): the acceptance-1 records of bench_identify_unitau.py (the fsms
simulator's unitau rig through VirtualPlant, random V_a, 20 dB SNR on the gauge, 300 s at
500 Hz, seeds 0..), each record's FRF estimated two ways — Welch H1 with 15 s Hann segments
(20 averages, the FRF LSCF is made for) and the LPM of the whole record (raw, unaveraged
lines at 1/300 Hz) — and both FRFs going to

* fsms: ``fit_tf(frf, 4, 8, discrete=True, fmin_hz=0.3, fmax_hz=40)`` (the acceptance-1 fit);
* sdypy-EMA: LSCF as below on the same FRF lines, pole orders up to 20.

``--set analytic``: the two-mode system of
bench_identify_coverage.py (2 Hz and 26 Hz, zeta = 0.018 each), white-noise input held
between samples, ``scipy.signal.lsim``, 20 dB output noise, fs = 500 Hz, 600 s per seed,
Welch H1 with 50 s Hann segments.  The same FRF (lines up to 60 Hz, fit band 0.3-40 Hz) goes
to

* fsms: ``fit_tf(frf, 4, 4, discrete=True, fmin_hz=0.3, fmax_hz=40)`` (Levy, SK, ML with the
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


def lscf(frf, targets=(2.0, 26.0), fmax: float = 60.0):
    import sdypy.EMA as EMA

    s = (frf.f <= fmax) & np.all(np.isfinite(frf.H), axis=0)  # LPM: no lines where U = 0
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


def analytic_set(seeds: int):
    """({'': FRF}, fsms fit kwargs) per seed of the analytic two-mode system, Welch H1."""
    num, den = system()
    fs, T = 500.0, 600.0
    t = np.arange(int(T * fs)) / fs
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal(t.size)
        y = sg.lsim((num, den), u, t, interp=False)[1]
        y = y + rng.standard_normal(t.size) * np.std(y) / 10
        yield {"": estimate_frf(u, y, fs, nperseg=int(50 * fs))}, dict(
            n_poles=4, n_zeros=4, fmin_hz=0.3, fmax_hz=40, discrete=True)


def unitau_set(seeds: int, cache: Path | None):
    """Welch and LPM FRFs of the acceptance-1 unitau records (bench_identify_unitau.py)."""
    import bench_identify_unitau as bu

    for seed in range(seeds):
        va, y, _, _ = bu.record(seed, 500.0, 300.0, cache)
        yield {"Welch": bu.noisy_frf(seed, va, y, 500.0, 15.0, estimator="welch"),
               "LPM": bu.noisy_frf(seed, va, y, 500.0)}, dict(bu.FIT)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--set", choices=("unitau", "analytic"), default="unitau")
    ap.add_argument("--cache", default="", help="unitau records cache (bench_identify_unitau)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    if a.set == "unitau":
        import bench_identify_unitau as bu

        truth, names = bu.truth(), bu.NAMES
        frfs = unitau_set(a.seeds, Path(a.cache) if a.cache else None)
    else:
        truth, names, frfs = TRUTH, NAMES, analytic_set(a.seeds)
    R, tm = {}, {}
    for frfs_seed, kw in frfs:  # {tag: FRF} per seed
        for tag, frf in frfs_seed.items():
            sfx = f", {tag}" if tag else ""
            t0 = time.perf_counter()
            fit = fit_tf(frf, **kw)
            tm.setdefault(f"fsms fit_tf (ML){sfx}", []).append(time.perf_counter() - t0)
            m1, m2 = fit.modes[:2]
            R.setdefault(f"fsms fit_tf (ML){sfx}", []).append([m1.f_hz, m1.zeta, m2.f_hz,
                                                                 m2.zeta])
            t0 = time.perf_counter()
            try:
                est = lscf(frf, targets=(truth[0], truth[2]))
            except np.linalg.LinAlgError:  # singular normal equations: no poles at all
                est = [np.nan] * 4
            tm.setdefault(f"sdypy-EMA LSCF{sfx}", []).append(time.perf_counter() - t0)
            R.setdefault(f"sdypy-EMA LSCF{sfx}", []).append(est)
    if a.set == "unitau":
        what = ("the acceptance-1 unitau records (fsms simulator, VirtualPlant, 20 dB SNR on "
                "the gauge, 300 s), Welch (15 s Hann) and LPM FRFs of each")
        why = ("On the Welch FRF LSCF finds both modes, with the window's leakage in its "
               "2 Hz numbers (fsms models the leakage). On the LPM lines it finds both too, "
               "but its unweighted least squares, with each line as noisy as one DFT, leave "
               "zeta biased low by percents and f2 off by ~15 of fsms's standard deviations; "
               "fsms weights each line by its LPM noise variance and fits through the LPM's "
               "kernel. (The session-3 run found no LSCF pole near 2 Hz on the LPM lines; the "
               "LPM has since dropped unexcited lines and floored its noise variance, the "
               "likely cause, not isolated.)")
    else:
        what = "analytic 2-mode system (2 / 26 Hz, zeta 0.018), 20 dB output noise, Welch H1"
        why = ("LSCF fits the Welch FRF as it is, so the window's leakage (which widens the "
               "2 Hz peak, 0.072 Hz wide, seen with 0.02 Hz lines) goes into its damping; "
               "fsms fits the window-smoothed model (docs/identification.md).")
    lines = [f"## Modal parameters: fsms vs sdypy-EMA LSCF on the same FRFs ({a.set})", "",
             f"`python benchmarks/bench_identify_lscf.py --seeds {a.seeds} --set {a.set}` — "
             f"{what}; see the script's docstring. Relative errors (estimate - truth) / "
             "truth.", "",
             "| method | parameter | bias | spread | worst | median time / fit |",
             "|---|---|---:|---:|---:|---:|"]
    for k, rows in R.items():
        rel = (np.array(rows) - truth) / truth
        for j, n in enumerate(names):
            r = rel[:, j]
            lines.append(f"| {k} | {n} | {np.nanmean(r):+.2e} | {np.nanstd(r, ddof=1):.2e} "
                         f"| {np.nanmax(np.abs(r)):.2e} | {1e3 * np.median(tm[k]):.0f} ms |"
                         + ("" if np.isfinite(r).all() else
                            f" ({int(np.sum(~np.isfinite(r)))} seeds: no poles)"))
    lines += ["", f"{why} fsms is slower per fit (ML iterations, interval computation); LSCF "
              "gives no intervals."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, f"bench_identify_lscf{'_unitau' if a.set == 'unitau' else ''}", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
