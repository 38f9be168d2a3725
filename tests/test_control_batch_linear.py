"""The linear batch engines (fsms.control.batch_linear) against independent references.

References: the nonlinear batch kernel and the single-run ``closed_loop`` simulator (small
amplitude), a closed-loop matrix built here from ``fsms.linear.plant`` (torque input),
finite differences of ``CouplingDamping.joint_command`` and python-control's ``c2d`` /
``forced_response``, and that matrix's eigenvalues.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from fsms.cli import main
from fsms.control.batch import batch_systems, perturbed, simulate_batch
from fsms.control.laws import CouplingDamping, locked_modes
from fsms.control.run import closed_loop
from fsms.control.tune import tune
from fsms.linear import PLANT_INPUTS, plant
from fsms.model.compile import build_model
from fsms.params import load_params
from fsms.simulate import tip_impulse

DT = 1e-3
LINEAR = ("linear", "linear-sampled")


@pytest.fixture(scope="module")
def rig():
    p = load_params("table1").with_model(n_modes=2)
    m = build_model(p)
    pp = perturbed(perturbed(p, "beam.E", 1.1), "links.0.mass", 0.95)
    return p, m, pp, m.with_params(pp)


def energy_zeta(model, q, qd, every=10):
    """The batch metric recomputed from a trajectory: log-linear fit of the energy of the
    plant's first locked mode, sampled every ``every`` steps and at the end, up to the
    first sample 40 dB below the start."""
    w, phi, M_ff = locked_modes(model, [0.0])
    v = phi[:, 0] @ M_ff
    eta, etad = q[:, 1:] @ v, qd[:, 1:] @ v
    e = 0.5 * (etad**2 + w[0] ** 2 * eta**2)
    idx = np.unique(np.r_[np.arange(0, e.size, every), e.size - 1])
    low = np.nonzero(e[idx] < 1e-4 * e[0])[0]
    idx = idx[: low[0]] if low.size else idx
    return -np.polyfit(idx * DT, np.log(e[idx]), 1)[0] / (2 * w[0])


def reference_loop(design, model, gain, sampled):
    """Closed-loop matrix Phi (x = [q - q_home, qd]) built without fsms.control.batch*: the
    torque-input plant of fsms.linear.plant turned into a prescribed-acceleration plant,
    the law's row by central differences of CouplingDamping.joint_command on the design
    model, discretised by python-control (continuous law, or law sampled and held)."""
    n = model.n
    sysp = plant(model, [0.0])
    A = sysp.A[: 2 * n, : 2 * n]
    b = sysp.B[: 2 * n, PLANT_INPUTS.index("torque")]
    Ap = A - np.outer(b, A[n]) / b[n]  # torque that gives qdd_r = a
    Bp = b / b[n]
    ctl = CouplingDamping(design, DT, gain, form="acceleration", estimator="ideal")
    h = 1e-6
    F = np.zeros(2 * n)
    for j in range(2 * n):
        e = np.zeros(2 * n)
        e[j] = h
        F[j] = (ctl.joint_command(e[:n], e[n:])[0] - ctl.joint_command(-e[:n], -e[n:])[0]) / (
            2 * h)
    eye = np.eye(2 * n)
    if sampled:
        sd = control.c2d(control.ss(Ap, Bp[:, None], eye, 0), DT, "zoh")
        Phi = sd.A + sd.B @ F[None, :]
    else:
        Phi = control.c2d(control.ss(Ap + np.outer(Bp, F), np.zeros((2 * n, 1)), eye, 0), DT,
                          "zoh").A
    return Phi, F, (A[n], b[n])


def test_small_amplitude_agrees_with_nonlinear_kernel_and_closed_loop(rig):
    """Linearisation error only: at the default 5 mN s impulse (joint <= 5 mrad) the
    summary numbers agree to 3e-4 (peaks) and 2e-3 (zeta, relative), and the differences
    fall ~4x when the impulse is halved (second order in the amplitude)."""
    p, m, pp, mod = rig
    g = np.array([1.0, 3.0, 8.0, 1.0, 3.0, 8.0])
    d = np.array([0, 0, 0, 1, 1, 1])
    err = {}
    for imp in (0.005, 0.0025):
        S = batch_systems(m, [p, pp], tip_impulse=imp)
        lin = simulate_batch(S, g, d, duration=3.0, engine="linear").metrics
        nl = simulate_batch(S, g, d, duration=3.0, engine="nonlinear").metrics
        err[imp] = {k: np.abs(lin[k] / nl[k] - 1) for k in ("zeta", "peak_joint_rad",
                                                          "peak_joint_rate", "peak_accel",
                                                          "peak_torque")}
        if imp == 0.005:
            assert np.all(err[imp]["zeta"] < 2e-3), err[imp]["zeta"]
            for k in ("peak_joint_rad", "peak_joint_rate", "peak_accel", "peak_torque"):
                assert np.all(err[imp][k] < 3e-4), (k, err[imp][k])
            assert np.all(lin["finite"] == 1) and np.all(lin["saturated_fraction"] == 0)
            # the single-run simulator, matched and mismatched plant
            for j, model in ((1, m), (5, mod)):
                ctl = CouplingDamping(m, DT, g[j], form="acceleration", estimator="ideal")
                x0 = tip_impulse(model, imp, q0=[0.0], joints="locked")
                sim = closed_loop(model, ctl, 3.0, x0=x0).sim
                assert abs(energy_zeta(model, sim.q, sim.qd) / lin["zeta"][j] - 1) < 2e-3
                for k, ref in (("peak_joint_rad", sim.q[:, 0]), ("peak_joint_rate", sim.qd[:, 0]),
                               ("peak_accel", sim.qdd[:, 0]), ("peak_torque", sim.u[:, 0])):
                    assert abs(np.max(np.abs(ref)) / lin[k][j] - 1) < 3e-4, k
    for k in ("zeta", "peak_joint_rad"):
        i = np.argmax(err[0.005][k])
        assert err[0.005][k][i] > 2.5 * err[0.0025][k][i], k


@pytest.mark.parametrize("engine", LINEAR)
def test_states_match_independent_propagation(rig, engine):
    p, m, pp, mod = rig
    S = batch_systems(m, [p, pp], tip_impulse=0.005)
    gain, T = 5.0, 2.0
    res = simulate_batch(S, [gain], [1], duration=T, engine=engine, record=1)
    Phi, F, (a_row, b_n) = reference_loop(m, mod, gain, engine == "linear-sampled")
    nsteps = int(round(T / DT))
    x0 = tip_impulse(mod, 0.005, q0=[0.0], joints="locked")
    ref = control.forced_response(control.ss(Phi, np.zeros((6, 1)), np.eye(6), 0, DT),
                                  T=np.arange(nsteps + 1) * DT, U=0.0, X0=x0).states.T
    got = res.states[0]
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(np.max(np.abs(got - ref), axis=0) <= 1e-9 * scale), \
        np.max(np.abs(got - ref), axis=0) / scale
    a = ref @ F
    tau = (a - ref @ a_row) / b_n
    met = res.metrics
    for k, v in (("peak_joint_rad", ref[:, 0]), ("peak_joint_rate", ref[:, 3]),
                 ("peak_accel", a), ("peak_torque", tau)):
        assert abs(met[k][0] / np.max(np.abs(v)) - 1) < 1e-9, k


@pytest.mark.parametrize("engine", LINEAR)
def test_zeta_matches_closed_loop_eigenvalues(rig, engine):
    """While the decay of mode 1 spans the window (2 zeta omega_1 T < 30), the energy fit
    gives -Re(s_1) / omega_1 with s = log(z) / T of the closed-loop matrix: measured within
    0.2 % (the fit averages the energy's ripple and the slow home-regulation tail)."""
    p, m, pp, mod = rig
    S = batch_systems(m, [p, pp], tip_impulse=0.005)
    gains = np.array([1.0, 2.0, 4.0, 1.0, 2.0, 4.0])
    draw = np.array([0, 0, 0, 1, 1, 1])
    res = simulate_batch(S, gains, draw, duration=2.0, engine=engine)
    for b in range(gains.size):
        model = m if draw[b] == 0 else mod
        Phi, _, _ = reference_loop(m, model, gains[b], engine == "linear-sampled")
        s = np.log(np.linalg.eigvals(Phi).astype(complex)) / DT
        w1 = locked_modes(model, [0.0])[0][0]
        s1 = s[np.argmin(np.abs(np.abs(s.imag) - w1) + (s.imag < 0) * 1e9)]
        assert abs(res.metrics["zeta"][b] / (-s1.real / w1) - 1) < 5e-3, (b, s1)


@pytest.mark.parametrize("engine", ("nonlinear",) + LINEAR)
def test_zeta_of_a_mode_that_dies_early(rig, engine):
    """Gains 5 and 10 1/s damp mode 1 (zeta ~0.2, ~0.4) within ~1 s of a 10 s run; the
    fit stops 40 dB down, so the slow home-regulation tail left after the mode is gone
    (energy 1e-13 of the start at 10 s) does not flatten it: the eigenvalues' zeta within
    3 % (it read 0.098 and 0.073 when the fit ran over the whole window)."""
    p, m, _, _ = rig
    S = batch_systems(m, [p], tip_impulse=0.005)
    gains = np.array([5.0, 10.0])
    res = simulate_batch(S, gains, np.zeros(2, int), duration=10.0, engine=engine)
    w1 = locked_modes(m, [0.0])[0][0]
    for b, g in enumerate(gains):
        Phi, _, _ = reference_loop(m, m, g, engine == "linear-sampled")
        s = np.log(np.linalg.eigvals(Phi).astype(complex)) / DT
        s1 = s[np.argmin(np.abs(np.abs(s.imag) - w1) + (s.imag < 0) * 1e9)]
        assert abs(res.metrics["zeta"][b] / (-s1.real / w1) - 1) < 0.03, (g, s1)
        assert res.metrics["energy_ratio"][b] < 1e-10


@pytest.mark.parametrize("engine", LINEAR)
def test_saturation_bounded_and_counted(rig, engine):
    p, m, _, _ = rig
    S = batch_systems(m, tip_impulse=0.005)
    gains = np.array([5.0, 20.0, 50.0])
    for limits in ({"rate": 0.005}, {"accel": 0.2}, {"torque": 0.035},
                   {"rate": 0.01, "accel": 0.3, "torque": 0.04}):
        res = simulate_batch(S, gains, duration=2.0, engine=engine, limits=limits, record=3)
        met = res.metrics
        assert all(np.all(np.isfinite(v)) for v in met.values()), limits
        assert np.all(met["finite"] == 1) and np.all(met["saturated_fraction"] > 0), limits
        assert np.all(np.isfinite(res.states)) and np.max(np.abs(res.states)) < 1.0, limits
        if "torque" in limits:
            assert np.all(met["peak_torque"] <= limits["torque"] * (1 + 1e-12))
        elif "rate" in limits:  # 'linear' holds the limit's deficit: the rate between
            # samples follows the continuous law's change, O(dt) over the limit
            tol = 1e-12 if engine == "linear-sampled" else 1e-2
            assert np.all(met["peak_joint_rate"] <= limits["rate"] * (1 + tol))
        else:
            assert np.all(met["peak_accel"] <= limits["accel"] * (1 + 1e-12))
    # rate and acceleration limits mean the same in the nonlinear kernel (applied at every
    # RK stage there, at the samples here): the peaks agree to the switching granularity
    for limits in ({"rate": 0.01}, {"accel": 0.3}):
        a = simulate_batch(S, gains, duration=2.0, engine=engine, limits=limits).metrics
        b = simulate_batch(S, gains, duration=2.0, engine="nonlinear", limits=limits).metrics
        for k in ("peak_joint_rad", "peak_joint_rate", "peak_accel", "saturated_fraction"):
            assert np.all(np.abs(a[k] - b[k]) <= 0.1 * np.abs(b[k]) + 1e-12), (limits, k)


def test_engine_and_limit_validation(rig):
    _, m, _, _ = rig
    S = batch_systems(m)
    with pytest.raises(ValueError, match="engine must be one of"):
        simulate_batch(S, [1.0], duration=0.01, engine="fast")
    for bad in ({"speed": 1.0}, {"rate": 0.0}, {"torque": -1.0}):
        with pytest.raises(ValueError):
            simulate_batch(S, [1.0], duration=0.01, engine="linear", limits=bad)


def test_tune_engines_agree_and_cli_reports_engine(rig, capsys):
    p, _, _, _ = rig
    kw = dict(gains=[1.0, 2.0, 4.0], n_draws=3, uncertainty="beam.E=10%", duration=2.0,
              limits="accel=5", constraints="saturated_fraction<=0.5")
    lin, nl = tune(p, engine="linear", **kw), tune(p, engine="nonlinear", **kw)
    assert lin["engine"] == "linear" and lin["limits"] == {"accel": 5.0}
    assert lin["best"]["gain"] == nl["best"]["gain"] == 4.0
    for a, b in zip(lin["table"], nl["table"]):
        assert abs(a["zeta_median"] / b["zeta_median"] - 1) < 2e-3
    rc = main(["tune", "-p", "table1", "--grid", "gain=0:4:3", "--duration", "1", "--engine",
               "linear", "--limits", "rate=3"])
    assert rc == 0 and "linear engine" in capsys.readouterr().out
