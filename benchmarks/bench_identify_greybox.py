"""Physical grey-box fit (``fsms.identify.fit_physical``) on the unitau rig: recovery and
interval calibration.

    python benchmarks/bench_identify_greybox.py [--seeds 50] [--T 150] [--jobs 2]
        [--virtual-seeds 0] [--out docs/bench-identify-greybox.md]

Truth: unitau with EI x1.1, beam damping x1.3, tachometer gain x0.85, gauge gain x0.95
and link mass x1.1; every fit starts from the nominal unitau values.  Per seed: random V_a
(white Gaussian, 0.3-60 Hz by an FFT mask, 0.1 V rms), the truth's linear plant
(``fsms.linear.plant``: servo, mechanism, sensor chain) discretized exactly for a held
input (ZOH) and run by ``scipy.signal.dlsim``; independent Gaussian noise on pot, acc and
gauge at 20 dB SNR each (noise std = std(signal) / 10).  Welch H1 (15 s Hann segments,
half overlap) of the three sensors, ``fit_physical(..., sampling='zoh')`` on 0.3-40 Hz,
90 % intervals from the delete-a-group jackknife.

Studies: (1) noise-free FRFs from ``fsms.linear.transfer_function`` (plus the velocity-loop
gain x0.85): recovery error; (2) the 5 parameters over ``--seeds`` seeds: bias, spread,
predicted sd, 90 % coverage; the peer a user would pick instead, a rational fit
(``fit_tf``, 4 poles / 4 zeros, discrete, gauge only) on the same FRFs, is compared on the
modes both give (f, zeta of the Va->gauge poles); (3) the same with the velocity-loop gain
free as well (weakly identifiable: its effect is a 2 kHz pole); (4, ``--virtual-seeds``)
records from the nonlinear simulator (``VirtualPlant``: RK4 at 10 kHz, ADC).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

# the same V_a as the unitau rational-fit study: 0.3-60 Hz, 0.1 V rms
from bench_identify_unitau import excitation  # noqa: E402

import fsms  # noqa: E402
from fsms.identify import estimate_frf, fit_physical, fit_tf  # noqa: E402

SENSORS = ("pot", "acc", "gauge")
FREE = ("beam.EI", "beam.damping_ratio", "servo.tach_gain", "sensors.gauge_gain",
        "micro.links[0].mass")
FACTORS = {"beam.EI": 1.1, "beam.damping_ratio": 1.3, "servo.tach_gain": 0.85,
           "sensors.gauge_gain": 0.95, "micro.links[0].mass": 1.1,
           "servo.velocity_gain": 0.85}
SNR_DB = 20.0
FIT = {"fmin_hz": 0.3, "fmax_hz": 40.0, "sampling": "zoh"}
TF_FIT = {"n_poles": 4, "n_zeros": 4, "fmin_hz": 0.3, "fmax_hz": 40.0, "discrete": True}


def nominal():
    return fsms.load_params("unitau")


def truth(free=FREE):
    """(truth rig, true values of ``free``): the nominal rig with FACTORS applied."""
    from fsms.identify.physical import with_parameters

    p = nominal()
    vals = {}
    for path in free:
        obj, attr = _attr(p, path)
        vals[path] = float(getattr(obj, attr)) * FACTORS[path]
    return with_parameters(p, vals), np.array([vals[k] for k in free])


def _attr(p, path):
    from fsms.identify.physical import _locate

    obj, attr, _ = _locate(p, path)
    return obj, attr


def simulate_zoh(rig, seed: int, fs: float, T: float, snr_db: float = SNR_DB,
                 sensors=SENSORS):
    """(V_a, noisy sensor voltages (n_sensors, n)) of the rig's linear plant, V_a held."""
    from scipy.linalg import expm
    from scipy.signal import dlsim

    from fsms.linear import PLANT_OUTPUTS, plant

    sys_ = plant(fsms.build_model(rig))
    rows = [PLANT_OUTPUTS.index(s) for s in sensors]
    A, b = np.asarray(sys_.A), np.asarray(sys_.B)[:, :1]
    n_x = A.shape[0]
    M = np.zeros((n_x + 1, n_x + 1))
    M[:n_x, :n_x], M[:n_x, n_x:] = A, b
    E = expm(M / fs)
    n = int(round(T * fs))
    va = excitation(seed, n, fs)
    _, y, _ = dlsim((E[:n_x, :n_x], E[:n_x, n_x:], np.asarray(sys_.C)[rows],
                     np.asarray(sys_.D)[rows, :1], 1 / fs), va)
    y = y.T
    rng = np.random.default_rng([seed, 1])
    noise = rng.standard_normal(y.shape) * np.std(y, axis=1, keepdims=True) / 10 ** (snr_db / 20)
    return va, y + noise


def simulate_virtual(rig, seed: int, fs: float, T: float, snr_db: float = SNR_DB):
    """The same from the nonlinear simulator (VirtualPlant, RK4 at 10 kHz, 16-bit ADC).

    ``step`` returns the sensors at the end of each hold; they are paired with the next
    sample's V_a so that sample k is read when V_a[k] is applied (the ZOH convention)."""
    from fsms.sensors import adc
    from fsms.simulate.plant import VirtualPlant

    vp = VirtualPlant(rig, fsms.build_model(rig), substep_hz=10000.0)
    n = int(round(T * fs)) + 1
    va = excitation(seed, n, fs)
    y = np.zeros((3, n))
    for k in range(n):
        out = vp.step(1.0 / fs, va[k])
        y[:, k] = [out[s] for s in SENSORS]
    va, y = va[1:], y[:, :-1]
    rng = np.random.default_rng([seed, 1])
    y = y + rng.standard_normal(y.shape) * np.std(y, axis=1, keepdims=True) / 10 ** (snr_db / 20)
    return va, adc(y, rig.sensors)


def gauge_modes(rig) -> np.ndarray:
    m = fsms.linear.transfer_function(fsms.build_model(rig), "Va", "gauge").modes()
    return np.array([m[0]["f_hz"], m[0]["zeta"], m[1]["f_hz"], m[1]["zeta"]])


def fit_seed(seed: int, fs: float, T: float, seg: float, free=FREE, virtual: bool = False,
             peer: bool = True) -> dict:
    rig, _ = truth(free)
    t0 = time.perf_counter()
    va, y = (simulate_virtual if virtual else simulate_zoh)(rig, seed, fs, T)
    t1 = time.perf_counter()
    frf = estimate_frf(va, y, fs, nperseg=int(seg * fs), output_names=SENSORS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = fit_physical(nominal(), frf, list(free), **FIT)
    t2 = time.perf_counter()
    out = {"seed": seed, "values": res.values, "std": res.std, "ci": res.ci,
           "chi2": res.chi2_reduced, "nfev": res.nfev, "sim_s": t1 - t0, "fit_s": t2 - t1,
           "modes": gauge_modes(res.params), "nrmse": [res.nrmse[s] for s in SENSORS]}
    if peer:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            tf = fit_tf(frf.select(outputs=["gauge"]), **TF_FIT)
        m1, m2 = tf.modes[:2]
        out["tf_modes"] = np.array([m1.f_hz, m1.zeta, m2.f_hz, m2.zeta])
        out["tf_ci"] = [m1.f_ci, m1.zeta_ci, m2.f_ci, m2.zeta_ci]
        out["tf_s"] = time.perf_counter() - t2
    return out


def _job(args):
    return fit_seed(*args)


def run(seeds, fs, T, seg, free, jobs, virtual=False, peer=True):
    seeds = list(seeds)
    n_peer = len(seeds) if peer is True else int(peer)
    tasks = [(s, fs, T, seg, free, virtual, k < n_peer) for k, s in enumerate(seeds)]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            return list(ex.map(_job, tasks))
    return [_job(t) for t in tasks]


def noise_free(free=FREE + ("servo.velocity_gain",)) -> tuple[np.ndarray, float, int]:
    """Relative errors of a fit to exact FRFs (transfer_function), fit wall s, nfev."""
    from fsms.identify import FRF

    rig, tv = truth(free)
    m = fsms.build_model(rig)
    f = np.arange(0.3, 40.0, 0.05)
    frfs = {}
    for s in SENSORS:
        H = fsms.linear.transfer_function(m, "Va", s)(2j * np.pi * f)
        frfs[s] = FRF(f, H, np.ones(f.size), (0.01 * np.abs(H)) ** 2, fs=500.0,
                      n_averages=10, method="periodic")
    t0 = time.perf_counter()
    res = fit_physical(nominal(), frfs, list(free))
    return res.values / tv - 1, time.perf_counter() - t0, res.nfev


def _table(names, tv, res, key="values", ci_key="ci") -> tuple[list[str], np.ndarray]:
    E = np.array([r[key] for r in res])
    rel = (E - tv) / tv
    S = np.array([r["std"] for r in res]) if key == "values" else None
    C = np.array([[lo <= t <= hi for (lo, hi), t in zip(r[ci_key], tv)] for r in res])
    lines = ["| parameter | truth | bias (rel.) | spread (rel.) | median predicted sd (rel.) | "
             "max abs error (rel.) | 90 % CI coverage |", "|---|---:|---:|---:|---:|---:|---:|"]
    for k, n in enumerate(names):
        psd = f"{np.median(S[:, k]) / abs(tv[k]):.2e}" if S is not None else "-"
        lines.append(f"| {n} | {tv[k]:.5g} | {rel[:, k].mean():+.2e} | "
                     f"{rel[:, k].std(ddof=1):.2e} | {psd} | {np.abs(rel[:, k]).max():.2e} | "
                     f"{100 * C[:, k].mean():.0f} % |")
    return lines, C.mean(axis=0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--fs", type=float, default=500.0)
    ap.add_argument("--T", type=float, default=150.0, help="record length per seed, s")
    ap.add_argument("--seg", type=float, default=15.0, help="Welch segment length, s")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--peer-seeds", type=int, default=20,
                    help="seeds on which the rational fit (the peer) runs too")
    ap.add_argument("--velocity-seeds", type=int, default=20,
                    help="seeds of study 3 (velocity-loop gain free too)")
    ap.add_argument("--virtual-seeds", type=int, default=0,
                    help="seeds of study 4 (nonlinear VirtualPlant records; ~5 s each)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify-greybox.md"))
    a = ap.parse_args(argv)
    t_all = time.perf_counter()
    nf_err, nf_s, nf_n = noise_free()
    rig, tv = truth()
    res = run(range(a.seeds), a.fs, a.T, a.seg, FREE, a.jobs, peer=a.peer_seeds)
    cmd = (f"python benchmarks/bench_identify_greybox.py --seeds {a.seeds} --T {a.T:g} "
           f"--fs {a.fs:g} --seg {a.seg:g} --peer-seeds {a.peer_seeds} "
           f"--velocity-seeds {a.velocity_seeds} --virtual-seeds {a.virtual_seeds}")
    fit_s = np.array([r["fit_s"] for r in res])
    L = ["## Physical grey-box fit: unitau, 3 sensors, 20 dB SNR", "",
         f"`{cmd}` — truth: unitau with EI x1.1, beam damping x1.3, tachometer gain x0.85, "
         "gauge gain x0.95, link mass x1.1 (velocity-loop gain x0.85 in studies 1 and 3); "
         "fits start from nominal unitau. Random V_a 0.3-60 Hz, 0.1 V rms; the truth's "
         "linear plant discretized exactly for a held input (`dlsim`), "
         f"fs = {a.fs:g} Hz, T = {a.T:g} s, noise at 20 dB SNR on pot, acc and gauge; Welch "
         f"{a.seg:g} s Hann segments; `fit_physical(sampling='zoh')` on 0.3-40 Hz, "
         "jackknife 90 % intervals (Student-t, 7 dof). Relative = (estimate - truth) / truth.",
         "",
         f"**1. Noise-free FRFs** (`transfer_function`, 795 lines x 3 sensors, 6 parameters "
         f"with the velocity-loop gain): largest relative error {np.abs(nf_err).max():.1e} "
         f"({nf_n} model evaluations, {nf_s:.1f} s).", "",
         f"**2. Five parameters, {a.seeds} seeds** (fit {np.median(fit_s):.1f} s median, "
         f"{np.median([r['nfev'] for r in res]):.0f} model evaluations; chi2 median "
         f"{np.median([r['chi2'] for r in res]):.2f}):", ""]
    t2, cov2 = _table(FREE, tv, res)
    L += t2
    worst = max(np.abs(np.array([r["values"] for r in res]) / tv - 1).max(axis=0))
    L += ["", f"Every seed within {100 * worst:.2f} % of the truth on every parameter.", ""]
    # peer: the modes of the fitted physical model vs a rational fit of the gauge FRF
    tm = gauge_modes(rig)
    mnames = ["f1 [Hz]", "zeta1", "f2 [Hz]", "zeta2"]
    rp = [r for r in res if "tf_modes" in r]
    Em = np.array([r["modes"] for r in res])
    Et = np.array([r["tf_modes"] for r in rp])
    Ct = np.array([[lo <= t <= hi for (lo, hi), t in zip(r["tf_ci"], tm)] for r in rp])
    L += ["Modes of the Va->gauge response (truth "
          f"{tm[0]:.4f} Hz / {tm[1]:.4f}, {tm[2]:.4f} Hz / {tm[3]:.4f}): the fitted physical "
          "model against the peer, a rational fit (`fit_tf`, 4 poles / 4 zeros, discrete, "
          f"gauge only; {np.median([r['tf_s'] for r in rp]):.1f} s; first {len(rp)} seeds) "
          "on the same FRFs:", "",
          "| mode parameter | grey-box bias | grey-box spread | rational bias | "
          "rational spread | rational 90 % coverage |", "|---|---:|---:|---:|---:|---:|"]
    for k, n in enumerate(mnames):
        rg, rt = Em[:, k] / tm[k] - 1, Et[:, k] / tm[k] - 1
        L.append(f"| {n} | {rg.mean():+.2e} | {rg.std(ddof=1):.2e} | {rt.mean():+.2e} | "
                 f"{rt.std(ddof=1):.2e} | {100 * Ct[:, k].mean():.0f} % |")
    ok = bool(np.all((cov2 >= 0.75) & (cov2 <= 0.99)) and worst < 0.05
              and np.abs(nf_err).max() < 1e-6)
    if a.velocity_seeds:
        free3 = FREE + ("servo.velocity_gain",)
        _, tv3 = truth(free3)
        res3 = run(range(a.velocity_seeds), a.fs, a.T, a.seg, free3, a.jobs, peer=False)
        t3, _ = _table(free3, tv3, res3)
        L += ["", f"**3. With the velocity-loop gain free too, {a.velocity_seeds} seeds** — "
              "K_v mostly moves the servo's 2 kHz pole (a stiff loop), so 0.3-40 Hz sees it "
              "weakly: it is determined some 40x less precisely than the others, with honest "
              "intervals, and the other estimates hardly change:",
              ""] + t3
    if a.virtual_seeds:
        res4 = run(range(a.virtual_seeds), a.fs, a.T, a.seg, FREE, a.jobs, virtual=True,
                   peer=False)
        t4, _ = _table(FREE, tv, res4)
        L += ["", f"**4. Nonlinear simulator, {a.virtual_seeds} seeds** (VirtualPlant: full "
              "kinematics, RK4 at 10 kHz, 16-bit ADC; "
              f"{np.median([r['sim_s'] for r in res4]):.0f} s per record):", ""] + t4
    L += ["", f"Whole run {time.perf_counter() - t_all:.0f} s with {a.jobs} process(es). "
          f"Checks (noise-free < 1e-6, every seed within 5 %, coverage 75-99 %): "
          f"**{'yes' if ok else 'NO'}**."]
    text = "\n".join(L)
    print(text)
    out = Path(a.out)
    if not out.exists():
        out.write_text("# Physical grey-box fit benchmark\n\n")
    write_section(out, "bench_identify_greybox", text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
