"""Transfer functions against the nonlinear plant: servo + mechanism + sensor chain simulated
(the virtual rig's compiled plant), excited by a small periodic random V_a (random-phase
multisine), FRFs from whole periods in steady state (leakage-free: the 2 Hz mode with
zeta = 0.018 is narrower than any practical Welch resolution)."""

import numpy as np
import pytest
from scipy.signal import cont2discrete

import fsms
from fsms.linear import plant


@pytest.fixture(scope="module")
def experiment():
    from fsms.simulate.plant import VirtualPlant

    rig = fsms.load_params("unitau")
    m = fsms.build_model(rig)
    vp = VirtualPlant(rig, m, substep_hz=10000.0)
    fs, P, periods, skip = 1000.0, 8192, 7, 3
    rng = np.random.default_rng(1)
    f = np.arange(P // 2 + 1) * fs / P
    lines = (f >= 0.4) & (f <= 60.0)
    U = np.zeros(f.size, complex)
    U[lines] = np.exp(2j * np.pi * rng.random(lines.sum()))
    u = np.fft.irfft(U, P)
    u *= 0.05 / np.std(u)  # 50 mV rms: small amplitude, far from any saturation
    va = np.tile(u, periods)
    Y = {s: np.zeros(va.size) for s in ("pot", "acc", "gauge")}
    for i in range(va.size):
        y = vp.step(1.0 / fs, va[i])  # V_a held for 1/fs, sensors read at the end
        for s in Y:
            Y[s][i] = y[s]
    sel = lines & (f >= 0.5) & (f <= 50.0)
    return m, fs, P, skip, u, Y, f, sel


@pytest.mark.parametrize("sensor", ["pot", "acc", "gauge"])
def test_tf_equals_frf_of_nonlinear_simulation(experiment, sensor):
    # acceptance: within 2 % in magnitude and 3 degrees in phase over 0.5-50 Hz, coherence
    # > 0.99 (here: across the averaged periods)
    m, fs, P, skip, u, Y, f, sel = experiment
    Yf = np.fft.rfft(Y[sensor][skip * P:].reshape(-1, P), axis=1)
    Uf = np.fft.rfft(u)
    mean = Yf.mean(0)
    coh = np.abs(mean) ** 2 / (np.abs(mean) ** 2 + Yf.var(0))
    H = mean[sel] / Uf[sel]
    # the transfer function seen through the zero-order hold of V_a (exact discretization)
    sys = plant(m)
    A, B, C, D = (np.asarray(x) for x in (sys.A, sys.B, sys.C, sys.D))
    i = list(sys.output_labels).index(sensor)
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B[:, [0]], C[[i]], D[[i], [0]][:, None]), 1 / fs,
                                      method="zoh")
    z = np.exp(2j * np.pi * f[sel] / fs)
    Hd = np.array([(Cd @ np.linalg.solve(zz * np.eye(A.shape[0]) - Ad, Bd))[0, 0] + Dd[0, 0]
                   for zz in z]) * z  # read at the end of the hold period
    r = H / Hd
    assert np.max(np.abs(np.abs(r) - 1)) < 0.02
    assert np.max(np.abs(np.degrees(np.angle(r)))) < 3.0
    assert coh[sel].min() > 0.99
    # and the continuous TF itself, corrected only by the hold's delay, at low frequency
    h = fsms.linear.transfer_function(m, "Va", sensor)
    lo = f[sel] < 5.0
    w = 2 * np.pi * f[sel][lo]
    hold = np.exp(-1j * w / (2 * fs)) * np.sinc(w / (2 * np.pi * fs)) * np.exp(1j * w / fs)
    assert np.max(np.abs(H[lo] / (h(1j * w) * hold) - 1)) < 0.02


def test_simulate_servo_cli_writes_sensor_columns(tmp_path, capsys):
    # fsms simulate --joint servo --excite random: the CSV has V_a and the sensor voltages
    from fsms.cli import main

    out = tmp_path / "servo.csv"
    assert main(["simulate", "--params", "unitau", "--joint", "servo", "--excite", "random",
                 "--amplitude", "0.05", "--duration", "1", "--out", str(out)]) == 0
    header = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")][0]
    cols = header.split(",")
    for c in ("t", "q_r1", "q_f1", "tip_displacement", "strain", "tip_acceleration", "energy",
              "Va", "pot", "acc", "gauge"):
        assert c in cols, c
    capsys.readouterr()
    assert main(["simulate", "--params", "table1", "--joint", "servo", "--duration", "1",
                 "--out", str(out)]) == 2
    assert "needs a [servo] section" in capsys.readouterr().err
