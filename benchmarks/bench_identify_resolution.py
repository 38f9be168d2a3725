"""Damping bias against frequency resolution: LPM (with and without its kernel) vs Welch.

    python benchmarks/bench_identify_resolution.py [--seeds 20] [--out docs/bench-identify.md]

The unitau rig's exact linear plant (``bench_identify_unitau.simulate_linear``: same input,
noise and 4/8 discrete fit as acceptance 1) for records / segments whose length puts
2.3 ... 23 DFT lines in the 2 Hz mode's half-power bandwidth ``2 zeta f`` (0.075 Hz).  The LPM
rows use records of T s, fitted directly to the LPM estimates (``leakage=False``) or through
the LPM's own kernel (the default: the model smoothed the way the estimator smooths the
data); the Welch rows 900 s records cut into Hann segments of T s (fitted through the
window's leakage kernel).  Mean and spread of the relative zeta error of the 2 Hz mode, the
90 % coverage, and how often ``fit_tf`` warned (``LPM_MIN_LINES``).
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_identify_unitau as U  # noqa: E402
from _report import write_section  # noqa: E402

from fsms.identify import fit_tf  # noqa: E402
from fsms.identify.fit import LPM_MIN_LINES  # noqa: E402

FS = 500.0
LPM_T = (30, 60, 90, 120, 180, 300)
WELCH_T = (30, 60, 120)
WELCH_RECORD = 900.0


def _job(args):
    seed, T, estimator, leakage = args
    rec = WELCH_RECORD if estimator == "welch" else T
    va, y, _ = U.simulate_linear(seed, FS, rec)
    frf = U.noisy_frf(seed, va, y, FS, T, estimator=estimator)
    fit = fit_tf(frf, **U.FIT, leakage=leakage)
    m = fit.modes[0]
    return m.zeta, m.zeta_ci, len(fit.info["warnings"]) > 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    tv = U.truth()
    f1, z1 = tv[0], tv[1]
    rows = []
    with ProcessPoolExecutor(a.jobs) as ex:
        for label, est, leak, lengths in (("LPM, direct", "lpm", False, LPM_T),
                                          ("LPM, through its kernel", "lpm", "auto", LPM_T),
                                          ("Welch H1", "welch", "auto", WELCH_T)):
            for T in lengths:
                res = list(ex.map(_job, [(1000 + s, T, est, leak) for s in range(a.seeds)]))
                z = np.array([r[0] for r in res])
                cover = np.mean([lo <= z1 <= hi for _, (lo, hi), _ in res])
                warned = np.mean([r[2] for r in res])
                rel = 100 * (z / z1 - 1)
                rows.append((label, T, 2 * z1 * f1 * T, rel.mean(), rel.std(), cover, warned))
                print(rows[-1], flush=True)
    lines = [
        "## Damping bias against frequency resolution (LPM warning threshold)",
        "",
        f"`python benchmarks/bench_identify_resolution.py --seeds {a.seeds}` — unitau exact "
        f"linear plant, 20 dB SNR, 4/8 discrete fit on 0.3-40 Hz, seeds 1000-{999 + a.seeds}; "
        f"the 2 Hz mode (zeta {z1:.4f}, half-power bandwidth {2 * z1 * f1:.3f} Hz). LPM: "
        f"record of T s; Welch: {WELCH_RECORD:g} s records, Hann segments of T s. "
        f"`fit_tf` warns on LPM fits below {LPM_MIN_LINES:g} lines.",
        "",
        "| FRF | T [s] | lines per bandwidth | zeta1 bias | zeta1 spread | 90 % coverage "
        "| warned |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for label, T, n, b, s, c, w in rows:
        lines.append(f"| {label} | {T} | {n:.1f} | "
                     f"{b:+.2f} % | {s:.2f} % | {100 * c:.0f} % | {100 * w:.0f} % |")
    write_section(a.out, "bench_identify_resolution", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
