"""Acceptance 1 of the identification issue on the fsms simulator (unitau rig).

    python benchmarks/bench_identify_unitau.py [--seeds 50] [--T 150] [--jobs 2]
        [--out docs/bench-identify-unitau.md]

Per seed: random V_a (white Gaussian, band-limited to 0.3-60 Hz by an FFT mask, 0.1 V rms:
small, linear regime), the nonlinear unitau plant with servo and sensor chain stepped by
:class:`fsms.realtime.daq.virtual.VirtualPlant` (RK4 sub-steps of 1/10 kHz, V_a held for
1/fs, gauge voltage read at the end of each period), one record per seed from rest;
independent Gaussian noise on the gauge output at 20 dB SNR (noise std = std(gauge) / 10).
Identification exactly as in ``bench_identify_coverage.py``'s ``zoh`` set-up (the sampled
record sees V_a through a zero-order hold, which maps poles to exp(p T) and does not move
them): Welch H1 with Hann segments, half overlap, discrete fit of 4 poles / 4 zeros on
0.3-40 Hz, 90 % intervals from the delete-a-group jackknife.

Truth: the poles of ``fsms.linear.transfer_function(model, 'Va', 'gauge')`` (2.080 Hz,
zeta 0.0181; 25.11 Hz, zeta 0.0179).  Acceptance: every seed within 0.5 % (frequency) and
10 % (damping) of the truth for both modes; 90 % interval coverage 80-98 % per parameter.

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

NAMES = ["f1 [Hz]", "zeta1", "f2 [Hz]", "zeta2"]
F_LO, F_HI, VA_RMS = 0.3, 60.0, 0.1
FIT = {"n_poles": 4, "n_zeros": 4, "fmin": 0.3, "fmax": 40.0, "discrete": True}

_PLANT = {}


def truth() -> np.ndarray:
    m = fsms.build_model(fsms.load_params("unitau"))
    modes = fsms.linear.transfer_function(m, "Va", "gauge").modes()
    return np.array([modes[0]["f_hz"], modes[0]["zeta"], modes[1]["f_hz"], modes[1]["zeta"]])


def excitation(seed: int, n: int, fs: float) -> np.ndarray:
    """Band-limited (F_LO-F_HI Hz) Gaussian V_a, VA_RMS V rms."""
    rng = np.random.default_rng([seed, 0])
    U = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / fs)
    U[(f < F_LO) | (f > F_HI)] = 0.0
    u = np.fft.irfft(U, n)
    return u * (VA_RMS / np.std(u))


def simulate(seed: int, fs: float, T: float, substep_hz: float = 10000.0):
    """(V_a, noise-free gauge voltage, wall-clock s) of one record from rest."""
    from fsms.realtime.daq.virtual import VirtualPlant

    key = substep_hz
    if key not in _PLANT:
        rig = fsms.load_params("unitau")
        _PLANT[key] = VirtualPlant(rig, fsms.build_model(rig), substep_hz=substep_hz)
    vp = _PLANT[key]
    vp.reset()
    n = int(round(T * fs))
    va = excitation(seed, n, fs)
    y = np.zeros(n)
    t0 = time.perf_counter()
    for k in range(n):
        y[k] = vp.step(1.0 / fs, va[k])["gauge"]
    return va, y, time.perf_counter() - t0


def record(seed: int, fs: float, T: float, cache: Path | None):
    """Cached :func:`simulate`; returns (va, gauge, sim wall s, cached?)."""
    path = None if cache is None else cache / f"unitau_s{seed}_fs{fs:g}_T{T:g}.npz"
    if path is not None and path.exists():
        d = np.load(path)
        return d["va"], d["y"], float(d["wall"]), True
    va, y, wall = simulate(seed, fs, T)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, va=va, y=y, wall=wall)
    return va, y, wall, False


def identify(seed: int, va, y, fs: float, seg: float):
    rng = np.random.default_rng([seed, 1])
    y = y - y.mean()
    y = y + rng.standard_normal(y.size) * np.std(y) / 10  # 20 dB SNR
    frf = estimate_frf(va, y, fs, nperseg=int(seg * fs))
    fit = fit_tf(frf, **FIT)
    m1, m2 = fit.modes[:2]
    est = [m1.f_hz, m1.zeta, m2.f_hz, m2.zeta]
    ci = [m1.f_ci, m1.zeta_ci, m2.f_ci, m2.zeta_ci]
    sd = [m1.omega_std / 2 / np.pi, m1.zeta_std, m2.omega_std / 2 / np.pi, m2.zeta_std]
    return est, sd, ci


def _job(args):
    seed, fs, T, seg, cache = args
    va, y, wall, cached = record(seed, fs, T, cache)
    est, sd, ci = identify(seed, va, y, fs, seg)
    return seed, est, sd, ci, wall, cached


def study(seeds, fs: float, T: float, seg: float, jobs: int = 1, cache: Path | None = None):
    tv = truth()
    tasks = [(s, fs, T, seg, cache) for s in seeds]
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
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--fs", type=float, default=500.0)
    ap.add_argument("--T", type=float, default=150.0, help="record length per seed, s")
    ap.add_argument("--seg", type=float, default=15.0, help="Welch segment length, s")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default="", help="directory for simulated records (npz)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify-unitau.md"))
    a = ap.parse_args(argv)
    cache = Path(a.cache) if a.cache else None
    t0 = time.perf_counter()
    tv, E, S, C, walls, cached = study(range(a.seeds), a.fs, a.T, a.seg, a.jobs, cache)
    total = time.perf_counter() - t0
    rel = (E - tv) / tv
    cmd = (f"python benchmarks/bench_identify_unitau.py --seeds {a.seeds} --T {a.T:g} "
           f"--fs {a.fs:g} --seg {a.seg:g}")
    lines = [f"## Acceptance 1 on the simulator: unitau, 20 dB SNR, {a.seeds} seeds", "",
             f"`{cmd}` — VirtualPlant (nonlinear plant, servo, sensor chain, RK4 at 10 kHz), "
             f"random V_a {F_LO:g}-{F_HI:g} Hz at {VA_RMS:g} V rms, fs = {a.fs:g} Hz, "
             f"T = {a.T:g} s per seed, Welch {a.seg:g} s Hann segments, discrete fit 4 poles "
             f"/ 4 zeros on {FIT['fmin']:g}-{FIT['fmax']:g} Hz, jackknife 90 % intervals. "
             f"Truth (poles of the Va->gauge TF): f = {tv[0]:.4f} / {tv[2]:.4f} Hz, "
             f"zeta = {tv[1]:.4f} / {tv[3]:.4f}. Relative numbers are "
             "(estimate - truth) / truth.", "",
             f"Simulation: {walls.mean():.0f} s wall per seed ({a.T / walls.mean():.1f}x real "
             f"time{', from cache' if cached else ''}); whole study {total:.0f} s with "
             f"{a.jobs} process(es).", "",
             "| parameter | bias (rel.) | spread (rel.) | median predicted sd (rel.) | "
             "max abs error (rel.) | worst seed | 90 % CI coverage |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    ok = True
    for k, n in enumerate(NAMES):
        cov = C[:, k].mean()
        w = int(np.argmax(np.abs(rel[:, k])))
        lines.append(f"| {n} | {rel[:, k].mean():+.2e} | {rel[:, k].std(ddof=1):.2e} | "
                     f"{np.median(S[:, k]) / tv[k]:.2e} | {np.abs(rel[:, k]).max():.2e} | "
                     f"{w} | {100 * cov:.0f} % |")
        ok &= bool(0.80 <= cov <= 0.98)
    acc = bool(np.all(np.abs(rel[:, [0, 2]]) < 0.005) and np.all(np.abs(rel[:, [1, 3]]) < 0.10))
    ok &= acc
    lines += ["", f"All seeds: frequencies within 0.5 % and damping within 10 %: "
              f"**{'yes' if acc else 'NO'}**; coverage in 80-98 % for every parameter: "
              f"**{'yes' if all(0.8 <= c <= 0.98 for c in C.mean(0)) else 'NO'}**.", ""]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_identify_unitau", text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
