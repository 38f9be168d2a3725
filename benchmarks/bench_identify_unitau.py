"""Acceptance 1 of the identification issue on the fsms simulator (unitau rig).

    python benchmarks/bench_identify_unitau.py [--seeds 400] [--T 300] [--jobs 2]
        [--estimator lpm|welch] [--poles 4] [--zeros 8] [--plant virtual|linear]
        [--first-seed 0] [--cache DIR] [--out docs/bench-identify-unitau.md]
        [--section bench_identify_unitau]

Per seed: random V_a (white Gaussian, band-limited to 0.3-60 Hz by an FFT mask, 0.1 V rms:
small; the nonlinearity still shifts f2 by -0.3 predicted sd and nothing else by more than
0.07, bench_identify_amplitude.py), the nonlinear unitau plant with servo and sensor chain
stepped by :class:`fsms.realtime.daq.virtual.VirtualPlant` (RK4 sub-steps of 1/10 kHz, V_a held for
1/fs, gauge voltage read at the end of each period), one record per seed from rest;
independent Gaussian noise on the gauge output at 20 dB SNR (noise std = std(gauge) / 10).
``--plant linear`` replaces the simulator by the exact zero-order-hold discretization of
the linear plant (``scipy.signal.dlsim``; seconds per seed) for calibration studies on
many seeds.

Identification (defaults): the local polynomial method on the whole record (degree 4,
13-line windows) gives the FRF and its noise variance; a discrete fit of 4 poles and a
numerator of degree 8 over z^4 (``fit_tf(..., 4, 8, discrete=True)``: the 2 and 26 Hz
modes plus a causal FIR extension for the 82 / 208 Hz modes and the servo pole) on
0.3-40 Hz; 90 % intervals from the LPM error covariance.  ``--estimator welch`` is the
previous pipeline (Hann segments of ``--seg`` s, jackknife intervals).

Truth: the poles of ``fsms.linear.transfer_function(model, 'Va', 'gauge')`` (2.080 Hz,
zeta 0.0181; 25.11 Hz, zeta 0.0179).  Acceptance: every seed within 0.5 % (frequency) and
10 % (damping) of the truth for both modes; 90 % interval coverage 80-98 % per parameter,
counted over all the study's seeds (400 by default, 8x the issue's 50: a 50-seed count
scatters by +-4.5 points: an exact 90 % interval falls outside 80-98 % in 1 of 70 such
counts, one that covers 88 % in 1 of 30; the table shows each block of 50 too).

Simulated records are cached in ``--cache`` (npz per seed) so fits can be redone cheaply.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

import fsms  # noqa: E402
from fsms.identify import estimate_frf, fit_tf  # noqa: E402

BLOCK = 50  # seeds per block in the coverage breakdown
NAMES = ["f1 [Hz]", "zeta1", "f2 [Hz]", "zeta2"]
F_LO, F_HI, VA_RMS = 0.3, 60.0, 0.1
FIT = {"n_poles": 4, "n_zeros": 8, "fmin_hz": 0.3, "fmax_hz": 40.0, "discrete": True}
LPM = {"lpm_order": 4, "lpm_half_width": 6}

_PLANT = {}


def truth() -> np.ndarray:
    m = fsms.build_model(fsms.load_params("unitau"))
    modes = fsms.linear.transfer_function(m, "Va", "gauge").modes()
    return np.array([modes[0]["f_hz"], modes[0]["zeta"], modes[1]["f_hz"], modes[1]["zeta"]])


def excitation(seed: int, n: int, fs: float, va_rms: float = VA_RMS) -> np.ndarray:
    """Band-limited (F_LO-F_HI Hz) Gaussian V_a, ``va_rms`` V rms."""
    rng = np.random.default_rng([seed, 0])
    U = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / fs)
    U[(f < F_LO) | (f > F_HI)] = 0.0
    u = np.fft.irfft(U, n)
    return u * (va_rms / np.std(u))


def simulate(seed: int, fs: float, T: float, substep_hz: float = 10000.0,
             va_rms: float = VA_RMS):
    """(V_a, noise-free gauge voltage, wall-clock s) of one record from rest."""
    from fsms.realtime.daq.virtual import VirtualPlant

    key = substep_hz
    if key not in _PLANT:
        rig = fsms.load_params("unitau")
        _PLANT[key] = VirtualPlant(rig, fsms.build_model(rig), substep_hz=substep_hz)
    vp = _PLANT[key]
    vp.reset()
    n = int(round(T * fs))
    va = excitation(seed, n, fs, va_rms)
    y = np.zeros(n)
    t0 = time.perf_counter()
    for k in range(n):
        y[k] = vp.step(1.0 / fs, va[k])["gauge"]
    return va, y, time.perf_counter() - t0


def simulate_linear(seed: int, fs: float, T: float, va_rms: float = VA_RMS):
    """(V_a, gauge, wall s): exact ZOH discretization of the linear plant, from rest."""
    import scipy.linalg as sl
    import scipy.signal as sg

    m = fsms.build_model(fsms.load_params("unitau"))
    sys_ = fsms.linear.plant(m)
    i, o = fsms.linear.PLANT_INPUTS.index("Va"), fsms.linear.PLANT_OUTPUTS.index("gauge")
    A, B, C = sys_.A, sys_.B[:, [i]], sys_.C[[o], :]
    n = A.shape[0]
    M = sl.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) / fs)
    Ad, Bd = M[:n, :n], M[:n, n:]
    va = excitation(seed, int(round(T * fs)), fs, va_rms)
    t0 = time.perf_counter()
    # the gauge is read at the end of each hold period: y[k] = C x(k+1)
    y = sg.dlsim(sg.StateSpace(Ad, Bd, C @ Ad, C @ Bd, dt=1 / fs), va)[1][:, 0]
    return va, y, time.perf_counter() - t0


def record(seed: int, fs: float, T: float, cache: Path | None, plant: str = "virtual",
           va_rms: float = VA_RMS):
    """Cached :func:`simulate`; returns (va, gauge, sim wall s, cached?)."""
    if plant == "linear":
        return (*simulate_linear(seed, fs, T, va_rms), False)
    amp = "" if va_rms == 0.1 else f"_A{va_rms:g}"  # 0.1 V: the cache's original name
    path = None if cache is None else cache / f"unitau_s{seed}_fs{fs:g}_T{T:g}{amp}.npz"
    if path is not None and path.exists():
        d = np.load(path)
        return d["va"], d["y"], float(d["wall"]), True
    va, y, wall = simulate(seed, fs, T, va_rms=va_rms)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, va=va, y=y, wall=wall)
    return va, y, wall, False


def noisy_frf(seed: int, va, y, fs: float, seg: float | None = None, *,
              estimator: str = "lpm", fit: dict | None = None):
    """The FRF of one record after adding the seed's 20 dB output noise."""
    fit_kw = FIT if fit is None else fit
    rng = np.random.default_rng([seed, 1])
    y = y - y.mean()
    y = y + rng.standard_normal(y.size) * np.std(y) / 10  # 20 dB SNR
    if estimator == "lpm":
        # the LPM windows reach 6 lines past the fitted band: estimate a little wider
        return estimate_frf(va, y, fs, estimator="LPM", fmin_hz=0.8 * fit_kw["fmin_hz"],
                            fmax_hz=fit_kw["fmax_hz"] + 1.0, **LPM)
    return estimate_frf(va, y, fs, nperseg=int((seg or 15.0) * fs))


def identify(seed: int, va, y, fs: float, seg: float | None = None, *,
             estimator: str = "lpm", fit: dict | None = None):
    """(estimates, sds, 90 % intervals) of [f1, zeta1, f2, zeta2] from one noisy record.

    The two lowest-frequency modes of the fit are taken: no use of the truth.
    """
    fit_kw = dict(FIT if fit is None else fit)
    res = fit_tf(noisy_frf(seed, va, y, fs, seg, estimator=estimator, fit=fit_kw), **fit_kw)
    if len(res.modes) < 2:
        nan = [np.nan] * 4
        return nan, nan, [(np.nan, np.nan)] * 4
    m1, m2 = res.modes[:2]
    est = [m1.f_hz, m1.zeta, m2.f_hz, m2.zeta]
    ci = [m1.f_ci, m1.zeta_ci, m2.f_ci, m2.zeta_ci]
    sd = [m1.omega_std / 2 / np.pi, m1.zeta_std, m2.omega_std / 2 / np.pi, m2.zeta_std]
    return est, sd, ci


def _job(args):
    seed, fs, T, seg, cache, plant, estimator, fit, va_rms = args
    va, y, wall, cached = record(seed, fs, T, cache, plant, va_rms)
    est, sd, ci = identify(seed, va, y, fs, seg, estimator=estimator, fit=fit)
    return seed, est, sd, ci, wall, cached


def study(seeds, fs: float, T: float, seg: float, jobs: int = 1, cache: Path | None = None,
          plant: str = "virtual", estimator: str = "lpm", fit: dict | None = None,
          va_rms: float = VA_RMS):
    tv = truth()
    tasks = [(s, fs, T, seg, cache, plant, estimator, fit, va_rms) for s in seeds]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            res = list(ex.map(_job, tasks))
    else:
        res = [_job(t) for t in tasks]
    E = np.array([r[1] for r in res])
    S = np.array([r[2] for r in res])
    C = np.array([[lo <= t <= hi for (lo, hi), t in zip(r[3], tv)] for r in res])
    walls = np.array([r[4] for r in res])
    return tv, E, S, C, walls, any(r[5] for r in res)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=400)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--fs", type=float, default=500.0)
    ap.add_argument("--T", type=float, default=300.0, help="record length per seed, s")
    ap.add_argument("--estimator", choices=("lpm", "welch"), default="lpm")
    ap.add_argument("--seg", type=float, default=15.0, help="Welch segment length, s")
    ap.add_argument("--poles", type=int, default=FIT["n_poles"])
    ap.add_argument("--zeros", type=int, default=FIT["n_zeros"])
    ap.add_argument("--fmax", type=float, default=FIT["fmax_hz"])
    ap.add_argument("--plant", choices=("virtual", "linear"), default="virtual")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default="", help="directory for simulated records (npz)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify-unitau.md"))
    ap.add_argument("--section", default="bench_identify_unitau",
                    help="marker name of the section written in --out")
    a = ap.parse_args(argv)
    cache = Path(a.cache) if a.cache else None
    fit = dict(FIT, n_poles=a.poles, n_zeros=a.zeros, fmax_hz=a.fmax)
    seeds = range(a.first_seed, a.first_seed + a.seeds)
    t0 = time.perf_counter()
    tv, E, S, C, walls, cached = study(seeds, a.fs, a.T, a.seg, a.jobs, cache, a.plant,
                                       a.estimator, fit)
    total = time.perf_counter() - t0
    rel = (E - tv) / tv
    # coverage of each block of BLOCK consecutive seeds, to show its sampling scatter
    blocks = [slice(i, i + BLOCK) for i in range(0, len(seeds) - BLOCK + 1, BLOCK)]
    opts = (f" --estimator {a.estimator}" + (f" --seg {a.seg:g}" if a.estimator == "welch"
                                              else "")
            + (f" --poles {a.poles} --zeros {a.zeros}" if (a.poles, a.zeros) != (4, 8) else "")
            + (f" --fmax {a.fmax:g}" if a.fmax != FIT["fmax_hz"] else "")
            + (f" --plant {a.plant}" if a.plant != "virtual" else "")
            + (f" --first-seed {a.first_seed}" if a.first_seed else "")
            + (f" --section {a.section}" if a.section != "bench_identify_unitau" else ""))
    cmd = (f"python benchmarks/bench_identify_unitau.py --seeds {a.seeds} --T {a.T:g} "
           f"--fs {a.fs:g}{opts}")
    plant = ("VirtualPlant (nonlinear plant, servo, sensor chain, RK4 at 10 kHz)"
             if a.plant == "virtual" else "exact ZOH discretization of the linear plant")
    e = a.zeros - a.poles
    model = (f"discrete fit of {a.poles} poles, numerator degree {a.zeros}"
             + (f" over z^{e} (FIR extension)" if e > 0 else ""))
    frf = ("LPM FRF (degree 4, 13-line windows) of the whole record, intervals from the LPM "
           "error covariance" if a.estimator == "lpm" else
           f"Welch {a.seg:g} s Hann segments, jackknife intervals")
    title = ("Acceptance 1 on the simulator" if a.plant == "virtual" else
             "Calibration check on the linear plant")
    lines = [f"## {title}: unitau, 20 dB SNR, {a.seeds} seeds"
             + (f" ({seeds.start}-{seeds.stop - 1})" if a.first_seed else ""), "",
             f"`{cmd}` — {plant}, random V_a {F_LO:g}-{F_HI:g} Hz at {VA_RMS:g} V rms, "
             f"fs = {a.fs:g} Hz, T = {a.T:g} s per seed (seeds {seeds.start}-"
             f"{seeds.stop - 1}), {frf}; {model} on {fit['fmin_hz']:g}-{fit['fmax_hz']:g} Hz; "
             f"90 % intervals. Truth (poles of the Va->gauge TF): f = {tv[0]:.4f} / "
             f"{tv[2]:.4f} Hz, zeta = {tv[1]:.4f} / {tv[3]:.4f}. Relative numbers are "
             "(estimate - truth) / truth; z = (estimate - truth) / predicted sd.", "",
             f"Simulation: {walls.mean():.1f} s wall per seed ({a.T / walls.mean():.1f}x real "
             f"time{', from cache' if cached else ''}); whole study {total:.0f} s with "
             f"{a.jobs} process(es).", "",
             "| parameter | bias (rel.) | spread (rel.) | median predicted sd (rel.) | "
             "sd of z | max abs error (rel.) | worst seed | 90 % CI coverage |"
             + (f" per block of {BLOCK} seeds |" if len(blocks) > 1 else ""),
             "|---|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if len(blocks) > 1 else "")]
    ok = True
    z = (E - tv) / S
    for k, n in enumerate(NAMES):
        cov = C[:, k].mean()
        w = int(np.nanargmax(np.abs(rel[:, k])))
        per = " / ".join(f"{100 * C[b, k].mean():.0f}" for b in blocks)
        lines.append(f"| {n} | {np.nanmean(rel[:, k]):+.2e} | {np.nanstd(rel[:, k], ddof=1):.2e} "
                     f"| {np.nanmedian(S[:, k]) / tv[k]:.2e} | {np.nanstd(z[:, k], ddof=1):.2f} "
                     f"| {np.nanmax(np.abs(rel[:, k])):.2e} | {seeds[w]} | {100 * cov:.0f} % |"
                     + (f" {per} % |" if len(blocks) > 1 else ""))
        ok &= bool(0.80 <= cov <= 0.98)
    acc = bool(np.all(np.abs(rel[:, [0, 2]]) < 0.005) and np.all(np.abs(rel[:, [1, 3]]) < 0.10))
    ok &= acc
    lines += ["", f"All seeds: frequencies within 0.5 % and damping within 10 %: "
              f"**{'yes' if acc else 'NO'}**; coverage in 80-98 % for every parameter: "
              f"**{'yes' if all(0.8 <= c <= 0.98 for c in C.mean(0)) else 'NO'}**"
              + (f" (pooled over {len(seeds)} seeds); in every block of {BLOCK}: **"
                 + ("yes" if all(0.8 <= C[b, k].mean() <= 0.98 for b in blocks
                                 for k in range(4)) else "NO") + "**"
                 if len(blocks) > 1 else "") + ".", ""]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, a.section, text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
