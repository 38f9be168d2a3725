"""Linear modes: damping, joint conditions, configuration dependence, argument checks."""

import dataclasses
import math

import numpy as np
import pytest

from fsms import build_model, linearize, load_params, modes
from fsms.model.basis import clamped_free_roots
from fsms.params import replace_beam


def bare_beam(zeta=0.0, modes_=6):
    p = load_params("table1").with_model(n_modes=modes_)
    p = dataclasses.replace(p, links=(dataclasses.replace(p.links[0], mass=1e-12, inertia=0.0,
                                                          com=0.0),))
    return replace_beam(p, damping_ratio=zeta)


def test_modal_damping_of_bare_beam():
    # Exact: every cantilever mode gets the damping ratio given; frequencies from beta L.
    zeta = 0.02
    p = bare_beam(zeta, modes_=10)
    res = modes(build_model(p), joints="locked")
    beam = p.beam
    exact = (np.array(clamped_free_roots(3)) ** 2 * math.sqrt(beam.EI / beam.mass_per_length)
             / beam.length**2)
    # damped poles: |lambda| = omega_n, zeta = -Re/|lambda|
    assert res.omega[:3] == pytest.approx(exact, rel=1e-6)  # 10 polynomials: Ritz error far below
    assert res.damping_ratios == pytest.approx(zeta, rel=1e-9)


def test_damped_and_undamped_paths_agree():
    # zeta -> 0: the state-space (eig) path must approach the eigh path
    m0 = build_model(load_params("table1"))
    p = replace_beam(load_params("table1"), damping_ratio=1e-7)
    m1 = build_model(p)
    for joints in ("locked", "free"):
        a, b = modes(m0, [0.4], joints), modes(m1, [0.4], joints)
        assert b.omega == pytest.approx(a.omega, rel=1e-9)
        for k in range(a.shapes.shape[1]):
            assert abs(abs(a.shapes[:, k] @ b.shapes[:, k])
                       / (np.linalg.norm(a.shapes[:, k]) * np.linalg.norm(b.shapes[:, k])) - 1
                       ) < 1e-6


def test_free_joint_has_rigid_mode_dropped():
    m = build_model(load_params("table1"))
    locked, free = modes(m, None, "locked"), modes(m, None, "free")
    assert len(locked.omega) == m.n_modes and len(free.omega) == m.n_modes
    assert free.dofs == m.dofs and locked.dofs == m.dofs[m.n_links:]
    # A free joint removes the link's restraint on the tip: first mode is stiffer than locked
    assert free.omega[0] > locked.omega[0]


def test_linearize_shapes_and_state_space():
    m = build_model(load_params("two-link").with_model(n_modes=2))
    lin = linearize(m, [0.3, -0.2], "free")
    A, B = lin.state_space()
    assert A.shape == (8, 8) and B.shape == (8, 2)
    # A's eigenvalues are +-i omega of the generalized problem
    w = np.sort(np.abs(np.linalg.eigvals(A).imag))[::2]
    assert w[w > 1e-6] == pytest.approx(modes(m, [0.3, -0.2], "free").omega, rel=1e-8)


@pytest.mark.parametrize("q0, joints, exc", [
    ([0.1, 0.2], "free", "wrong size"),
    ([math.nan], "free", "finite"),
    ([0.0], "welded", "joints must be one of"),
])
def test_bad_arguments(q0, joints, exc):
    m = build_model(load_params("table1"))
    with pytest.raises(ValueError, match=exc):
        modes(m, q0, joints)
