"""Batch closed-loop simulation: many 1-link systems under the coupling-momentum law at once.

One numba kernel (``@njit(parallel=True, fastmath=True)``, generated per model structure
from the model's own flat functions, see :func:`fsms.simulate._backend.model_functions`)
advances B systems with fixed-step RK4 at the controller rate.  Each system has its own
plant parameter vector (a Monte-Carlo draw), its own damping gain, and the law evaluated at
every RK stage in the acceleration form (eq. 19), exactly as
:func:`fsms.control.run.closed_loop` runs ``CouplingDamping(form='acceleration',
estimator='ideal')``: the joint acceleration is prescribed by the law (computed on the
*design* model), the flexible coordinates of the *plant* follow
``M_ff qdd_f = -(M_fr qdd_r + h_f) - D qd_f - K q_f``.

Nothing but summary numbers leaves the kernel (the batch would not fit in memory
otherwise): peaks of joint travel, rate, acceleration and the torque that realises it, the
energy of the first locked mode at start and end, and a log-linear fit of that energy's
decay (zeta = -slope / (2 omega_1)).  The full state of the first ``record`` systems can be
kept for checks.  Systems are independent: ``prange`` over systems, each system's state in
registers (measured faster than a structure-of-arrays sweep for 3-dof models; see
docs/decisions.md).
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from dataclasses import dataclass, replace
from types import ModuleType

import numpy as np

from ..model.compile import NumericModel
from ..params import Params

__all__ = ["ENGINES", "LIMITS", "METRICS", "BatchResult", "BatchSystems", "batch_limits",
           "batch_systems", "simulate_batch"]

_MODULES: dict[str, ModuleType] = {}

_KERNEL = '''
@njit(inline="always")
def _rhs(x, dx, pp, pc, K, D, bb, phc, lam, g, kh, qh, lim, dt, wp, wc, r, r1):
    for i in range(N):
        wc[W_QS + i] = x[i]
        wc[W_QDS + i] = x[N + i]
        wp[W_QS + i] = x[i]
        wp[W_QDS + i] = x[N + i]
    mm_w(pc, wc)
    vt_w(pc, wc)
    # the law on the design model (CouplingDamping.joint_command, one link, one mode)
    c = 0.0
    etad = 0.0
    phf = 0.0
    for k in range(NM):
        c += phc[k] * wc[W_M + (1 + k) * N]
        s = 0.0
        for j in range(NM):
            s += wc[W_M + (1 + k) * N + 1 + j] * x[N + 1 + j]
        etad += phc[k] * s
        phf += phc[k] * wc[W_HV + 1 + k]
    lam2 = 0.0
    if abs(c) < lam:
        lam2 = lam * lam * (1.0 - (c / lam) ** 2)
    ci = c / (c * c + lam2)
    P = 1.0 - ci * c
    if abs(P) <= 1e-9:
        P = 1.0
    a = ci * (g * etad - phf) + P * (-(kh * kh) * (x[0] - qh) - 2.0 * kh * x[N])
    # the plant's flexible coordinates, qdd_f = r + r1 a (M_ff r = -(h_f + D qd + K q)_f,
    # M_ff r1 = -M_fr), and the joint torque tau0 + taua a that realises a
    mm_w(pp, wp)
    vt_w(pp, wp)
    for i in range(NM):
        v = -wp[W_HV + 1 + i]
        for j in range(N):
            v -= D[(1 + i) * N + j] * x[N + j] + K[(1 + i) * N + j] * x[j]
        r[i] = v
        r1[i] = -wp[W_M + (1 + i) * N]
    # solve M_ff [r r1] (Gaussian elimination, M_ff symmetric positive definite)
    for i in range(NM):
        for j in range(NM):
            wp[W_A + i * NM + j] = wp[W_M + (1 + i) * N + 1 + j]
    for i in range(NM):
        piv = wp[W_A + i * NM + i]
        for k in range(i + 1, NM):
            f = wp[W_A + k * NM + i] / piv
            for j in range(i, NM):
                wp[W_A + k * NM + j] -= f * wp[W_A + i * NM + j]
            r[k] -= f * r[i]
            r1[k] -= f * r1[i]
    for i in range(NM - 1, -1, -1):
        v = r[i]
        v1 = r1[i]
        for j in range(i + 1, NM):
            v -= wp[W_A + i * NM + j] * r[j]
            v1 -= wp[W_A + i * NM + j] * r1[j]
        r[i] = v / wp[W_A + i * NM + i]
        r1[i] = v1 / wp[W_A + i * NM + i]
    tau0 = wp[W_HV]
    taua = wp[W_M]
    for j in range(NM):
        tau0 += wp[W_M + 1 + j] * r[j]
        taua += wp[W_M + 1 + j] * r1[j]
    for j in range(N):
        tau0 += D[j] * x[N + j] + K[j] * x[j]
    tau0 /= bb
    taua /= bb
    u, tau = torque_limit(saturate(a, x[N], lim, dt), tau0, taua, lim[2])
    for i in range(N):
        dx[i] = x[N + i]
    dx[N] = u
    for i in range(NM):
        dx[N + 1 + i] = r[i] + r1[i] * u
    return u, tau, u != a


@njit(inline="always")
def _mode_energy(x, php, w1, wp):
    eta = 0.0
    etad = 0.0
    for k in range(NM):
        s = 0.0
        sd = 0.0
        for j in range(NM):
            s += wp[W_M + (1 + k) * N + 1 + j] * x[1 + j]
            sd += wp[W_M + (1 + k) * N + 1 + j] * x[N + 1 + j]
        eta += php[k] * s
        etad += php[k] * sd
    return 0.5 * (etad * etad + w1 * w1 * eta * eta)


# fastmath without nnan/ninf: the kernel must see a diverging system's NaN/inf
@njit(parallel=True, fastmath={"nsz", "arcp", "contract", "afn", "reassoc"}, cache=True)
def run_batch(draw, gains, PP, PC, KK, DD, BB, PHC, LAM, PHP, W1, X0, QH, kh, dt, nsteps,
              every, lim, out, rec):
    nb = gains.shape[0]
    nrec = rec.shape[0]
    for b in prange(nb):
        d = draw[b]
        pp = PP[d]
        pc = PC[d]
        K = KK[d]
        D = DD[d]
        bb = BB[d]
        phc = PHC[d]
        php = PHP[d]
        lam = LAM[d]
        w1 = W1[d]
        g = gains[b]
        qh = QH[d]
        wp = np.empty(NW)
        wc = np.empty(NW)
        r = np.empty(NM)
        r1 = np.empty(NM)
        x = np.empty(2 * N)
        xs = np.empty(2 * N)
        kk = np.empty((4, 2 * N))
        for i in range(2 * N):
            x[i] = X0[d, i]
            xs[i] = x[i]
        q0 = x[0]
        pj = 0.0
        pr = 0.0
        pa = 0.0
        pt = 0.0
        e0 = 0.0
        e1 = 0.0
        st = 0.0
        sy = 0.0
        stt = 0.0
        sty = 0.0
        ns = 0.0
        fon = 1.0
        nsat = 0.0
        ok = 1.0
        n = 0
        s = 0
        # one call site of the right-hand side (the RK4 stages in a loop): one inlined copy
        while True:
            a, tau, sat = _rhs(xs, kk[s], pp, pc, K, D, bb, phc, lam, g, kh, qh, lim, dt, wp,
                               wc, r, r1)
            if s == 0:
                if b < nrec:
                    for i in range(2 * N):
                        rec[b, n, i] = x[i]
                if sat:
                    nsat += 1.0
                pj = max(pj, abs(x[0] - q0))
                pr = max(pr, abs(x[N]))
                pa = max(pa, abs(a))
                pt = max(pt, abs(tau))
                if n % every == 0 or n == nsteps:
                    e = _mode_energy(x, php, w1, wp)
                    if not (e < np.inf and abs(tau) < np.inf):
                        ok = 0.0
                        break
                    if n == 0:
                        e0 = e
                    e1 = e
                    st, sy, stt, sty, ns, fon = fit_add(st, sy, stt, sty, ns, fon, n * dt,
                                                        e, e0)
                if n == nsteps:
                    break
                for i in range(2 * N):
                    xs[i] = x[i] + 0.5 * dt * kk[0, i]
                s = 1
            elif s == 1:
                for i in range(2 * N):
                    xs[i] = x[i] + 0.5 * dt * kk[1, i]
                s = 2
            elif s == 2:
                for i in range(2 * N):
                    xs[i] = x[i] + dt * kk[2, i]
                s = 3
            else:
                for i in range(2 * N):
                    x[i] += dt / 6.0 * (kk[0, i] + 2.0 * kk[1, i] + 2.0 * kk[2, i] + kk[3, i])
                    xs[i] = x[i]
                s = 0
                n += 1
                if not np.isfinite(x[0] + x[N] + x[1] + x[N + 1]):
                    ok = 0.0
                    break
        summary(out[b], ok, fit_zeta(st, sy, stt, sty, ns, w1), e0, e1, pj, pr, pa, pt,
                nsat / (n + 1.0))
    return 0
'''

METRICS = ("zeta", "energy_ratio", "peak_joint_rad", "peak_joint_rate", "peak_accel",
           "peak_torque", "finite", "saturated_fraction")

#: the joint limits every engine applies to the law's acceleration, in this order (the
#: actuator's torque limit has the last word, so a rate or acceleration the torque cannot
#: give is not reached): joint rate (rad/s), acceleration (rad/s^2), torque (N m);
#: infinite by default (no saturation, as ``closed_loop`` runs the law)
LIMITS = ("rate", "accel", "torque")

#: engines of :func:`simulate_batch`
ENGINES = ("nonlinear", "linear", "linear-sampled")

#: the zeta fit of the first locked mode's energy uses the decay down to this fraction of
#: its initial energy (40 dB), see ``fit_add``
FIT_FLOOR = 1e-4

# Numba helpers shared by the nonlinear and the linear kernel (pasted into both modules).
SHARED_SOURCE = f'''
FIT_FLOOR = {FIT_FLOOR!r}

@njit(inline="always")
def saturate(a, qdr, lim, dt):
    """The law's joint acceleration a after the rate limit (the rate one sample ahead
    within +-lim[0]: a stiff 1/dt rate loop where a continuous law is integrated) and the
    acceleration limit +-lim[1]."""
    u = min(max(a, (-lim[0] - qdr) / dt), (lim[0] - qdr) / dt)
    return min(max(u, -lim[1]), lim[1])


@njit(inline="always")
def torque_limit(a, tau0, taua, tmax):
    """(a, tau): the torque tau0 + taua a that realises a, clipped to +-tmax; past the
    limit the joint is driven by the limit torque and a follows from it."""
    tau = tau0 + taua * a
    ts = min(max(tau, -tmax), tmax)
    if ts != tau:
        return (ts - tau0) / taua, ts
    return a, tau


@njit(inline="always")
def fit_add(st, sy, stt, sty, ns, on, t, e, e0):
    """One point (t, log e) of the log-linear fit of the mode energy's decay, while ``on``.
    The fit ends for good once e falls below FIT_FLOOR e0: past that the mode is gone and
    what is left of its energy is the slow home-regulation tail, which would flatten the
    slope (a strongly damped mode would score less than a weakly damped one)."""
    if on > 0.0 and e > 0.0:
        if e < FIT_FLOOR * e0:
            return st, sy, stt, sty, ns, 0.0
        y = np.log(e)
        return st + t, sy + y, stt + t * t, sty + t * y, ns + 1.0, on
    return st, sy, stt, sty, ns, on


@njit(inline="always")
def fit_zeta(st, sy, stt, sty, ns, w1):
    slope = 0.0
    den = ns * stt - st * st
    if ns > 1.0 and den > 0.0:
        slope = (ns * sty - st * sy) / den
    return -slope / (2.0 * w1)


@njit(inline="always")
def summary(o, ok, zeta, e0, e1, pj, pr, pa, pt, fsat):
    """One row of METRICS."""
    o[0] = zeta if ok > 0.0 else np.nan
    o[1] = e1 / e0 if (e0 > 0.0 and ok > 0.0) else np.nan
    o[2] = pj
    o[3] = pr
    o[4] = pa
    o[5] = pt
    o[6] = ok
    o[7] = fsat
'''


def load_kernel(source: str, prefix: str) -> ModuleType:
    """Import generated kernel ``source`` (written once to the JIT cache directory, so
    numba's ``cache=True`` works), keyed by its hash."""
    key = hashlib.sha1(source.encode()).hexdigest()[:16]
    mod = _MODULES.get(key)
    if mod is not None:
        return mod
    from ..jit.modules import jit_dir

    name = f"{prefix}_{key}"
    path = jit_dir() / f"{name}.py"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{id(source)}")
        tmp.write_text(source, encoding="utf-8")
        tmp.replace(path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _MODULES[key] = mod
    return mod


def _kernel_module(model: NumericModel) -> ModuleType:
    from ..simulate._backend import model_functions

    if model.n_links != 1:
        raise ValueError(f"the batch simulator handles 1-link rigs (got {model.n_links} links)")
    n, nm = model.n, model.n_modes
    flat = model_functions(model)
    body = "\n\n\n".join('@njit(inline="always")\n' + f for f in flat[:2])
    header = "\n".join([
        "# generated by fsms.control.batch; do not edit", "import math", "",
        "import numpy as np", "from numba import njit, prange", "",
        f"N = {n}", f"NM = {nm}", "W_QS = 0", f"W_QDS = {n}", f"W_QDD = {2 * n}",
        f"W_BASE = {3 * n}", f"W_M = {3 * n + 5}", f"W_HV = {3 * n + 5 + n * n}",
        f"W_FB = {4 * n + 5 + n * n}", f"W_Y = {5 * n + 5 + n * n}",
        f"W_A = {5 * n + 5 + n * n + len(model.output_names)}",
        f"NW = {5 * n + 5 + n * n + len(model.output_names) + nm * nm}", ""])
    return load_kernel(header + "\n\n" + body + "\n\n" + SHARED_SOURCE + "\n\n" + _KERNEL,
                       "fsms_batch")


@dataclass
class BatchSystems:
    """Packed per-draw arrays (index ``d``) of a batch; systems pick a draw and a gain."""

    model: NumericModel  # the design model (structure shared by every draw)
    p_plant: np.ndarray  # (ND, NP)
    p_design: np.ndarray  # (ND, NP)
    K: np.ndarray  # (ND, N*N)
    D: np.ndarray  # (ND, N*N)
    B: np.ndarray  # (ND,)
    phi_design: np.ndarray  # (ND, NM) damped locked mode of the design model
    lam: np.ndarray  # (ND,)
    phi_plant: np.ndarray  # (ND, NM) first locked mode of the plant
    omega1: np.ndarray  # (ND,) rad/s
    x0: np.ndarray  # (ND, 2N)
    q_home: np.ndarray  # (ND,)
    k_home: float = 0.3
    # mass matrices at home (fsms.linear.linearize), for the linear engine
    M_plant: np.ndarray | None = None  # (ND, N*N)
    M_design: np.ndarray | None = None  # (ND, N*N)

    @property
    def n_draws(self) -> int:
        return self.p_plant.shape[0]


def batch_systems(design: NumericModel, plants: list[Params] | None = None, *,
                  tip_impulse: float = 0.005, q_home: float = 0.0, k_home: float = 0.3,
                  singular_fraction: float = 0.1) -> BatchSystems:
    """Pack the plant draws ``plants`` (default: the design rig itself) for the kernels."""
    from ..linear import linearize
    from ..simulate import tip_impulse as impulse_state
    from .laws import locked_modes

    if design.n_links != 1:
        raise ValueError(f"the batch simulator handles 1-link rigs (got {design.n_links} links)")
    n = design.n
    qh = np.array([float(q_home)])
    _, phi_c, _ = locked_modes(design, qh)
    M_c = np.asarray(linearize(design, qh).M)
    C0 = phi_c[:, :1].T @ M_c[1:, :1]
    lam = singular_fraction * float(np.linalg.norm(C0, 2))
    plants = [design.params] if plants is None else list(plants)
    rows = []
    for pr in plants:
        m = design if pr is design.params else NumericModel(pr, design._ns)
        if m.n != n:
            raise ValueError("every plant draw must have the design model's structure")
        if np.any(np.asarray(m.B)[1:, 0] != 0.0):
            # the kernels drive the beam through the joint's acceleration only
            raise ValueError(f"the batch simulator needs a model whose joint torque does not "
                             f"act on the beam coordinates directly (rig '{pr.name}', "
                             f"formulation '{pr.model.formulation}' has B_f != 0; use the "
                             "'full' formulation)")
        w, phi_p, _ = locked_modes(m, qh)
        x0 = impulse_state(m, tip_impulse, q0=[float(q_home)], joints="locked")
        lin = linearize(m, qh)
        rows.append((m.p, lin.K.ravel(), lin.D.ravel(), float(lin.B[0, 0]), phi_p[:, 0], w[0],
                     x0, lin.M.ravel()))
    nd = len(rows)
    st = lambda i: np.ascontiguousarray(np.array([r[i] for r in rows], float))  # noqa: E731
    return BatchSystems(design, st(0), np.repeat(design.p[None, :], nd, 0), st(1), st(2),
                        st(3), np.repeat(phi_c[None, :, 0], nd, 0), np.full(nd, lam),
                        st(4), st(5), st(6), np.full(nd, float(q_home)), float(k_home),
                        st(7), np.repeat(M_c.ravel()[None, :], nd, 0))


@dataclass
class BatchResult:
    """Summary numbers per system (``metrics[name]`` arrays of length B), recorded states."""

    metrics: dict[str, np.ndarray]
    draw: np.ndarray
    gain: np.ndarray
    t: np.ndarray
    states: np.ndarray  # (record, nsteps + 1, 2N)


def batch_limits(limits=None) -> np.ndarray:
    """``{'rate': .., 'accel': .., 'torque': ..}`` (any subset; missing = no limit) ->
    the kernels' (rate, accel, torque) array."""
    limits = dict(limits or {})
    bad = sorted(set(limits) - set(LIMITS))
    if bad:
        raise ValueError(f"unknown limit(s) {', '.join(bad)}; expected {', '.join(LIMITS)}")
    out = np.array([float(limits.get(k, np.inf)) for k in LIMITS])
    if np.any(np.isnan(out)) or np.any(out <= 0):
        raise ValueError("joint limits must be > 0 (rate rad/s, accel rad/s^2, torque N m)")
    return out


def simulate_batch(sys_: BatchSystems, gains, draw=None, *, duration: float = 10.0,
                   dt: float = 1e-3, energy_every: int = 10, record: int = 0,
                   engine: str = "nonlinear", limits=None) -> BatchResult:
    """Run every system (gain ``gains[b]`` on draw ``draw[b]``) for ``duration`` s.

    ``engine='nonlinear'``: the model's equations and the law at every RK4 stage (the law
    acts continuously, as :func:`fsms.control.run.closed_loop` runs it).  ``'linear'``: the
    same closed loop linearised about home and discretised exactly at ``dt``
    (:mod:`fsms.control.batch_linear`), ~30x faster; ``'linear-sampled'``: the linearised
    plant under the law sampled every ``dt`` and held (a digital controller, ZOH).
    ``limits`` (see :func:`batch_limits`) saturate the joint acceleration in every engine.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)} (got {engine!r})")
    gains = np.ascontiguousarray(np.atleast_1d(np.asarray(gains, float)))
    if np.any(~np.isfinite(gains)) or np.any(gains < 0):
        raise ValueError("damping gains must be finite and >= 0")
    draw = np.zeros(gains.size, np.int64) if draw is None else \
        np.ascontiguousarray(np.asarray(draw, np.int64))
    if draw.shape != gains.shape or (draw.size and (draw.min() < 0
                                                    or draw.max() >= sys_.n_draws)):
        raise ValueError("draw indices must match the gains and lie in 0..n_draws-1")
    if not (dt > 0 and duration > 0):
        raise ValueError("dt and duration must be > 0")
    if int(energy_every) < 1:
        raise ValueError("energy_every must be >= 1")
    lim = batch_limits(limits)
    nsteps = int(round(duration / dt))
    n = sys_.model.n
    out = np.zeros((gains.size, len(METRICS)))
    rec = np.zeros((min(int(record), gains.size), nsteps + 1, 2 * n))
    if engine != "nonlinear":
        from .batch_linear import run_linear

        run_linear(sys_, gains, draw, float(dt), nsteps, int(energy_every), lim, out, rec,
                   sampled=engine == "linear-sampled")
    else:
        mod = _kernel_module(sys_.model)
        mod.run_batch(draw, gains, sys_.p_plant, sys_.p_design, sys_.K, sys_.D, sys_.B,
                      sys_.phi_design, sys_.lam, sys_.phi_plant, sys_.omega1, sys_.x0,
                      sys_.q_home, float(sys_.k_home), float(dt), nsteps, int(energy_every),
                      lim, out, rec)
    return BatchResult({k: out[:, i] for i, k in enumerate(METRICS)}, draw, gains,
                       np.arange(nsteps + 1) * dt, rec)


def perturbed(params: Params, path: str, factor: float) -> Params:
    """Copy of ``params`` with the number at ``path`` ('beam.E', 'links.0.mass',
    'lumped.K_ff') multiplied by ``factor``."""
    parts = path.split(".")
    if parts[0] == "links" and len(parts) == 3:
        try:
            j = int(parts[1])
            link = params.links[j]
            v = getattr(link, parts[2])
        except (ValueError, IndexError, AttributeError):
            raise ValueError(f"unknown parameter {path!r}") from None
        links = list(params.links)
        links[j] = replace(link, **{parts[2]: float(v) * factor})
        return replace(params, links=tuple(links))
    if len(parts) == 2 and parts[0] in ("beam", "lumped", "macro", "servo", "sensors"):
        sec = getattr(params, parts[0], None)
        if sec is None or not hasattr(sec, parts[1]) or \
                not isinstance(getattr(sec, parts[1]), (int, float)):
            raise ValueError(f"unknown parameter {path!r}")
        return replace(params, **{parts[0]: replace(sec, **{parts[1]: float(
            getattr(sec, parts[1])) * factor})})
    raise ValueError(f"unknown parameter {path!r} (use e.g. beam.E or links.0.mass)")
