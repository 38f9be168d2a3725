"""fsms's ``full`` formulation against an independent sympy.physics.mechanics derivation.

The reference (tests/reference/mechanics_model.py) builds the same rig from frames, points,
rigid bodies and LagrangesMethod, with the beam's energies written from the modal
integrals; only the numeric beam constants are shared with fsms.  Checked here: the mass
matrix, each term of the forcing (stiffness, velocity terms, joint torques, base motion)
and the resulting accelerations, at random states; and the power balance of fsms's
equations (energy conserved without input, rate of change = joint power with torques).
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import mechanics_model as mm  # noqa: E402

from fsms import build_model, load_params  # noqa: E402
from fsms.params import params_from_dict, to_dict  # noqa: E402

RTOL_M = 1e-10
RTOL_F = 1e-9

# (links, modes, basis); 3 links with 2 modes keeps the file well under a minute
CASES = [
    (1, 1, "polynomial"),
    (1, 3, "polynomial"),
    (1, 2, "junkins"),
    (2, 1, "polynomial"),
    (2, 3, "polynomial"),
    (2, 2, "clamped-free"),
    (3, 2, "polynomial"),
]


def rig(n_links: int, modes: int, basis: str = "polynomial"):
    """table1 (1 link), two-link (2), two-link plus a third, lighter link (3); no damping."""
    data = to_dict(load_params("table1" if n_links == 1 else "two-link"))
    if n_links == 3:
        data["micro"]["links"].append(
            {"length": 0.10, "mass": 0.10, "com": 0.04, "inertia": 2.0e-4})
    data["beam"]["damping_ratio"] = 0.0
    data["macro"]["radius"] = 0.35
    # the reference is the linear-deflection model; the geometric stiffening that fsms adds
    # under base motion is checked against its own references in tests/test_stiffening.py
    data["model"].update(modes=modes, basis=basis, formulation="full", stiffening=False)
    return params_from_dict(data, source=f"mechanics-test-{n_links}-{modes}-{basis}")


@cache
def models(n_links: int, modes: int, basis: str):
    params = rig(n_links, modes, basis)
    eq = mm.mechanics_equations(mm.constants_from_params(params))
    return build_model(params, cache=False), mm.lambdify_equations(eq), eq


def random_states(model, seed: int, count: int = 4):
    rng = np.random.default_rng(seed)
    nl, nm = model.n_links, model.n_modes
    for _ in range(count):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, nl),
                            rng.uniform(-1e-2, 1e-2, nm) * rng.choice([-1, 1], nm)])
        qd = np.concatenate([rng.normal(0, 2.0, nl), rng.normal(0, 0.5, nm)])
        u = rng.normal(0, 1.0, nl)
        base = np.array([rng.uniform(0.0, 1.5), rng.normal(0, 0.5), rng.normal(0, 2.0),
                         rng.normal(0, 1.0), rng.normal(0, 3.0)])
        yield q, qd, u, base


def rel(a, b, scale=None) -> float:
    """max |a - b| relative to max |b| (or to ``scale``)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.max(np.abs(b)) if scale is None else scale
    return float(np.max(np.abs(a - b)) / max(scale, 1e-300))


def rest(base):
    return np.array([base[0], 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("n_links, modes, basis", CASES)
def test_mass_matrix(n_links, modes, basis):
    m, ref, _ = models(n_links, modes, basis)
    for q, *_ in random_states(m, seed=10 * n_links + modes):
        Mr = ref.mass_matrix(q)
        assert rel(m.mass_matrix(q), Mr) < RTOL_M
        assert np.allclose(Mr, Mr.T, rtol=0, atol=1e-15 * np.max(np.abs(Mr)))


@pytest.mark.parametrize("n_links, modes, basis", CASES)
def test_accelerations(n_links, modes, basis):
    """fsms's qdd satisfies the mechanics equations M qdd = F (and both give the same qdd)."""
    m, ref, _ = models(n_links, modes, basis)
    for q, qd, u, base in random_states(m, seed=100 + 10 * n_links + modes):
        a = m.accelerations(q, qd, u, base)
        F = ref.forcing(q, qd, u, base)
        assert rel(m.mass_matrix(q) @ a, F) < RTOL_F
        assert rel(a, ref.accelerations(q, qd, u, base)) < RTOL_F


@pytest.mark.parametrize("n_links, modes, basis", CASES)
def test_forcing_terms(n_links, modes, basis):
    """Term by term, so the large stiffness forces cannot hide an error in the small ones.

    The reference forcing is split by superposition (it is affine in u and vanishes with
    the base motion): stiffness F(q, 0, 0, rest), velocity terms F(q, qd, 0, rest) - that,
    input F(q, 0, u, rest) - that, base motion F(q, qd, 0, base) - F(q, qd, 0, rest).
    """
    m, ref, _ = models(n_links, modes, basis)
    zero_u = np.zeros(m.n_links)
    for q, qd, u, base in random_states(m, seed=200 + 10 * n_links + modes):
        z = np.zeros(m.n)
        F_K = ref.forcing(q, z, zero_u, rest(base))
        F_h = ref.forcing(q, qd, zero_u, rest(base)) - F_K
        F_u = ref.forcing(q, z, u, rest(base)) - F_K
        F_b = ref.forcing(q, qd, zero_u, base) - ref.forcing(q, qd, zero_u, rest(base))
        assert rel(-m.K @ q, F_K) < RTOL_F
        assert rel(-m.velocity_terms(q, qd), F_h) < RTOL_F
        assert rel(m.B @ u, F_u) < RTOL_F
        assert rel(m.base_forcing(q, qd, base), F_b) < RTOL_F
        assert np.max(np.abs(m.base_forcing(q, qd, rest(base)))) == 0.0
        # each base rate on its own (rdot alone exerts nothing: its Coriolis term needs thdot)
        for k in range(1, 5):
            b = rest(base)
            b[k] = base[k]
            F_bk = ref.forcing(q, qd, zero_u, b) - ref.forcing(q, qd, zero_u, rest(base))
            assert rel(m.base_forcing(q, qd, b), F_bk, scale=np.max(np.abs(F_b))) < RTOL_F


@pytest.mark.parametrize("n_links, modes, basis", [(1, 2, "polynomial"), (2, 2, "polynomial"),
                                                   (3, 2, "polynomial")])
def test_reference_generalized_forces(n_links, modes, basis):
    """Torque u_j on link j and -u_j on the body before it: generalized force u_j on q_rj."""
    _, _, eq = models(n_links, modes, basis)
    expected = sp.zeros(n_links + modes, n_links)
    for j in range(n_links):
        expected[j, j] = 1
    assert eq.F.jacobian(eq.u) == expected
    assert not eq.M.free_symbols - set(eq.q)  # M depends on the configuration only


def _power_terms(m, q, qd, u, eps=1e-6):
    """qd.(M qdd), qd.(Mdot qd)/2, qd.(K q) along fsms's equations (fixed base, no D)."""
    a = m.accelerations(q, qd, u)
    Mdot = (m.mass_matrix(q + eps * qd) - m.mass_matrix(q - eps * qd)) / (2 * eps)
    return np.array([qd @ m.mass_matrix(q) @ a, 0.5 * qd @ Mdot @ qd, qd @ m.K @ q])


@pytest.mark.parametrize("n_links, modes", [(1, 3), (2, 3), (3, 2)])
def test_power_balance(n_links, modes):
    """dE/dt = qd.(M qdd + Mdot qd / 2 + K q) is 0 without input and qd_r.u with torques."""
    m, _, _ = models(n_links, modes, "polynomial")
    assert np.all(m.D == 0)
    for q, qd, u, _ in random_states(m, seed=300 + 10 * n_links + modes):
        terms = _power_terms(m, q, qd, np.zeros(m.n_links))
        assert abs(terms.sum()) < 1e-8 * np.abs(terms).sum()
        terms = _power_terms(m, q, qd, u)
        power = qd[: m.n_links] @ u
        assert abs(terms.sum() - power) < 1e-8 * (np.abs(terms).sum() + abs(power))


def test_energy_along_trajectory():
    """RK4 run of fsms's equations: E(t) - E(0) equals the work of the joint torques."""
    m, _, _ = models(2, 2, "polynomial")
    nl, n = m.n_links, m.n
    u0 = np.array([0.3, -0.2])

    def torque(t):
        return u0 * np.cos(40.0 * t)

    def rhs(t, x):
        q, qd = x[:n], x[n:2 * n]
        u = torque(t)
        return np.concatenate([qd, m.accelerations(q, qd, u), [qd[:nl] @ u]])

    x = np.concatenate([[0.4, -1.1], [3e-3, -1e-3], [1.5, -2.0], [0.05, 0.1], [0.0]])
    e0 = m.energy(x[:n], x[n:2 * n])
    dt, steps = 2e-5, 500
    for k in range(steps):
        t = k * dt
        k1 = rhs(t, x)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2)
        k4 = rhs(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    e1 = m.energy(x[:n], x[n:2 * n])
    work = x[-1]
    assert abs(work) > 1e-4 * e0  # the torques did work that matters
    assert abs(e1 - e0 - work) < 1e-9 * e0


def test_with_params_is_the_model_built_for_those_params():
    """``with_params`` rebinds the compiled model: the same numbers as building the other
    rig from scratch (cache off: an independent derivation and compile)."""
    from fsms.errors import InputError
    from fsms.params import replace_beam

    p = load_params("table1").with_model(n_modes=2)
    m = build_model(p)
    p2 = replace_beam(p, E=1.3 * p.beam.E, mass_per_length=0.9 * p.beam.mass_per_length)
    ref = build_model(p2, cache=False)
    got = m.with_params(p2)
    q = np.array([0.4, 0.003, -0.001])
    np.testing.assert_allclose(got.mass_matrix(q), ref.mass_matrix(q), rtol=1e-13)
    for name in ("K", "D", "B", "p"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-13)
    assert got.params is p2 and got.source == m.source and got.param_names == m.param_names
    assert len(got.param_names) == got.p.size and "def mass_matrix" in got.source
    with pytest.raises(InputError, match="same structure"):
        m.with_params(p.with_model(n_modes=3))
