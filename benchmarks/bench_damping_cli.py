"""Acceptance 4 through the command line: ``fsms damping`` on impulse decays.

    python benchmarks/bench_damping_cli.py [--seeds 10] [--out docs/bench-identify.md]

Per seed, an exact impulse response of one 2 Hz mode (zeta 0.018, the paper's open loop,
and 0.038, its closed loop) after 1 s of pre-trigger noise, 20 dB SNR on the RMS, fs 200 Hz,
written to CSV and read back by ``fsms damping FILE --signal x --fs 200 --method M --json``
(automatic decay start and stop).  Goal: every seed within 5 % of zeta.  Then two close
modes (2.0 Hz / zeta 0.018 and 2.3 Hz / 0.03, 30 s) with ``--method pencil --modes 2``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

FS = 200.0
METHODS = ("logdec", "hilbert", "nls", "pencil")


def decay(modes, T=20.0, pre=1.0, seed=0, snr_db=20.0) -> np.ndarray:
    """Exact damped sinusoids (impulse responses) after pre-trigger noise; SNR on the RMS
    (tests/test_identify_decay.py uses these records too)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(T * FS)) / FS
    x = np.zeros_like(t)
    for A, f, z in modes:
        wn = 2 * np.pi * f
        x += A * np.exp(-z * wn * t) * np.sin(wn * np.sqrt(1 - z * z) * t)
    x = np.concatenate([np.zeros(int(pre * FS)), x])
    return x + np.sqrt(np.mean(x**2)) / 10 ** (snr_db / 20) * rng.standard_normal(x.size)


def cli(path: Path, *extra: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "fsms.cli", "damping", str(path), "--signal", "x",
                          "--fs", f"{FS:g}", "--json", *extra],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                         / "bench-identify.md"))
    a = ap.parse_args(argv)
    rows, ok = [], True
    with tempfile.TemporaryDirectory() as tmp:
        for zeta in (0.018, 0.038):
            err = {m: [] for m in METHODS}
            for seed in range(a.seeds):
                p = Path(tmp) / f"d{zeta}_{seed}.csv"
                np.savetxt(p, decay([(1.0, 2.0, zeta)], seed=seed), header="x", comments="")
                for m in METHODS:
                    z = cli(p, "--method", m)["modes"][0]["zeta"]
                    err[m].append(z / zeta - 1)
            for m in METHODS:
                e = np.array(err[m])
                ok &= bool(np.all(np.abs(e) < 0.05))
                rows.append(f"| {zeta:g} | {m} | {100 * e.mean():+.2f} | "
                            f"{100 * np.abs(e).max():.2f} |")
        p = Path(tmp) / "two.csv"
        np.savetxt(p, decay([(1.0, 2.0, 0.018), (0.7, 2.3, 0.03)], T=30.0), header="x",
                   comments="")
        two = cli(p, "--method", "pencil", "--modes", "2")["modes"]
    sep = ", ".join(f"{m['f_hz']:.4f} Hz / zeta {m['zeta']:.5f} [{m['zeta_ci'][0]:.5f}, "
                    f"{m['zeta_ci'][1]:.5f}]" for m in two)
    lines = ["## Free-decay damping through `fsms damping` (acceptance 4)", "",
             f"`python benchmarks/bench_damping_cli.py --seeds {a.seeds}` — 2 Hz impulse "
             "decays after 1 s of noise, 20 dB SNR, fs 200 Hz, CSV through the CLI, "
             "automatic decay start / stop.", "",
             "| zeta | method | mean error [%] | worst error [%] |", "|---:|---|---:|---:|",
             *rows, "",
             f"Goal: every seed within 5 % — **{'met' if ok else 'NOT met'}**. Two close "
             f"modes (2.0 Hz / 0.018, 2.3 Hz / 0.03; `--method pencil --modes 2`): {sep}."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_damping_cli", text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
