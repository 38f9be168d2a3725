"""Kernels of the sampled plant: the rig (mechanism + velocity servo + sensor chain) held
over each sample and stepped by RK4, one sample at a time or a whole run in one call.

This module is a *template*, compiled once per model structure: :mod:`fsms.simulate.plant`
writes the structure's sizes and its model functions in flat form (``mm_w``, ``vt_w``,
``out_w`` from :mod:`fsms.model.codegen`, reading and writing the work array ``wk`` at the
``W_*`` offsets below) and then this file's text, unchanged, into one module that
:mod:`fsms.jit.modules` loads, so numba caches the machine code on disk.  Imported on its
own (lint, tests) it has placeholders instead (:mod:`fsms.jit.template`).  Without numba
the same code runs as plain Python.  The hardware equations are :mod:`fsms.rig`'s, compiled
here; linear solves and RK4 stages are :mod:`fsms.jit`'s.

Data layout (built by :class:`fsms.simulate.plant.VirtualPlant`):
  cf (float64): p[NP] | K[N*N] | D[N*N] | b[N] (input column of joint 1)
                | j_tip[N] (d tip displacement / dq: a transverse tip force's column)
                | servo vector (fsms.rig.servo) | sensor vector (fsms.rig.sensors)
                | base at rest[5] | signal data of the base motion (from OFF_SIG)
  ci (int64):   servo states | accelerometer-chain states | n_terms | kinds | channels
                | offsets (the base motion's signal terms, fsms.simulate._signals; channel
                0 = radial position r(t) - r0, channel 1 = slew angle theta(t))
  x (state):    q[N] | qd[N] | servo states | accelerometer-chain states

The base (the macro manipulator carrying the beam clamp) is at rest unless the signal terms
describe a prescribed motion: then every evaluation at time t puts [r0 + r(t), r'(t),
r''(t), theta'(t), theta''(t)] where the model functions read the base, and the model's
base forcing enters the right-hand side (the engine's convention, fsms.simulate._kernels).

A tip force is piecewise constant: ``tb`` its breakpoints (increasing), ``fv[i]`` its value
on [tb[i], tb[i+1]) and zero before tb[0] (fv[-1] is the value after the last one).

The sampled run (:func:`run`, and :func:`begin_sample` / :func:`end_sample` around a
controller written in Python) records at each sample time t_k, in this order: an ideal
tap ``imp[k]`` if any, the state, the sensor voltages (computed with the command held so
far, as a DAQ reads them; through the ADC when ``conv`` asks), then the command (the
compiled linear law, the excitation ``va_in[k]`` and the experiment's output feedback,
through the DAC when ``conv`` asks), the servo torque and amplifier voltage under it; then
holds the command until t_{k+1}.  Record row: pot, acc, gauge, Va, torque, e.
"""

import math

import numpy as np

from fsms.jit import integrate, linalg
from fsms.jit.backend import njit
from fsms.jit.template import no_model, provided
from fsms.rig import adc as _adc
from fsms.rig import sensors as _sensors
from fsms.rig import servo as _servo
from fsms.rig.sensors import (
    SEN_ACC_D,
    SEN_GAUGE_GAIN,
    SEN_POT_GAIN,
    SEN_POT_OFFSET,
    SEN_SIZE,
)
from fsms.rig.servo import SV_BADD, SV_JADD, SV_SIZE
from fsms.simulate._signals import eval_channels

# the structure (sizes) and the flat model functions of the generated part
N, NL, NM, NP, NOUT, HAS_BASE = provided(globals(), {"N": 1, "NL": 1, "NM": 0, "NP": 0,
                                                     "NOUT": 0, "HAS_BASE": False})
mm_w, vt_w, bf_w, out_w, sens_w = provided(globals(), dict.fromkeys(
    ("mm_w", "vt_w", "bf_w", "out_w", "sens_w"), no_model))



def _inlined(fn):
    """``fn`` compiled into its callers here: the loops over N (a constant of this module)
    unroll, and the right-hand side, evaluated millions of times per run, pays no calls
    (in numba each call with array arguments also updates their reference counts)."""
    return njit(inline="always")(getattr(fn, "py_func", fn))


# the rig's equations (fsms.rig), the shared Cholesky solve and RK4 stages (fsms.jit),
# compiled for these kernels
servo_law = _inlined(_servo.servo_law)
acc_chain_derivative = _inlined(_sensors.acc_chain_derivative)
chol_solve = _inlined(linalg.chol_solve)
rk4_stage = _inlined(integrate.rk4_stage)
rk4_combine = _inlined(integrate.rk4_combine)

# array types of the entry points' signatures
_V = "float64[::1]"
_I = "int64[::1]"
_M = "float64[:, ::1]"
_STANDALONE = mm_w is no_model


def _entry(signature: str):
    """An entry point: compiled for ``signature`` when the generated module loads (inside
    the loader's compile notice, and never later inside a real-time loop); the template
    imported on its own compiles nothing."""
    return njit(signature=None if _STANDALONE else signature)
acc_voltage = njit(_sensors.acc_voltage)
pot_voltage = njit(_sensors.pot_voltage)
gauge_voltage = njit(_sensors.gauge_voltage)
quantize = njit(_adc.quantize)

OFF_K = NP
OFF_D = OFF_K + N * N
OFF_B = OFF_D + N * N
OFF_JT = OFF_B + N
OFF_SV = OFF_JT + N
OFF_SEN = OFF_SV + SV_SIZE
OFF_BASE = OFF_SEN + SEN_SIZE
OFF_SIG = OFF_BASE + 5
CF_SIZE = OFF_SIG  # without the base motion's signal data

CI_NS = 0
CI_NA = 1
CI_NT = 2  # signal terms of the base motion (0: at rest)
CI_TERMS = 3
NCH = 2  # base-motion channels: radial position, slew angle
CH_R = 0
CH_TH = 1

# work array layout (the offsets the flat model functions read and write)
W_M = 0
W_HV = W_M + N * N
W_FB = W_HV + N
W_Y = W_FB + N
W_QS = W_Y + NOUT
W_QDS = W_QS + N
W_QDD = W_QDS + N
W_BASE = W_QDD + N
W_R = W_BASE + 5
W_YS = W_R + N  # the sensed outputs: strain, tip acceleration (sens_w)
W_CH = W_YS + 2  # the base-motion channels' value, rate, acceleration
W_SIZE = W_CH + 3 * NCH

# measurements a compiled law reads: pot, acc, gauge, then q[N], qd[N]
NZ = 3 + 2 * N
# record row
R_POT, R_ACC, R_GAUGE, R_VA, R_TAU, R_E = 0, 1, 2, 3, 4, 5
NREC = 6
# conv: ADC full scale, ADC lsb, DAC full scale, DAC lsb (0: that converter is ideal)
C_ADC_FS, C_ADC_LSB, C_DAC_FS, C_DAC_LSB, C_USE_ADC, C_USE_DAC = 0, 1, 2, 3, 4, 5


@_entry(f"void({_V}, {_V})")
def init_work(cf, wk):
    """Put the base at rest where the output functions read it."""
    for i in range(5):
        wk[W_BASE + i] = cf[OFF_BASE + i]


@njit(inline="always")
def set_base(cf, ci, t, wk):
    """The base's state at time ``t`` where the model functions read it; True if the base
    moves (a prescribed motion: its forcing enters the equations)."""
    for i in range(5):
        wk[W_BASE + i] = cf[OFF_BASE + i]
    nt = ci[CI_NT]
    if nt == 0:
        return False
    eval_channels(t, ci, CI_TERMS, nt, cf, OFF_SIG, NCH, wk, W_CH)
    wk[W_BASE] += wk[W_CH + 3 * CH_R]
    wk[W_BASE + 1] = wk[W_CH + 3 * CH_R + 1]
    wk[W_BASE + 2] = wk[W_CH + 3 * CH_R + 2]
    wk[W_BASE + 3] = wk[W_CH + 3 * CH_TH + 1]
    wk[W_BASE + 4] = wk[W_CH + 3 * CH_TH + 2]
    return True


def derivative(cf, ci, t, x, va, ftip, wk, dx, j0):
    """dx/dt of the rig at time ``t`` (into ``dx[j0:]``) with servo reference ``va`` and a
    transverse force ``ftip`` (N) on the beam tip; returns the tip acceleration (m/s^2).
    Leaves the strain and the tip acceleration at ``wk[W_YS:]``."""
    ns = ci[CI_NS]
    moving = set_base(cf, ci, t, wk)
    for i in range(N):
        wk[W_QS + i] = x[i]
        wk[W_QDS + i] = x[N + i]
    mm_w(cf, wk)
    wk[W_M] += cf[OFF_SV + SV_JADD]
    vt_w(cf, wk)
    if HAS_BASE and moving:
        bf_w(cf, wk)
    tau, _e = servo_law(cf, OFF_SV, x, 2 * N, va, x[N], dx, j0 + 2 * N)
    for i in range(N):
        s = -wk[W_HV + i]
        if HAS_BASE and moving:
            s += wk[W_FB + i]
        for j in range(N):
            s -= cf[OFF_D + i * N + j] * x[N + j] + cf[OFF_K + i * N + j] * x[j]
        wk[W_R + i] = s + cf[OFF_B + i] * tau + cf[OFF_JT + i] * ftip
    wk[W_R] -= cf[OFF_SV + SV_BADD] * x[N]
    chol_solve(wk, W_M, W_R, N)
    for i in range(N):
        dx[j0 + i] = x[N + i]
        dx[j0 + N + i] = wk[W_R + i]
        wk[W_QDD + i] = wk[W_R + i]
    sens_w(cf, wk)
    acc = wk[W_YS + 1]
    acc_chain_derivative(cf, OFF_SEN, x, 2 * N + ns, acc, dx, j0 + 2 * N + ns)
    return acc


rhs = _inlined(derivative)  # the RK4 stages: millions of calls per run
derivative_c = njit(derivative)  # the sensor reads: once or twice per sample


@_entry(f"int64({_V}, {_I}, {_V}, float64, float64, float64, float64, float64, {_V}, {_V}, "
        f"{_V})")
def advance(cf, ci, x, t, duration, va, ftip, h_max, wk, kk, xs):
    """Advance ``x`` in place from time ``t`` by ``duration`` s with a constant command and
    tip force (classic RK4 in equal steps no longer than ``h_max``); returns the number of
    steps."""
    if duration <= 0.0:
        return 0
    nx = x.shape[0]
    steps = int(math.ceil(duration / h_max - 1e-9))
    if steps < 1:
        steps = 1
    h = duration / steps
    for n_step in range(steps):
        ts = t + n_step * h
        # the four stages through one (inlined) right-hand side: one copy to compile
        for i in range(nx):
            xs[i] = x[i]
        for stage in range(4):
            # stage times t, t + h/2, t + h/2, t + h (the base motion's clock)
            tc = ts if stage == 0 else (ts + h if stage == 3 else ts + 0.5 * h)
            rhs(cf, ci, tc, xs, va, ftip, wk, kk, stage * nx)
            if stage < 3:
                rk4_stage(x, kk, stage * nx, h if stage == 2 else 0.5 * h, xs, nx)
        rk4_combine(x, kk, h, nx)
    return steps


@njit(inline="always")
def force_at(tb, fv, t):
    """The tip force (N) at time ``t``."""
    f = 0.0
    for i in range(tb.shape[0]):
        if tb[i] <= t:
            f = fv[i]
        else:
            break
    return f


@_entry(f"int64({_V}, {_I}, {_V}, float64, float64, float64, {_V}, {_V}, float64, {_V}, {_V}, "
        f"{_V})")
def hold(cf, ci, x, t, t_end, va, tb, fv, h_max, wk, kk, xs):
    """Hold ``va`` from ``t`` to ``t_end``: RK4 pieces between the tip force's breakpoints
    (each with the force of its midpoint); returns the number of RK4 steps."""
    steps = 0
    a = t
    for i in range(tb.shape[0]):
        b = tb[i]
        if a < b < t_end:
            steps += advance(cf, ci, x, a, b - a, va, force_at(tb, fv, 0.5 * (a + b)),
                             h_max, wk, kk, xs)
            a = b
    if t_end > a:
        steps += advance(cf, ci, x, a, t_end - a, va, force_at(tb, fv, 0.5 * (a + t_end)),
                         h_max, wk, kk, xs)
    return steps


@njit(inline="always")
def read_sensors(cf, ci, x, acc, wk):
    """(pot, acc, gauge) voltages at ``x``, after :func:`derivative` of ``x`` (whose tip
    acceleration is ``acc`` and whose outputs are in ``wk``)."""
    pot = pot_voltage(x[0], cf[OFF_SEN + SEN_POT_GAIN], cf[OFF_SEN + SEN_POT_OFFSET])
    accv = acc_voltage(cf, OFF_SEN, x, 2 * N + ci[CI_NS], acc)
    gauge = gauge_voltage(wk[W_YS], cf[OFF_SEN + SEN_GAUGE_GAIN])
    return pot, accv, gauge


@_entry(f"{_V}({_V}, {_I}, float64, {_V}, float64, float64, {_V}, {_V}, {_V}, "
        f"{_V})")
def sensor_values(cf, ci, t, x, va, ftip, wk, dx, x2, out):
    """Sensor voltages [pot, acc, gauge] at time ``t`` and state ``x``, their time
    derivatives in out[3:6] (difference along the state derivative) and the true strain
    in out[6]."""
    eps = 1e-7
    acc = derivative_c(cf, ci, t, x, va, ftip, wk, dx, 0)
    pot, accv, gauge = read_sensors(cf, ci, x, acc, wk)
    out[0] = pot
    out[1] = accv
    out[2] = gauge
    out[6] = wk[W_YS]
    for i in range(x.shape[0]):
        x2[i] = x[i] + eps * dx[i]
    acc = derivative_c(cf, ci, t + eps, x2, va, ftip, wk, dx, 0)
    pot, accv, gauge = read_sensors(cf, ci, x2, acc, wk)
    out[3] = (pot - out[0]) / eps
    out[4] = (accv - out[1]) / eps
    out[5] = (gauge - out[2]) / eps
    return out


@_entry(f"void({_V}, {_I}, float64, {_V}, float64, {_V})")
def tip_impulse(cf, ci, t, x, impulse, wk):
    """An ideal transverse impulse (N s) on the beam tip at time ``t``:
    qd += M(q)^-1 j_tip impulse."""
    set_base(cf, ci, t, wk)
    for i in range(N):
        wk[W_QS + i] = x[i]
    mm_w(cf, wk)
    wk[W_M] += cf[OFF_SV + SV_JADD]
    for i in range(N):
        wk[W_R + i] = cf[OFF_JT + i] * impulse
    linalg.chol_solve(wk, W_M, W_R, N)  # once per tap: the shared compiled solve
    for i in range(N):
        x[N + i] += wk[W_R + i]


@njit(inline="always")
def servo_at(cf, x, va, scratch):
    """(joint torque, amplifier voltage) of the servo at ``x`` under ``va``."""
    return servo_law(cf, OFF_SV, x, 2 * N, va, x[N], scratch, 0)


@_entry(f"void({_V}, {_I}, {_V}, int64, float64, float64, {_V}, {_V}, {_V}, {_V}, {_M}, {_M}, "
        f"{_M}, {_V}, {_V}, {_V})")
def begin_sample(cf, ci, x, k, t, va_held, tb, fv, imp, conv, Q, QD, R, z, wk, dx):
    """Sample k at time t: the ideal tap, the state and the sensors (see module
    docstring); the measurements a law reads are left in ``z``."""
    if imp[k] != 0.0:
        tip_impulse(cf, ci, t, x, imp[k], wk)
    for i in range(N):
        Q[k, i] = x[i]
        QD[k, i] = x[N + i]
    if cf[OFF_SEN + SEN_ACC_D] != 0.0:  # the reading has the tip acceleration in it
        acc = derivative_c(cf, ci, t, x, va_held, force_at(tb, fv, t), wk, dx, 0)
    else:  # only the strain (a function of q) and the chain's states
        set_base(cf, ci, t, wk)
        for i in range(N):
            wk[W_QS + i] = x[i]
            wk[W_QDS + i] = x[N + i]
        sens_w(cf, wk)
        acc = 0.0
    pot, accv, gauge = read_sensors(cf, ci, x, acc, wk)
    if conv[C_USE_ADC] != 0.0:
        pot = quantize(pot, conv[C_ADC_FS], conv[C_ADC_LSB])
        accv = quantize(accv, conv[C_ADC_FS], conv[C_ADC_LSB])
        gauge = quantize(gauge, conv[C_ADC_FS], conv[C_ADC_LSB])
    R[k, R_POT] = pot
    R[k, R_ACC] = accv
    R[k, R_GAUGE] = gauge
    z[0] = pot
    z[1] = accv
    z[2] = gauge
    for i in range(2 * N):
        z[3 + i] = x[i]


@_entry(f"Tuple((int64, float64, int64))({_V}, {_I}, {_V}, int64, float64, float64, float64, "
        f"{_V}, {_V}, {_V}, {_V}, {_V}, float64, {_M}, {_V}, boolean, {_V}, {_V}, {_V})")
def end_sample(cf, ci, x, k, t, t_next, u_law, va_in, fb, conv, tb, fv, h_max, R, z,
               last, wk, kk, xs):
    """The command of sample k (``u_law`` + excitation + output feedback, DAC), the servo
    under it, and the hold until ``t_next`` (none when ``last``).  Returns (RK4 steps,
    the command, 1 if it was not finite and replaced by zero)."""
    va = u_law + va_in[k] + fb[NZ]
    for i in range(NZ):
        va += fb[i] * z[i]
    bad = 0
    if not math.isfinite(va):
        va = 0.0
        bad = 1
    if conv[C_USE_DAC] != 0.0:
        va = quantize(va, conv[C_DAC_FS], conv[C_DAC_LSB])
    tau, e = servo_at(cf, x, va, xs)
    R[k, R_VA] = va
    R[k, R_TAU] = tau
    R[k, R_E] = e
    steps = 0
    if not last:
        steps = hold(cf, ci, x, t, t_next, va, tb, fv, h_max, wk, kk, xs)
    return steps, va, bad


begin_inlined = _inlined(begin_sample)  # the compiled loop pays no calls per sample
end_inlined = _inlined(end_sample)


@njit(inline="always")
def linear_law(z, xl, sel, Ad, Bd, C, Du, L, K, F, law, innov, xf):
    """One sample of a compiled linear law: observer correction xf = xl + L (z[sel] - C xl
    - Du u_prev), command u = sat(c + F z - K xf), prediction xl = Ad xf + Bd u.
    ``law`` = [limit, c, u_prev].  Returns (u, 1 if it was not finite and set to zero)."""
    nxl = xl.shape[0]
    u_prev = law[2]
    for j in range(sel.shape[0]):
        s = z[sel[j]] - Du[j] * u_prev
        for i in range(nxl):
            s -= C[j, i] * xl[i]
        innov[j] = s
    for i in range(nxl):
        s = xl[i]
        for j in range(sel.shape[0]):
            s += L[i, j] * innov[j]
        xf[i] = s
    u = law[1]
    for i in range(z.shape[0]):
        u += F[i] * z[i]
    for i in range(nxl):
        u -= K[i] * xf[i]
    lim = law[0]
    if u > lim:
        u = lim
    elif u < -lim:
        u = -lim
    bad = 0
    if not math.isfinite(u):
        u = 0.0
        bad = 1
    for i in range(nxl):
        s = Bd[i] * u
        for j in range(nxl):
            s += Ad[i, j] * xf[j]
        xl[i] = s
    law[2] = u
    return u, bad


@_entry(f"Tuple((int64, float64, int64))({_V}, {_I}, {_V}, float64, float64, int64, float64, "
        f"float64, {_V}, {_V}, {_V}, {_V}, {_V}, {_V}, boolean, {_V}, {_I}, {_M}, {_V}, {_M}, "
        f"{_V}, {_M}, {_V}, {_V}, {_V}, {_M}, {_M}, {_M})")
def run(cf, ci, x, t0, dt, m, h_max, va_held, tb, fv, imp, va_in, fb, conv, use_law, xl, sel,
        Ad, Bd, C, Du, L, K, F, law, Q, QD, R):
    """A whole sampled run of ``m`` samples from ``x`` at ``t0`` (see module docstring),
    the linear law in the loop when ``use_law``.  Returns (RK4 steps, last command,
    non-finite commands replaced)."""
    nx = x.shape[0]
    wk = np.zeros(W_SIZE)
    init_work(cf, wk)
    kk = np.zeros(4 * nx)
    xs = np.zeros(nx)
    dx = np.zeros(nx)
    z = np.zeros(NZ)
    innov = np.zeros(max(sel.shape[0], 1))
    xf = np.zeros(max(xl.shape[0], 1))
    steps = 0
    bad = 0
    va = va_held
    for k in range(m):
        t = t0 + k * dt
        begin_inlined(cf, ci, x, k, t, va, tb, fv, imp, conv, Q, QD, R, z, wk, dx)
        u = 0.0
        if use_law:
            u, b = linear_law(z, xl, sel, Ad, Bd, C, Du, L, K, F, law, innov, xf)
            bad += b
        s, va, b = end_inlined(cf, ci, x, k, t, t0 + (k + 1) * dt, u, va_in, fb, conv, tb,
                               fv, h_max, R, z, k == m - 1, wk, kk, xs)
        steps += s
        bad += b
    return steps, va, bad


@_entry(f"void({_V}, {_I}, {_V}, {_M}, {_M}, {_M}, {_M}, {_V}, {_M}, {_M})")
def post(cf, ci, T, Q, QD, QDD, Y, E, CM, BASE):
    """Model outputs, energy (with the rotor's inertia at the joint; relative to the
    base), coupling momentum and the base's state of each recorded sample (times ``T``)."""
    wk = np.zeros(W_SIZE)
    init_work(cf, wk)
    jadd = cf[OFF_SV + SV_JADD]
    for k in range(Q.shape[0]):
        set_base(cf, ci, T[k], wk)
        for i in range(5):
            BASE[k, i] = wk[W_BASE + i]
        for i in range(N):
            wk[W_QS + i] = Q[k, i]
            wk[W_QDS + i] = QD[k, i]
            wk[W_QDD + i] = QDD[k, i]
        mm_w(cf, wk)
        out_w(cf, wk)
        for i in range(NOUT):
            Y[k, i] = wk[W_Y + i]
        e = 0.5 * jadd * QD[k, 0] * QD[k, 0]
        for i in range(N):
            for j in range(N):
                e += 0.5 * QD[k, i] * wk[W_M + i * N + j] * QD[k, j] \
                    + 0.5 * Q[k, i] * cf[OFF_K + i * N + j] * Q[k, j]
        E[k] = e
        for i in range(NM):
            s = 0.0
            for j in range(NL):
                s += wk[W_M + (NL + i) * N + j] * QD[k, j]
            CM[k, i] = s
