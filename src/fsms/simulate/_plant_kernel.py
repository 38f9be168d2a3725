"""Integration kernel of the virtual rig (template; see :mod:`fsms.simulate.plant`).

This file is not used as it stands: :func:`fsms.simulate.plant.plant_kernels` writes
it, followed by the model's generated source (which defines ``mass_matrix``,
``velocity_terms`` and ``outputs``), into one module file in the model cache and compiles
every function with ``numba.njit(cache=True)`` (plain Python without numba).

State ``x = [q (n), qd (n), servo states (ns), accelerometer-chain states (na)]``.  The
packed servo vector ``sv`` holds::

    0 mode (0 velocity, 1 current)   1 eta*efficiency*K_t   2 K_v   3 K_tach   4 K_i
    5 voltage limit                  6 R_a                  7 L_a   8 K_e*eta  9 K_a
    10 index of the current state (-1: none)   11 index of the integral state (-1: none)
    12 eta^2 J_m (joint inertia added)          13 eta^2 b_m (joint friction added)

and ``sen`` the sensor chain: ``[pot_gain, pot_offset, gauge_gain, i_strain, i_tip_acc,
acc_D, na, A (2x2 row-major), B (2), C (2)]``.
"""

import math

import numpy as np

# placeholders, replaced by the generated model source appended to this file
mass_matrix = velocity_terms = outputs = None


def solve_spd(M, b, out):
    """Solve M x = b for a symmetric positive definite M (Cholesky, in place on a copy)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]
    return out


def servo_torque(sv, x, base, va, qd1, dx):
    """Joint torque of the servo; writes the servo-state derivatives into dx[base:]."""
    if sv[0] == 1.0:
        return sv[1] * sv[9] * va
    ii = int(sv[10])
    iz = int(sv[11])
    err = va - sv[3] * qd1
    e = sv[2] * err
    if iz >= 0:
        e += sv[2] * sv[4] * x[base + iz]
        sat = abs(e) >= sv[5] and ((err > 0) == (e > 0)) and err != 0.0
        dx[base + iz] = 0.0 if sat else err
    if e > sv[5]:
        e = sv[5]
    elif e < -sv[5]:
        e = -sv[5]
    back = sv[8] * qd1
    if ii >= 0:
        cur = x[base + ii]
        dx[base + ii] = (e - sv[6] * cur - back) / sv[7]
    else:
        cur = (e - back) / sv[6]
    return sv[1] * cur


def derivative(x, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, Mw, rhs, qdd, yw, dx):
    """dx/dt of the rig with servo command ``va`` and a transverse force ``ftip`` (N) on the
    beam tip (generalized force ``jac * ftip``); returns the tip acceleration (m/s^2)."""
    q = x[0:n]
    qd = x[n:2 * n]
    mass_matrix(q, p, Mw)
    Mw[0, 0] += sv[12]
    velocity_terms(q, qd, p, rhs)
    tau = servo_torque(sv, x, 2 * n, va, qd[0], dx)
    for i in range(n):
        s = -rhs[i]
        for j in range(n):
            s -= D[i, j] * qd[j] + K[i, j] * q[j]
        rhs[i] = s + b0[i] * tau + jac[i] * ftip
    rhs[0] -= sv[13] * qd[0]
    solve_spd(Mw, rhs, qdd)
    for i in range(n):
        dx[i] = qd[i]
        dx[n + i] = qdd[i]
    outputs(q, qd, qdd, base_v, p, yw)
    acc = yw[int(sen[4])]
    na = int(sen[6])
    ia = 2 * n + ns
    for i in range(na):
        s = sen[11 + i] * acc
        for j in range(na):
            s += sen[7 + 2 * i + j] * x[ia + j]
        dx[ia + i] = s
    return acc


def advance(x, duration, va, ftip, h_max, n, ns, p, K, D, b0, jac, sv, sen, base_v):
    """Advance ``x`` in place by ``duration`` s with a constant command (classic RK4 in
    equal steps no longer than ``h_max``)."""
    if duration <= 0.0:
        return 0
    m = x.shape[0]
    steps = int(math.ceil(duration / h_max - 1e-9))
    if steps < 1:
        steps = 1
    h = duration / steps
    Mw = np.zeros((n, n))
    rhs = np.zeros(n)
    qdd = np.zeros(n)
    yw = np.zeros(64)
    k1 = np.zeros(m)
    k2 = np.zeros(m)
    k3 = np.zeros(m)
    k4 = np.zeros(m)
    xt = np.zeros(m)
    for _ in range(steps):
        derivative(x, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, Mw, rhs, qdd, yw, k1)
        for i in range(m):
            xt[i] = x[i] + 0.5 * h * k1[i]
        derivative(xt, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, Mw, rhs, qdd, yw, k2)
        for i in range(m):
            xt[i] = x[i] + 0.5 * h * k2[i]
        derivative(xt, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, Mw, rhs, qdd, yw, k3)
        for i in range(m):
            xt[i] = x[i] + h * k3[i]
        derivative(xt, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, Mw, rhs, qdd, yw, k4)
        for i in range(m):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return steps


def sensor_values(x, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, out):
    """Sensor voltages [pot, acc, gauge] at ``x`` and their time derivatives in out[3:6]
    (difference along the state derivative), plus the true strain in out[6]."""
    m = x.shape[0]
    Mw = np.zeros((n, n))
    rhs = np.zeros(n)
    qdd = np.zeros(n)
    yw = np.zeros(64)
    dx = np.zeros(m)
    x2 = np.zeros(m)
    eps = 1e-7
    for stage in range(2):
        xs = x if stage == 0 else x2
        acc = derivative(xs, va, ftip, n, ns, p, K, D, b0, jac, sv, sen, base_v, Mw, rhs, qdd, yw,
                         dx)
        na = int(sen[6])
        ia = 2 * n + ns
        acc_v = sen[5] * acc
        for j in range(na):
            acc_v += sen[13 + j] * xs[ia + j]
        pot = sen[0] * xs[0] + sen[1]
        gauge = sen[2] * yw[int(sen[3])]
        if stage == 0:
            out[0] = pot
            out[1] = acc_v
            out[2] = gauge
            out[6] = yw[int(sen[3])]
            for i in range(m):
                x2[i] = x[i] + eps * dx[i]
        else:
            out[3] = (pot - out[0]) / eps
            out[4] = (acc_v - out[1]) / eps
            out[5] = (gauge - out[2]) / eps
    return out
