"""Geometric (centrifugal) stiffening of the beam under base motion (decision D6).

First the geometrically exact reference (tests/reference/ancf_beam.py) is checked against
published and closed-form results; then fsms's ``full`` formulation is checked against it
(acceptance of issue 21) and its stiffening term against an independent derivation
(tests/reference/mechanics_shortening.py).  Longer studies (2 s and 3 s slews, convergence
of the reference, the validity envelope) are in benchmarks/bench_stiffening.py.

Sources
-------
- Published frequencies of a uniform rotating cantilever, no hub radius, bending out of the
  plane of rotation ("flapwise"), dimensionless omega sqrt(rho L^4 / EI) against
  Omega sqrt(rho L^4 / EI): Wright, Smith, Thresher & Wang (1982), "Vibration modes of
  centrifugally stiffened beams", J. Appl. Mech. 49, 197-202; the same values in Hodges &
  Rutkowski (1981), "Free-vibration analysis of rotating beams by a variable-order
  finite-element method", AIAA J. 19, 1459-1466.  In the plane of rotation (this rig) the
  linear equation has the extra term -rho Omega^2 w, so omega_in^2 = omega_flap^2 -
  Omega^2 (e.g. Kane, Ryan & Banerjee 1987, J. Guidance 10, 139-151).
- Southwell's coefficient of the first flapwise mode, omega^2 = omega_0^2 + 1.193 Omega^2
  for small Omega (same sources).
"""

from __future__ import annotations

import math
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import eigh

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import mechanics_shortening as ms  # noqa: E402
from reference.ancf_beam import AncfBeam, Base, TipLink, quintic  # noqa: E402
from reference.exact_beam import exact_frequencies_hz, link_tip_matrix  # noqa: E402
from reference.inextensible_beam import from_params as reduced_beam  # noqa: E402

from fsms import build_model, load_params  # noqa: E402
from fsms.linear import modes, steady_state  # noqa: E402
from fsms.params import params_from_dict, to_dict  # noqa: E402
from fsms.simulate import BaseMotion, rest_to_rest, simulate  # noqa: E402

# Wright et al. (1982) / Hodges & Rutkowski (1981), first flapwise mode
PUBLISHED_FLAP = {0: 3.5160, 1: 3.6816, 2: 4.1373, 5: 6.4495, 10: 11.2023}
SOUTHWELL_1 = 1.193


def table1_reference(n_el: int = 8, angle: float = 0.0) -> AncfBeam:
    """table1 as ANCF elements: EA = E b e_b of the strip, the link as a uniform rod."""
    p = load_params("table1")
    b, lk = p.beam, p.links[0]
    return AncfBeam(b.length, b.EI, b.E * b.width * b.thickness, b.mass_per_length, n_el,
                    TipLink(lk.mass, lk.com, lk.inertia, angle))


@cache
def table1_model(stiffening: bool = True):
    return build_model(load_params("table1").with_model(stiffening=stiffening))


# ------------------------------------------------------------------ the reference itself


def test_reference_rotating_cantilever_matches_published_table():
    """Uniform cantilever, no hub radius, no tip body, slender (EA / EI = 1.2e7 / L^2):
    in-plane first frequency against the published flapwise values."""
    beam = AncfBeam(1.0, 1.0, 1.2e7, 1.0, 16)
    for W, flap in PUBLISHED_FLAP.items():
        expected = math.sqrt(flap**2 - W**2)
        got = beam.first_frequency(Base(thd=W))
        # the table has 5 digits; 16 elements: 1.3e-4 at Omega = 10 (2.7e-5 at 5)
        assert got == pytest.approx(expected, rel=2e-4 if W == 10 else 6e-5), W
    # Southwell: (omega^2 - omega0^2) / Omega^2 -> 1.193 - 1 in the plane of rotation
    w0 = beam.first_frequency(Base())
    w = beam.first_frequency(Base(thd=0.2))
    assert (w**2 - w0**2) / 0.2**2 + 1.0 == pytest.approx(SOUTHWELL_1, abs=2e-3)


def test_reference_at_rest_matches_the_continuum_with_tip_body():
    """Omega = 0, table1: the exact frequency equation of the beam with the rigid link."""
    p = load_params("table1")
    lk = p.links[0]
    mt = link_tip_matrix(lk.mass, lk.com, lk.inertia, 0.0, "locked")
    exact = exact_frequencies_hz(p.beam.EI, p.beam.mass_per_length, p.beam.length, mt, 1)[0]
    got = table1_reference(8).first_frequency(Base()) / (2 * math.pi)
    assert got == pytest.approx(exact, rel=1e-6)


def test_reference_slew_acceleration_load_matches_closed_form_deflection():
    """At rest (thd = 0) under a small slew acceleration alpha, the beam is loaded by
    -rho alpha (r + x) and the link by -m alpha (r + L + c) at its centre of mass and
    -J alpha: the tip deflection by the unit-load integral of the bending moment."""
    p = load_params("table1")
    b, lk = p.beam, p.links[0]
    r, alpha = 0.3, 0.01
    ref = table1_reference(8)
    e = ref.equilibrium(Base(r=r, thdd=alpha), quasi_static=True)
    L, rho = b.length, b.mass_per_length
    F = -lk.mass * alpha * (r + L + lk.com)

    def moment(x):
        beam_part = quad(lambda s: -rho * alpha * (r + s) * (s - x), x, L)[0]
        return beam_part + F * (L + lk.com - x) - lk.inertia * alpha

    w_tip = quad(lambda x: moment(x) * (L - x), 0, L)[0] / b.EI
    assert ref.tip_position(e)[1] == pytest.approx(w_tip, rel=1e-7)


def test_reference_time_integration_matches_its_modal_solution():
    """Free vibration at rest from a small static shape: the generalized-alpha history
    against the superposition of the reference's own linear modes."""
    ref = table1_reference(6)
    e = ref.equilibrium(Base(thdd=0.05), quasi_static=True)
    res = ref.simulate(1.0, 1e-3, lambda t: Base(), e0=e)
    straight = ref.straight()[4:]
    z = np.zeros(ref.n)
    _, Ma, _, K = ref.residual(straight, z, z, Base())
    w2, phi = eigh(K, Ma)
    amp = phi.T @ Ma @ (e - straight)
    y = (phi[-3] * amp) @ np.cos(np.sqrt(w2)[:, None] * res["t"][None, :])
    rms = lambda v: float(np.sqrt(np.mean(v**2)))  # noqa: E731
    assert rms(res["y_tip"] - y) < 5e-4 * rms(y)


# ------------------------------------------------------------------ fsms: the term itself


def _rig(n_links: int, stiffening: bool = True):
    data = to_dict(load_params("table1" if n_links == 1 else "two-link"))
    data["beam"]["damping_ratio"] = 0.0
    data["macro"]["radius"] = 0.35
    data["model"].update(modes=2, basis="polynomial", stiffening=stiffening)
    return params_from_dict(data, source=f"stiffening-{n_links}")


def _d_dq(f, q, idx, h=1e-6):
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(q.size)[idx]]).T


def _compare_at(m, off, ref, q, qd, base):
    nl, n = m.n_links, m.n
    rest = np.array([base[0], 0, 0, 0, 0])
    u = np.zeros(nl)

    def F_ref(qq, vv):
        return ref.forcing(qq, vv, u, base) - ref.forcing(qq, vv, u, rest)

    modal = range(nl, n)
    Jq_ref = _d_dq(lambda x: F_ref(x, qd), q, modal)
    Jq = _d_dq(lambda x: m.base_forcing(x, qd, base), q, modal)
    Jq_off = _d_dq(lambda x: off.base_forcing(x, qd, base), q, modal)
    Jv_ref = _d_dq(lambda v: F_ref(q, v), qd, modal)
    Jv = _d_dq(lambda v: m.base_forcing(q, v, base), qd, modal)
    scale = np.max(np.abs(Jq_ref))
    assert np.max(np.abs(Jq - Jq_ref)) < 1e-8 * scale
    assert np.max(np.abs(Jv - Jv_ref)) < 1e-7 * np.max(np.abs(Jv_ref))
    assert np.max(np.abs(Jq_off - Jq_ref)) > 1e-3 * scale  # the term matters
    F0 = F_ref(q, qd)
    assert np.allclose(m.base_forcing(q, qd, base), F0, rtol=0,
                       atol=1e-12 * np.max(np.abs(F0)))


@pytest.mark.parametrize("n_links", [1, 2])
def test_stiffening_matches_the_shortened_kinematics(n_links):
    """Lagrange's equations with the beam's axial shortening in the kinematics (the tip's
    exact in the links' positions, the beam's own to third order in its energy), their part
    that depends on the base motion: at q_f = 0 d f_base / d(q_f, qd_f) is the same, and
    with the beam bent f_base agrees to second order in the deflection (halving the
    deflection divides the difference by 8; without stiffening it is ten times larger)."""
    params = _rig(n_links)
    m = build_model(params, cache=False)
    off = build_model(_rig(n_links, False), cache=False)
    ref = ms.numeric_model(params)
    nl, n = m.n_links, m.n
    rng = np.random.default_rng(21 + n_links)
    for _ in range(3):
        q, qd = np.zeros(n), np.zeros(n)
        q[:nl] = rng.uniform(-np.pi, np.pi, nl)
        qd[:nl] = rng.normal(0, 2.0, nl)
        base = np.array([rng.uniform(0.0, 1.5), rng.normal(0, 0.5), rng.normal(0, 2.0),
                         rng.normal(0, 1.0), rng.normal(0, 3.0)])
        _compare_at(m, off, ref, q, qd, base)
        # bent beam: the base-driven forces differ only at third order in the deflection
        decay = 1.0 / (1 + np.arange(n - nl)) ** 2  # tip slope ~0.05 rad
        dq, dv = rng.uniform(-0.01, 0.01, n - nl) * decay, rng.normal(0, 0.1, n - nl) * decay
        rest = np.array([base[0], 0, 0, 0, 0])
        u = np.zeros(nl)
        diff, diff_off = [], []
        for eps in (1.0, 0.5):
            q[nl:], qd[nl:] = eps * dq, eps * dv
            F_ref = ref.forcing(q, qd, u, base) - ref.forcing(q, qd, u, rest)
            diff.append(np.max(np.abs(m.base_forcing(q, qd, base) - F_ref)))
            diff_off.append(np.max(np.abs(off.base_forcing(q, qd, base) - F_ref)))
        assert diff[1] / diff[0] < 0.13  # third order
        assert diff[0] < 0.1 * diff_off[0]


def test_fixed_base_equations_unchanged():
    """With the base at rest the stiffening terms vanish exactly: M, h, K, B are those of
    the model without it, and f_base is exactly zero."""
    on, off = build_model(_rig(2), cache=False), build_model(_rig(2, False), cache=False)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-0.02, 0.02, 2)])
        qd = rng.normal(0, 1, 4)
        assert np.array_equal(on.mass_matrix(q), off.mass_matrix(q))
        assert np.array_equal(on.velocity_terms(q, qd), off.velocity_terms(q, qd))
        assert np.all(on.base_forcing(q, qd, [0.35, 0, 0, 0, 0]) == 0.0)
    assert np.array_equal(on.K, off.K) and np.array_equal(on.B, off.B)


# ------------------------------------------------------------------ fsms vs the reference


@pytest.fixture(scope="module")
def reference_frequencies():
    out = {}
    for angle in (0.0, math.pi / 2):
        ref = table1_reference(8, angle)
        out[angle] = {W: ref.first_frequency(Base(thd=W)) for W in (0.0, 2.0, 5.0, 10.0, 15.0)}
    return out


def test_spin_frequency_joint_radial(reference_frequencies):
    """Acceptance 2, joint at 0: turning-frame first frequency within 1 % (measured
    <= 0.004 %), rising with Omega; without stiffening it falls and diverges near 14.3."""
    ref = reference_frequencies[0.0]
    m = table1_model()
    got = {W: modes(m, [0.0], "locked", spin=W).omega[0] for W in ref}
    for W in ref:
        assert got[W] == pytest.approx(ref[W], rel=1e-4), W
    assert all(np.diff([got[W] for W in sorted(got)]) > 0)
    off = modes(table1_model(False), [0.0], "locked", spin=10.0).omega[0]
    assert off < 0.7 * ref[10.0]
    assert np.min(modes(table1_model(False), [0.0], "locked", spin=15.0).damping_ratios) < 0


def test_spin_frequency_joint_sideways(reference_frequencies):
    """Acceptance 2, joint at pi/2: the link's centrifugal load bends the beam statically
    (tip slope 0.026 rad at 5 rad/s, 0.19 rad at 15), so the linearisation is about a
    deflected state and the links' terms of higher order in the deflection matter (through
    the tip's shortening, to second order in the equations).  Within 1 % (measured -0.70 %
    at 10 rad/s, -0.82 % at 15), rising with Omega, stable as the reference; with the
    shortening to first order only it was 1.6 % (4.4 %) low (docs/bench-stiffening.md)."""
    ref = reference_frequencies[math.pi / 2]
    m = table1_model()
    got = {}
    for W in ref:
        md = modes(m, [math.pi / 2], "locked", spin=W)
        assert np.min(md.damping_ratios) > -1e-8  # stable, as the reference
        got[W] = md.omega[0]
        assert got[W] == pytest.approx(ref[W], rel=1e-2), W
    q, _ = steady_state(m, [math.pi / 2], 15.0)
    slope = m.outputs(q, np.zeros(m.n))["tip_slope"]
    assert -0.2 < slope < -0.18  # the deflected state this is about
    assert all(np.diff([got[W] for W in sorted(got)]) > 0)


def test_reduced_model_with_exact_kinematics_is_the_reference(reference_frequencies):
    """Joint at pi/2: an independent numeric reduced model (fsms's admissible functions,
    energies by quadrature, linearised numerically) with the inextensible beam's exact
    kinematics gives the ANCF reference's frequencies (<= 0.005 %): the remaining error of
    fsms (<= 0.82 % at 15 rad/s) is its truncation in the deflection, not its basis."""
    exact = reduced_beam(load_params("table1"), joint=math.pi / 2, order="exact")
    for W in (5.0, 15.0):
        assert exact.first_frequency(W) == pytest.approx(reference_frequencies[math.pi / 2][W],
                                                         rel=1e-4), W


def test_slew_90_deg_in_1_s_matches_reference():
    """Acceptance 1 (1 s, the CLI default): table1, joint locked, undamped, 90 deg quintic
    slew.  History: RMS(w_fsms - w_ref) / RMS(w_ref) over the slew and 2 s after; residual:
    the largest |w| after the slew.  The 2 s and 3 s slews: benchmarks/bench_stiffening.py."""
    T = 1.0
    prof = quintic(math.pi / 2, T)

    def base(t):
        _, w, a = prof(t)
        return Base(thd=w, thdd=a)

    ref = table1_reference(8).simulate(T + 2.0, 1e-3, base)
    res = simulate(table1_model(), T + 2.0, joints="locked", rtol=1e-10, dt=1e-3,
                   base=BaseMotion(slew=rest_to_rest(math.pi / 2, T)))
    y, yr = res.outputs["tip_displacement"], ref["y_tip"]
    assert y.shape == yr.shape
    history = np.sqrt(np.mean((y - yr) ** 2) / np.mean(yr**2))
    after = res.t >= T
    residual = np.max(np.abs(y[after])) / np.max(np.abs(yr[after])) - 1
    assert history < 0.01
    assert abs(residual) < 0.02
