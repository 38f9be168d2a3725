"""Acceptance 2: a small tip impulse rings at the frequencies ``fsms modes`` predicts.

The frequencies come from the linearized model (fsms.linear.modes: generalized eigenvalue
problem of K and M(q0)); the simulation integrates the nonlinear equations.  Each peak is
read off the spectrum of the simulated signals (Hann window, 16x zero padding, parabolic
interpolation of the log magnitude).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from fsms import build_model, load_params, modes
from fsms.simulate import simulate, tip_impulse


@cache
def table1():
    return build_model(load_params("table1"))


def spectrum_peak(t: np.ndarray, y: np.ndarray, f_guess: float, width: float = 0.03):
    """Frequency (Hz) of the spectral peak within +-width*f_guess; None if the maximum
    sits on the edge of the window (no peak there)."""
    y = y - np.mean(y)
    n = y.size
    fs = 1.0 / (t[1] - t[0])
    nfft = 1 << int(np.ceil(np.log2(16 * n)))
    Y = np.abs(np.fft.rfft(y * np.hanning(n), nfft))
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    sel = np.flatnonzero((f > f_guess * (1 - width)) & (f < f_guess * (1 + width)))
    k = sel[np.argmax(Y[sel])]
    if k in (sel[0], sel[-1]):
        return None
    a, b, c = np.log(Y[k - 1:k + 2])
    return f[k] + 0.5 * (a - c) / (a - 2 * b + c) * (f[1] - f[0])


@pytest.mark.parametrize("joints, impulse", [("locked", 1e-4), ("free", 1e-6)])
def test_tip_impulse_rings_at_the_linear_mode_frequencies(joints, impulse):
    m = table1()
    predicted = modes(m, None, joints).frequencies_hz
    x0 = tip_impulse(m, impulse, joints=joints)
    res = simulate(m, 20.0, x0=x0, joints=joints, rtol=1e-9, dt=1.0 / 2000)
    assert res.status == "success"
    nl = m.n_links
    signals = [res.q[:, i] for i in range(nl, m.n)] + [res.outputs["tip_acceleration"]]
    for f_lin in predicted:
        found = [spectrum_peak(res.t, y, f_lin) for y in signals]
        found = [f for f in found if f is not None]
        assert found, f"no spectral peak near {f_lin:.4g} Hz"
        err = max(abs(f - f_lin) / f_lin for f in found)
        assert err < 1e-5, (f_lin, found)  # acceptance: 0.2 %; measured ~1e-8
