"""Ready experiment procedures for the real-time loop, and their quick analyses.

An :class:`Experiment` tells the loop, every cycle, what to add to the controller's
command, whether the controller's command is applied, and when to tap the beam:

``none`` (:class:`Experiment`)
    the controller alone.
``noise`` (:class:`NoiseExcitation`)
    random-noise excitation of the joint for identification (paper section 5): Gaussian
    noise band-limited to ``[f_lo, f_hi]`` Hz with ``rms`` volts on ``Va``, plus a weak
    proportional term ``-centering * K_tach * q_r1`` that keeps the joint from drifting
    (time constant ``1/centering`` s, far below the modes).  The log feeds
    ``fsms frf``/``fsms identify`` directly (input ``Va``, outputs ``gauge``, ``pot``,
    ``acc``).
``decay`` (:class:`DecayTest`)
    impulse-decay test (Figs. 8-9): the rig at rest, one tap of ``impulse`` N s on the
    beam tip at ``t_tap`` s, then the free (``--law off``) or controlled decay.  The log
    feeds ``fsms damping LOG --signal tip_displacement`` directly.
    :func:`fsms.realtime.procedures.fig89` runs it twice, controller off and on.
``move`` (:class:`MoveExperiment`)
    a rest-to-rest macro slew (issue 20), the scenario of ``fsms move``: the planned,
    optionally input-shaped slew profile sent every cycle to the macro axis (log columns
    ``base_theta``, ``base_thetadot``, ``base_thetaddot``), the micro law (``--law``, or
    off) active throughout; the quick analysis is the end point's settling time per
    tolerance, computed from the logged estimates with ``fsms move``'s settling function.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..control import shaping
from ..control.laws import CouplingDamping
from ..control.move import MoveController, PlannedDeflection, check_reach, settling_time
from ..errors import DAQConfigError, InputError
from ..lti.linearization import check_q0
from ..lti.linearization import modes as _modes
from ..model.compile import build_model
from ..simulate.profiles import PROFILES, delay, peak_rate_acceleration, profile
from ..simulate.scenarios import BaseMotion, base_motion_warning
from .daq.base import MACRO_RATE_OUTPUT

__all__ = ["EXPERIMENTS", "MACRO_COLUMNS", "DecayTest", "Experiment", "MoveExperiment",
           "NoiseExcitation", "check_reach", "decay_damping", "end_point_error",
           "make_experiment", "noise_modes", "settling_summary"]

EXPERIMENTS = ("none", "noise", "decay", "move")
#: the macro axis's command, as the loop logs it and the DAQ takes it (slew angle from the
#: start, rad; its rate, rad/s; its acceleration, rad/s^2)
MACRO_COLUMNS = ("base_theta", "base_thetadot", "base_thetaddot")


class Experiment:
    """No excitation, controller always on (the base class: override :meth:`at`)."""

    name = "none"
    #: True when the experiment drives the macro axis (:meth:`macro_at`)
    moves_macro = False
    #: inputs the loop's safety monitor does not check in this experiment (logged anyway)
    unchecked_inputs: tuple[str, ...] = ()
    #: joint angles (rad) the rig should start at (None: wherever it is / at rest at 0)
    initial_joints: tuple[float, ...] | None = None

    def prepare(self, rate_hz: float, duration: float, rig) -> None:
        self.rate_hz = float(rate_hz)
        self.duration = float(duration)

    def at(self, k: int, t: float, est: Mapping[str, float]) -> tuple[float, bool, float]:
        """(excitation V added to Va, controller applied?, tap impulse N s or 0) at cycle k."""
        return 0.0, True, 0.0

    def macro_at(self, t: float) -> tuple[float, float, float]:
        """The macro axis's command at measured run time ``t`` (s): (slew angle rad, rate
        rad/s, acceleration rad/s^2).  Only called when :attr:`moves_macro`."""
        return 0.0, 0.0, 0.0

    def check_daq(self, daq) -> None:
        """Refuse a back end the experiment cannot run on (before anything is driven)."""
        return None

    def micro_controller(self, controller):
        """The controller the loop runs in this experiment (after :meth:`prepare`): the
        given one, or one built around it."""
        return controller

    def config(self) -> dict[str, Any]:
        return {"name": self.name}

    def analyse(self, log) -> dict[str, Any]:
        """A quick look at the finished run (the real analyses: fsms identify/damping)."""
        return {}


class NoiseExcitation(Experiment):
    """Band-limited Gaussian noise on Va (see module docstring)."""

    name = "noise"

    def __init__(self, rms: float = 0.5, f_lo: float = 0.5, f_hi: float = 60.0,
                 centering: float = 0.5, seed: int | None = None,
                 controller: bool = True):
        problems = []
        if not (rms > 0 and math.isfinite(rms)):
            problems.append(f"experiment.rms must be > 0 V (got {rms})")
        if not (0 <= f_lo < f_hi):
            problems.append(f"experiment band must satisfy 0 <= f_lo < f_hi (got {f_lo}, {f_hi})")
        if not (centering >= 0):
            problems.append(f"experiment.centering must be >= 0 1/s (got {centering})")
        if problems:
            raise InputError("; ".join(problems))
        self.rms, self.f_lo, self.f_hi = float(rms), float(f_lo), float(f_hi)
        self.centering = float(centering)
        self.seed = seed
        self.controller = bool(controller)

    def prepare(self, rate_hz, duration, rig) -> None:
        from scipy import signal as sg

        super().prepare(rate_hz, duration, rig)
        if self.f_hi >= rate_hz / 2:
            raise InputError(f"experiment.f_hi {self.f_hi:g} Hz must be below half the loop "
                             f"rate ({rate_hz / 2:g} Hz)")
        n = int(math.ceil(duration * rate_hz)) + 2
        rng = np.random.default_rng(self.seed)
        white = rng.standard_normal(n + int(2 * rate_hz))
        band = [self.f_hi] if self.f_lo <= 0 else [self.f_lo, self.f_hi]
        sos = sg.butter(4, band, btype="lowpass" if self.f_lo <= 0 else "bandpass",
                        fs=rate_hz, output="sos")
        x = sg.sosfilt(sos, white)[int(2 * rate_hz):]  # drop the filter's start-up
        self._u = (x / np.std(x) * self.rms).tolist()
        self._kc = self.centering * (rig.servo.tach_gain if rig.servo else 1.0)

    def at(self, k, t, est):
        u = self._u[k] if k < len(self._u) else 0.0
        q = est.get("q_r1", 0.0)
        if self._kc and math.isfinite(q):
            u -= self._kc * q
        return u, self.controller, 0.0

    def config(self):
        return {"name": self.name, "rms_V": self.rms, "band_hz": [self.f_lo, self.f_hi],
                "centering_per_s": self.centering, "seed": self.seed,
                "controller": self.controller}

    def analyse(self, log):
        return {"modes_hz": noise_modes(log)}


class DecayTest(Experiment):
    """One tap of ``impulse`` N s on the beam tip at ``t_tap`` s, then the decay."""

    name = "decay"

    def __init__(self, impulse: float = 0.15, t_tap: float = 0.5):
        if not (math.isfinite(impulse) and impulse != 0):
            raise InputError(f"experiment.impulse must be a non-zero N s (got {impulse})")
        if not (t_tap >= 0):
            raise InputError(f"experiment.t_tap must be >= 0 s (got {t_tap})")
        self.impulse = float(impulse)
        self.t_tap = float(t_tap)
        self._done = False

    def prepare(self, rate_hz, duration, rig):
        super().prepare(rate_hz, duration, rig)
        if self.t_tap >= duration:
            raise InputError(f"experiment.t_tap {self.t_tap:g} s must fall inside the run "
                             f"(--duration {duration:g} s)")
        self._k_tap = int(math.ceil(self.t_tap * rate_hz - 1e-9))

    def at(self, k, t, est):
        return 0.0, True, (self.impulse if k == self._k_tap else 0.0)

    def config(self):
        return {"name": self.name, "impulse_Ns": self.impulse, "t_tap_s": self.t_tap}

    def analyse(self, log):
        try:
            f, z, n = decay_damping(log.t, log["tip_displacement"], self.t_tap, log.fs)
        except ValueError as exc:  # e.g. a run too short to see the decay
            return {"not_analysed": str(exc)}
        return {"f_hz": f, "zeta": z, "peaks": n}


class MoveExperiment(Experiment):
    """A rest-to-rest macro slew (``fsms move``'s scenario) and how the end point settles.

    Options (the ``[experiment]`` table, or ``fsms rt run --slew/--time/...``), in the
    units of ``fsms move``: ``slew`` deg, ``time`` s (None with ``vmax`` and ``amax``: the
    shortest move the limits allow), ``profile`` (one of
    :data:`fsms.simulate.profiles.PROFILES`), ``vmax`` deg/s, ``amax`` deg/s^2,
    ``shaper`` (none | zv | zvd | zvdd | ei, designed on the beam's locked modes at
    ``q0``), ``shaper_modes``, ``v_tol``, ``q0`` (the micro joint angles, rad: the rig
    starts there, the shaper and the rigid reference are designed there), ``start`` s of
    rest before the move, ``tol`` settling tolerances of the end point, m.

    The macro command is sampled at the loop's cycle times: slew angle, rate and
    acceleration of the planned (shaped) profile.  The micro law (``--law``, or off) acts
    throughout.  Every check (limits of the profile, the shaper, a move that does not fit
    in the run, a rig or a DAQ without a macro axis) raises a one-line error in
    :meth:`prepare` / :meth:`check_daq`, before anything moves.
    """

    name = "move"
    moves_macro = True
    # the accelerometer rides on the slewing base: its integrating chain saturates (the
    # tip travels ~1 m), and the loop uses neither it nor a check of it here
    unchecked_inputs = ("acc",)

    def __init__(self, slew: float = 90.0, time: float | None = None,
                 profile: str = "quintic", vmax: float | None = None,
                 amax: float | None = None, shaper: str = "none", shaper_modes: int = 1,
                 v_tol: float = 0.05, q0=None, start: float = 0.2, tol=(1e-3, 1e-4),
                 compensate: bool = False, joint_limit: float = 90.0):
        problems = []

        def number(key, value, *, positive=False, allow_none=False):
            if value is None and allow_none:
                return None
            try:
                v = float(value)
            except (TypeError, ValueError):
                problems.append(f"experiment.{key} must be a number (got {value!r})")
                return None
            if not math.isfinite(v) or (positive and v <= 0):
                problems.append(f"experiment.{key} must be a {'positive' if positive else 'finite'}"
                                f" number (got {value!r})")
                return None
            return v

        self.slew = number("slew", slew)
        self.vmax = number("vmax", vmax, positive=True, allow_none=True)
        self.amax = number("amax", amax, positive=True, allow_none=True)
        if time is None and (self.vmax is None or self.amax is None):
            time = 1.0  # fsms move's default
        self.time = number("time", time, positive=True, allow_none=True)
        self.start = number("start", start)
        if self.start is not None and self.start < 0:
            problems.append(f"experiment.start must be >= 0 s (got {start!r})")
        if profile not in PROFILES:
            problems.append(f"experiment.profile must be one of {', '.join(PROFILES)} "
                            f"(got {profile!r})")
        self.profile = profile
        if shaper not in SHAPERS:
            problems.append(f"experiment.shaper must be one of {', '.join(SHAPERS)} "
                            f"(got {shaper!r})")
        self.shaper = shaper
        if not (isinstance(shaper_modes, int) and not isinstance(shaper_modes, bool)
                and shaper_modes >= 1):
            problems.append(f"experiment.shaper_modes must be a whole number >= 1 "
                            f"(got {shaper_modes!r})")
        self.shaper_modes = shaper_modes
        self.v_tol = number("v_tol", v_tol, positive=True)
        tols = [tol] if isinstance(tol, (int, float)) else list(tol or ())
        self.tol = [number("tol", v, positive=True) for v in tols]
        if not self.tol:
            problems.append("experiment.tol: give at least one tolerance, m")
        try:
            self.q0 = None if q0 is None else tuple(float(v) for v in np.atleast_1d(q0))
        except (TypeError, ValueError):
            problems.append(f"experiment.q0 must be joint angles in rad (got {q0!r})")
            self.q0 = None
        if not isinstance(compensate, bool):
            problems.append(f"experiment.compensate must be true or false (got {compensate!r})")
        self.compensate = bool(compensate)
        self.joint_limit = number("joint_limit", joint_limit, positive=True)
        if problems:
            raise InputError("; ".join(problems))
        self.initial_joints = self.q0

    def prepare(self, rate_hz, duration, rig):
        super().prepare(rate_hz, duration, rig)
        if rig.model.formulation != "full":
            raise InputError(f"experiment 'move' needs a rig with macro motion (formulation "
                             f"'full'); rig '{rig.name}' has formulation "
                             f"'{rig.model.formulation}'")
        self._rig = rig
        model = build_model(rig)
        if self.q0 is not None and len(self.q0) != model.n_links:
            raise InputError(f"experiment.q0: expected {model.n_links} joint angle(s), rad "
                             f"(got {len(self.q0)})")
        q = check_q0(model, self.q0)
        joints = q[:model.n_links]
        rad = math.radians
        if self.time is not None:  # in the user's units (deg), as fsms move says it
            v, a = peak_rate_acceleration(self.profile, self.slew, self.time)
            for key, peak, limit, unit in (("vmax", v, self.vmax, "deg/s"),
                                           ("amax", a, self.amax, "deg/s^2")):
                if limit is not None and peak > limit * (1 + 1e-9):
                    raise InputError(f"experiment.{key}: the {self.profile} slew of "
                                     f"{self.slew:g} deg in {self.time:g} s peaks at "
                                     f"{peak:.4g} {unit}, above {limit:g} {unit}")
        move = profile(self.profile, rad(self.slew), self.time,
                       vmax=None if self.vmax is None else rad(self.vmax),
                       amax=None if self.amax is None else rad(self.amax))
        T = float(move.breakpoints()[-1])
        self._shaper = None
        if self.shaper != "none":
            self._shaper = shaping.from_model(self.shaper, model, joints,
                                              modes=tuple(range(self.shaper_modes)),
                                              v_tol=self.v_tol)
            move = self._shaper.shape(move)
            T += self._shaper.duration
        self.move_time = T
        self.command = move
        self.warning = base_motion_warning(model, BaseMotion(slew=move), T, q)
        # one period of the first locked mode: the settling function's hold (fsms move's)
        self.period = 1.0 / float(_modes(model, joints, "locked").frequencies_hz[0])
        if self.start + T + self.period > duration:
            raise InputError(f"experiment 'move': the move ({self.start:g} s of rest, then "
                             f"{T:.3g} s) and one period of the first mode "
                             f"({self.period:.3g} s) do not fit in --duration {duration:g} s")
        n = int(math.ceil(duration * rate_hz)) + 2
        th, rate, acc = move.derivatives(np.arange(n) / rate_hz - self.start)
        before = np.arange(n) / rate_hz < self.start  # at rest until the move starts
        th[before] = rate[before] = acc[before] = 0.0
        # the table the loop interpolates in: a cycle's command is the profile at the
        # time it is written (the plant's clock, also after a late cycle), cheaply
        self._cmd = list(zip(th.tolist(), rate.tolist(), acc.tolist()))
        self._last = (float(th[-1]), 0.0, 0.0)
        self._peaks = (float(np.max(np.abs(rate))), float(np.max(np.abs(acc))))
        self.joints = joints
        self._model = model

    def macro_at(self, t):
        x = t * self.rate_hz
        i = int(x) if x > 0 else 0
        cmd = self._cmd
        if i + 1 >= len(cmd):
            return self._last
        a, b = cmd[i], cmd[i + 1]
        f = min(x - i, 1.0) if x > 0 else 0.0
        return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))

    def micro_controller(self, controller):
        """The coupling law becomes fsms move's :class:`~fsms.control.move.MoveController`
        around it: gain-scheduled over the joint's range, damping the vibration about the
        planned deflection and, with ``compensate``, adding the joint angle that keeps the
        end point on the planned path (the unreachable refused here, before the run).
        Other laws run as given."""
        if not isinstance(controller, CouplingDamping):
            if self.compensate:
                raise InputError("experiment.compensate needs --law coupling (the law whose "
                                 "state estimate the compensation uses)")
            return controller
        if not np.allclose(controller.q_home, self.joints):
            raise InputError(f"experiment 'move': the coupling law's q_home "
                             f"{[float(v) for v in controller.q_home]} must be the move's q0 "
                             f"{[float(v) for v in self.joints]} (set q_home in the "
                             "controller file)")
        model, joints, rate_hz = self._model, self.joints, self.rate_hz
        # the deflection the planned move holds the beam in (what the law is told not to
        # damp, fsms move's reference), on the run's clock
        reference = PlannedDeflection(
            model, delay(self.command, self.start), joints, self.start + self.move_time,
            1.0 / rate_hz, kind="locked" if self._shaper is not None else "quasi-static")
        lim = math.radians(self.joint_limit)
        if self.compensate:  # can the arm hold the end point against that deflection?
            jac = model.output_jacobians(np.concatenate([joints, np.zeros(model.n_modes)]))
            nl = model.n_links
            w, sl = (float(np.max(np.abs(reference.qf @ np.asarray(jac[k][0], float)[nl:])))
                     for k in ("tip_displacement", "tip_slope"))
            check_reach(float(model.params.links[0].length), float(joints[0]), w, sl, lim,
                        what="experiment.compensate")
        # gain-scheduled over the joint's range as fsms move schedules it (9 designs)
        grid = np.linspace(joints[0] - lim, joints[0] + lim, 9)
        return MoveController(controller, compensate=self.compensate, schedule=grid,
                              reference=reference)

    def check_daq(self, daq):
        have = getattr(daq, "macro_outputs", ())
        if not have:
            raise DAQConfigError(
                f"experiment 'move' needs a macro-axis output on the {daq.backend} back end: "
                + ("its rig has no macro motion" if daq.backend == "virtual" else
                   f"add an output named '{MACRO_RATE_OUTPUT}' (the macro drive's slew-rate "
                   "command, rad/s; gain in V per rad/s) to [[daq.outputs]]"))
        limit = getattr(daq, "macro_rate_limit", None)
        if limit is not None and self._peaks[0] > limit * (1 + 1e-9):
            raise DAQConfigError(
                f"experiment 'move': the move peaks at {math.degrees(self._peaks[0]):.4g} "
                f"deg/s, above what the output '{MACRO_RATE_OUTPUT}' can command "
                f"({math.degrees(limit):.4g} deg/s: its range / gain)")

    def config(self):
        return {"name": self.name, "slew_deg": self.slew, "time_s": self.time,
                "profile": self.profile, "vmax_deg_s": self.vmax, "amax_deg_s2": self.amax,
                "shaper": None if getattr(self, "_shaper", None) is None
                else self._shaper.to_dict(), "shaper_modes": self.shaper_modes,
                "q0": None if self.q0 is None else list(self.q0), "start_s": self.start,
                "tol_m": list(self.tol), "move_time_s": getattr(self, "move_time", None),
                "compensate": self.compensate, "joint_limit_deg": self.joint_limit,
                "warning": getattr(self, "warning", None)}

    def analyse(self, log):
        model = build_model(self._rig)  # the supervisor's process: the cached model
        # measured read times: the plant's clock (log.t is nominal, behind it after
        # deadlines skipped in a stall)
        t = np.asarray(log["t_read"], float)
        # the run only: during the stop ramp the law is off and Va goes to zero
        run = np.asarray(log["state"]) == 0
        err = end_point_error(model, log["q_r1"][run], log["tip_displacement"][run],
                              self.joints)
        t = t[run]
        return settling_summary(t - self.start, err, self.tol, self.period, self.move_time,
                                self._peaks)


SHAPERS = ("none", "zv", "zvd", "zvdd", "ei")


def end_point_error(model, q_r1, tip, joints) -> np.ndarray:
    """The end point's distance (m) from where the rigid system at ``joints`` puts it, in
    the frame turning with the macro, from the loop's estimates: joint 1 at ``q_r1``
    (rad), the beam in its first locked mode with tip displacement ``tip`` (m; the
    estimator's strain-gauge estimate), the other joints at ``joints``."""
    q_r1 = np.asarray(q_r1, float)
    tip = np.asarray(tip, float)
    joints = np.asarray(joints, float)
    md = _modes(model, joints, "locked")
    shape = np.asarray(md.shapes[:, 0], float)
    zero = np.zeros(model.n)
    rest = np.concatenate([joints, np.zeros(model.n_modes)])
    tip_1 = float(model.outputs(np.concatenate([joints, shape]), zero)["tip_displacement"])
    rigid = model.outputs(rest, zero)
    x0, y0 = float(rigid["end_effector_x"]), float(rigid["end_effector_y"])
    err = np.empty(q_r1.size)
    q = rest.copy()
    for i in range(q_r1.size):
        q[0] = q_r1[i]
        q[model.n_links:] = shape * (tip[i] / tip_1)
        out = model.outputs(q, zero)
        err[i] = math.hypot(out["end_effector_x"] - x0, out["end_effector_y"] - y0)
    return err


def settling_summary(t, err, tolerances, hold: float, move_time: float, peaks) -> dict:
    """Settling time (s from the move's start) per tolerance, computed by ``fsms move``'s
    settling function, and the residual and peak end-point error (m)."""
    t = np.asarray(t, float)
    err = np.asarray(err, float)
    ok = np.isfinite(err) & (t >= 0)
    t, err = t[ok], err[ok]
    after = t >= move_time
    return {"move_time_s": move_time,
            "settling_time_s": {f"{v:g}": settling_time(t, err, v, hold)
                                for v in tolerances},
            "residual_end_point_m": float(np.max(err[after])) if after.any() else None,
            "peak_end_point_error_m": float(np.max(err)) if err.size else None,
            "peak_slew_rate_rad_s": peaks[0], "peak_slew_acceleration_rad_s2": peaks[1]}


def make_experiment(name: str | None, options: Mapping[str, Any] | None = None,
                    seed: int | None = None) -> Experiment:
    """An experiment by name with options from an ``[experiment]`` table."""
    options = dict(options or {})
    options.pop("name", None)
    if name in (None, "none"):
        if options:
            raise InputError(f"experiment 'none' takes no options (got {', '.join(options)})")
        return Experiment()
    classes = {"noise": NoiseExcitation, "decay": DecayTest, "move": MoveExperiment}
    if name not in classes:
        raise InputError(f"--experiment: unknown experiment {name!r}; expected one of "
                         f"{', '.join(EXPERIMENTS)}")
    cls = classes[name]
    import inspect

    known = [p for p in inspect.signature(cls).parameters]
    bad = [k for k in options if k not in known]
    if bad:
        raise InputError(f"experiment '{name}': unknown option(s) {', '.join(bad)} "
                         f"(known: {', '.join(known)})")
    if name == "noise" and seed is not None and "seed" not in options:
        options["seed"] = seed
    try:
        return cls(**options)
    except TypeError as exc:
        raise InputError(f"experiment '{name}': {exc}") from None


# ---------------------------------------------------------------- quick analyses


def decay_damping(t, x, t_tap: float, fs: float, *, band: tuple[float, float] | None = None,
                  upper: float = 0.8, lower: float = 0.1) -> tuple[float, float, int]:
    """(frequency Hz, damping ratio, peaks used) of the dominant mode of a decay after
    ``t_tap``: band-pass around the strongest spectral peak, then a straight line through
    the log of the peaks between ``upper`` and ``lower`` of the largest one (logarithmic
    decrement).  A quick, independent check of ``fsms damping``."""
    from scipy import signal as sg

    t = np.asarray(t, float)
    x = np.asarray(x, float)
    sel = (t > t_tap) & np.isfinite(x)
    t, x = t[sel], x[sel] - np.median(x[sel])
    if x.size < 64:
        raise InputError("decay: too few samples after the tap")
    if band is None:
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
        f = np.fft.rfftfreq(x.size, 1 / fs)
        spec[f < 0.3] = 0
        f0 = float(f[np.argmax(spec)])
        band = (0.5 * f0, min(1.8 * f0, 0.45 * fs))
    sos = sg.butter(2, band, btype="bandpass", fs=fs, output="sos")
    y = sg.sosfiltfilt(sos, x)
    pk, _ = sg.find_peaks(y)
    if pk.size < 4:
        raise InputError("decay: fewer than 4 peaks")
    a = y[pk]
    top = np.argmax(a)
    pk, a = pk[top:], a[top:]
    keep = (a <= upper * a[0] * 1.0001) & (a >= lower * a[0])
    pk, a = pk[keep], a[keep]
    if pk.size < 4:
        raise InputError("decay: fewer than 4 peaks between the amplitude bounds")
    tp = t[pk]
    slope, _ = np.polyfit(tp, np.log(a), 1)
    wd = 2 * np.pi * (pk.size - 1) / (tp[-1] - tp[0])
    sigma = -slope
    wn = math.hypot(sigma, wd)
    return wn / (2 * np.pi), sigma / wn, int(pk.size)


def noise_modes(log, input: str = "Va", output: str = "gauge", fmax: float = 60.0,
                n: int = 2) -> list[float]:
    """Frequencies (Hz) of the ``n`` strongest resonances of H1(output/input), peak-picked
    with a parabolic fit on the log magnitude (a quick check of ``fsms identify``)."""
    from scipy import signal as sg

    u, y, fs = np.asarray(log[input]), np.asarray(log[output]), log.fs
    nper = int(min(u.size // 4, 2 ** int(np.log2(max(256, 40 * fs)))))
    f, Puu = sg.welch(u, fs, nperseg=nper)
    _, Puy = sg.csd(u, y, fs, nperseg=nper)
    H = np.abs(Puy / np.where(Puu > 0, Puu, np.inf))
    sel = (f > 0.5) & (f < fmax)
    f, L = f[sel], np.log(H[sel] + 1e-300)
    pk, prop = sg.find_peaks(L, prominence=0.5)
    order = np.argsort(prop["prominences"])[::-1][:n]
    out = []
    for i in sorted(pk[order]):
        if 0 < i < L.size - 1:
            d = (L[i - 1] - L[i + 1]) / (2 * (L[i - 1] - 2 * L[i] + L[i + 1]))
            out.append(float(f[i] + d * (f[1] - f[0])))
        else:
            out.append(float(f[i]))
    return out
