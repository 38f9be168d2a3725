# ruff: noqa: F821
# Simulation kernels: right-hand side, Jacobian, fixed-step and adaptive integrators.
#
# This file is a *template*.  fsms.simulate._backend appends it to a header that defines
# the structure constants (N, NL, NM, NP, NOUT, HAS_BASE), the Runge-Kutta tableaus
# (DOP_*, RK_*), ``np``, ``math``, ``njit``, ``eval_channels`` and the model functions in
# flat form (mm_w, vt_w, bf_w, out_w: the generated source of fsms.model.compile with its
# array arguments replaced by offsets into ``cf`` and the work array ``wk``).  The result
# is written to a file and imported, so numba caches the machine code on disk
# (fsms.model.jit).  Without numba the same code runs as plain Python.
#
# Everything is indexed with offsets into a few flat arrays instead of slicing views:
# in numba every array view or array argument costs reference-count updates (atomic
# instructions), which measured as most of the run time of a 5-DOF right-hand side.
#
# Data layout (built by fsms.simulate._backend.pack):
#   cf (float64): p[NP] | K[N*N] | D[N*N] | B[N*NL] | base at rest[5] | q0 of joints[NL]
#                 | signal data
#   ci (int64):   joint mode[NL] | flags | n_terms | kinds | channels | offsets
#   channels:     torque of joint j = j, prescribed motion of joint j = NL + j,
#                 radial position = 2 NL, slew angle = 2 NL + 1

NX = 2 * N
NCH = 2 * NL + 2
CH_TQ = 0
CH_PR = NL
CH_R = 2 * NL
CH_TH = 2 * NL + 1

OFF_K = NP
OFF_D = NP + N * N
OFF_B = NP + 2 * N * N
OFF_BASE = OFF_B + N * NL
OFF_Q0 = OFF_BASE + 5
OFF_SIG = OFF_Q0 + NL

CI_FLAGS = NL
CI_NT = NL + 1
CI_TERMS = NL + 2
FLAG_BASE_MOVING = 1
FLAG_DAMPED = 2

# joint modes
J_TORQUE = 0      # torque from the signal channel (a free joint has no terms: torque 0)
J_LOCKED = 1      # held at its angle; the locking torque is an output
J_PRESCRIBED = 2  # angle q0 + s(t), rate s'(t), acceleration s''(t) from its channel
J_ACCEL = 3       # acceleration given from outside (state feedback, Python path)
J_TORQUE_EXT = 4  # torque given from outside (Python callable)

# work array layout
W_M = 0
W_A = W_M + N * N
W_HV = W_A + N * N
W_FB = W_HV + N
W_R = W_FB + N
W_CH = W_R + N
W_QS = W_CH + 3 * NCH
W_QDS = W_QS + N
W_U = W_QDS + N
W_AJ = W_U + NL
W_BASE = W_AJ + NL
W_QDD = W_BASE + 5
W_TAU = W_QDD + N
W_Y = W_TAU + NL
W_SIZE = W_Y + NOUT

# integrator status codes
ST_OK = 0
ST_EVENT = 1
ST_SMALL_STEP = -1
ST_MAX_STEPS = -2
ST_NONFINITE = -3
ST_SINGULAR = -4

LIM_NONE = 0
LIM_STOP = 1
LIM_LOCK = 2

# explicit signatures of the inner functions (see fsms.model.jit.njit)
_V = "float64[::1]"
SIG_LU_SOLVE = f"boolean({_V}, int64, int64, int64)"
SIG_CHOL_SOLVE = SIG_LU_SOLVE
SIG_KNOWN = "boolean(int64)"
SIG_ACCEL = (f"boolean(float64, {_V}, int64, {_V}, int64[::1], {_V}, boolean, {_V}, {_V}, "
             f"{_V}, int64)")
SIG_TORQUES_AT = f"void({_V}, int64[::1], float64, {_V}, {_V})"
SIG_IMPACT = f"boolean({_V}, int64[::1], {_V}, int64)"
SIG_RK4_SUBSTEP = (f"boolean({_V}, int64[::1], {_V}, float64, float64, {_V}, {_V}, {_V}, "
                   f"{_V}, {_V})")
SIG_HERMITE = f"float64({_V}, {_V}, {_V}, {_V}, float64, float64, int64)"
SIG_CROSSING = f"Tuple((int64, float64))(float64[:, ::1], int64[::1], int64[::1], {_V}, {_V})"
SIG_DENSE_EVAL = f"void(int64, {_V}, {_V}, float64, float64, {_V}, int64, int64)"

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0

# the flat model functions mm_w, vt_w, bf_w, out_w (inlined) and mm_c, vt_c, bf_c, out_c
# (called) are inserted at the next line
# @@MODEL_FUNCTIONS@@


@njit(signature=SIG_LU_SOLVE)
def _lu_solve(wk, a0, b0, n):
    """Solve A z = b in place (A at wk[a0:], row-major; b at wk[b0:]) by Gaussian
    elimination with partial pivoting.  False if A is singular."""
    for k in range(n):
        piv = k
        big = abs(wk[a0 + k * n + k])
        for i in range(k + 1, n):
            v = abs(wk[a0 + i * n + k])
            if v > big:
                big = v
                piv = i
        if big == 0.0:
            return False
        if piv != k:
            for j in range(n):
                tmp = wk[a0 + k * n + j]
                wk[a0 + k * n + j] = wk[a0 + piv * n + j]
                wk[a0 + piv * n + j] = tmp
            tmp = wk[b0 + k]
            wk[b0 + k] = wk[b0 + piv]
            wk[b0 + piv] = tmp
        inv = 1.0 / wk[a0 + k * n + k]
        wk[a0 + k * n + k] = inv
        for i in range(k + 1, n):
            f = wk[a0 + i * n + k] * inv
            if f != 0.0:
                for j in range(k + 1, n):
                    wk[a0 + i * n + j] -= f * wk[a0 + k * n + j]
                wk[b0 + i] -= f * wk[b0 + k]
    for i in range(n - 1, -1, -1):
        s = wk[b0 + i]
        for j in range(i + 1, n):
            s -= wk[a0 + i * n + j] * wk[b0 + j]
        wk[b0 + i] = s * wk[a0 + i * n + i]
    return True


@njit(signature=SIG_CHOL_SOLVE)
def _chol_solve(wk, m0, b0, n):
    """Solve M z = b in place for symmetric positive definite M (at wk[m0:]; Cholesky
    factor in the lower triangle, reciprocal pivots on the diagonal).  False if M is not
    positive definite."""
    for j in range(n):
        s = wk[m0 + j * n + j]
        for k in range(j):
            s -= wk[m0 + j * n + k] * wk[m0 + j * n + k]
        if not s > 0.0:
            return False
        inv = 1.0 / math.sqrt(s)
        wk[m0 + j * n + j] = inv
        for i in range(j + 1, n):
            s = wk[m0 + i * n + j]
            for k in range(j):
                s -= wk[m0 + i * n + k] * wk[m0 + j * n + k]
            wk[m0 + i * n + j] = s * inv
    for i in range(n):
        s = wk[b0 + i]
        for k in range(i):
            s -= wk[m0 + i * n + k] * wk[b0 + k]
        wk[b0 + i] = s * wk[m0 + i * n + i]
    for i in range(n - 1, -1, -1):
        s = wk[b0 + i]
        for k in range(i + 1, n):
            s -= wk[m0 + k * n + i] * wk[b0 + k]
        wk[b0 + i] = s * wk[m0 + i * n + i]
    return True


@njit(signature=SIG_KNOWN)
def _known(mode):
    return mode == J_LOCKED or mode == J_PRESCRIBED or mode == J_ACCEL


@njit(signature=SIG_ACCEL)
def accel(t, x, x0, cf, ci, wk, hold, u_ext, a_ext, out, o0):
    """x' = f(t, x) for the state at x[x0:x0+NX], written to out[o0:o0+NX].  The
    substituted q, qd, the accelerations, the joint torques and the base motion are left
    in wk.  Returns False if the system matrix is singular.

    Unknowns are qdd of free/torque joints and of all modes, and the torque of every
    locked/prescribed joint; the known joint accelerations a_K move to the right side:
    [M[:, U], -B[:, K]] [qdd_U; u_K] = B[:, T] u_T + f_base - h - D qd - K q - M[:, K] a_K.
    """
    nt = ci[CI_NT]
    if nt > 0:
        eval_channels(t, ci, CI_TERMS, nt, cf, OFF_SIG, NCH, wk, W_CH)
    nknown = 0
    for i in range(N):
        wk[W_QS + i] = x[x0 + i]
        wk[W_QDS + i] = x[x0 + N + i]
    for j in range(NL):
        mode = ci[j]
        uj = 0.0
        aj = 0.0
        if mode == J_TORQUE:
            if hold:
                uj = u_ext[j]
            elif nt > 0:
                uj = wk[W_CH + 3 * (CH_TQ + j)]
        elif mode == J_TORQUE_EXT:
            uj = u_ext[j]
        elif mode == J_LOCKED:
            wk[W_QDS + j] = 0.0
            nknown += 1
        elif mode == J_PRESCRIBED:
            wk[W_QS + j] = cf[OFF_Q0 + j]
            wk[W_QDS + j] = 0.0
            if nt > 0:
                c = W_CH + 3 * (CH_PR + j)
                wk[W_QS + j] += wk[c]
                wk[W_QDS + j] = wk[c + 1]
                aj = wk[c + 2]
            nknown += 1
        else:  # J_ACCEL
            aj = a_ext[j]
            nknown += 1
        wk[W_U + j] = uj
        wk[W_AJ + j] = aj
    wk[W_BASE] = cf[OFF_BASE]
    for i in range(1, 5):
        wk[W_BASE + i] = 0.0
    moving = nt > 0 and (ci[CI_FLAGS] & FLAG_BASE_MOVING) != 0
    damped = (ci[CI_FLAGS] & FLAG_DAMPED) != 0
    if moving:
        wk[W_BASE] += wk[W_CH + 3 * CH_R]
        wk[W_BASE + 1] = wk[W_CH + 3 * CH_R + 1]
        wk[W_BASE + 2] = wk[W_CH + 3 * CH_R + 2]
        wk[W_BASE + 3] = wk[W_CH + 3 * CH_TH + 1]
        wk[W_BASE + 4] = wk[W_CH + 3 * CH_TH + 2]
    mm_w(cf, wk)
    vt_w(cf, wk)
    if HAS_BASE and moving:
        bf_w(cf, wk)
    for i in range(N):
        s = -wk[W_HV + i]
        if HAS_BASE and moving:
            s += wk[W_FB + i]
        for j in range(N):
            s -= cf[OFF_K + i * N + j] * wk[W_QS + j]
        if damped:
            for j in range(N):
                s -= cf[OFF_D + i * N + j] * wk[W_QDS + j]
        for j in range(NL):
            s += cf[OFF_B + i * NL + j] * wk[W_U + j]  # u = 0 for locked/prescribed joints
        wk[W_R + i] = s
    if nknown == 0:
        ok = _chol_solve(wk, W_M, W_R, N)
        if not ok:  # not positive definite (should not happen): retry with pivoting
            mm_c(cf, wk)
            ok = _lu_solve(wk, W_M, W_R, N)
    else:
        for i in range(N):
            for c in range(N):
                if c < NL and _known(ci[c]):
                    wk[W_A + i * N + c] = -cf[OFF_B + i * NL + c]
                    wk[W_R + i] -= wk[W_M + i * N + c] * wk[W_AJ + c]
                else:
                    wk[W_A + i * N + c] = wk[W_M + i * N + c]
        ok = _lu_solve(wk, W_A, W_R, N)
    for c in range(N):
        if nknown > 0 and c < NL and _known(ci[c]):
            wk[W_QDD + c] = wk[W_AJ + c]
            wk[W_TAU + c] = wk[W_R + c]
        else:
            wk[W_QDD + c] = wk[W_R + c]
            if c < NL:
                wk[W_TAU + c] = wk[W_U + c]
        out[o0 + c] = wk[W_QDS + c]
        out[o0 + N + c] = wk[W_QDD + c]
    return ok


@njit
def rhs(cf, ci, t, x):
    """x' = f(t, x) with inputs from the signal channels (the fast path seen from Python)."""
    if x.shape[0] != NX:
        raise ValueError("x has the wrong size")
    wk = np.empty(W_SIZE)
    dx = np.empty(NX)
    accel(t, x, 0, cf, ci, wk, False, wk, wk, dx, 0)
    return dx


@njit
def rhs_into(cf, ci, t, x, out):
    """As :func:`rhs`, writing into ``out`` (no array to box for Python: the cheapest call)."""
    if x.shape[0] != NX or out.shape[0] != NX:
        raise ValueError("x or out has the wrong size (2 n entries each)")
    wk = np.empty(W_SIZE)
    accel(t, x, 0, cf, ci, wk, False, wk, wk, out, 0)


@njit
def rhs_ext(cf, ci, t, x, u_ext, a_ext, hold):
    """x' = f(t, x) with torques / accelerations given from outside (Python callables)."""
    if x.shape[0] != NX:
        raise ValueError("x has the wrong size")
    wk = np.empty(W_SIZE)
    dx = np.empty(NX)
    accel(t, x, 0, cf, ci, wk, hold, u_ext, a_ext, dx, 0)
    return dx


@njit
def jacobian(cf, ci, t, x, u_ext, a_ext, hold):
    """df/dx by central differences of the compiled right-hand side (2 NX evaluations)."""
    if x.shape[0] != NX:
        raise ValueError("x has the wrong size")
    wk = np.empty(W_SIZE)
    J = np.empty((NX, NX))
    fp = np.empty(NX)
    fm = np.empty(NX)
    xp = x.copy()
    eps = 6.0554544523933395e-06  # cube root of machine epsilon
    for j in range(NX):
        step = eps * max(1.0, abs(x[j]))
        xp[j] = x[j] + step
        accel(t, xp, 0, cf, ci, wk, hold, u_ext, a_ext, fp, 0)
        xp[j] = x[j] - step
        accel(t, xp, 0, cf, ci, wk, hold, u_ext, a_ext, fm, 0)
        xp[j] = x[j]
        for i in range(NX):
            J[i, j] = (fp[i] - fm[i]) / (2.0 * step)
    return J


@njit(signature=SIG_TORQUES_AT)
def torques_at(cf, ci, t, wk, u_out):
    """Joint torques of the signal channels at t (the value a zero-order hold keeps)."""
    nt = ci[CI_NT]
    for j in range(NL):
        u_out[j] = 0.0
    if nt > 0:
        eval_channels(t, ci, CI_TERMS, nt, cf, OFF_SIG, NCH, wk, W_CH)
        for j in range(NL):
            u_out[j] = wk[W_CH + 3 * (CH_TQ + j)]


@njit(signature=SIG_IMPACT)
def impact(cf, ci, x, joint):
    """Perfectly plastic stop of ``joint``: its rate becomes zero and the generalized
    momentum M qd changes only by the stop's impulse, which acts through B[:, joint]
    (locked and prescribed joints keep their rates and react likewise)."""
    wk = np.zeros(W_SIZE)
    for i in range(N):
        wk[W_QS + i] = x[i]
    mm_c(cf, wk)
    target = x[N:].copy()
    target[joint] = 0.0
    for i in range(N):
        s = 0.0
        for c in range(N):
            s += wk[W_M + i * N + c] * x[N + c]
        wk[W_R + i] = s
    for i in range(N):
        for c in range(N):
            if c == joint or (c < NL and _known(ci[c])):
                wk[W_A + i * N + c] = -cf[OFF_B + i * NL + c]
                wk[W_R + i] -= wk[W_M + i * N + c] * target[c]
            else:
                wk[W_A + i * N + c] = wk[W_M + i * N + c]
    ok = _lu_solve(wk, W_A, W_R, N)
    for c in range(N):
        fixed = c == joint or (c < NL and _known(ci[c]))
        x[N + c] = target[c] if fixed else wk[W_R + c]
    return ok


# ------------------------------------------------------------------ fixed step (RK4, ZOH)


@njit(signature=SIG_RK4_SUBSTEP)
def _rk4_substep(cf, ci, wk, t, h, x, u_hold, a_ext, kk, xs):
    """One classical RK4 step of size h, in place; stages in kk (4 NX)."""
    ok = accel(t, x, 0, cf, ci, wk, True, u_hold, a_ext, kk, 0)
    for i in range(NX):
        xs[i] = x[i] + 0.5 * h * kk[i]
    ok = accel(t + 0.5 * h, xs, 0, cf, ci, wk, True, u_hold, a_ext, kk, NX) and ok
    for i in range(NX):
        xs[i] = x[i] + 0.5 * h * kk[NX + i]
    ok = accel(t + 0.5 * h, xs, 0, cf, ci, wk, True, u_hold, a_ext, kk, 2 * NX) and ok
    for i in range(NX):
        xs[i] = x[i] + h * kk[2 * NX + i]
    ok = accel(t + h, xs, 0, cf, ci, wk, True, u_hold, a_ext, kk, 3 * NX) and ok
    for i in range(NX):
        x[i] += h / 6.0 * (kk[i] + 2.0 * kk[NX + i] + 2.0 * kk[2 * NX + i] + kk[3 * NX + i])
    return ok


@njit(signature=SIG_HERMITE)
def _hermite(x0, x1, f0, f1, h, s, j):
    """Cubic Hermite interpolation of component j at fraction s of a step."""
    h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s)
    h10 = s * (1.0 - s) * (1.0 - s)
    h01 = s * s * (3.0 - 2.0 * s)
    h11 = s * s * (s - 1.0)
    return h00 * x0[j] + h10 * h * f0[j] + h01 * x1[j] + h11 * h * f1[j]


@njit(signature=SIG_CROSSING)
def _crossing(lim, lim_act, ci, xa, xb):
    """First limited joint (not locked or prescribed) whose angle reaches a limit between
    the states xa and xb.  Returns (joint, limit) or (-1, 0)."""
    for j in range(NL):
        if lim_act[j] == LIM_NONE or ci[j] == J_LOCKED or ci[j] == J_PRESCRIBED:
            continue
        lo = lim[j, 0]
        hi = lim[j, 1]
        if xb[j] <= lo and xa[j] > lo:
            return j, lo
        if xb[j] >= hi and xa[j] < hi:
            return j, hi
    return -1, 0.0


@njit
def run_rk4(cf, ci, x0, t0, dt, n_samples, n_sub, lim, lim_act, X, ev_t, ev_j, a_ext):
    """Fixed-step RK4.  Torque signals are sampled at each t0 + k dt and held for the
    sample (zero-order hold, as a sampled controller's output); motion signals (prescribed
    joints, base) are evaluated at every stage.  ``n_sub`` RK4 substeps per sample.

    Fills X[k] = x(t0 + k dt).  Returns (status, samples filled, time reached, events,
    right-hand-side evaluations)."""
    wk = np.zeros(W_SIZE)
    kk = np.empty(4 * NX)
    xs = np.empty(NX)
    xold = np.empty(NX)
    fold = np.empty(NX)
    fnew = np.empty(NX)
    u_hold = np.zeros(NL)
    x = x0.copy()
    for i in range(NX):
        X[0, i] = x[i]
    h = dt / n_sub
    n_ev = 0
    nfev = 0
    for k in range(n_samples - 1):
        t = t0 + k * dt
        torques_at(cf, ci, t, wk, u_hold)
        for s in range(n_sub):
            ts = t + s * h
            for i in range(NX):
                xold[i] = x[i]
            ok = _rk4_substep(cf, ci, wk, ts, h, x, u_hold, a_ext, kk, xs)
            nfev += 4
            if not ok:
                return ST_SINGULAR, k + 1, ts, n_ev, nfev
            for i in range(NX):
                if not math.isfinite(x[i]):
                    return ST_NONFINITE, k + 1, ts, n_ev, nfev
            j, val = _crossing(lim, lim_act, ci, xold, x)
            if j < 0:
                continue
            # locate on the Hermite cubic through the substep, then step there exactly
            for i in range(NX):
                fold[i] = kk[i]
            accel(ts + h, x, 0, cf, ci, wk, True, u_hold, a_ext, fnew, 0)
            nfev += 1
            a = 0.0
            b = 1.0
            sgn = xold[j] - val
            for _ in range(60):
                mid = 0.5 * (a + b)
                g = _hermite(xold, x, fold, fnew, h, mid, j) - val
                if (g > 0.0) == (sgn > 0.0):
                    a = mid
                else:
                    b = mid
            he = b * h
            for i in range(NX):
                x[i] = xold[i]
            _rk4_substep(cf, ci, wk, ts, he, x, u_hold, a_ext, kk, xs)
            nfev += 4
            x[j] = val
            if n_ev < ev_t.shape[0]:
                ev_t[n_ev] = ts + he
                ev_j[n_ev] = 2 * j + (1 if val == lim[j, 1] else 0)
            n_ev += 1
            if lim_act[j] == LIM_STOP:
                return ST_EVENT, k + 1, ts + he, n_ev, nfev
            impact(cf, ci, x, j)
            ci[j] = J_LOCKED
            rest = h - he
            if rest > 0.0:
                _rk4_substep(cf, ci, wk, ts + he, rest, x, u_hold, a_ext, kk, xs)
                nfev += 4
        for i in range(NX):
            X[k + 1, i] = x[i]
    return ST_OK, n_samples, t0 + (n_samples - 1) * dt, n_ev, nfev


@njit
def rk4_sample(cf, ci, x, t, dt, n_sub, u_hold, a_ext):
    """Advance x in place by one sample (n_sub RK4 substeps, torque held at u_hold)."""
    wk = np.zeros(W_SIZE)
    kk = np.empty(4 * NX)
    xs = np.empty(NX)
    h = dt / n_sub
    ok = True
    for s in range(n_sub):
        ok = _rk4_substep(cf, ci, wk, t + s * h, h, x, u_hold, a_ext, kk, xs) and ok
    return ok


# ------------------------------------------------------------------ adaptive (DOP853, RK45)


@njit(signature=SIG_DENSE_EVAL)
def _dense_eval(method, F, y, h, s, out, j0, j1):
    """Interpolated state at fraction s of the last step, components j0..j1-1."""
    if method == 0:
        for i in range(j0, j1):
            v = 0.0
            for k in range(7):
                v += F[(6 - k) * NX + i]
                if k % 2 == 0:
                    v *= s
                else:
                    v *= 1.0 - s
            out[i] = v + y[i]
    else:
        for i in range(j0, j1):
            p = s
            v = 0.0
            for k in range(4):
                v += F[k * NX + i] * p
                p *= s
            out[i] = y[i] + h * v


@njit
def run_adaptive(method, cf, ci, x0, t0, t1, t_eval, tstops, rtol, atol, h_init, max_step,
                 max_steps, lim, lim_act, X, ev_t, ev_j):
    """Embedded Runge-Kutta with error control: method 0 = DOP853 (order 8, error
    estimators of order 5 and 3), 1 = RK45 (Dormand-Prince 5(4)).  Step-size control, error
    norms and the initial step follow scipy's solve_ivp, so the steps match it.

    Dense output fills X[k] = x(t_eval[k]) for t_eval in [t0, t1].  ``tstops`` are times
    where an input is discontinuous: steps end on them and stages there see the left
    limit.  Returns (status, samples filled, time reached, accepted steps, rejected steps,
    rhs evaluations, next step size, events, state reached)."""
    wk = np.zeros(W_SIZE)
    S = 12 if method == 0 else 6
    expo = -1.0 / 8.0 if method == 0 else -1.0 / 5.0
    TA = DOP_A if method == 0 else RK_A
    TB = DOP_B if method == 0 else RK_B
    TC = DOP_C if method == 0 else RK_C
    Kst = np.zeros(16 * NX)
    F = np.zeros(7 * NX)
    y = x0.copy()
    ynew = np.empty(NX)
    ys = np.empty(NX)
    yi = np.empty(NX)
    sc = np.empty(NX)
    f = np.empty(NX)
    t = t0
    n_eval = t_eval.shape[0]
    ke = 0
    nsteps = 0
    nrej = 0
    nfev = 1
    n_ev = 0
    status = ST_OK
    if not accel(t, y, 0, cf, ci, wk, False, wk, wk, f, 0):
        return ST_SINGULAR, 0, t, 0, 0, nfev, 0.0, 0, y
    while ke < n_eval and t_eval[ke] <= t:
        for i in range(NX):
            X[ke, i] = y[i]
        ke += 1
    if h_init > 0.0:
        h_abs = h_init
    else:  # as scipy.integrate._ivp.common.select_initial_step
        for i in range(NX):
            sc[i] = atol[i] + abs(y[i]) * rtol
        d0 = 0.0
        d1 = 0.0
        for i in range(NX):
            d0 += (y[i] / sc[i]) ** 2
            d1 += (f[i] / sc[i]) ** 2
        d0 = math.sqrt(d0 / NX)
        d1 = math.sqrt(d1 / NX)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, t1 - t0)
        for i in range(NX):
            ys[i] = y[i] + h0 * f[i]
        accel(t + h0, ys, 0, cf, ci, wk, False, wk, wk, yi, 0)
        nfev += 1
        d2 = 0.0
        for i in range(NX):
            d2 += ((yi[i] - f[i]) / sc[i]) ** 2
        d2 = math.sqrt(d2 / NX) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / (8.0 if method == 0 else 5.0))
        h_abs = min(100.0 * h0, h1, t1 - t0)
    ks = 0
    while ks < tstops.shape[0] and tstops[ks] <= t:
        ks += 1
    while t < t1:
        if nsteps >= max_steps:
            status = ST_MAX_STEPS
            break
        t_bound = t1
        at_stop = False
        if ks < tstops.shape[0] and tstops[ks] < t1:
            t_bound = tstops[ks]
            at_stop = True
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
        rejected = False
        accepted = False
        singular = False
        h = 0.0
        tnew = t
        while not accepted:
            if h_abs < min_step:
                break
            tnew = t + h_abs
            if tnew >= t_bound:
                tnew = t_bound
            h = tnew - t
            h_abs = h
            t_left = tnew
            if at_stop and tnew == t_bound:
                t_left = np.nextafter(tnew, -np.inf)
            for i in range(NX):
                Kst[i] = f[i]
            for s in range(1, S):
                for i in range(NX):
                    acc = 0.0
                    for jj in range(s):
                        acc += TA[s, jj] * Kst[jj * NX + i]
                    ys[i] = y[i] + h * acc
                ts = t + TC[s] * h
                if ts > t_left:
                    ts = t_left
                if not accel(ts, ys, 0, cf, ci, wk, False, wk, wk, Kst, s * NX):
                    singular = True
            for i in range(NX):
                acc = 0.0
                for jj in range(S):
                    acc += TB[jj] * Kst[jj * NX + i]
                ynew[i] = y[i] + h * acc
            if not accel(t_left, ynew, 0, cf, ci, wk, False, wk, wk, Kst, S * NX):
                singular = True
            nfev += S
            if singular:
                break
            finite = True
            for i in range(NX):
                sc[i] = atol[i] + max(abs(y[i]), abs(ynew[i])) * rtol
                if not (math.isfinite(ynew[i]) and math.isfinite(Kst[S * NX + i])):
                    finite = False
            if method == 0:
                n5 = 0.0
                n3 = 0.0
                for i in range(NX):
                    a5 = 0.0
                    a3 = 0.0
                    for jj in range(13):
                        a5 += DOP_E5[jj] * Kst[jj * NX + i]
                        a3 += DOP_E3[jj] * Kst[jj * NX + i]
                    n5 += (a5 / sc[i]) ** 2
                    n3 += (a3 / sc[i]) ** 2
                if n5 == 0.0 and n3 == 0.0:
                    err = 0.0
                else:
                    err = h * n5 / math.sqrt((n5 + 0.01 * n3) * NX)
            else:
                n5 = 0.0
                for i in range(NX):
                    acc = 0.0
                    for jj in range(7):
                        acc += RK_E[jj] * Kst[jj * NX + i]
                    n5 += (acc * h / sc[i]) ** 2
                err = math.sqrt(n5 / NX)
            if not finite or not math.isfinite(err):
                h_abs *= MIN_FACTOR
                rejected = True
                nrej += 1
                continue
            if err < 1.0:
                if err == 0.0:
                    factor = MAX_FACTOR
                else:
                    factor = min(MAX_FACTOR, SAFETY * err ** expo)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * err ** expo)
                rejected = True
                nrej += 1
        if singular:
            status = ST_SINGULAR
            break
        if not accepted:
            status = ST_SMALL_STEP
            break
        nsteps += 1
        jev, val = _crossing(lim, lim_act, ci, y, ynew)
        if jev >= 0 or (ke < n_eval and t_eval[ke] <= tnew):
            # interpolation coefficients of this step (DOP853: three extra stages)
            if method == 0:
                for s in range(3):
                    srow = 13 + s
                    for i in range(NX):
                        acc = 0.0
                        for jj in range(srow):
                            acc += DOP_AX[s, jj] * Kst[jj * NX + i]
                        ys[i] = y[i] + h * acc
                    accel(t + DOP_CX[s] * h, ys, 0, cf, ci, wk, False, wk, wk, Kst,
                          srow * NX)
                nfev += 3
                for i in range(NX):
                    dy = ynew[i] - y[i]
                    F[i] = dy
                    F[NX + i] = h * Kst[i] - dy
                    F[2 * NX + i] = 2.0 * dy - h * (Kst[12 * NX + i] + Kst[i])
                    for k in range(4):
                        acc = 0.0
                        for jj in range(16):
                            acc += DOP_D[k, jj] * Kst[jj * NX + i]
                        F[(3 + k) * NX + i] = h * acc
            else:
                for i in range(NX):
                    for k in range(4):
                        acc = 0.0
                        for jj in range(7):
                            acc += Kst[jj * NX + i] * RK_P[jj, k]
                        F[k * NX + i] = acc
        if jev >= 0:
            a = 0.0
            b = 1.0
            sgn = y[jev] - val
            for _ in range(60):
                mid = 0.5 * (a + b)
                _dense_eval(method, F, y, h, mid, yi, jev, jev + 1)
                if (yi[jev] - val > 0.0) == (sgn > 0.0):
                    a = mid
                else:
                    b = mid
            te = t + b * h
            while ke < n_eval and t_eval[ke] <= te:
                _dense_eval(method, F, y, h, (t_eval[ke] - t) / h, yi, 0, NX)
                for i in range(NX):
                    X[ke, i] = yi[i]
                ke += 1
            _dense_eval(method, F, y, h, b, yi, 0, NX)
            yi[jev] = val
            if n_ev < ev_t.shape[0]:
                ev_t[n_ev] = te
                ev_j[n_ev] = 2 * jev + (1 if val == lim[jev, 1] else 0)
            n_ev += 1
            for i in range(NX):
                y[i] = yi[i]
            t = te
            if lim_act[jev] == LIM_STOP:
                status = ST_EVENT
                break
            impact(cf, ci, y, jev)
            ci[jev] = J_LOCKED
            accel(t, y, 0, cf, ci, wk, False, wk, wk, f, 0)
            nfev += 1
            continue
        while ke < n_eval and t_eval[ke] <= tnew:
            _dense_eval(method, F, y, h, (t_eval[ke] - t) / h, yi, 0, NX)
            for i in range(NX):
                X[ke, i] = yi[i]
            ke += 1
        t = tnew
        for i in range(NX):
            y[i] = ynew[i]
        if at_stop and tnew == t_bound:
            ks += 1
            # an input jumps here: the next step starts from the right limit
            accel(t, y, 0, cf, ci, wk, False, wk, wk, f, 0)
            nfev += 1
        else:
            for i in range(NX):
                f[i] = Kst[S * NX + i]
    return status, ke, t, nsteps, nrej, nfev, h_abs, n_ev, y


# ------------------------------------------------------------------ stiff (ROS34PW2)

# Rang & Angermann (2005) ROS34PW2: 4-stage Rosenbrock-W method of order 3 with an
# embedded order-2 solution, L-stable and stiffly accurate; as a W-method it keeps its
# order with an approximate Jacobian, so the finite-difference one is enough.
RW_G = 0.435866521508459
RW_A = np.array([[0.0, 0.0, 0.0, 0.0],
                 [0.87173304301691801, 0.0, 0.0, 0.0],
                 [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
                 [0.0, 0.0, 1.0, 0.0]])
RW_GM = np.array([[0.0, 0.0, 0.0, 0.0],
                  [-0.87173304301691801, 0.0, 0.0, 0.0],
                  [-0.90338057013044082, 0.054180672388095326, 0.0, 0.0],
                  [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, 0.0]])
RW_B = np.array([0.24212380706095346, -1.2232505839045147, 1.5452602553351020,
                 0.435866521508459])
RW_BH = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])
RW_JAC_REUSE = 10  # accepted steps between Jacobian refreshes


@njit
def _lu_factor(A, piv, n):
    """LU with partial pivoting in place (row swaps recorded in piv); False if singular."""
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        A[k, k] = inv
        for i in range(k + 1, n):
            A[i, k] *= inv
            f = A[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
    return True


@njit
def _lu_apply(A, piv, b, n):
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= A[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s * A[i, i]


@njit
def run_rosenbrock(cf, ci, x0, t0, t1, t_eval, tstops, rtol, atol, h_init, max_step,
                   max_steps, lim, lim_act, X, ev_t, ev_j):
    """Linearly implicit ROS34PW2 with error control, for stiff models (many beam modes,
    strong damping).  The Jacobian is formed by forward differences once per step; dense
    output and event location use the cubic Hermite interpolant of the step.  Same returns
    as :func:`run_adaptive`."""
    wk = np.zeros(W_SIZE)
    J = np.empty((NX, NX))
    W = np.empty((NX, NX))
    piv = np.zeros(NX, dtype=np.int64)
    kst = np.zeros((4, NX))
    y = x0.copy()
    ynew = np.empty(NX)
    ys = np.empty(NX)
    yi = np.empty(NX)
    f = np.empty(NX)
    fnew = np.empty(NX)
    fs = np.empty(NX)
    ft = np.empty(NX)
    g = np.empty(NX)
    rhs_ = np.empty(NX)
    t = t0
    n_eval = t_eval.shape[0]
    ke = 0
    nsteps = 0
    nrej = 0
    nfev = 1
    n_ev = 0
    status = ST_OK
    if not accel(t, y, 0, cf, ci, wk, False, wk, wk, f, 0):
        return ST_SINGULAR, 0, t, 0, 0, nfev, 0.0, 0, y
    while ke < n_eval and t_eval[ke] <= t:
        for i in range(NX):
            X[ke, i] = y[i]
        ke += 1
    h_abs = h_init
    if h_abs <= 0.0:
        d0 = 0.0
        d1 = 0.0
        for i in range(NX):
            sc = atol[i] + abs(y[i]) * rtol
            d0 += (y[i] / sc) ** 2
            d1 += (f[i] / sc) ** 2
        d0 = math.sqrt(d0 / NX)
        d1 = math.sqrt(d1 / NX)
        h_abs = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h_abs = min(h_abs, max_step, t1 - t0)
    ks = 0
    while ks < tstops.shape[0] and tstops[ks] <= t:
        ks += 1
    jac_age = RW_JAC_REUSE
    while t < t1:
        if nsteps >= max_steps:
            status = ST_MAX_STEPS
            break
        t_bound = t1
        at_stop = False
        if ks < tstops.shape[0] and tstops[ks] < t1:
            t_bound = tstops[ks]
            at_stop = True
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        h_abs = max(min(h_abs, max_step), min_step)
        if jac_age >= RW_JAC_REUSE:
            # forward differences for J = df/dx; as a W-method the scheme keeps its order
            # with a Jacobian several steps old, so it is refreshed only every few steps
            for j in range(NX):
                step = 1.4901161193847656e-08 * max(1.0, abs(y[j]))
                for i in range(NX):
                    ys[i] = y[i]
                ys[j] += step
                accel(t, ys, 0, cf, ci, wk, False, wk, wk, fs, 0)
                for i in range(NX):
                    J[i, j] = (fs[i] - f[i]) / step
            nfev += NX
            jac_age = 0
        # df/dt of the time-dependent inputs, every step
        dt_ = 1.4901161193847656e-08 * max(1.0, abs(t))
        if t + dt_ > t_bound:
            dt_ = -dt_
        if ci[CI_NT] > 0:
            accel(t + dt_, y, 0, cf, ci, wk, False, wk, wk, fs, 0)
            nfev += 1
            for i in range(NX):
                ft[i] = (fs[i] - f[i]) / dt_
        else:
            for i in range(NX):
                ft[i] = 0.0
        accepted = False
        singular = False
        rejected = False
        h = 0.0
        tnew = t
        while not accepted:
            if h_abs < min_step:
                break
            tnew = t + h_abs
            if tnew >= t_bound:
                tnew = t_bound
            h = tnew - t
            h_abs = h
            t_left = tnew
            if at_stop and tnew == t_bound:
                t_left = np.nextafter(tnew, -np.inf)
            for i in range(NX):
                for j in range(NX):
                    W[i, j] = -h * RW_G * J[i, j]
                W[i, i] += 1.0
            if not _lu_factor(W, piv, NX):
                singular = True
                break
            finite = True
            for s in range(4):
                # stage state and time
                for i in range(NX):
                    acc = 0.0
                    for jj in range(s):
                        acc += RW_A[s, jj] * kst[jj, i]
                    ys[i] = y[i] + acc
                csum = 0.0
                gsum = RW_G
                for jj in range(s):
                    csum += RW_A[s, jj]
                    gsum += RW_GM[s, jj]
                ts = t + csum * h
                if ts > t_left:
                    ts = t_left
                if s == 0:
                    for i in range(NX):
                        fs[i] = f[i]
                else:
                    if not accel(ts, ys, 0, cf, ci, wk, False, wk, wk, fs, 0):
                        singular = True
                    nfev += 1
                for i in range(NX):
                    acc = 0.0
                    for jj in range(s):
                        acc += RW_GM[s, jj] * kst[jj, i]
                    g[i] = acc
                for i in range(NX):
                    acc = 0.0
                    for j in range(NX):
                        acc += J[i, j] * g[j]
                    rhs_[i] = h * fs[i] + h * acc + h * h * gsum * ft[i]
                _lu_apply(W, piv, rhs_, NX)
                for i in range(NX):
                    kst[s, i] = rhs_[i]
                    if not math.isfinite(rhs_[i]):
                        finite = False
            if singular:
                break
            err = 0.0
            for i in range(NX):
                acc = 0.0
                acc_e = 0.0
                for s in range(4):
                    acc += RW_B[s] * kst[s, i]
                    acc_e += (RW_B[s] - RW_BH[s]) * kst[s, i]
                ynew[i] = y[i] + acc
                sc = atol[i] + max(abs(y[i]), abs(ynew[i])) * rtol
                err += (acc_e / sc) ** 2
            err = math.sqrt(err / NX)
            if not finite or not math.isfinite(err):
                h_abs *= MIN_FACTOR
                rejected = True
                nrej += 1
                continue
            if err < 1.0:
                factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR,
                                                           SAFETY * err ** (-1.0 / 3.0))
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * err ** (-1.0 / 3.0))
                rejected = True
                nrej += 1
        if singular:
            status = ST_SINGULAR
            break
        if not accepted:
            status = ST_SMALL_STEP
            break
        nsteps += 1
        jac_age += RW_JAC_REUSE if rejected else 1  # a rejection: fresh Jacobian next step
        if not accel(t_left, ynew, 0, cf, ci, wk, False, wk, wk, fnew, 0):
            status = ST_SINGULAR
            break
        nfev += 1
        jev, val = _crossing(lim, lim_act, ci, y, ynew)
        if jev >= 0:
            a = 0.0
            b = 1.0
            sgn = y[jev] - val
            for _ in range(60):
                mid = 0.5 * (a + b)
                if (_hermite(y, ynew, f, fnew, h, mid, jev) - val > 0.0) == (sgn > 0.0):
                    a = mid
                else:
                    b = mid
            te = t + b * h
            while ke < n_eval and t_eval[ke] <= te:
                sfr = (t_eval[ke] - t) / h
                for i in range(NX):
                    X[ke, i] = _hermite(y, ynew, f, fnew, h, sfr, i)
                ke += 1
            for i in range(NX):
                yi[i] = _hermite(y, ynew, f, fnew, h, b, i)
            yi[jev] = val
            if n_ev < ev_t.shape[0]:
                ev_t[n_ev] = te
                ev_j[n_ev] = 2 * jev + (1 if val == lim[jev, 1] else 0)
            n_ev += 1
            for i in range(NX):
                y[i] = yi[i]
            t = te
            if lim_act[jev] == LIM_STOP:
                status = ST_EVENT
                break
            impact(cf, ci, y, jev)
            ci[jev] = J_LOCKED
            accel(t, y, 0, cf, ci, wk, False, wk, wk, f, 0)
            nfev += 1
            jac_age = RW_JAC_REUSE
            continue
        while ke < n_eval and t_eval[ke] <= tnew:
            sfr = (t_eval[ke] - t) / h
            for i in range(NX):
                X[ke, i] = _hermite(y, ynew, f, fnew, h, sfr, i)
            ke += 1
        t = tnew
        for i in range(NX):
            y[i] = ynew[i]
            f[i] = fnew[i]
        if at_stop and tnew == t_bound:
            ks += 1
            accel(t, y, 0, cf, ci, wk, False, wk, wk, f, 0)
            nfev += 1
    return status, ke, t, nsteps, nrej, nfev, h_abs, n_ev, y


# ------------------------------------------------------------------ outputs


@njit
def post(cf, ci, T, X, U, Aext, ext, Q, QD, QDD, TAU, BASE, Y, E, P):
    """Every output signal at the samples (T, X); prescribed joints take their motion.

    ``ext`` = 1: torques of torque joints from U (a sampled Python controller), else from
    the signal channels.  Accelerations of J_ACCEL joints always come from Aext."""
    wk = np.zeros(W_SIZE)
    dx = np.empty(NX)
    xk = np.empty(NX)
    uk = np.zeros(NL)
    ak = np.zeros(NL)
    for k in range(T.shape[0]):
        for i in range(NX):
            xk[i] = X[k, i]
        for j in range(NL):
            uk[j] = U[k, j]
            ak[j] = Aext[k, j]
        accel(T[k], xk, 0, cf, ci, wk, ext == 1, uk, ak, dx, 0)
        for i in range(N):
            Q[k, i] = wk[W_QS + i]
            QD[k, i] = wk[W_QDS + i]
            QDD[k, i] = wk[W_QDD + i]
        for j in range(NL):
            TAU[k, j] = wk[W_TAU + j]
        for i in range(5):
            BASE[k, i] = wk[W_BASE + i]
        out_c(cf, wk)
        for i in range(NOUT):
            Y[k, i] = wk[W_Y + i]
        mm_c(cf, wk)
        e = 0.0
        for i in range(N):
            s = 0.0
            sk = 0.0
            for j in range(N):
                s += wk[W_M + i * N + j] * wk[W_QDS + j]
                sk += cf[OFF_K + i * N + j] * wk[W_QS + j]
            e += 0.5 * wk[W_QDS + i] * s + 0.5 * wk[W_QS + i] * sk
        E[k] = e
        for i in range(NM):
            s = 0.0
            for j in range(NL):
                s += wk[W_M + (NL + i) * N + j] * wk[W_QDS + j]
            P[k, i] = s
