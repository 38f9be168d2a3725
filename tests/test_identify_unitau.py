"""Acceptance 1 of the identification issue on the simulator, smoke size: the unitau rig
(VirtualPlant: nonlinear plant, servo, sensor chain), random V_a, 20 dB SNR on the gauge,
2 seeds (LPM FRF, FIR-extended discrete fit); the 200-seed study with interval coverage is
benchmarks/bench_identify_unitau.py."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_identify_unitau as bench  # noqa: E402

SEEDS = (0, 1)
FS, T = 500.0, 150.0


@pytest.fixture(scope="module")
def errors():
    tv = bench.truth()
    rel = []
    for seed in SEEDS:
        va, y, _ = bench.simulate(seed, FS, T)
        est, _, _ = bench.identify(seed, va, y, FS)
        rel.append((np.array(est) - tv) / tv)
    return np.array(rel)  # seeds x [f1, zeta1, f2, zeta2]


def test_frequencies_within_half_percent(errors):
    assert np.all(np.abs(errors[:, [0, 2]]) < 0.005), errors


def test_damping_26hz_within_10_percent(errors):
    assert np.all(np.abs(errors[:, 3]) < 0.10), errors


def test_damping_2hz_within_10_percent(errors):
    # LPM on the whole record: spread ~0.1 % (it was 5-10 % with 15 s Welch segments)
    assert np.all(np.abs(errors[:, 1]) < 0.10), errors
    assert np.all(np.abs(errors[:, [1, 3]]) < 0.02), errors
