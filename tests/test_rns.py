"""Acceptance 3 of the control issue: reaction null space on the two-link micro arm.

A point-to-point end_effector_x move (rest-to-rest quintic) excites the beam at most 5 %
(peak tip displacement) of the same move without the null-space projection, and the
damping of the first mode still acts during the move.  Numbers: docs/control.md,
``python benchmarks/rns_move.py``.
"""

import numpy as np
import pytest

from fsms import build_model, load_params
from fsms.control.laws import ReactionNullSpace
from fsms.control.run import closed_loop, decay_metrics

Q_HOME = np.array([0.5, 1.0])
DX, T_MOVE, ZETA = -0.05, 1.5, 0.1


@pytest.fixture(scope="module")
def two_link():
    return build_model(load_params("two-link"))


def _quintic(x0, dx, T):
    def traj(t):
        s = min(max(t / T, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T if 0.0 < t < T else 0.0
        return np.array([x0 + dx * p]), np.array([dx * pd])
    return traj


def _move(model, *, project, zeta=ZETA, duration=2.0, tip_impulse=0.0):
    q = np.concatenate([Q_HOME, np.zeros(model.n_modes)])
    x0 = float(model.outputs(q, np.zeros(model.n))["end_effector_x"])
    c = ReactionNullSpace(model, 1e-3, zeta=zeta, estimator="ideal", q_home=Q_HOME,
                          project=project, trajectory=_quintic(x0, DX, T_MOVE))
    assert c.outputs == ("qd_r1", "qd_r2")
    return closed_loop(model, c, duration, q0=Q_HOME, tip_impulse=tip_impulse)


def test_null_space_move_barely_excites_the_beam(two_link):
    peak, x_end = {}, {}
    for project in (True, False):
        res = _move(two_link, project=project)
        assert res.statuses == ()
        assert np.all(np.isfinite(res.sim.q))
        peak[project] = float(np.max(np.abs(res.sim["tip_displacement"])))
        ex = np.asarray(res.sim["end_effector_x"])
        x_end[project] = ex[-1] - ex[0]
    # both runs do the move (to within 0.1 mm of the 50 mm)
    assert x_end[True] == pytest.approx(DX, abs=1e-4)
    assert x_end[False] == pytest.approx(DX, abs=1e-4)
    assert peak[False] > 1e-5  # the unprojected move really excites the beam
    assert peak[True] <= 0.05 * peak[False]


def test_damping_acts_during_the_move(two_link):
    z = {}
    for zeta in (ZETA, 0.0):
        res = _move(two_link, project=True, zeta=zeta, duration=1.2, tip_impulse=0.01)
        z[zeta] = decay_metrics(res, signal="tip_displacement")["zeta"]
    assert z[0.0] < 0.01
    assert z[ZETA] > z[0.0] + 0.05
    assert z[ZETA] == pytest.approx(ZETA, rel=0.2)
