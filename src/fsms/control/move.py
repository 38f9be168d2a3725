"""Move and settle: a macro slew and how the end point settles after it, for five
strategies (issue 20).

The scenario (:class:`MoveSpec`) is a rest-to-rest slew of the macro manipulator
(:mod:`fsms.simulate.profiles`) on the nonlinear model, the micro joint at ``q0``.  The
strategies:

``none``
    the slew as planned.  On a rig with a velocity servo the micro joint is held by the
    servo at zero command (Va = 0: a zero joint-rate reference, the joint's own dynamics,
    reflected rotor inertia and back-EMF included), through the sampled plant
    (:class:`fsms.simulate.plant.VirtualPlant` with the slew as its base motion); on a rig
    without a servo the joint is locked (``simulate()``).
``shaping``
    the slew convolved with an input shaper designed on the beam's locked modes at ``q0``
    (:mod:`fsms.control.shaping`); the joint as in ``none``.
``damping``
    the unshaped slew with a vibration-damping law (``coupling`` or ``rns``, designed by
    :func:`fsms.control.workflow.make_controller` as ``fsms control`` designs it) active
    during the move and after, about the deflection the planned move needs
    (:class:`PlannedDeflection`); with a servo through the sampled plant (the law's
    ``Va``; Kalman estimator on the pot and gauge by default), without one the law's joint
    rate through the stiff velocity loop ``fsms control`` uses for such rigs (the joint
    prescribed, the true state).  Gain-scheduled over the joint angle:
    the damped mode's shape and frequency (hence the gain 2 zeta omega) are those of the
    locked beam at the current q_r, interpolated from designs on a grid over the range the
    joint may move in.
``shaping+damping``
    both.
``shaping+damping+compensation``
    both, and the micro joint corrects the beam's tip deflection w and slope w' (from the
    law's state estimate, the damped modes' part of it) so that the end effector stays on
    the planned path: inverse
    kinematics with the deflection, l sin(q_des + w') = l sin(q0) - w for the transverse
    coordinate (the one a single joint can hold; the along-beam error left is second order
    in the deflection), tracked at :data:`COMPENSATION_BANDWIDTH` with the damping law's
    rate added.

The end-point error is the distance of the end effector from where the rigid system at
``q0`` puts it, in the frame turning with the slew (the model's outputs).  Its settling
time to a tolerance (:func:`settling_time`) is measured from the start of the move.

Limits: the servo amplifier saturates at ``servo.voltage_limit`` and the laws clip the
joint-rate command at ``rate_limit`` (saturation, counted); the rig's parameters have no
joint-angle limit, so :class:`MoveSpec` takes one (``joint_limit``): compensation that
would need more (or more than the arm can reach) is refused before the run with one line,
and a run whose joint leaves it is an error.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..lti.linearization import check_q0
from ..lti.linearization import modes as _modes
from ..model.compile import NumericModel
from ..model.damping import locked_modes
from ..simulate.engine import AccelerationLaw, simulate
from ..simulate.plant import VirtualPlant
from ..simulate.profiles import profile
from ..simulate.sampled import run_sampled
from ..simulate.scenarios import BaseMotion, base_motion_warning, check_move_envelope
from . import shaping
from .base import Controller
from .run import VELOCITY_LOOP_GAIN, measurements
from .workflow import make_controller

__all__ = ["COMPENSATION_BANDWIDTH", "LAWS", "SHAPER_CHOICES", "STRATEGIES", "MoveController",
           "MoveSpec", "check_reach", "end_point_error", "run_move", "settling_time"]

SHAPER_CHOICES = ("none", "zv", "zvd", "zvdd", "ei")
STRATEGIES = ("none", "shaping", "damping", "shaping+damping",
              "shaping+damping+compensation")
LAWS = ("coupling", "rns")
#: rad/s: the joint's tracking of the compensation angle (far above the beam's first modes,
#: below the servo's own bandwidth)
COMPENSATION_BANDWIDTH = 60.0
_GRID = 9  # gain-schedule designs over the joint's range


def settling_time(t, err, tol: float, hold: float) -> float | None:
    """First sample time (s) after which ``err`` stays within ``tol`` to the record's end;
    None unless it then stays there for at least ``hold`` s (one period of the first mode:
    a zero crossing of the vibration near the end is not settling)."""
    t, err = np.asarray(t, float), np.asarray(err, float)
    above = np.flatnonzero(err > tol)
    if above.size == 0:
        return 0.0
    if above[-1] == err.size - 1 or t[-1] - t[above[-1] + 1] < hold:
        return None
    return float(t[above[-1] + 1])


def end_point_error(model: NumericModel, res, q_r0) -> np.ndarray:
    """Distance (m) of the end effector from where the rigid system at joint angles
    ``q_r0`` puts it, at each sample of ``res``, in the frame turning with the slew."""
    rigid = model.outputs(np.concatenate([np.asarray(q_r0, float), np.zeros(model.n_modes)]),
                          np.zeros(model.n))
    return np.hypot(np.asarray(res["end_effector_x"]) - rigid["end_effector_x"],
                    np.asarray(res["end_effector_y"]) - rigid["end_effector_y"])


@dataclass(frozen=True)
class MoveSpec:
    """A move-and-settle scenario (angles in rad, times in s, lengths in m).

    ``slew`` and ``move_time`` (or ``vmax``/``amax`` for the shortest move) make the
    profile; ``shaper`` is used by the shaping strategies, ``law``/``zeta``/``gain``/
    ``estimator`` by the damping ones; ``settle`` s are simulated after the command ends;
    ``rate_hz`` is the controller's (and the sampled plant's) sample rate."""

    slew: float
    move_time: float | None = 1.0
    profile: str = "quintic"
    vmax: float | None = None
    amax: float | None = None
    shaper: str = "zvd"
    shaper_modes: int = 1
    v_tol: float = 0.05
    shaper_from: Any = None
    law: str = "coupling"
    zeta: float | None = 0.1
    gain: float | None = None
    estimator: str | None = None
    q0: Sequence[float] | None = None
    settle: float = 3.0
    tolerances: tuple[float, ...] = (1e-3, 1e-4)
    rate_hz: float = 1000.0
    joint_limit: float = math.pi / 2
    strategies: tuple[str, ...] = STRATEGIES
    schedule: bool = True
    reference: bool = True
    k_home: float | None = None

    def check(self) -> None:
        """Every bad field in one line each (the first raised)."""
        if self.shaper not in SHAPER_CHOICES:
            raise InputError(f"--shaper: expected one of {', '.join(SHAPER_CHOICES)} "
                             f"(got {self.shaper!r})")
        if int(self.shaper_modes) < 1:
            raise InputError(f"--shaper-modes must be >= 1 (got {self.shaper_modes})")
        if self.law not in LAWS:
            raise InputError(f"--law: expected one of {', '.join(LAWS)} (got {self.law!r})")
        for name, option in (("settle", "--settle"), ("rate_hz", "--rate"),
                             ("joint_limit", "--joint-limit")):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{option} must be > 0 (got {v:g})")
        for name, option in (("zeta", "--zeta"), ("gain", "--gain"), ("k_home", "--k-home")):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(float(v)) and float(v) >= 0):
                raise InputError(f"{option} must be >= 0 (got {float(v):g})")
        if not self.tolerances or any(not (math.isfinite(v) and v > 0)
                                      for v in self.tolerances):
            raise InputError("--tol: tolerances must be positive lengths in m")
        bad = [s for s in self.strategies if s not in STRATEGIES]
        if bad or not self.strategies:
            raise InputError(f"--strategies: unknown {', '.join(bad) or '(none given)'}; "
                             f"expected some of {', '.join(STRATEGIES)} or 'all'")
        if self.shaper == "none" and any("shaping" in s for s in self.strategies):
            raise InputError("the shaping strategies need --shaper (zv, zvd, zvdd or ei)")
        if self.shaper_from is not None and self.shaper == "none":
            raise InputError("--shaper-from needs --shaper (zv, zvd, zvdd or ei)")


class MoveController(Controller):
    """The micro joint's command during a move: a damping law (gain-scheduled over q_r)
    and/or end-point compensation, on the law's own state estimate.

    ``law`` is a :class:`~fsms.control.laws.CouplingDamping` (or RNS) in velocity form:
    output ``Va`` on a servo rig, the joint rates ``qd_r1``.. without one.  Its
    ``joint_command`` gives the damping part (on the deviation from ``reference``, a
    :class:`PlannedDeflection`); the compensation part tracks the angle that puts the end
    effector back on the planned path (see the module docstring), as a rate.
    """

    def __init__(self, law, *, damping: bool = True, compensate: bool = False,
                 schedule: Sequence[float] | None = None, zeta=None, gain=None,
                 reference=None):
        super().__init__(law.dt)
        self.law, self.damping, self.compensate = law, bool(damping), bool(compensate)
        self.outputs = law.outputs
        m = law.model
        self.model = m
        nl = m.n_links
        self.q0 = np.array(law.q_home, float)
        d = law.phi_d.shape[1]
        if compensate:
            law.k_home = 0.0  # the compensation's tracking replaces the slow homing
        # the gain schedule: mode shapes (signs aligned with the home design) and
        # frequencies of the locked beam over q_r1
        self._grid = None
        if schedule is not None and len(schedule) > 1:
            grid = np.asarray(schedule, float)
            phis, oms = [], []
            for qg in grid:
                om, ph, _ = locked_modes(m, np.concatenate([[qg], self.q0[1:]]))
                ph = ph[:, :d].copy()
                for k in range(d):
                    if ph[:, k] @ law.phi_d[:, k] < 0:
                        ph[:, k] = -ph[:, k]
                phis.append(ph)
                oms.append(om[:d])
            self._grid = (grid, np.array(phis), np.array(oms))
            self._gain = None if zeta is None else np.broadcast_to(
                np.asarray(zeta, float), (d,)).copy()
            self._fixed_gain = law.g.copy()
        # tip deflection and slope: linear in the beam coordinates (their rest Jacobians)
        jac = m.output_jacobians(np.concatenate([self.q0, np.zeros(m.n_modes)]))
        self._jw = np.asarray(jac["tip_displacement"][0], float)[nl:]
        self._js = np.asarray(jac["tip_slope"][0], float)[nl:]
        self._jstrain = np.asarray(jac["strain"][0], float)[nl:]
        # the compensation follows the deflection of the damped (low) modes only: the
        # joint's own reaction excites the higher beam modes, and fed back through the
        # tip's deflection and slope they close a loop the servo cannot hold (the joint
        # chatters at its rate and voltage limits)
        q_home = np.concatenate([self.q0, np.zeros(m.n_modes)])
        Mff = m.mass_matrix(q_home)[nl:, nl:]
        self._low = law.phi_d @ law.phi_d.T @ Mff  # q_f -> its part in the damped modes
        self.ell = float(m.params.links[0].length)
        self._target = self.ell * math.sin(self.q0[0])
        self.saturated = 0
        self.samples = 0
        self.reference = reference

    def reset(self):
        super().reset()
        self.law.reset()
        self.saturated = 0
        self.samples = 0

    def config(self):
        return {**self.law.config(), "damping": self.damping, "compensate": self.compensate,
                "scheduled": self._grid is not None}

    def _schedule_at(self, q1: float) -> None:
        grid, phis, oms = self._grid
        x = float(np.clip(q1, grid[0], grid[-1]))
        i = int(min(np.searchsorted(grid, x, side="right") - 1, grid.size - 2))
        a = (x - grid[i]) / (grid[i + 1] - grid[i])
        self.law.phi_d = (1 - a) * phis[i] + a * phis[i + 1]
        om = (1 - a) * oms[i] + a * oms[i + 1]
        self.law.g = 2 * self._gain * om if self._gain is not None else self._fixed_gain

    def desired(self, q, qd) -> tuple[float, float]:
        """Compensation angle of joint 1 and its rate: l sin(q + w') = l sin(q0) - w."""
        nl = self.model.n_links
        qf, qfd = self._low @ q[nl:], self._low @ qd[nl:]
        w, s = self._jw @ qf, self._js @ qf
        wd, sd = self._jw @ qfd, self._js @ qfd
        arg = (self._target - w) / self.ell
        arg = min(max(arg, -1.0), 1.0)
        qdes = math.asin(arg) - s
        c = math.sqrt(max(1.0 - arg * arg, 1e-12))
        return qdes, -wd / (self.ell * c) - sd

    def update(self, t, y):
        law = self.law
        nl = self.model.n_links
        ref = self.reference(t) if self.reference is not None else None
        if ref is not None and law.source.kind == "kalman":
            # the filter's linear model knows nothing of the slew's load: give it the
            # gauge's deviation from the planned deflection, so that it estimates the
            # deviation (the state the law acts on), driven by the joint as it models
            y = dict(y)
            y["gauge"] = y["gauge"] - self.model.params.sensors.gauge_gain * float(
                self._jstrain @ ref[0])
            qv, qdv = law.source.state(y)
            q, qd = qv.copy(), qdv.copy()
            q[nl:] += ref[0]
            qd[nl:] += ref[1]
        else:
            q, qd = law.source.state(y)
            qv, qdv = q, qd
            if ref is not None:
                # damp the vibration about the planned deflection, not the deflection
                # the move itself needs (see PlannedDeflection)
                qv, qdv = q.copy(), qd.copy()
                qv[nl:] -= ref[0]
                qdv[nl:] -= ref[1]
        self.samples += 1
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            law.status = "non-finite state estimate: command zero"
            law.source.predict(0.0)
            return {k: 0.0 for k in self.outputs}
        if self._grid is not None:
            self._schedule_at(q[0])
        cmd = law.joint_command(qv, qdv) if self.damping else np.zeros(nl)
        if self.compensate:
            qdes, qddes = self.desired(q, qd)
            wc = COMPENSATION_BANDWIDTH
            cmd = cmd.copy()
            cmd[0] += qddes + wc * (qdes - q[0])
            cmd = np.clip(cmd, -law.rate_limit, law.rate_limit)
        if law.form == "velocity":
            if law.has_servo:
                servo = self.model.params.servo
                va = float(servo.tach_gain * cmd[0])
                lim = law.va_limit
                if abs(va) > lim:
                    self.saturated += 1
                    va = math.copysign(lim, va)
                law.source.predict(va)
                return {"Va": va}
        law.source.predict(0.0)
        return {k: float(v) for k, v in zip(self.outputs, cmd)}


class PlannedDeflection:
    """The beam deflection a planned slew is expected to cause without vibration, q_f(t)
    and its rate, sampled at ``dt`` over the command (zero after it): what the damping law
    is told *not* to damp.

    A damping law fed the raw deflection during a move pushes against the deflection the
    move itself needs: the joint then travels with the integral of the slew's load, tenths
    of a radian from home for a 90 deg slew in 1 s, and the end point with it.  Fed the
    deviation from the planned deflection, it damps the vibration only; after the command
    the reference is zero and the law is the plain one.

    ``kind`` 'quasi-static': q_f = K_ff^-1 f_base,f(q0, base(t)), the deflection the
    slew's acceleration and centrifugal load hold the beam in (the vibration-free part of
    an unshaped move's response).  'locked': the response of the beam with the joint
    locked at q0 to the command (``simulate()``), for a shaped command, whose response is
    vibration-free after the command by design, so the law leaves the shaper's work alone.
    """

    def __init__(self, model: NumericModel, slew, q_r0, t_end: float, dt: float, *,
                 kind: str = "quasi-static"):
        nl = model.n_links
        q = np.concatenate([np.asarray(q_r0, float), np.zeros(model.n_modes)])
        qd = np.zeros(model.n)
        self.dt = float(dt)
        self.t = np.arange(0.0, t_end + 0.5 * dt, dt)
        self.kind = kind
        if kind == "locked":
            res = simulate(model, float(self.t[-1]), q0=q, joints="locked",
                           base=BaseMotion(slew=slew), dt=dt, rtol=1e-8)
            m = min(res.t.size, self.t.size)
            self.t = self.t[:m]
            self.qf = np.ascontiguousarray(res.q[:m, nl:])
            self.qfd = np.ascontiguousarray(res.qd[:m, nl:])
            return
        if kind != "quasi-static":  # pragma: no cover - internal choice
            raise InputError(f"unknown reference {kind!r}")
        Kff = np.asarray(model.K, float)[nl:, nl:]
        _, rate, acc = slew.derivatives(self.t)
        b0 = np.asarray(model.base_at_rest, float)
        qf = np.zeros((self.t.size, model.n_modes))
        for k in range(self.t.size):
            if rate[k] == 0.0 and acc[k] == 0.0:
                continue
            base = b0.copy()
            base[3], base[4] = rate[k], acc[k]
            qf[k] = np.linalg.solve(Kff, model.base_forcing(q, qd, base)[nl:])
        self.qf = qf
        self.qfd = np.gradient(qf, self.dt, axis=0)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_f, qd_f) at ``t`` (linear between samples; zero outside the command)."""
        x = t / self.dt
        k = int(math.floor(x))
        if k < 0 or k >= self.t.size - 1:
            z = np.zeros(self.qf.shape[1])
            return z, z
        a = x - k
        return ((1 - a) * self.qf[k] + a * self.qf[k + 1],
                (1 - a) * self.qfd[k] + a * self.qfd[k + 1])


def _commands(spec: MoveSpec, model, joints) -> tuple[Any, float, dict]:
    """The planned slew, its profile time and the shaped slew (or None) with its shaper."""
    move = profile(spec.profile, spec.slew, spec.move_time, vmax=spec.vmax, amax=spec.amax)
    T = float(move.breakpoints()[-1])
    shaped = None
    if any("shaping" in s for s in spec.strategies):
        which = tuple(range(int(spec.shaper_modes)))
        if spec.shaper_from is None:
            sh = shaping.from_model(spec.shaper, model, joints, modes=which, v_tol=spec.v_tol)
        else:
            sh = shaping.from_identified(spec.shaper, spec.shaper_from, modes=which,
                                         v_tol=spec.v_tol)
        shaped = (sh.shape(move), sh)
    return move, T, {"shaped": shaped}


def _law(spec: MoveSpec, model, joints, dt):
    law = make_controller(spec.law, model, dt, gain=spec.gain,
                          zeta=None if spec.gain is not None else spec.zeta,
                          q0=list(joints), estimator=spec.estimator)
    if model.params.servo is None and law.form != "velocity":
        # no servo: the law's velocity form (joint-rate commands) through the ideal stiff
        # velocity loop fsms control uses for them (fsms.control.run.VELOCITY_LOOP_GAIN),
        # so that damping and compensation add as rates on both kinds of rig
        law = type(law)(model, dt, spec.gain, zeta=None if spec.gain is not None
                        else spec.zeta, form="velocity", q_home=list(joints),
                        estimator=law.source.kind)
    if spec.k_home is not None:
        law.k_home = float(spec.k_home)
    return law


def check_reach(length: float, q_r0: float, w: float, slope: float, limit: float, *,
                what: str = "--compensate") -> None:
    """Refuse (one line, naming ``what``) an end-point compensation the micro arm (``length``
    m at joint angle ``q_r0``) cannot make for a tip deflection up to ``w`` m with slope
    ``slope``: holding l sin(q + w') = l sin(q0) -/+ w needs |l sin(q0)| + w <= l, and the
    joint angle asin(...) + w' within ``limit`` rad."""
    target = length * math.sin(q_r0)
    if abs(target) + w > length:
        raise InputError(f"{what}: the tip deflects up to {w * 1e3:.4g} mm; the micro arm "
                         f"({length:g} m at q_r = {q_r0:g} rad) cannot reach that far across "
                         "the beam")
    need = max(abs(math.asin(min(1.0, (target + sgn * w) / length))) + slope
               for sgn in (-1.0, 1.0))
    if need > limit:
        raise InputError(f"{what}: holding the end point needs the joint at up to "
                         f"{math.degrees(need):.4g} deg, beyond the joint limit "
                         f"{math.degrees(limit):.4g} deg")


def _check_compensation(model, joints, limit: float, peak_w: float, peak_s: float) -> None:
    """:func:`check_reach` on the uncompensated move's peak tip deflection and slope."""
    check_reach(float(model.params.links[0].length), float(joints[0]), peak_w, peak_s, limit)


def _run_one(spec: MoveSpec, model, joints, q, base: BaseMotion, duration: float,
             controller: MoveController | None, dt: float):
    """One strategy's run: the sampled plant with its servo, or simulate() without."""
    if model.params.servo is not None:
        plant = VirtualPlant(model.params, model, base=base)
        plant.reset(q)
        res = run_sampled(plant, dt, duration, controller)
        torque = res.u[:, 0]
        return res, torque
    if controller is None:
        res = simulate(model, duration, q0=q, joints="locked", base=base, dt=dt, rtol=1e-8)
        return res, res.u[:, 0]

    n, nl = model.n, model.n_links

    def accel(t, x):
        # the joint-rate command through the stiff velocity loop, evaluated at every RK4
        # stage (a continuous law on the true state: no sampling delay)
        x = np.asarray(x, float)
        u = controller.update(t, measurements(model, x))
        cmd = np.array([u[k] for k in controller.outputs])
        return VELOCITY_LOOP_GAIN * (cmd - x[n:n + nl])

    res = simulate(model, duration, q0=q, joints="prescribed",
                   prescribed=AccelerationLaw(accel, "move controller"), base=base,
                   method="rk4", dt=dt)
    return res, res.u[:, 0]


def run_move(model: NumericModel, spec: MoveSpec, *, warn_fn: Callable | None = None,
             progress: Callable | None = None) -> tuple[dict, dict]:
    """Run the strategies of ``spec`` on ``model``; returns (summary, histories: strategy
    -> (t, end-point error m, SimulationResult))."""
    spec.check()
    if not model.has_base_motion:
        raise InputError("fsms move needs a rig with macro motion (formulation 'full')")
    q = check_q0(model, spec.q0)
    joints = q[:model.n_links]
    dt = 1.0 / float(spec.rate_hz)
    move, T, cmds = _commands(spec, model, joints)
    period = 1.0 / float(_modes(model, joints, "locked").frequencies_hz[0])
    servo = model.params.servo is not None
    lim = float(spec.joint_limit)
    out: dict[str, dict] = {}
    hist: dict[str, tuple] = {}

    def strategy(name: str):
        """(command, shaper, command time, controller, result, joint torque) of one."""
        shaped = "shaping" in name
        cmd, sh = cmds["shaped"] if shaped else (move, None)
        t_cmd = T + (sh.duration if sh is not None else 0.0)
        base = BaseMotion(slew=cmd)
        ctrl = None
        if "damping" in name:
            law = _law(spec, model, joints, dt)
            grid = (np.linspace(joints[0] - lim, joints[0] + lim, _GRID)
                    if spec.schedule else None)
            ref = (PlannedDeflection(model, cmd, joints, t_cmd, dt,
                                     kind="locked" if shaped else "quasi-static")
                   if spec.reference else None)
            ctrl = MoveController(law, compensate=name.endswith("compensation"),
                                  schedule=grid, zeta=None if spec.gain is not None
                                  else spec.zeta, reference=ref)
        if progress is not None:
            progress(name)
        with np.errstate(all="ignore"):
            res, torque = _run_one(spec, model, joints, q, base, t_cmd + spec.settle, ctrl, dt)
        if res.status == "failed" or not np.all(np.isfinite(res.q)):
            raise InputError(f"the {name} move's simulation failed: {res.message or 'blew up'}")
        return cmd, sh, t_cmd, ctrl, res, torque

    done = {}
    if any(v.endswith("compensation") for v in spec.strategies):
        # refuse before the compensated run: judged on the same move without compensation
        done["shaping+damping"] = strategy("shaping+damping")
        res0 = done["shaping+damping"][4]
        _check_compensation(model, joints, lim,
                            float(np.max(np.abs(res0["tip_displacement"]))),
                            float(np.max(np.abs(res0["tip_slope"]))))
    for name in spec.strategies:
        cmd, sh, t_cmd, ctrl, res, torque = done.pop(name, None) or strategy(name)
        check_move_envelope(model, BaseMotion(slew=cmd), t_cmd, q, res)  # > 1 % off: refuse
        if warn_fn is not None:
            warn_fn(base_motion_warning(model, BaseMotion(slew=cmd), t_cmd, q))
        t = res.t
        err = end_point_error(model, res, joints)
        dq = res.q[:, 0] - joints[0]
        if np.max(np.abs(dq)) > lim:
            raise InputError(f"the {name} move drove the micro joint to "
                             f"{math.degrees(np.max(np.abs(dq))):.4g} deg from q0, beyond the "
                             f"joint limit {math.degrees(lim):.4g} deg")
        after = t >= t_cmd
        _, rate, acc = cmd.derivatives(t)
        joint_mode = ("locked" if not servo and ctrl is None else
                      "servo, zero command (Va = 0)" if ctrl is None else
                      "servo, law's Va" if servo else "law's rate, stiff velocity loop")
        r = {
            "move_time_s": t_cmd,
            "settling_time_s": {f"{v:g}": settling_time(t, err, v, period)
                                for v in spec.tolerances},
            "residual_end_point_m": float(np.max(err[after])),
            "residual_tip_displacement_m": float(np.max(np.abs(res["tip_displacement"][after]))),
            "peak_end_point_error_m": float(np.max(err)),
            "peak_joint_angle_rad": float(np.max(np.abs(dq))),
            "peak_joint_rate_rad_s": float(np.max(np.abs(res.qd[:, 0]))),
            "peak_joint_torque_nm": float(np.max(np.abs(torque))),
            "peak_slew_rate_rad_s": float(np.max(np.abs(rate))),
            "peak_slew_acceleration_rad_s2": float(np.max(np.abs(acc))),
            "micro_joint": joint_mode,
            "shaper": sh.to_dict() if sh is not None else None,
            "controller": ctrl.config() if ctrl is not None else None,
        }
        if servo:
            e = np.abs(np.asarray(res.outputs["servo_voltage"]))
            r["servo_saturated_fraction"] = float(np.mean(
                e >= model.params.servo.voltage_limit * (1 - 1e-9)))
        if ctrl is not None:
            r["command_saturated_samples"] = int(ctrl.saturated)
            if ctrl.law.status:
                r["status"] = ctrl.law.status
        out[name] = r
        hist[name] = (t, err, res)
    summary = {"params": model.params.name, "q0": [float(v) for v in joints],
               "slew_deg": math.degrees(spec.slew), "profile": spec.profile,
               "profile_time_s": T, "settle_s": spec.settle, "rate_hz": spec.rate_hz,
               "shaper": spec.shaper,
               "shaper_from": None if spec.shaper_from is None else str(spec.shaper_from),
               "law": spec.law, "zeta": spec.zeta, "gain": spec.gain,
               "joint_limit_deg": math.degrees(lim),
               "plant": ("sampled plant with the velocity servo" if servo else
                         "simulate(): joint locked, or prescribed by the law"),
               "first_locked_mode_hz": 1.0 / period, "strategies": out}
    return summary, hist
