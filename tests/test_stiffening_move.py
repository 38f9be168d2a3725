"""Issue 20, acceptance 3: fsms against the geometrically exact beam
(tests/reference/ancf_beam.py, itself checked in tests/test_stiffening.py) for the slews and
spins `fsms move` offers, and the refusal of the slews where it departs by more than 1 %.

- 90 deg in 1 s on table1: tests/test_stiffening.py (joint 0, within 1 %).
- 90 deg in 0.3 s: on table1 (and unitau, the same beam) a large-deflection move (peak tip
  slope 1.9 rad, 168 % off the reference): `fsms move` refuses it.  Within the model's
  validity on a stiff rig, table1 with its beam 3x thicker (9.3 Hz): checked here over the
  move and 0.5 s after, and over 2 s after in the slow test (docs/bench-stiffening.md).
- Spin at 0.5 omega_1 and omega_1 (omega_1: the first locked frequency at rest at that joint
  angle): the turning-frame first frequency within 1 %, and 4-50 % off without the
  stiffening term.
"""

from __future__ import annotations

import math
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference.ancf_beam import AncfBeam, Base, TipLink, quintic  # noqa: E402

from fsms import build_model, load_params  # noqa: E402
from fsms.cli import main  # noqa: E402
from fsms.cli.move import run_move  # noqa: E402
from fsms.errors import InputError  # noqa: E402
from fsms.linear import modes  # noqa: E402
from fsms.params import params_from_dict, to_dict  # noqa: E402
from fsms.simulate import BaseMotion, rest_to_rest, simulate  # noqa: E402

THICKER = 3.0  # the stiff rig: table1's beam this many times thicker


@cache
def rig(thicker: float = 1.0, stiffening: bool = True):
    """table1, or with its beam ``thicker`` times thicker (mass x thicker, I x thicker^3)."""
    data = to_dict(load_params("table1"))
    data["model"]["stiffening"] = stiffening
    b = data["beam"]
    b["thickness"] *= thicker
    b["I"] *= thicker**3
    b["mass_per_length"] *= thicker
    return params_from_dict(data, source="table1")


@cache
def model(thicker: float = 1.0, stiffening: bool = True):
    return build_model(rig(thicker, stiffening))


def reference(thicker: float, angle: float, n_el: int = 8) -> AncfBeam:
    p = rig(thicker)
    b, lk = p.beam, p.links[0]
    return AncfBeam(b.length, b.EI, b.E * b.width * b.thickness, b.mass_per_length, n_el,
                    TipLink(lk.mass, lk.com, lk.inertia, angle))


@cache
def reference_slew(thicker: float, angle: float, T: float, after: float,
                   dt: float) -> np.ndarray:
    """The reference's tip deflection (m) every 1 ms over a 90 deg quintic slew in ``T`` s
    and ``after`` s, integrated with step ``dt``."""
    prof = quintic(math.pi / 2, T)

    def base(t):
        _, w, a = prof(t)
        return Base(thd=w, thdd=a)

    ref = reference(thicker, angle).simulate(T + after, dt, base)
    return ref["y_tip"][::int(round(1e-3 / dt))]


def slew_errors(thicker: float, angle: float, T: float, after: float, dt: float,
                stiffening: bool = True) -> tuple[float, float]:
    """(history, residual) of fsms's tip deflection against the reference: RMS of the
    difference over RMS of the reference over the move and ``after`` s; largest |w| after
    the move, fsms / reference - 1."""
    yr = reference_slew(thicker, angle, T, after, dt)
    res = simulate(model(thicker, stiffening), T + after, q0=[angle], joints="locked",
                   rtol=1e-10, dt=1e-3, base=BaseMotion(slew=rest_to_rest(math.pi / 2, T)))
    y = res.outputs["tip_displacement"]
    assert y.shape == yr.shape
    history = math.sqrt(np.mean((y - yr) ** 2) / np.mean(yr**2))
    late = res.t >= T
    return history, float(np.max(np.abs(y[late])) / np.max(np.abs(yr[late])) - 1)


def test_stiff_rig_is_what_it_claims():
    # the first locked mode: the continuum with a tip body is checked in test_stiffening.py;
    # here only that the stiff rig is 3x thicker and near 9.3 Hz, 4.9x table1's
    f0 = modes(model(), [0.0], "locked").frequencies_hz[0]
    f3 = modes(model(THICKER), [0.0], "locked").frequencies_hz[0]
    assert f0 == pytest.approx(1.920, abs=1e-3)
    assert f3 == pytest.approx(9.32, abs=0.01)


@pytest.mark.parametrize("angle", [0.0, math.pi / 2], ids=["joint 0", "joint pi/2"])
def test_slew_90_deg_in_0_3_s_on_the_stiff_rig(angle):
    """Within 1 % over the move and 0.5 s after (measured over 2 s after: 0.54 % / 0.91 %
    history, docs/bench-stiffening.md), and several times worse without stiffening."""
    h, _ = slew_errors(THICKER, angle, 0.3, 0.5, 2.5e-4)
    h_off, _ = slew_errors(THICKER, angle, 0.3, 0.5, 2.5e-4, stiffening=False)
    assert h < 0.01
    assert h_off > 3 * h


@pytest.mark.slow
@pytest.mark.parametrize("angle", [0.0, math.pi / 2], ids=["joint 0", "joint pi/2"])
def test_slew_90_deg_in_0_3_s_on_the_stiff_rig_2_s_after(angle):
    h, r = slew_errors(THICKER, angle, 0.3, 2.0, 1.25e-4)
    assert h < 0.01
    assert abs(r) < 0.01


@pytest.mark.parametrize("angle", [0.0, math.pi / 2], ids=["joint 0", "joint pi/2"])
@pytest.mark.parametrize("ratio", [0.5, 1.0])
def test_spin_at_half_and_full_first_frequency(angle, ratio):
    """Turning-frame first frequency about the steady spin within 1 % (measured <= 0.84 %:
    joint pi/2 at omega_1, bent by the link's centrifugal load); without stiffening off by
    more than 4 %."""
    w1 = modes(model(), [angle], "locked").omega[0]
    W = ratio * w1
    ref = reference(1.0, angle).first_frequency(Base(thd=W))
    got = modes(model(), [angle], "locked", spin=W).omega[0]
    off = modes(model(stiffening=False), [angle], "locked", spin=W).omega[0]
    assert got == pytest.approx(ref, rel=0.01)
    assert abs(off / ref - 1) > 0.04


def test_fsms_move_refuses_a_large_deflection_slew(capsys):
    # table1, 90 deg in 0.3 s: peak tip slope 1.9 rad, 168 % off the reference
    code = main(["move", "-p", "table1", "--slew", "90", "--time", "0.3", "--settle", "1"])
    err = capsys.readouterr().err
    assert code == 2
    errors = [line for line in err.strip().splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0]  # after progress
    assert "outside what fsms models within 1 %" in errors[0] and "tip slope" in errors[0]


def test_fsms_move_runs_the_fast_slew_on_the_stiff_rig():
    s, _ = run_move(model(THICKER), math.pi / 2, 0.3, q0=[0.0], settle=1.0)
    assert s["strategies"]["none"]["residual_end_point_m"] > 0
    # and refuses it with the link across the beam (there the bound on the tip slope is
    # tighter, 0.02 rad, than the 0.053 rad this move reaches)
    with pytest.raises(InputError, match="tip slope"):
        run_move(model(THICKER), math.pi / 2, 0.3, q0=[math.pi / 2], settle=1.0)


def test_a_strategy_moving_the_joint_is_judged_at_its_start():
    """table1's compensated 90 deg in 1 s swings the joint ~12 deg (past the 11.5 deg where
    a link counts as across the beam): judged at q0 = 0, where the envelope was measured
    (joint locked), it runs; the same tip slope with the joint locked across is refused."""
    from fsms.control.move import MoveSpec
    from fsms.control.move import run_move as run_strategies

    spec = MoveSpec(math.pi / 2, 1.0, settle=1.0, estimator="ideal",
                    strategies=("shaping+damping+compensation",))
    s, _ = run_strategies(model(), spec)
    r = s["strategies"]["shaping+damping+compensation"]
    assert r["peak_joint_angle_rad"] > math.radians(11.5)
    with pytest.raises(InputError, match="tip slope"):
        run_move(model(), math.pi / 2, 1.0, q0=[math.pi / 2], settle=1.0)
