"""fsms.control.move (issue 20, acceptance 2): each strategy's metrics against an
independent check -- the settling-time function against closed-form decays, damping
against the closed-loop damping ratio it was designed for, compensation against the
rigid geometry of the arm on the deflected beam, the planned deflection against a slow
move, the gain schedule against designs at each angle, shaping + damping >= 3x faster than
none -- and bad move specs as one line, exit 2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsms import build_model, load_params
from fsms.cli import main
from fsms.control.laws import CouplingDamping
from fsms.control.move import (
    MoveController,
    MoveSpec,
    PlannedDeflection,
    run_move,
    settling_time,
)
from fsms.errors import InputError
from fsms.model.damping import locked_modes
from fsms.simulate import BaseMotion, rest_to_rest, simulate


@pytest.fixture(scope="module")
def unitau():
    return build_model(load_params("unitau"))


@pytest.fixture(scope="module")
def table1():
    return build_model(load_params("table1"))


def test_settling_time_of_closed_form_decays():
    """A decaying exponential A exp(-s t) reaches tol at ln(A / tol) / s (to a sample);
    a decaying cosine settles after its last peak above tol; a record too short to hold
    for ``hold`` s after the last excursion is not settled."""
    t = np.arange(0.0, 10.0, 1e-3)
    A, s, tol = 0.05, 1.3, 1e-3
    exact = math.log(A / tol) / s
    got = settling_time(t, A * np.exp(-s * t), tol, hold=0.5)
    assert got == pytest.approx(exact, abs=1.1e-3)
    w = 2 * math.pi * 2.0
    err = np.abs(A * np.exp(-s * t) * np.cos(w * t))
    got = settling_time(t, err, tol, hold=0.5)
    # the last time |cos| * envelope equals tol before the envelope drops below it
    k = np.flatnonzero(err > tol)[-1]
    assert got == pytest.approx(t[k + 1], abs=1e-12)
    assert exact - 0.5 / 2.0 <= got <= exact + 1e-3  # within half a period of the envelope
    assert settling_time(t, np.zeros_like(t), tol, hold=0.5) == 0.0
    assert settling_time(t[: int(exact * 1000) + 100], A * np.exp(-s * t[: int(exact * 1000)
                                                                       + 100]), tol, 0.5) is None


def test_planned_deflection_is_the_slow_moves_response(table1):
    """Quasi-static reference K_ff^-1 f_base(theta', theta'') against the locked beam's
    response to a slow slew (5 deg in 8 s: the move's time scale 40 x the first mode's
    period), where the dynamic part is (f_move / f_1)^2 small."""
    slew = rest_to_rest(math.radians(5.0), 8.0)
    dt = 1e-2
    qs = PlannedDeflection(table1, slew, [0.0], 8.0, dt)
    res = simulate(table1, 8.0, q0=[0.0], joints="locked", base=BaseMotion(slew=slew),
                   dt=dt, rtol=1e-10, damping=0.05)  # light: a small lag, no start-up ringing
    mid = (res.t > 4.0) & (res.t < 6.5)
    ref = res.q[mid, 1]
    got = np.array([qs(t)[0][0] for t in res.t[mid]])
    assert np.max(np.abs(got - ref)) <= 0.02 * np.max(np.abs(ref))
    assert np.max(np.abs(ref)) > 1e-7
    locked = PlannedDeflection(table1, slew, [0.0], 8.0, dt, kind="locked")
    assert np.all(locked(9.0)[0] == 0.0)  # zero after the command


def test_gain_schedule_equals_the_design_at_each_angle(unitau):
    """The schedule's mode shape and gain at a grid angle are those of the law designed
    there (signs aligned), and halfway between two angles the mean of both."""
    law = CouplingDamping(unitau, 1e-3, zeta=0.1, estimator="ideal")
    grid = np.linspace(-0.6, 0.6, 7)
    ctrl = MoveController(law, schedule=grid, zeta=0.1)
    for q1 in (grid[1], grid[4]):
        ctrl._schedule_at(q1)
        om, ph, _ = locked_modes(unitau, [q1])
        phi = ph[:, 0] * np.sign(ph[:, 0] @ law.phi_d[:, 0] or 1.0)
        np.testing.assert_allclose(ctrl.law.phi_d[:, 0], phi, rtol=1e-10, atol=1e-12)
        assert ctrl.law.g[0] == pytest.approx(2 * 0.1 * om[0], rel=1e-12)
    ctrl._schedule_at(0.5 * (grid[2] + grid[3]))
    om2 = locked_modes(unitau, [grid[2]])[0][0]
    om3 = locked_modes(unitau, [grid[3]])[0][0]
    assert ctrl.law.g[0] == pytest.approx(0.1 * (om2 + om3), rel=1e-12)


@pytest.mark.parametrize("rig", ["unitau", "table1"])
def test_damping_decays_at_the_designed_ratio(rig, request):
    """After a 20 deg slew in 1 s with the coupling law at zeta 0.1 (true state), the
    first mode's vibration decays at the beam's own damping plus the law's: zeta 0.017 +
    0.1 (g = 2 zeta w adds g eta' to the mode), so the end-point error's envelope falls by
    e every 1 / (zeta w) s and the settling time to 1 mm is where the envelope crosses it.
    The 'none' strategy's mode decays at the beam's zeta alone (unitau: the servo
    holds the joint; table1: undamped beam, joint locked; its law runs through the stiff
    velocity loop)."""
    unitau = request.getfixturevalue(rig)
    spec = MoveSpec(slew=math.radians(20.0), move_time=1.0, strategies=("none", "damping"),
                    zeta=0.1, estimator="ideal", settle=4.0, k_home=2.0)
    summary, hist = run_move(unitau, spec)
    w = 2 * math.pi * summary["first_locked_mode_hz"]
    zb = unitau.params.beam.damping_ratio
    rates = {}
    om, phi, _ = locked_modes(unitau, [0.0])
    ph = phi[:, 0]
    for name in ("none", "damping"):
        # the first locked mode's energy (eta'^2 + w^2 eta^2) / 2, eta = phi^T M_ff q_f,
        # decays as exp(-2 zeta w t): fitted 0.3-3 s after the move
        t, err, res = hist[name]
        sel = (t > 1.3) & (t < 4.0)
        Mff = unitau.mass_matrix(np.zeros(unitau.n))[1:, 1:]
        eta, etad = res.q[sel, 1:] @ Mff @ ph, res.qd[sel, 1:] @ Mff @ ph
        energy = 0.5 * (etad**2 + om[0] ** 2 * eta**2)
        slope = np.polyfit(t[sel], np.log(energy), 1)[0]
        rates[name] = -slope / (2 * om[0])
    assert rates["none"] == pytest.approx(zb, rel=0.15, abs=2e-3)
    assert rates["damping"] == pytest.approx(zb + 0.1, rel=0.1)
    # the settling time to 1 mm from the envelope through the error peaks after the move
    t, err, _ = hist["damping"]
    sel = (t > 1.3) & (t < 2.3)
    k = np.flatnonzero(sel[1:-1] & (err[1:-1] >= err[:-2]) & (err[1:-1] >= err[2:])) + 1
    a0, t0 = err[k[0]], t[k[0]]
    predicted = t0 + math.log(a0 / 1e-3) / ((zb + 0.1) * w)
    got = summary["strategies"]["damping"]["settling_time_s"]["0.001"]
    assert got is not None
    assert abs(got - predicted) <= 0.5 / summary["first_locked_mode_hz"]


def test_compensation_holds_the_end_point_by_the_rigid_geometry(unitau):
    """With compensation the end point is where the rigid arm at the joint angle on the
    deflected tip puts it: sideways w + l sin(q + w') - l sin(q0), along the beam the
    rest (second order: l (1 - cos(q + w')) and the beam's foreshortening).  The joint
    turns by about -(w / l + w') to hold it, and the peak end-point error during the move
    falls far below the uncompensated one while the beam deflects as much."""
    spec = MoveSpec(slew=math.radians(90.0), move_time=1.0, strategies=(
        "shaping+damping", "shaping+damping+compensation"), settle=1.0, estimator="ideal")
    summary, hist = run_move(unitau, spec)
    t, err, res = hist["shaping+damping+compensation"]
    ell = unitau.params.links[0].length
    w, s, q = res["tip_displacement"], res["tip_slope"], res.q[:, 0]
    lateral = w + ell * np.sin(q + s)
    rigid_y = unitau.outputs(np.zeros(unitau.n), np.zeros(unitau.n))["end_effector_y"]
    np.testing.assert_allclose(res["end_effector_y"] - rigid_y, lateral, rtol=0,
                               atol=1e-9 * ell)
    along = ell * (1 - np.cos(q + s))
    assert np.all(err >= np.abs(lateral) - 1e-12)
    assert np.max(np.abs(err - np.hypot(lateral, along))) <= 0.5 * np.max(along)
    plain = hist["shaping+damping"]
    assert np.max(err) < 0.1 * np.max(plain[1])
    assert np.max(np.abs(w)) > 0.5 * np.max(np.abs(plain[2]["tip_displacement"]))
    # during the move the joint holds sin(q + w') ~ -w / l (the first mode's share of w)
    during = (t > 0.3) & (t < 1.0)
    np.testing.assert_allclose(q[during], np.arcsin(-w[during] / ell) - s[during],
                               atol=0.1 * np.max(np.abs(q)))
    assert summary["strategies"]["shaping+damping+compensation"]["peak_end_point_error_m"] \
        == pytest.approx(float(np.max(err)), rel=1e-12)


def test_shaping_plus_damping_settles_three_times_faster_than_none(unitau):
    """unitau, 90 deg in 1 s: settling to 1 mm, none (the servo holding the joint at zero
    command; the beam's own zeta 0.017 only) against shaping + damping (ZVD, coupling law
    at zeta 0.1, Kalman estimator)."""
    spec = MoveSpec(slew=math.radians(90.0), move_time=1.0, strategies=(
        "none", "shaping+damping"), settle=25.0, tolerances=(1e-3,))
    summary, _ = run_move(unitau, spec)
    none = summary["strategies"]["none"]["settling_time_s"]["0.001"]
    best = summary["strategies"]["shaping+damping"]["settling_time_s"]["0.001"]
    assert none is not None and best is not None
    assert none >= 3 * best
    # none: the envelope of the first mode at the beam's damping crosses 1 mm near
    # ln(A / 1 mm) / (zeta w) after the move, A the residual amplitude
    r = summary["strategies"]["none"]
    w = 2 * math.pi * summary["first_locked_mode_hz"]
    predicted = 1.0 + math.log(r["residual_end_point_m"] / 1e-3) / (
        unitau.params.beam.damping_ratio * w)
    assert none == pytest.approx(predicted, rel=0.15)


@pytest.mark.parametrize("args, words", [
    (["--strategies", "fast"], "--strategies: unknown fast"),
    (["--law", "velocity", "--strategies", "damping"], "--law: expected one of coupling, rns"),
    (["--compensate"], "--compensate is added to shaping + damping"),
    (["--strategies", "damping", "--zeta", "-1"], "--zeta must be >= 0"),
    (["--joint-limit", "0"], "--joint-limit must be > 0"),
    (["--rate", "0"], "--rate must be > 0"),
    (["--strategies", "all", "--joint-limit", "2", "--settle", "0.3"],
     "beyond the joint limit 2 deg"),
    (["--strategies", "all", "--q0", "1.5", "--settle", "0.3"], "cannot reach"),
])
def test_bad_move_specs_are_one_line_exit_2(capsys, args, words):
    code = main(["move", "-p", "unitau", "--slew", "90", "--time", "1"] + args)
    err = capsys.readouterr().err
    lines = [v for v in err.strip().splitlines() if not v.startswith("running ")]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], err


def test_library_errors_are_input_errors(unitau):
    with pytest.raises(InputError, match="--shaper"):
        run_move(unitau, MoveSpec(slew=1.0, shaper="none", strategies=("shaping",)))
    with pytest.raises(InputError, match="--tol"):
        run_move(unitau, MoveSpec(slew=1.0, tolerances=(0.0,), strategies=("none",)))
