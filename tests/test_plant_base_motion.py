"""The sampled plant (fsms.simulate.plant.VirtualPlant) with a prescribed macro motion,
against the simulation engine on an independent path: the same slew given to
``simulate()`` (adaptive DOP853) with the micro joint *prescribed* to the angle the servo
gave it in the sampled run (a cubic spline through the recorded samples).  The engine
then returns the joint torque that motion needs, which must be the servo's torque, and
the beam's response, which must be the plant's.  The base-at-rest plant is covered by
tests/test_simulate_sampled.py, unchanged."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import fsms
from fsms.errors import InputError
from fsms.simulate import BaseMotion, simulate
from fsms.simulate.plant import VirtualPlant
from fsms.simulate.sampled import Excitation, run_sampled
from fsms.simulate.signals import rest_to_rest, table

DT = 1e-3


@pytest.fixture(scope="module")
def rig():
    return fsms.load_params("unitau")


@pytest.fixture(scope="module")
def model(rig):
    return fsms.build_model(rig)


@pytest.mark.parametrize("axis", ["slew", "radial"])
def test_servo_held_joint_during_a_slew_matches_the_engine(rig, model, axis):
    """A 60 deg quintic slew (or a 0.3 m radial move) in 0.6 s from 0.05 s; the servo
    commanded a smooth 0.4 s pulse of Va (up to 0.3 V), then 0 (the joint moves, then the
    servo holds it): the plant's beam coordinates, tip displacement and servo torque
    against simulate() with the joint prescribed to the plant's recorded angle.  The
    plant's base channels report the motion."""
    slew = rest_to_rest(math.radians(60.0) if axis == "slew" else 0.3, 0.6, 0.05)
    base = BaseMotion(**{axis: slew})
    plant = VirtualPlant(rig, model, base=base, substep_hz=20000.0)
    m = 1001
    tk = np.arange(m) * DT
    va = np.where(tk < 0.4, 0.3 * np.sin(math.pi * tk / 0.4) ** 2, 0.0)
    res = run_sampled(plant, DT, 1.0, experiment=Excitation(va=va))
    t, q1 = res.t, res.q[:, 0]
    assert np.ptp(q1) > 0.02  # the joint really moved (about 2.5 deg)
    ref = simulate(model, 1.0, joints="prescribed", prescribed=table(t, q1 - q1[0], "cubic"),
                   base=base, dt=DT, rtol=1e-10, q0=[q1[0]])
    assert ref.status != "failed", ref.message
    # a cubic spline through 1 ms samples of the joint angle: the residual error is the
    # interpolation's (the torque needs its second derivative; Va is held per sample)
    ok = t > 0.01
    for i in range(1, model.n):
        scale = np.max(np.abs(ref.q[:, i]))
        assert np.max(np.abs(res.q[ok, i] - ref.q[ok, i])) <= 2e-3 * scale, i
    tip, tip_ref = res["tip_displacement"], ref["tip_displacement"]
    assert np.max(np.abs(tip[ok] - tip_ref[ok])) <= 2e-3 * np.max(np.abs(tip_ref))
    # the servo's torque is what the prescribed motion needs (the engine's locking torque
    # minus the rotor's inertia and friction the plant adds at the joint)
    sv = rig.servo
    eta = sv.gear_ratio
    tau_ref = ref.u[:, 0] + eta**2 * (sv.rotor_inertia * ref.qdd[:, 0] + sv.friction
                                      * ref.qd[:, 0])
    # after the pulse: the servo holds the joint at Va = 0 (the slew goes on until 0.65 s)
    inner = (t > 0.45) & (t < 0.99)
    assert np.max(np.abs(res.u[inner, 0] - tau_ref[inner])) <= 1e-2 * np.max(np.abs(tau_ref))
    value, rate, acc = slew.derivatives(t)
    cols = (3, 4) if axis == "slew" else (1, 2)
    np.testing.assert_allclose(res.base[:, cols[0]], rate, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.base[:, cols[1]], acc, rtol=0, atol=1e-9)
    if axis == "radial":  # r = r0 + r(t)
        np.testing.assert_allclose(res.base[:, 0], model.base_at_rest[0] + value, atol=1e-12)
    assert res.metadata["base"] == base.describe()


def test_slew_excites_the_beam_and_at_rest_is_unchanged(rig, model):
    """With a slew the beam vibrates (base forcing enters); a motionless BaseMotion or
    none gives bit-identical runs; a plant sent to another process keeps its motion."""
    slew = rest_to_rest(math.radians(30.0), 0.5)
    moving = run_sampled(VirtualPlant(rig, model, base=BaseMotion(slew=slew)), DT, 0.6)
    still = run_sampled(VirtualPlant(rig, model), DT, 0.6)
    empty = run_sampled(VirtualPlant(rig, model, base=BaseMotion()), DT, 0.6)
    assert np.max(np.abs(moving["tip_displacement"])) > 1e-3
    assert np.max(np.abs(still.q)) == 0.0
    np.testing.assert_array_equal(still.q, empty.q)
    np.testing.assert_array_equal(still.base, np.tile(model.base_at_rest, (still.t.size, 1)))
    copy = pickle.loads(pickle.dumps(VirtualPlant(rig, model, base=BaseMotion(slew=slew))))
    again = run_sampled(copy, DT, 0.6)
    np.testing.assert_array_equal(again.q, moving.q)


def test_sample_by_sample_follows_the_base_clock(rig, model):
    """advance/sample over the slew equals the whole compiled run (one clock)."""
    slew = rest_to_rest(math.radians(30.0), 0.3)
    whole = run_sampled(VirtualPlant(rig, model, base=BaseMotion(slew=slew)), DT, 0.4)
    p = VirtualPlant(rig, model, base=BaseMotion(slew=slew))
    gauge = []
    for _ in range(whole.t.size):
        gauge.append(p.sample()[2])
        p.advance(DT, 0.0)
    np.testing.assert_allclose(gauge, whole["gauge"], rtol=0,
                               atol=1e-12 * np.max(np.abs(whole["gauge"])))


def test_bad_base(rig, model):
    with pytest.raises(InputError, match="BaseMotion"):
        VirtualPlant(rig, model, base="slew")
