"""simulate(): conservation laws, closed forms and the independent mechanics model.

References used here, none of them fsms's own integrator output:
- energy conservation of the undamped, unforced system (acceptance 1) and the order of
  RK4 (energy error ~ h^4);
- the closed-form decay of M_ff qdd_f + G_f qd_f + K_ff q_f = 0 under the paper's
  eq. 19 joint acceleration, written from the numbers printed in eqs. 17-19 (acceptance 4);
- tests/reference/mechanics_model.py, a sympy.physics.mechanics derivation of the same
  rig, integrated separately with scipy (acceptance 3), for torque, prescribed, locked
  joints and macro motion, 1 and 2 links;
- Carnot's theorem for the plastic stop at a joint limit.
"""

from __future__ import annotations

import math
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import mechanics_model as mm  # noqa: E402

from fsms import build_model, load_params  # noqa: E402
from fsms.simulate import (  # noqa: E402
    AccelerationLaw,
    BaseMotion,
    MotionFunction,
    rest_to_rest,
    simulate,
    sweep,
    table,
    tip_deflection,
    tip_impulse,
)


@cache
def model(name: str, modes: int | None = None, stiffening: bool = True):
    p = load_params(name).with_model(modes=modes, stiffening=stiffening)
    return build_model(p)


@cache
def reference(name: str, modes: int):
    return mm.numeric_model(load_params(name).with_model(modes=modes))


# ------------------------------------------------------------------ acceptance 1: energy


def _energy_cases():
    t1 = model("table1")
    two = model("two-link", 2)
    lump = model("paper-eq17")
    return {
        "table1 locked, tip impulse": (t1, dict(x0=tip_impulse(t1, 1e-3, joints="locked"),
                                                joints="locked")),
        "table1 free, tip impulse": (t1, dict(x0=tip_impulse(t1, 1e-3, joints="free"),
                                              joints="free")),
        "table1 free, tip deflection": (t1, dict(x0=tip_deflection(t1, 0.02), joints="free")),
        "table1 free, large joint motion": (t1, dict(x0=np.r_[0.3, 0.01, 0, 0, 0,
                                                           2.0, 0, 0, 0, 0])),
        "two-link free, large motion": (two, dict(x0=np.r_[0.2, -0.4, 0.01, 0,
                                                         1.0, -2.0, 0, 0])),
        "paper-eq17 free": (lump, dict(x0=[0.1, 0.01, 0.5, 0.0])),
    }


@pytest.mark.parametrize("case", list(_energy_cases()))
def test_energy_conserved_adaptive(case):
    m, kw = _energy_cases()[case]
    res = simulate(m, 10.0, rtol=1e-10, **kw)
    assert res.status == "success"
    assert res.t[-1] == pytest.approx(10.0)
    assert res.energy[0] > 0
    assert res.energy_drift < 1e-8, res.energy_drift


@pytest.mark.parametrize("name, modes, x0", [
    ("paper-eq17", None, [0.1, 0.01, 0.5, 0.0]),
    ("table1", 2, [0.3, 0.01, 0.0, 2.0, 0.0, 0.0]),
])
def test_rk4_energy_error_shrinks_with_its_order(name, modes, x0):
    """Fixed-step RK4 (4th order) with all modes resolved: the energy error falls by
    2^4..2^5 per halving of the step (h^4 from the nonlinear coupling, h^5 for a purely
    oscillatory error)."""
    m = model(name, modes)
    drifts = []
    for dt in (2e-3, 1e-3, 5e-4):
        res = simulate(m, 2.0, x0=x0, method="rk4", dt=dt, substeps=1)
        drifts.append(res.energy_drift)
    assert drifts[-1] > 1e-12  # still far above round-off
    for coarse, fine in zip(drifts, drifts[1:]):
        assert 12 < coarse / fine < 40, drifts


# ------------------------------------------------------------------ acceptance 4: eq. 19


def test_eq19_prescribed_joint_decays_as_closed_form():
    """paper-eq17 with q_r prescribed by eq. 19: M_ff qdd_f + G_f qd_f + K_ff q_f = 0."""
    m = model("paper-eq17")
    Mrf, Mff, Kff = 0.26775, 6.4138, 1192.85  # eqs. 17-18
    zeta = 0.05
    G = 2 * zeta * math.sqrt(Kff * Mff)

    def eq19(t, x):
        qr, qf, qdr, qdf = x
        Mfr = Mrf * math.cos(qr)
        Nfr = -Mrf * math.sin(qr) * qdr
        return (G * qdf - Nfr * qdr) / Mfr

    qf0 = 0.01
    res = simulate(m, 3.0, x0=[0.0, qf0, 0.0, 0.0], joints="prescribed",
                   prescribed=AccelerationLaw(eq19, "eq. 19"), rtol=1e-10)
    assert res.status == "success"
    wn = math.sqrt(Kff / Mff)
    wd = wn * math.sqrt(1 - zeta**2)
    t = res.t
    exact = qf0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(res.q[:, 1] - exact)) < 1e-8 * qf0
    assert abs(res.q[-1, 0]) > 0.5  # the joint really moved (Fig. 4), M_fr stayed nonzero
    # the joint's acceleration is the law's, the torque it needed is reported
    law = np.array([eq19(tt, xx) for tt, xx in zip(res.t, res.x)])
    np.testing.assert_allclose(res.qdd[:, 0], law, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(res.u)) and np.max(np.abs(res.u)) > 0


# ------------------------------------------------------------------ acceptance 3: reference


def _ref_rhs(ref, n, nl, mode, torque, presc, base, q_joint0):
    """Independent right-hand side from the mechanics model: torque joints use M qdd = F;
    locked / prescribed joints have known acceleration a and unknown torque."""
    def f(t, x):
        q, qd = x[:n].copy(), x[n:].copy()
        u = np.zeros(nl)
        a = np.zeros(nl)
        known = []
        for j in range(nl):
            if mode[j] == "torque":
                u[j] = torque[j](t) if torque[j] is not None else 0.0
            elif mode[j] == "locked":
                known.append(j)
                qd[j] = 0.0
            else:
                s, s1, s2 = presc[j].derivatives(t)
                q[j], qd[j], a[j] = q_joint0[j] + s, s1, s2
                known.append(j)
        b = np.zeros(5)
        if base is not None:
            if base.radial is not None:
                b[0], b[1], b[2] = base.radial.derivatives(t)
            if base.slew is not None:
                _, b[3], b[4] = base.slew.derivatives(t)
        M = ref.mass_matrix(q)
        F = ref.forcing(q, qd, u, b)
        free = [i for i in range(n) if i not in known]
        qdd = np.zeros(n)
        qdd[known] = a[known]
        qdd[free] = np.linalg.solve(M[np.ix_(free, free)],
                                    F[free] - M[np.ix_(free, known)] @ a[known])
        return np.concatenate([qd, qdd]), u + (M @ qdd - F)[:nl]
    return f


REF_CASES = {
    "1 link torque sweep + slew + radial": (
        "table1", 2, ["torque"],
        dict(torque=sweep(0.02, 0.5, 5.0, 1.0, ramp=0.1),
             base=BaseMotion(slew=rest_to_rest(0.5, 0.8, 0.1),
                             radial=rest_to_rest(0.05, 0.6, 0.2)))),
    "1 link prescribed rest-to-rest": (
        "table1", 2, ["prescribed"], dict(prescribed=rest_to_rest(0.4, 0.6, 0.1))),
    "2 links torque + slew": (
        "two-link", 2, ["torque", "torque"],
        dict(torque=[sweep(0.01, 1.0, 3.0, 1.0, ramp=0.1), 0.004 * rest_to_rest(1, 0.5)],
             base=BaseMotion(slew=rest_to_rest(0.3, 0.7, 0.05)))),
    "2 links locked + prescribed": (
        "two-link", 2, ["locked", "prescribed"],
        dict(prescribed=[None, rest_to_rest(-0.5, 0.5, 0.2, profile="cycloidal")])),
}


@pytest.mark.parametrize("case, method", [(c, "adaptive") for c in REF_CASES]
                         + [(c, "stiff") for c in list(REF_CASES)[:2]])
def test_trajectory_matches_mechanics_reference(case, method):
    name, modes, jmodes, inputs = REF_CASES[case]
    # the reference is the linear-deflection model: compare without geometric stiffening
    # (checked on its own in tests/test_stiffening.py)
    m = model(name, modes, stiffening=False)
    ref = reference(name, modes)
    n, nl = m.n, m.n_links
    x0 = tip_deflection(m, 0.01, q0=[0.2] * nl)
    res = simulate(m, 1.0, x0=x0, joints=jmodes, rtol=1e-10, dt=5e-3, method=method,
                   **inputs)
    assert res.status == "success"
    torque = inputs.get("torque")
    torque = (list(torque) if isinstance(torque, list) else [torque]) if torque else [None] * nl
    presc = inputs.get("prescribed")
    presc = (list(presc) if isinstance(presc, list) else [presc]) if presc else [None] * nl
    f = _ref_rhs(ref, n, nl, jmodes, torque, presc, inputs.get("base"), x0[:nl])
    x_ref0 = x0.copy()
    for j in range(nl):
        if jmodes[j] == "prescribed":
            s, s1, _ = presc[j].derivatives(0.0)
            x_ref0[j], x_ref0[n + j] = x0[j] + s, s1
    sol = solve_ivp(lambda t, x: f(t, x)[0], (0, 1.0), x_ref0, method="DOP853", rtol=1e-11,
                    atol=1e-14, t_eval=res.t)
    assert sol.success
    X = sol.y.T
    scale = np.maximum(np.max(np.abs(X), axis=0), 1e-12)
    err = np.max(np.abs(res.x - X), axis=0) / scale
    assert np.all(err < (1e-7 if method == "adaptive" else 1e-6)), dict(zip(list(res.dofs) * 2,
                                                                             err))
    # the torque every joint needed (locked/prescribed) or got (torque)
    u_ref = np.array([f(t, x)[1] for t, x in zip(sol.t, X)])
    tol = 1e-6 * max(np.max(np.abs(u_ref)), 1e-9)
    assert np.max(np.abs(res.u - u_ref)) < tol


@pytest.mark.parametrize("method", ["stiff", "radau", "lsoda"])
def test_stiff_methods_match_reference(method):
    """The compiled ROS34PW2 ('stiff') and scipy's Radau and LSODA on the compiled rhs and
    Jacobian follow the reference trajectory."""
    m = model("table1", 2)
    ref = reference("table1", 2)
    x0 = tip_impulse(m, 1e-3, joints="free")
    res = simulate(m, 0.5, x0=x0, method=method, rtol=1e-9, dt=5e-3)
    assert res.status == "success"
    f = _ref_rhs(ref, m.n, 1, ["torque"], [None], [None], None, x0[:1])
    sol = solve_ivp(lambda t, x: f(t, x)[0], (0, 0.5), x0, method="DOP853", rtol=1e-11,
                    atol=1e-15, t_eval=res.t)
    X = sol.y.T
    scale = np.max(np.abs(X), axis=0)
    scale[scale == 0] = 1.0
    assert np.max(np.abs(res.x - X) / scale) < 1e-5


# ------------------------------------------------------------------ joints, inputs, paths


def test_callable_inputs_match_signals():
    """A torque given as a Python function takes the scipy path and gives the same
    trajectory as the same torque given as a Signal (compiled path)."""
    m = model("table1", 2)
    sig = sweep(0.02, 1.0, 4.0, 1.0, ramp=0.1)
    x0 = tip_deflection(m, 0.005)
    a = simulate(m, 1.0, x0=x0, torque=sig, rtol=1e-10, dt=1e-2)
    b = simulate(m, 1.0, x0=x0, torque=lambda t: float(sig(t)), rtol=1e-10, dt=1e-2)
    assert b.metadata["joints"] == ["torque"]
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-8 * np.max(np.abs(a.x)))
    np.testing.assert_allclose(b.u, a.u, atol=1e-12)


def test_motion_function_matches_signal():
    m = model("table1", 2)
    sig = rest_to_rest(0.3, 0.5, 0.1)
    x0 = tip_deflection(m, 0.005)
    a = simulate(m, 0.8, x0=x0, prescribed=sig, rtol=1e-10, dt=1e-2)
    b = simulate(m, 0.8, x0=x0, prescribed=MotionFunction(lambda t: sig.derivatives(t)),
                 rtol=1e-10, dt=1e-2)
    np.testing.assert_allclose(b.q, a.q, atol=1e-9)
    np.testing.assert_allclose(a.q[:, 0], x0[0] + sig(a.t), atol=1e-15)


def test_zoh_rk4_matches_adaptive_with_breakpoints():
    """A torque table held over 1 ms samples: RK4 stepping on the samples (ZOH at the
    step) and DOP853 stopping at every sample time (breakpoints) integrate the same ODE."""
    m = model("table1", 2)
    t = np.arange(0, 0.5, 1e-3)
    u = 0.05 * np.sin(2 * np.pi * 3 * t) + 0.02 * np.sign(np.sin(2 * np.pi * 17 * t))
    sig = table(t, u, "zoh")
    x0 = np.zeros(2 * m.n)
    a = simulate(m, 0.5, x0=x0, torque=sig, method="rk4", dt=1e-3, substeps=16)
    b = simulate(m, 0.5, x0=x0, torque=sig, rtol=1e-10, dt=1e-3)
    scale = np.max(np.abs(b.x), axis=0)
    assert np.max(np.abs(a.x - b.x) / scale) < 1e-6
    np.testing.assert_allclose(a.u[:-1, 0], u[: a.t.size - 1], atol=0)


def test_locked_joint_keeps_its_angle_and_reports_the_torque():
    m = model("table1", 2)
    x0 = tip_deflection(m, 0.01, q0=[0.3])
    res = simulate(m, 0.5, x0=x0, joints="locked", dt=1e-2)
    np.testing.assert_array_equal(res.q[:, 0], 0.3)
    np.testing.assert_array_equal(res.qd[:, 0], 0.0)
    assert np.max(np.abs(res.u)) > 0


def test_joint_limit_stop_time_matches_reference_event():
    m = model("table1", 2)
    ref = reference("table1", 2)
    x0 = np.r_[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]  # joint spinning at 1 rad/s
    res = simulate(m, 2.0, x0=x0, limits=(-0.5, 0.5), on_limit="stop", rtol=1e-10, dt=1e-2)
    assert res.status == "event" and res.success
    f = _ref_rhs(ref, m.n, 1, ["torque"], [None], [None], None, x0[:1])

    def hit(t, x):
        return x[0] - 0.5
    hit.terminal = True
    sol = solve_ivp(lambda t, x: f(t, x)[0], (0, 2.0), x0, method="DOP853", rtol=1e-11,
                    atol=1e-14, events=hit)
    t_ref = sol.t_events[0][0]
    assert res.events[0]["t"] == pytest.approx(t_ref, abs=1e-8)
    assert res.events[0]["joint"] == 1 and res.events[0]["limit"] == 0.5
    assert res.t[-1] <= t_ref and "limit 0.5" in res.message


@pytest.mark.parametrize("method", ["adaptive", "rk4", "stiff"])
def test_joint_limit_lock_is_a_plastic_impact(method):
    """After the stop the joint stays at the limit; the kinetic energy lost equals
    1/2 dqd^T M dqd (Carnot's theorem for a perfectly plastic impact)."""
    m = model("table1", 2)
    x0 = np.r_[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    res = simulate(m, 1.5, x0=x0, limits=(-0.5, 0.5), on_limit="lock", method=method,
                   rtol=1e-10, dt=1e-3, substeps=8)
    assert res.status == "success"
    (ev,) = res.events
    after = res.t > ev["t"]
    np.testing.assert_allclose(res.q[after, 0], 0.5, atol=1e-12)
    np.testing.assert_allclose(res.qd[after, 0], 0.0, atol=1e-12)
    e_before = res.energy[res.t < ev["t"]]
    e_after = res.energy[after]
    assert np.ptp(e_before) < 1e-6 * e_before[0] and np.ptp(e_after) < 1e-6 * e_after[0]
    # Carnot: reconstruct the state at the impact from the kernel's own impact map
    from fsms.simulate import _backend as be

    K = be.kernels(m)
    cf, ci = be.pack(m, np.zeros(1, np.int64), [], np.zeros(1), np.array(m.D), False)
    xb = np.r_[0.5, 0.003, -0.001, 0.9, 0.2, -0.1]
    xa = xb.copy()
    K.impact(cf, ci, xa, 0)
    M = m.mass_matrix(xb[:3])
    dv = xa[3:] - xb[3:]
    ke = lambda v: 0.5 * v @ M @ v  # noqa: E731
    assert xa[3] == 0.0
    assert ke(xb[3:]) - ke(xa[3:]) == pytest.approx(0.5 * dv @ M @ dv, rel=1e-10)
    np.testing.assert_allclose((M @ xa[3:])[1:], (M @ xb[3:])[1:], rtol=1e-12)
    assert e_after[0] < e_before[-1]


def test_failed_integration_keeps_the_partial_result():
    """RK4 beyond its stability limit (omega h = 4.7 for the 372 Hz mode) blows up; the
    samples before are kept."""
    m = model("table1")
    x0 = tip_impulse(m, 1e-3, joints="free")
    res = simulate(m, 1.0, x0=x0, method="rk4", dt=2e-3, substeps=1)
    assert res.status == "failed" and not res.success
    assert 1 < res.t.size < 501
    assert np.all(np.isfinite(res.x))
    assert "integration stopped at t =" in res.message and "kept" in res.message


def test_auto_substeps_keep_rk4_stable():
    m = model("table1")
    x0 = tip_impulse(m, 1e-3, joints="free")
    res = simulate(m, 0.2, x0=x0, method="rk4", dt=2e-3)
    assert res.status == "success"
    # highest free mode 372 Hz: omega h = 4.7 at 2 ms, <= 2.5 needs 2 substeps
    assert res.metadata["substeps"] == 2


@pytest.mark.parametrize("kwargs, message", [
    (dict(duration=-1.0), "duration must be > 0"),
    (dict(duration=float("nan")), "duration must be finite"),
    (dict(x0=[float("nan")] + [0.0] * 9), "initial state must be finite"),
    (dict(x0=[0.0] * 9), "x0 has the wrong size"),
    (dict(joints="welded"), "unknown joint mode 'welded'"),
    (dict(joints="prescribed"), "no motion is given"),
    (dict(joints="free", torque=0.1), "needs the joint mode 'torque'"),
    (dict(method="euler"), "unknown method 'euler'"),
    (dict(rtol=0.0), "rtol must be > 0"),
    (dict(dt=0.0), "dt must be > 0"),
    (dict(limits=(0.5, -0.5)), "need lo < hi"),
    (dict(x0=[0.0] * 5 + [0.1] + [0.0] * 4, joints="locked"), "is locked but"),
])
def test_bad_input_is_a_clear_error(kwargs, message):
    m = model("table1")
    kw = {"duration": 1.0, **kwargs}
    duration = kw.pop("duration")
    with pytest.raises(ValueError, match=message):
        simulate(m, duration, **kw)


def test_base_motion_needs_the_full_formulation():
    with pytest.raises(ValueError, match="no base-motion terms"):
        simulate(model("paper-eq17"), 1.0, base=BaseMotion(slew=rest_to_rest(1.0, 1.0)))
