"""Closed-loop runs: a controller designed on one rig, sampled, driving another (the plant).

:func:`closed_loop` simulates the plant with the controller in the loop at its sample rate
(zero-order hold on the command, like a D/A converter), from an impulse on the beam tip, and
:func:`decay_metrics` turns the result into the numbers of the paper's Figs. 8-9: the damping
ratio of the decay (estimated by the identification code, not read from the model), peak
joint motion, torque and saturation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..identify import damping_from_decay
from ..model.compile import NumericModel
from ..names import Signals, rate_name
from ..rig.sensors import gauge_voltage, pot_voltage
from ..simulate.plant import VirtualPlant
from ..simulate.result import SimulationResult
from ..simulate.sampled import Excitation, LinearLaw, run_sampled
from ..simulate.scenarios import tip_impulse as impulse_state
from .base import Controller, ZeroController
from .laws import StateFeedback, locked_modes

__all__ = ["ClosedLoopResult", "closed_loop", "decay_metrics", "linear_law", "measurements",
           "mode_energy", "mode_zeta"]


def measurements(model: NumericModel, x: np.ndarray) -> dict[str, float]:
    """What a controller sees at state ``x``: sensor voltages (noise-free, unquantized) and,
    for the 'ideal' estimator, the true coordinates and rates."""
    n = model.n
    q, qd = x[:n], x[n:]
    y = model.outputs(q, qd)
    s = model.params.sensors
    out = {"pot": pot_voltage(q[0], s.pot_gain, s.pot_offset),
           "gauge": gauge_voltage(y["strain"], s.gauge_gain),
           "acc": 0.0, "strain": y["strain"], "tip_displacement": y["tip_displacement"]}
    for i, d in enumerate(model.dofs):
        out[d] = float(q[i])
        out[rate_name(d)] = float(qd[i])
    out = Signals(out)
    return out


@dataclass(frozen=True)
class ClosedLoopResult:
    """A closed-loop run: the simulation, the command history and summary numbers."""

    sim: SimulationResult
    t_cmd: np.ndarray
    commands: dict[str, np.ndarray]
    statuses: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"sim": self.sim.to_dict(), "t_cmd": np.asarray(self.t_cmd).tolist(),
                "commands": {k: np.asarray(v).tolist() for k, v in self.commands.items()},
                "statuses": list(self.statuses)}


def closed_loop(plant: NumericModel, controller: Controller, duration: float, *,
                x0=None, q0=None, tip_impulse: float = 0.0, progress=None
                ) -> ClosedLoopResult:
    """Simulate ``plant`` with ``controller`` in the loop (sampled at ``controller.dt``).

    Torque commands (``torque``, ``torque_1``..) drive the joints in torque mode;
    joint-acceleration commands (``qdd_r1``..) prescribe the joints (the paper's eq. 19
    scheme of Fig. 2).  Velocity-servo commands (``Va``) run the virtual rig's servo plant
    (:func:`fsms.simulate.sampled.run_sampled`; a state-feedback law runs compiled in its
    loop, see :func:`linear_law`).

    Joint-rate commands (``qd_r1``.., a velocity-form law on a rig without a servo) drive
    the joints through an ideal stiff velocity loop at acceleration level, ``qdd_r = K_V
    (qd_cmd - qd_r)`` with ``K_V`` = :data:`VELOCITY_LOOP_GAIN` (2000 1/s, a 0.5 ms lag,
    far above the beam modes).  The command is *sampled*: the controller is called once
    per sample ``k dt`` with the true state at that instant and its output is held over
    the sample (ZOH, as a D/A would), while the loop itself acts continuously.
    """
    outs = tuple(controller.outputs)
    nl = plant.n_links
    if x0 is None:
        joints = "locked" if outs[0].startswith(("qdd", "qd_r")) else "free"
        x0 = impulse_state(plant, tip_impulse, q0=q0, joints=joints) if tip_impulse else None
    controller.reset()
    t_cmd: list[float] = []
    cmds: list[list[float]] = []
    statuses: set[str] = set()

    silent = isinstance(controller, ZeroController)  # reads nothing: skip the sensors

    def command(t: float, x: np.ndarray) -> np.ndarray:
        y = {} if silent else measurements(plant, np.asarray(x, float))
        u = controller.update(t, y)
        vals = [float(u.get(k, 0.0)) for k in outs]
        if not all(math.isfinite(v) for v in vals):
            vals = [0.0] * len(vals)
            statuses.add("non-finite command replaced by zero")
        if controller.status:
            statuses.add(controller.status)
        t_cmd.append(float(t))
        cmds.append(vals)
        return np.asarray(vals[:nl] + [0.0] * (nl - len(vals)))

    if outs[0] in ("torque", "torque_1", "torque1", "qdd_r1") or outs[0].startswith("qdd"):
        from ..simulate.engine import AccelerationLaw, simulate  # lazy: continuous laws only
    if outs[0] in ("torque", "torque_1", "torque1"):
        sim = simulate(plant, duration, x0=x0, q0=None if x0 is not None else q0,
                       joints="torque", torque=command, method="rk4", dt=controller.dt,
                       progress=progress)
    elif outs[0].startswith("qdd"):
        # acceleration-level law evaluated continuously, as in the paper's Fig. 2 scheme
        sim = simulate(plant, duration, x0=x0, q0=None if x0 is not None else q0,
                       joints="prescribed", prescribed=AccelerationLaw(command),
                       method="rk4", dt=controller.dt, progress=progress)
    elif outs[0].startswith("qd_r"):
        sim = _velocity_loop(plant, controller, duration, x0, q0, progress, command,
                             t_cmd, cmds)
    elif outs[0] == "Va":
        sim = _servo_loop(plant, controller, duration, x0, tip_impulse)
        t_cmd[:] = sim.t.tolist()
        cmds[:] = [[v] for v in sim.outputs["Va"]]
        if controller.status:
            statuses.add(controller.status)
    else:
        raise InputError(f"closed-loop runs cannot drive {outs[0]!r} commands")
    arr = np.asarray(cmds, float).reshape(-1, len(outs))
    return ClosedLoopResult(sim, np.asarray(t_cmd), {k: arr[:, i] for i, k in enumerate(outs)},
                            tuple(sorted(statuses)))


#: bandwidth (1/s) of the ideal joint velocity loop used for ``qd_r`` commands
VELOCITY_LOOP_GAIN = 2000.0


def _velocity_loop(plant: NumericModel, controller: Controller, duration: float, x0, q0,
                   progress, command, t_cmd: list, cmds: list):
    """Joint-rate commands through a stiff ideal velocity loop (see :func:`closed_loop`).

    Runs RK4 with the sample period ``controller.dt``.  The controller is sampled once per
    instant ``t_k = k dt``: the integrator's first call at ``t_k`` (the last stage of the
    step that ends there, a trial state) still uses the command held from ``t_{k-1}``; the
    next call at ``t_k`` (the first stage of the new step, the true state) samples the
    controller.  The samples are kept, so the engine's post-processing at the grid times
    sees the same held commands.
    """
    nl, dt = plant.n_links, controller.dt
    kv = VELOCITY_LOOP_GAIN
    holds: dict[int, np.ndarray] = {}
    seen: set[int] = set()
    tol = 1e-6 * dt

    def held(k: int) -> np.ndarray:
        if k in holds:
            return holds[k]
        return holds[max(i for i in holds if i <= k)] if holds else np.zeros(nl)

    def law(t: float, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        r = t / dt
        k = int(round(r))
        if abs(r - k) * dt < tol and k not in holds:
            if k == 0 or k in seen:
                t_cmd_k = len(t_cmd)
                holds[k] = command(k * dt, x)
                if len(t_cmd) > t_cmd_k:
                    t_cmd[-1] = k * dt
                cmd = holds[k]
            else:
                seen.add(k)
                cmd = held(k - 1)
        else:
            cmd = held(int(math.floor(r + tol / dt)))
        return kv * (cmd - x[plant.n: plant.n + nl])

    from ..simulate.engine import AccelerationLaw, simulate  # lazy: as in closed_loop

    return simulate(plant, duration, x0=x0, q0=None if x0 is not None else q0,
                    joints="prescribed", prescribed=AccelerationLaw(law, "velocity loop"),
                    method="rk4", dt=dt, progress=progress)


def linear_law(controller: Controller, model: NumericModel):
    """The sampled-plant runner's compiled form of ``controller`` (from its reset state):
    ``None`` for the open loop, a :class:`~fsms.simulate.sampled.LinearLaw` for a
    state-feedback law on ``Va`` (Kalman observer or the true state), or ``controller``
    itself when it is not linear (then called from Python once per sample)."""
    if isinstance(controller, ZeroController):
        return None
    if not isinstance(controller, StateFeedback) or controller.command != "Va" \
            or type(controller).update is not StateFeedback.update:
        return controller
    K = controller.K[0]
    obs = controller.source.obs
    n, nl = model.n, model.n_links
    if obs is None:
        # u = -K [q - q_home, qd, 0]: direct feedback of the true coordinates and rates
        F = np.zeros(3 + 2 * n)
        F[3:3 + 2 * n] = -K[:2 * n]
        return LinearLaw(F=F, c=float(K[:nl] @ controller.q_home), limit=controller.limit)
    sel = [("pot", "acc", "gauge").index(name) for name in obs.measurements]
    return LinearLaw(K=K, limit=controller.limit, sel=sel, Ad=obs.Ad, Bd=obs.Bd, C=obs.C,
                     Du=obs.Du, L=obs.L, x0=obs.x.copy(), u0=0.0)


def _servo_loop(plant: NumericModel, controller: Controller, duration: float, x0,
                tip_impulse: float):
    """The velocity-servoed rig (servo states, reflected rotor inertia, sensor chain: the
    virtual rig's compiled plant) with ``Va`` held over each controller sample, by the
    sampled-plant runner (the controller compiled into its loop when it is linear)."""
    vp = VirtualPlant(plant.params, plant)
    if x0 is not None:
        vp.reset(np.asarray(x0, float)[: plant.n])
        vp.x[plant.n:2 * plant.n] = np.asarray(x0, float)[plant.n:2 * plant.n]
    dt = controller.dt
    taps = ((0.0, float(tip_impulse), 0.0),) if tip_impulse else ()
    law = linear_law(controller, plant)
    sim = run_sampled(vp, dt, duration, law, Excitation(taps=taps),
                      samples=int(round(duration / dt)) + 1)
    if law is not controller and law is not None and sim.metadata["non_finite_commands"]:
        controller.status = "non-finite command: zero"  # what StateFeedback itself says
    return sim


#: the mode energy enters the zeta fit every ENERGY_EVERY samples (what the batch engines
#: of ``fsms tune`` do at their default ``energy_every``)
ENERGY_EVERY = 10


def mode_energy(model: NumericModel, q, qd, *, q_home=None, mode: int = 0,
                every: int = 1) -> tuple[np.ndarray, float]:
    """Energy ``(eta'^2 + w^2 eta^2) / 2`` of locked mode ``mode`` (``eta = phi^T M_ff(q)
    q_f``, phi the mass-normalised locked mode at ``q_home``) at every ``every``-th sample
    (and the last), with the mode's locked angular frequency ``w`` (rad/s)."""
    nl = model.n_links
    qh = np.zeros(nl) if q_home is None else np.atleast_1d(np.asarray(q_home, float))
    omega, phi, _ = locked_modes(model, qh)
    if not 0 <= mode < omega.size:
        raise InputError(f"mode must be 0..{omega.size - 1} (got {mode})")
    w, ph = float(omega[mode]), phi[:, mode]
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    last = q.shape[0] - 1
    idx = [k for k in range(q.shape[0]) if k % every == 0 or k == last]
    e = np.empty(len(idx))
    for i, k in enumerate(idx):
        Mff = model.mass_matrix(q[k])[nl:, nl:]
        eta, etad = ph @ Mff @ q[k, nl:], ph @ Mff @ qd[k, nl:]
        e[i] = 0.5 * (etad * etad + w * w * eta * eta)
    return e, w


def mode_zeta(model: NumericModel, t, q, qd, *, q_home=None, mode: int = 0,
              every: int = ENERGY_EVERY) -> float:
    """Damping ratio of locked mode ``mode`` (0 = the first) in a run, measured as
    ``fsms tune`` measures it: the mode's energy (:func:`mode_energy`) sampled every
    ``every`` samples, a log-linear fit of its decay down to FIT_FLOOR of the initial
    energy, ``zeta = -slope / (2 w)`` -- the batch kernels' own fit (:func:`fit_add`,
    :func:`fit_zeta`), so the two commands report one number.  NaN if the run blew up."""
    from .batch.kernels.common import fit_add, fit_zeta  # lazy: loads the numba batch engines

    t, q, qd = np.asarray(t, float), np.asarray(q, float), np.asarray(qd, float)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        return math.nan
    e, w = mode_energy(model, q, qd, q_home=q_home, mode=mode, every=every)
    last = t.size - 1
    ts = [t[k] - t[0] for k in range(t.size) if k % every == 0 or k == last]
    st = sy = stt = sty = ns = 0.0
    on = 1.0
    for tk, ek in zip(ts, e):
        st, sy, stt, sty, ns, on = fit_add(st, sy, stt, sty, ns, on, float(tk), float(ek),
                                           float(e[0]))
    return float(fit_zeta(st, sy, stt, sty, ns, w))


def decay_metrics(res: ClosedLoopResult, *, signal: str = "q_f1", method: str = "nls",
                  model: NumericModel | None = None, q_home=None, mode: int = 0
                  ) -> dict[str, float]:
    """Damping and frequency of the decay of ``signal`` (by the identification code), peaks
    of the joint motion and commands; with ``model`` also ``zeta_mode``, the damping of
    locked mode ``mode`` measured as ``fsms tune`` does (:func:`mode_zeta`), and
    ``f_mode_hz`` its locked frequency.  A record without a measurable decay gives NaN
    (``decay_note`` says why)."""
    sim = res.sim
    t = np.asarray(sim.t)
    fs = 1.0 / float(t[1] - t[0]) if t.size > 1 else 1.0
    x = np.asarray(sim[signal], float)
    out: dict = {"zeta": math.nan, "f_hz": math.nan, "decay_note": ""}
    try:
        mode_fit = damping_from_decay(x, fs, method=method).modes[0]
        out.update(zeta=float(mode_fit.zeta), f_hz=float(mode_fit.omega / (2 * np.pi)))
    except InputError as exc:  # DataError too: no free decay, too short, non-finite
        out["decay_note"] = str(exc)
    q_r = np.asarray(sim["q_r1"], float)
    qd_r = np.gradient(q_r, t) if t.size > 1 else np.zeros_like(q_r)
    out.update({"peak_joint_rad": float(np.max(np.abs(q_r - q_r[0]))),
                "peak_joint_rate": float(np.max(np.abs(qd_r)))})
    if model is not None:
        omega, _, _ = locked_modes(model, np.zeros(model.n_links) if q_home is None
                                   else np.atleast_1d(np.asarray(q_home, float)))
        out["zeta_mode"] = mode_zeta(model, t, sim.q, sim.qd, q_home=q_home, mode=mode)
        out["f_mode_hz"] = float(omega[mode] / (2 * np.pi))
    for k, v in res.commands.items():
        out[f"peak_{k}"] = float(np.max(np.abs(v))) if v.size else 0.0
    return out


def open_loop_controller(controller: Controller) -> ZeroController:
    """The 'controller off' counterpart of ``controller`` (same sample rate and outputs)."""
    return ZeroController(controller.dt, controller.outputs)
