"""Vibration-damping control laws (paper eqs. 10, 15, 19, 20; Nenchev's reaction null space).

Why they work.  With the joints' motion imposed (a stiff velocity servo, or computed torque),
the flexible equations are M_ff qdd_f + D qd_f + K_ff q_f = -(M_fr qdd_r + h_f) = -d/dt
(M_fr qd_r) (eq. 10): the arm pushes the beam through the rate of change of the coupling
momentum M_fr qd_r.  In the mass-normalised modes eta = Phi^T M_ff q_f of the beam with the
arm locked at its home angle, eta_k'' + w_k^2 eta_k = -d/dt(phi_k^T M_fr qd_r).  Commanding

    phi_d^T M_fr(q) qd_r = g * eta_d          (velocity form, the re-derived eq. 20)

for the damped modes d makes the reaction -g eta_d', i.e. eta'' + g eta' + w^2 eta = 0 with
zeta = g / (2 w).  Differentiating gives the acceleration form (eq. 19) qdd_r =
C^+ (g eta_d' - phi_d^T h_f) and, through the inverse dynamics, the torque form (eq. 15).
The printed eq. 20, V_r = int M_fr^+ (G_f q_f - M_fr q_r) dt, is garbled; with the velocity
servo the integral is not needed: the servo reference is V_a = K_tach qd_r.

C = phi_d^T M_fr vanishes where the arm cannot push the beam (cos q_r = 0 for one link); C^+
is then a damped least-squares inverse C^T (C C^T + lambda^2)^-1 with lambda a fraction of
the coupling at home, so commands stay bounded and ``status`` says the law is singular.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .._deprecation import renamed_kwarg
from ..errors import InputError
from ..model.compile import NumericModel
from ..model.damping import locked_modes  # re-exported: fsms.control.laws.locked_modes
from ..names import rate_name
from ..rig.sensors import pot_angle
from .base import Controller
from .dls import dls_inverse, home_projector
from .estimate import KalmanObserver

__all__ = ["CouplingDamping", "ReactionNullSpace", "StateFeedback", "coupling_scale",
           "locked_modes"]

_dls = dls_inverse  # its former name here (tests/test_control.py)


def coupling_scale(model: NumericModel, phi_d: np.ndarray, q_home) -> float:
    """|C| = |phi_d^T M_fr| the damped least-squares lambda is a fraction of: the coupling
    at home, or at zero joint angles where that is larger.  At a home where the coupling
    vanishes (one link at q = pi/2) a lambda taken there alone would be zero and C^+ = 1/C
    unbounded: the first command overflowed the run."""
    nl = model.n_links
    qh = np.atleast_1d(np.asarray(q_home, float))
    scale = 0.0
    for q_r in (qh, np.zeros(nl)):
        q = np.concatenate([q_r, np.zeros(model.n_modes)])
        scale = max(scale, float(np.linalg.norm(phi_d.T @ model.mass_matrix(q)[nl:, :nl], 2)))
    return scale




class _StateSource:
    """Where a law gets q, qd: the true signals of a simulation ('ideal') or a Kalman filter
    on the sensor voltages ('kalman', with the joint angle read from the potentiometer)."""

    def __init__(self, model: NumericModel, dt: float, estimator: str, q_home, command: str):
        if estimator not in ("ideal", "kalman"):
            raise InputError(f"estimator must be 'ideal' or 'kalman' (got {estimator!r})")
        self.model, self.kind = model, estimator
        self.obs = KalmanObserver(model, dt, command=command, q0=q_home) \
            if estimator == "kalman" else None
        self.q_home = np.atleast_1d(np.asarray(q_home, float))

    def reset(self):
        if self.obs is not None:
            self.obs.reset()

    def predict(self, u: float) -> None:
        if self.obs is not None:
            self.obs.predict(u)

    def state(self, y: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        if self.obs is None:
            try:
                q = np.array([y[d] for d in m.dofs], float)
                qd = np.array([y[rate_name(d)] for d in m.dofs], float)
            except KeyError as exc:
                raise InputError(f"estimator 'ideal' needs the true state in the measurements "
                                 f"(missing {exc.args[0]!r})") from None
            return q, qd
        x = self.obs.correct(y)
        q, qd = self.obs.split(x)
        q = q.copy()
        q[: m.n_links] += self.q_home  # the observer works in deviations from home
        pot = m.params.sensors
        if "pot" in y and pot.pot_gain != 0:
            q[0] = pot_angle(y["pot"], pot.pot_gain, pot.pot_offset)
        return q, qd


class CouplingDamping(Controller):
    """Coupling-momentum damping (see module docstring), for any number of modes and links.

    Parameters
    ----------
    model : NumericModel of the design rig
    dt : sample period, s
    gain : modal damping gain g (1/s) per damped mode, or use ``zeta`` instead
    zeta : target damping ratio(s) of the damped mode(s): g = 2 zeta omega
    form : 'velocity' (returns Va for a velocity servo, or qd_r1.. if the rig has no servo),
        'acceleration' (returns qdd_r1..: eq. 19, for a prescribed joint), 'torque' (eq. 15)
    n_modes : how many locked modes to damp (default: as many as there are links;
        ``modes=`` is its deprecated name)
    q_home : home joint angle(s); a slow term k_home (1/s) brings the joint(s) back to it
    rate_limit : joint-rate command limit, rad/s; command saturation by the servo limit
    singular_fraction : DLS damping lambda as a fraction of |C| (:func:`coupling_scale`)
    estimator : 'kalman' (from pot, gauge) or 'ideal' (true state from a simulation)
    """

    def __init__(self, model: NumericModel, dt: float, gain=None, *, zeta=None,
                 form: str = "velocity", n_modes: int | None = None, q_home=None,
                 k_home: float = 0.3, rate_limit: float = 3.0, singular_fraction: float = 0.1,
                 estimator: str = "kalman", delay: float = 0.0, **deprecated):
        n_modes = renamed_kwarg(deprecated, "modes", "n_modes", n_modes, type(self).__name__)
        if deprecated:
            raise TypeError(f"{type(self).__name__}() got an unexpected keyword argument "
                            f"{next(iter(deprecated))!r}")
        super().__init__(dt, delay)
        if form not in ("velocity", "acceleration", "torque"):
            raise InputError(f"form must be velocity, acceleration or torque (got {form!r})")
        nl = model.n_links
        self.model, self.form = model, form
        self.q_home = np.zeros(nl) if q_home is None else np.atleast_1d(np.asarray(q_home, float))
        d = nl if n_modes is None else int(n_modes)
        if not 1 <= d <= model.n_modes:
            raise InputError(f"modes to damp must be 1..{model.n_modes} (got {d})")
        self.omega, phi, _ = locked_modes(model, self.q_home)
        self.phi_d = phi[:, :d]
        if (gain is None) == (zeta is None):
            raise InputError("give either gain or zeta")
        g = np.broadcast_to(np.asarray(gain if gain is not None else 2 * np.asarray(zeta)
                                       * self.omega[:d], float), (d,)).copy()
        if np.any(g < 0) or not np.all(np.isfinite(g)):
            raise InputError(f"damping gains must be finite and >= 0 (got {g.tolist()})")
        self.g = g
        self.k_home, self.rate_limit = float(k_home), float(rate_limit)
        servo = model.params.servo
        self.has_servo = servo is not None and form == "velocity"
        self.outputs = (("Va",) if self.has_servo else
                        tuple(f"qd_r{j + 1}" for j in range(nl))) if form == "velocity" else \
            tuple((f"qdd_r{j + 1}" if form == "acceleration" else f"torque_{j + 1}")
                  for j in range(nl))
        if form == "torque" and nl == 1:
            self.outputs = ("torque",)
        self.va_limit = servo.voltage_limit if servo is not None else np.inf
        self.lam = singular_fraction * coupling_scale(model, self.phi_d, self.q_home)
        command = "Va" if self.has_servo else "torque"
        self.source = _StateSource(model, dt, estimator, self.q_home, command)
        self._u = 0.0

    def reset(self):
        super().reset()
        self.source.reset()
        self._u = 0.0

    def config(self):
        return {**super().config(), "form": self.form, "gain": self.g.tolist(),
                "omega_locked": self.omega[: len(self.g)].tolist(), "k_home": self.k_home,
                "rate_limit": self.rate_limit, "estimator": self.source.kind}

    def _coupling(self, q):
        m, nl = self.model, self.model.n_links
        M = m.mass_matrix(q)
        return M, self.phi_d.T @ M[nl:, :nl]

    def joint_command(self, q, qd) -> np.ndarray:
        """The law's joint rate (velocity form) or acceleration (other forms)."""
        m, nl = self.model, self.model.n_links
        M, C = self._coupling(q)
        Cinv, singular = dls_inverse(C, self.lam)
        self.status = "singular coupling: damped least squares" if singular else ""
        eta = self.phi_d.T @ M[nl:, nl:] @ q[nl:]
        # Slow regulation to the home angle (the drift of Fig. 4).  With a redundant arm it
        # acts in the null space of the coupling; with as many damped modes as joints there
        # is no null space and it acts directly, at a rate k_home far below the beam modes so
        # that its reaction hardly undoes the damping.
        P = home_projector(Cinv, C)
        err = q[:nl] - self.q_home
        if self.form == "velocity":
            rate = Cinv @ (self.g * eta) - self.k_home * (P @ err)
            return np.clip(rate, -self.rate_limit, self.rate_limit)
        etad = self.phi_d.T @ M[nl:, nl:] @ qd[nl:]
        h_f = m.velocity_terms(q, qd)[nl:]
        # acceleration level: a critically damped PD at k_home rad/s
        home = -(self.k_home**2) * err - 2.0 * self.k_home * qd[:nl]
        return Cinv @ (self.g * etad - self.phi_d.T @ h_f) + P @ home

    def update(self, t, y):
        out = self._update(t, y)
        self.source.predict(self._u)
        return out

    def _update(self, t, y):
        self._u = 0.0
        q, qd = self.source.state(y)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            self.status = "non-finite state estimate: command zero"
            return {k: 0.0 for k in self.outputs}
        cmd = self.joint_command(q, qd)
        if self.form == "velocity":
            if self.has_servo:
                servo = self.model.params.servo
                va = float(np.clip(servo.tach_gain * cmd[0], -self.va_limit, self.va_limit))
                self._u = va
                return {"Va": va}
            return {k: float(v) for k, v in zip(self.outputs, cmd)}
        if self.form == "acceleration":
            return {k: float(v) for k, v in zip(self.outputs, cmd)}
        # torque form: inverse dynamics with the flexible accelerations eliminated
        m, nl = self.model, self.model.n_links
        M = m.mass_matrix(q)
        rhs = -m.velocity_terms(q, qd) - np.asarray(m.D) @ qd - np.asarray(m.K) @ q
        Mrr, Mrf, Mfr, Mff = M[:nl, :nl], M[:nl, nl:], M[nl:, :nl], M[nl:, nl:]
        B = np.asarray(m.B)
        Br, Bf = B[:nl], B[nl:]
        # qdd_f = Mff^-1 (rhs_f + Bf tau - Mfr qdd_r); joint rows: Mrr qdd_r + Mrf qdd_f =
        # rhs_r + Br tau  ->  (Br - Mrf Mff^-1 Bf) tau = Mrr qdd_r - Mrf Mff^-1 (Mfr qdd_r
        # - rhs_f) - rhs_r
        X = np.linalg.solve(Mff, np.column_stack([Bf, Mfr, rhs[nl:]]))
        XB, XM, Xr = X[:, :nl], X[:, nl:2 * nl], X[:, -1]
        lhs = Br - Mrf @ XB
        tau = np.linalg.solve(lhs, (Mrr - Mrf @ XM) @ cmd + Mrf @ Xr - rhs[:nl])
        self._u = float(tau[0])
        return {k: float(v) for k, v in zip(self.outputs, tau)}


class ReactionNullSpace(CouplingDamping):
    """Reaction null-space control for redundant arms (Nenchev et al.), velocity level:

        qd_r = C^+ g eta_d + N (J N)^+ (xd_task + k_task (x_task - x) - J C^+ g eta_d)

    with C = phi_d^T M_fr, N = I - C^+ C the null space of the coupling (joint motions that
    do not push the damped modes), J the Jacobian of the task coordinates (end-effector
    x, y, or both).  ``project=False`` gives the same move without the projection (plain
    minimum-norm J^+ tracking), the reference the null-space move is compared with.
    Both inverses are damped least squares below ``singular_fraction`` of |C| and
    ``task_fraction`` of the arm's reach (the task Jacobian, m/rad).
    """

    def __init__(self, model: NumericModel, dt: float, gain=None, *, zeta=None,
                 task: tuple[str, ...] = ("end_effector_x",), trajectory=None,
                 k_task: float = 5.0, project: bool = True, task_fraction: float = 0.1,
                 **kw):
        kw.setdefault("form", "velocity")
        if "modes" not in kw:  # the deprecated name still passes through
            kw.setdefault("n_modes", 1)
        super().__init__(model, dt, gain, zeta=zeta, **kw)
        if model.n_links < 2:
            raise InputError("reaction null-space control needs a redundant arm (2-3 links)")
        bad = [t for t in task if t not in model.output_names]
        if bad:
            raise InputError(f"unknown task coordinate(s) {bad}; use end_effector_x/_y")
        self.task, self.k_task, self.project = tuple(task), float(k_task), bool(project)
        # a tenth of the arm's reach (m/rad: |J| of a position task is at most the reach)
        self.task_eps = task_fraction * sum(link.length for link in model.params.links)
        self.trajectory = trajectory  # callable t -> (x_des, xd_des) arrays, or None: hold
        self._t = 0.0
        self._x_hold = None  # task position held when there is no trajectory

    def reset(self):
        super().reset()
        self._t = 0.0
        self._x_hold = None

    def _task(self, q):
        m = self.model
        x = np.array([m.outputs(q, np.zeros(m.n))[k] for k in self.task])
        h = 1e-6
        J = np.zeros((len(self.task), m.n_links))
        for j in range(m.n_links):
            e = np.zeros(m.n)
            e[j] = h
            xp = np.array([m.outputs(q + e, np.zeros(m.n))[k] for k in self.task])
            xm = np.array([m.outputs(q - e, np.zeros(m.n))[k] for k in self.task])
            J[:, j] = (xp - xm) / (2 * h)
        return x, J

    def joint_command(self, q, qd):
        nl = self.model.n_links
        M, C = self._coupling(q)
        Cinv, singular = dls_inverse(C, self.lam)
        self.status = "singular coupling: damped least squares" if singular else ""
        eta = self.phi_d.T @ M[nl:, nl:] @ q[nl:]
        damp = Cinv @ (self.g * eta)
        x, J = self._task(q)
        if self.trajectory is None:  # hold the task position of the first sample
            if self._x_hold is None:
                self._x_hold = x.copy()
            x_des, xd_des = self._x_hold, np.zeros(len(self.task))
        else:
            x_des, xd_des = self.trajectory(self._t)
        x_des = np.atleast_1d(np.asarray(x_des, float)).ravel()
        xd_des = np.atleast_1d(np.asarray(xd_des, float)).ravel()
        if x_des.size != len(self.task) or xd_des.size != len(self.task):
            raise InputError(f"trajectory must return (x_des, xd_des) with {len(self.task)} "
                             f"value(s) each, one per task coordinate {self.task}")
        v = xd_des + self.k_task * (x_des - x)
        # the task inverse is singularity-robust as C^+ is: exact while the task Jacobian's
        # smallest singular value is above task_eps, damped below.  A plain pseudo-inverse
        # is 1/|J N| near a task singularity (the straight arm, where end_effector_x does
        # not move to first order): the rates saturated and the loop went unstable.
        N = np.eye(nl) - Cinv @ C if self.project else np.eye(nl)
        Jinv, task_singular = dls_inverse(J @ N, self.task_eps)
        if task_singular and not self.status:
            self.status = "singular task: damped least squares"
        rate = damp + N @ Jinv @ (v - J @ damp)
        return np.clip(rate, -self.rate_limit, self.rate_limit)

    def update(self, t, y):
        self._t = t
        return super().update(t, y)


class StateFeedback(Controller):
    """u = -K (x_hat - x_home) on the linear plant's state, with a Kalman observer.

    Built by :func:`fsms.control.design.place_feedback` or
    :func:`fsms.control.design.lqr_feedback`.  The
    command is the servo reference ``Va`` (or ``torque`` for a rig without servo), saturated
    at the servo's voltage limit.
    """

    def __init__(self, model: NumericModel, dt: float, K: np.ndarray, *, command: str = "Va",
                 q_home=None, estimator: str = "kalman", design: dict | None = None,
                 delay: float = 0.0):
        super().__init__(dt, delay)
        self.model, self.K = model, np.atleast_2d(np.asarray(K, float))
        self.command = command
        self.outputs = (command,)
        self.q_home = np.zeros(model.n_links) if q_home is None else \
            np.atleast_1d(np.asarray(q_home, float))
        self.source = _StateSource(model, dt, estimator, self.q_home, command)
        servo = model.params.servo
        self.limit = servo.voltage_limit if (servo is not None and command == "Va") else np.inf
        self.design = design or {}
        self._u = 0.0

    def reset(self):
        super().reset()
        self.source.reset()
        self._u = 0.0

    def config(self):
        return {**super().config(), "K": self.K.tolist(), "command": self.command,
                **self.design}

    def update(self, t, y):
        if self.source.obs is not None:
            x = self.source.obs.correct(y)
        else:
            q, qd = self.source.state(y)
            x = np.zeros(self.K.shape[1])
            n = self.model.n
            q = q.copy()
            q[: self.model.n_links] -= self.q_home
            x[:n], x[n:2 * n] = q, qd
        u = float(np.clip(-(self.K @ x)[0], -self.limit, self.limit))
        if not np.isfinite(u):
            self.status = "non-finite command: zero"
            u = 0.0
        self._u = u
        self.source.predict(u)
        return {self.command: u}
