"""FRF benchmark (acceptance 5): H1 + coherence, 1 input x 3 outputs x 10**6 samples.

    python benchmarks/bench_frf.py [--repeat 7] [--n 1000000] [--out docs/bench-identify.md]

Side by side in one process, same data, same segmentation (Hann window as numpy's
symmetric ``np.hanning``, which is what pyFRF uses; nperseg 4096, half overlap, constant
detrend):

* fsms: ``fsms.identify.estimate_frf(u, Y, fs, window=np.hanning(N), nperseg=N)``;
* pyFRF / sdypy-FRF: ``FRF(fs, u, Y[None], window='hann', nperseg=N, noverlap=N//2,
  fft_len=N, resp_type='d')`` then ``get_H1()`` and ``get_coherence()`` (what a user calls);
* plain scipy: ``welch(u)``, and ``csd(u, y)``, ``welch(y)`` for each output.

Two timings, both medians over the repetitions: **first call in a fresh process** (what
a script or ``fsms frf`` pays: each repetition of each implementation is its own Python
process, data made there before the clock starts) and **warm, in-process** (the same call
repeated in one process, interleaved; large buffers are then already mapped).  Also the
largest relative difference of H1 and coherence between fsms and each peer (all lines but
DC, where both spectra are ~0 after detrending).  Goal: identical to 1e-10 and >= 3x faster
than pyFRF.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.signal as sg

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

from fsms.identify import estimate_frf  # noqa: E402


def data(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    Y = np.vstack([sg.lfilter([1, 0.5], [1, -1.6, 0.9], u), sg.lfilter([0.3], [1, -0.5], u),
                   sg.lfilter([1, -1], [1, -0.2], u)]) + 0.2 * rng.standard_normal((3, n))
    return u, Y


def run_fsms(u, Y, fs, N):
    frf = estimate_frf(u, Y, fs, window=np.hanning(N), nperseg=N, noverlap=N // 2)
    return frf.H, frf.coherence


def run_pyfrf(u, Y, fs, N):
    from pyFRF import FRF

    f = FRF(int(fs), u, Y[None, :, :], exc_type="f", resp_type="d", window="hann",
            nperseg=N, noverlap=N // 2, fft_len=N)
    return f.get_H1()[:, 0, :], f.get_coherence()


def run_scipy(u, Y, fs, N):
    w = np.hanning(N)
    _, Pxx = sg.welch(u, fs, window=w, nperseg=N)
    H, C = [], []
    for y in Y:
        _, Pxy = sg.csd(u, y, fs, window=w, nperseg=N)
        _, Pyy = sg.welch(y, fs, window=w, nperseg=N)
        H.append(Pxy / Pxx)
        C.append(np.abs(Pxy) ** 2 / (Pxx * Pyy))
    return np.array(H), np.array(C)


def rel(a, b):
    return float(np.max(np.abs(a[:, 1:] - b[:, 1:]) / np.abs(b[:, 1:])))


RUNS = {"fsms": run_fsms, "pyFRF (sdypy-FRF)": run_pyfrf, "scipy.signal csd/welch": run_scipy}


def cold(name: str, n: int, N: int) -> float:
    """Time of the first call in a fresh process."""
    out = subprocess.run([sys.executable, __file__, "--worker", name, "--n", str(n),
                          "--nperseg", str(N)], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--nperseg", type=int, default=4096)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    fs, N = 1000.0, a.nperseg
    u, Y = data(a.n)
    if a.worker:
        import pyFRF  # noqa: F401 - imports are not part of the timed call

        t0 = time.perf_counter()
        RUNS[a.worker](u, Y, fs, N)
        print(time.perf_counter() - t0)
        return 0
    runs = RUNS
    cold_t = {k: [] for k in runs}
    for _ in range(a.repeat):
        for k in runs:
            cold_t[k].append(cold(k, a.n, N))
    cmed = {k: statistics.median(v) for k, v in cold_t.items()}
    times = {k: [] for k in runs}
    results = {}
    for _ in range(a.repeat):  # interleaved, so machine noise hits all alike
        for k, fn in runs.items():
            t0 = time.perf_counter()
            results[k] = fn(u, Y, fs, N)
            times[k].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    H0, C0 = results["fsms"]
    import pyFRF

    lines = [
        "## FRF estimation: H1 + coherence, 1 input x 3 outputs x 10^6 samples",
        "",
        f"`python benchmarks/bench_frf.py --repeat {a.repeat}` — n = {a.n}, nperseg = {N} "
        f"(Hann, half overlap), {a.repeat} interleaved repetitions, medians. "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"pyFRF {getattr(pyFRF, '__version__', '1.5')}; 2-core machine.",
        "",
        "| implementation | first call, fresh process [s] | / fsms | warm, in-process [s] | "
        "/ fsms | max rel. diff H1 | max rel. diff coherence |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for k in runs:
        H, C = results[k]
        lines.append(f"| {k} | {cmed[k]:.3f} | {cmed[k] / cmed['fsms']:.2f} | {med[k]:.3f} | "
                     f"{med[k] / med['fsms']:.2f} | "
                     f"{'—' if k == 'fsms' else f'{rel(H0, H):.1e}'} | "
                     f"{'—' if k == 'fsms' else f'{rel(C0, C):.1e}'} |")
    ok_same = all(rel(H0, results[k][0]) < 1e-10 and rel(C0, results[k][1]) < 1e-10
                  for k in runs if k != "fsms")
    speed = cmed["pyFRF (sdypy-FRF)"] / cmed["fsms"]
    warm = med["pyFRF (sdypy-FRF)"] / med["fsms"]
    per_rep = [p / f for p, f in zip(times["pyFRF (sdypy-FRF)"], times["fsms"])]
    per_cold = [p / f for p, f in zip(cold_t["pyFRF (sdypy-FRF)"], cold_t["fsms"])]
    lines += ["", f"Goal: identical (1e-10) — **{'met' if ok_same else 'NOT met'}**; "
              f">= 3x faster than pyFRF — first call **{speed:.1f}x "
              f"({'met' if speed >= 3 else 'NOT met'})**, warm in-process **{warm:.1f}x "
              f"({'met' if warm >= 3 else 'NOT met'})**. Per-repetition pyFRF/fsms ratios: first "
              f"call {min(per_cold):.1f}-{max(per_cold):.1f}x, warm {min(per_rep):.1f}-"
              f"{max(per_rep):.1f}x (shared machine; pyFRF's warm time depends on whether its "
              "~130 MB of segment arrays are still mapped from the previous call).",
              "", "fsms computes each channel's segment FFTs once, in cache-sized blocks of "
              "segments, and forms all auto/cross spectra from them (the input's FFTs are "
              "shared by every output); pyFRF materializes all detrended, windowed segments "
              "at once and scipy recomputes the input FFTs for every csd call."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_frf", text)
    return 0 if ok_same else 1


if __name__ == "__main__":
    sys.exit(main())
