"""Reproduce the reference paper end to end: ``fsms paper --out DIR``.

:func:`paper_report` runs one function per section of the paper, each returning its
numbers and figures, and writes

* ``DIR/report.html`` -- self-contained (figures embedded as base64 PNG, LaTeX shown as
  text, inline CSS; no network needed to view it);
* ``DIR/*.png`` -- every figure;
* ``DIR/summary.json`` -- the numbers under stable keys: ``coefficients``,
  ``frequencies_hz``, ``damping``, ``convergence``, ``simulation``, ``inputs``,
  ``structure``, ``paper_vs_fsms`` (one row per number the paper prints, see
  :mod:`fsms.report.paper_numbers`), ``sections`` (status of each section) and, once the
  sections that compute them exist, ``identified_modes``, ``zeta_open``,
  ``zeta_closed_mismatched``, ``zeta_closed_matched``.

Sections and what they compute:

``equations`` (paper sec. 2)
    eqs. 8-9 derived by fsms as LaTeX; the eq. 9 coefficients of the numbers printed in
    eqs. 17-18 (preset ``paper-eq17``) next to Table 1 put into eqs. 8-9 (preset ``paper``);
    the audit of each discrepancy.
``simulation`` (sec. 4, Figs. 2-4)
    the printed model (eqs. 17-18) released from a tip deflection, under the control law
    of eq. 19 (:class:`fsms.control.laws.CouplingDamping`, acceleration form) and without
    it: modal coordinate and joint angle.
``transfer`` (sec. 3 and 5, Figs. 5-7)
    the linear model of the ``unitau`` rig: its modes and the Bode plots from the servo
    reference ``Va`` to the potentiometer, accelerometer and strain gauge.
``convergence``
    the assumed-modes frequencies against the number of modes for each basis, relative to
    the exact continuum solution (:mod:`fsms.report.exact_beam`).

Sections that need parts of fsms still being built (the random-noise identification on
the virtual rig, Figs. 5-7 measured; the impulse decays with and without control, Figs.
8-9) are listed in :data:`PENDING` and left out of the report, with the reason, until
their functions exist: the report never shows a number it did not compute.
"""

from __future__ import annotations

import base64
import html
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._figures import subplots
from .._jsonable import jsonable
from .._version import __version__
from ..control import ZeroController
from ..control.laws import CouplingDamping
from ..control.run import closed_loop, decay_metrics, open_loop_controller
from ..control.workflow import control_run
from ..errors import InputError
from ..identify import Record, damping_file, identify_file, write_record
from ..identify.data import read_record
from ..identify.decay import damping_from_decay
from ..identify.frf import frf_from_record
from ..identify.modal import format_interval
from ..lti.linearization import modes
from ..lti.transfer import transfer_function
from ..model.compile import build_model
from ..model.summary import coefficients
from ..params import BASES, load_params, replace_beam, to_toml
from ..realtime.experiments import NoiseExcitation
from ..simulate import BaseMotion, tip_deflection
from ..simulate.plant import VirtualPlant
from ..simulate.sampled import Excitation
from .demo import equation_exprs
from .exact_beam import exact_frequencies_hz, link_tip_matrix
from .figures import (
    COHERENCE_MIN,
    control_figure,
    decay_figure,
    describe,
    frf_figure,
    scheme_figure,
    time_figure,
)
from .mathml import math_block, to_mathml
from .paper_numbers import AUDIT, compare
from .plots import bode_plot

__all__ = ["PENDING", "SECTIONS", "Section", "paper_report", "section_convergence",
           "section_equations", "section_simulation", "section_transfer"]

#: Sections not in the report yet, and what each needs.
PENDING: dict[str, str] = {}

CONVERGENCE_NS = (1, 2, 3, 4, 6, 8)
SIM_ZETA = 0.1           # damping ratio the eq. 19 gain is designed for (G_f is not printed)
SIM_DEFLECTION = 1e-3    # m, initial tip deflection of the simulation (not printed either)
SIM_DURATION = 10.0      # s
SENSORS = ("pot", "acc", "gauge")
FIG_NO = {"pot": 5, "acc": 6, "gauge": 7}
#: what the paper prints about each FRF figure: the resonances it names (Hz)
PAPER_FRF_HZ = {"pot": (26.0,), "acc": (26.0,), "gauge": (2.0, 26.0)}
PAPER_FRF_CAPTION = {"pot": "experimental and identified FRF for the micro manipulator joint "
                            "angle", "acc": "experimental and identified FRF for the "
                     "accelerometer", "gauge": "experimental and identified FRF for the strain "
                     "gage sensor"}
FRF_DISPLAY_NPERSEG = 8192  # Welch segments of the figures' FRFs: 0.061 Hz lines at 500 Hz


@dataclass
class Section:
    """One section of the report: its numbers (JSON-ready), figures and HTML body."""

    key: str
    title: str
    numbers: dict[str, Any] = field(default_factory=dict)
    figures: dict[str, Path] = field(default_factory=dict)  # caption -> PNG
    body: list[str] = field(default_factory=list)           # HTML fragments, in order
    structure: dict[str, list] = field(default_factory=dict)  # PNG name -> describe(fig)
    seconds: float = 0.0


# ----------------------------------------------------------------------------- helpers




def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def _figure(sec: Section, caption: str, fig, path: Path) -> None:
    """Save ``fig`` as a figure of ``sec`` and keep its structure (axes, labels, lines)."""
    sec.figures[caption] = _save(fig, path)
    sec.structure[path.name] = describe(fig)


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _fmt(v: Any, digits: int = 6) -> str:
    if v is None:
        return "—"
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if v == 0:
            return "0"
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{digits}g}"
    return str(v)


def _table(header: list[str], rows: list[list[Any]], cls: str = "") -> str:
    h = "".join(f"<th>{_esc(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{c if isinstance(c, _Raw) else _esc(_fmt(c))}</td>"
                                    for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


class _Raw(str):
    """HTML that :func:`_table` must not escape."""


def _p(text: str) -> str:
    return f"<p>{_esc(text)}</p>"


# ----------------------------------------------------------------------------- equations


def _names(m) -> dict:
    return dict(m.symbolic.latex_names)


def _eq8_block(m, latex: str) -> str:
    """Eq. 8 as fsms derives it: M q'' + h + K q = B u, in MathML."""
    import sympy as sp

    sm = m.symbolic
    names = _names(m)
    u = sp.Matrix([sp.Symbol(f"u_{j + 1}") for j in range(sm.B.shape[1])])
    mm = lambda e: to_mathml(e, names)  # noqa: E731
    body = (mm(sm.M) + mm(sp.Matrix(sm.qdd)) + "<mo>+</mo>" + mm(sm.h) + "<mo>+</mo>"
            + mm(sm.K) + mm(sp.Matrix(sm.q)) + "<mo>=</mo>" + mm(sm.B) + mm(u))
    return math_block(body, latex, 8)


def _numeric_blocks(m, label: str) -> list[str]:
    """One displayed equation per coordinate, the model's numbers substituted."""
    import sympy as sp

    names = _names(m)
    names.update({f"u{j + 1}": f"u_{{{j + 1}}}" for j in range(m.symbolic.B.shape[1])})
    out = []
    for dof, lhs, rhs in equation_exprs(m):
        eq = sp.Eq(lhs, rhs, evaluate=False)
        out.append(math_block(to_mathml(eq, names),
                              sp.latex(eq, symbol_names={sp.Symbol(k) if isinstance(k, str)
                                                         else k: v
                                                         for k, v in names.items()}),
                              f"{label}; {dof}"))
    return out


def _law_block(latex: str, label: str) -> str:
    """A printed control law (eqs. 19-20), parsed by SymPy from its LaTeX-free form."""
    import sympy as sp

    qdd_r, qd_r, qd_f, q_r = sp.symbols("qdd_r qd_r qd_f q_r")
    M_fr, G_f, N_fr, V_r, t = sp.symbols("M_fr G_f N_fr V_r t")
    names = {"qdd_r": "\\ddot{q}_{r}", "qd_r": "\\dot{q}_{r}", "qd_f": "\\dot{q}_{f}",
             "q_r": "q_{r}", "M_fr": "M_{fr}^{+}", "G_f": "G_{f}", "N_fr": "N_{fr}",
             "V_r": "V_{r}"}
    if label == "19":
        eq = sp.Eq(qdd_r, sp.Mul(M_fr, G_f * qd_f - N_fr * qd_r, evaluate=False),
                   evaluate=False)
    else:
        eq = sp.Eq(V_r, sp.Integral(sp.Mul(M_fr, G_f * qd_f - N_fr * qd_r, evaluate=False),
                                    t), evaluate=False)
    return math_block(to_mathml(eq, names), latex, label)


_TF_NAMES = {"M_rr": "M_{rr}", "M_rf": "M_{rf}", "M_ff": "M_{ff}", "K_ff": "K_{ff}",
             "c_r": "c_{r}", "c_f": "c_{f}", "k_t": "k_{t}", "K_v": "K_{v}",
             "K_tach": "K_{tach}", "K_e": "K_{e}", "eta": "\\eta", "R_a": "R_{a}",
             "G_v": "G_{v}", "G_w": "G_{w}", "Q_r": "Q_{r}", "Q_f": "Q_{f}", "V_a": "V_{a}",
             **{f"{c}{i}": f"{c}_{{{i}}}" for c in "abf" for i in range(3)}}


def _servo_tf_blocks() -> list[str]:
    """Eqs. 13-14 as fsms re-derives them (fsms.lti.symbolic.servo_transfer), in MathML."""
    import sympy as sp

    from ..lti.symbolic import servo_transfer  # lazy: the symbolic solve only for the report

    st = servo_transfer()
    S = {k: sp.Symbol(k) for k in _TF_NAMES}
    s = sp.Symbol("s")
    den = sp.Function("Den")(s)
    b_poly = S["b2"] * s**2 + S["b1"] * s + S["b0"]
    eq14 = sp.Eq(s * S["Q_r"] / S["V_a"], S["G_v"] * b_poly / den, evaluate=False)
    eq13 = sp.Eq(S["Q_f"] / S["V_a"], S["G_v"] * (S["f1"] * s + S["f0"]) / den,
                 evaluate=False)
    den_eq = sp.Eq(den, sp.Add(s * (S["a2"] * s**2 + S["a1"] * s + S["a0"]),
                               S["c_r"] * (S["M_ff"] * s**2 + S["c_f"] * s + S["K_ff"]),
                               S["G_w"] * b_poly, evaluate=False), evaluate=False)
    latex = st.latex().split("\n\n")
    out = [math_block(to_mathml(eq14, _TF_NAMES), latex[0], "14"),
           math_block(to_mathml(eq13, _TF_NAMES), latex[0], "13"),
           math_block(to_mathml(den_eq, _TF_NAMES), latex[1], "13-14")]
    coeffs = [sp.Eq(sp.Symbol(k), v, evaluate=False) for k, v in st.coefficients.items()]
    out.append(math_block("<mtable>" + "".join(
        f"<mtr><mtd>{to_mathml(c, _TF_NAMES)}</mtd></mtr>" for c in coeffs) + "</mtable>",
        "\\\\ ".join(latex[2:]), "coefficients"))
    return out


# ----------------------------------------------------------------------------- sections


def section_equations(out: Path) -> Section:
    """Paper sec. 2: eqs. 8-9 derived by fsms, eqs. 17-18 vs Table 1, the audit."""
    sec = Section("equations", "Equations of motion (sec. 2, eqs. 8-9, 17-18)")
    paper, eq17 = load_params("paper"), load_params("paper-eq17")
    m_paper, m_eq17 = build_model(paper), build_model(eq17)
    c_paper, c_eq17 = coefficients(m_paper), coefficients(m_eq17)
    t1 = load_params("table1")
    beam, link = t1.beam, t1.links[0]
    sec.numbers["coefficients"] = {"paper-eq17": c_eq17, "paper": c_paper}
    sec.numbers["inputs"] = {
        "table1": {"E": beam.E, "I": beam.I, "m_r": link.mass, "L_r": link.length,
                   "L_f": beam.length, "rho": beam.mass_per_length, "e_b": beam.thickness,
                   "h_b": beam.width},
        "I_from_section": beam.width * beam.thickness**3 / 12.0,
    }
    from dataclasses import fields


    sec.numbers["structure"] = {
        "macro_dof": len(fields(BaseMotion)),  # the macro coordinates fsms moves the base in
        "micro_links_two_link": load_params("two-link").n_links,
        "paper_links": m_paper.n_links, "paper_modes": m_paper.n_modes}
    latex = m_paper.latex()
    sec.numbers["latex"] = {"paper": latex}
    sec.body += [
        _p("The paper's model (preset paper: Table 1, one link as a point mass, one eq. 3 "
           "function, eqs. 2 and 6-9 as printed), derived symbolically by fsms: eq. 8 with "
           "the entries of eq. 9 (the LaTeX is kept in each equation's annotation):"),
        _eq8_block(m_paper, latex),
        _p("With Table 1's numbers (preset paper):"),
        *_numeric_blocks(m_paper, "8, Table 1"),
        _p("With the numbers printed in eqs. 17-18 (preset paper-eq17; eq. 17's sign of the "
           "coupling term corrected, see the audit):"),
        *_numeric_blocks(m_eq17, "17-18"),
    ]
    names = [("M_rr", "kg m^2", "9a"), ("M_rf", "kg m", "9c (amplitude of cos q_r)"),
             ("M_ff", "kg", "9b"), ("K_ff", "N/m", "9e"), ("b", "1/m", "9f"),
             ("psi_tip", "-", "psi(L_f)")]
    rows = []
    for k, unit, eq in names:
        a, b = c_eq17[k], c_paper[k]
        rows.append([k, eq, unit, a, b, (b - a) / a if a else None])
    sec.body += [
        "<h3>Coefficients: eqs. 17-18 as printed vs Table 1 in eqs. 8-9</h3>",
        _table(["coefficient", "eq.", "unit", "eqs. 17-18 (paper-eq17)",
                "Table 1 + eq. 3 (paper)", "relative difference"], rows),
        "<h3>Audit of the discrepancies</h3>",
        "<ol>" + "".join(f"<li><b>{_esc(t)}.</b> {_esc(d)}</li>" for t, d in AUDIT) + "</ol>",
    ]
    return sec


def section_convergence(out: Path, ns: tuple[int, ...] = CONVERGENCE_NS) -> Section:
    """Frequencies vs number of assumed modes and basis, against the exact solution."""
    sec = Section("convergence", "Convergence of the assumed-modes model")
    rig = load_params("table1")
    beam, link = rig.beam, rig.links[0]
    cases = (("locked", 0.0), ("free", 0.0))
    exact, rel = {}, {}
    fig, axes = subplots(1, 2, figsize=(10, 4))
    for ax, (joints, q0) in zip(axes, cases):
        tip = link_tip_matrix(link.mass, link.com, link.inertia, q0, joints)
        ex = exact_frequencies_hz(beam.EI, beam.mass_per_length, beam.length, tip, 2)
        exact[joints] = ex.tolist()
        rel[joints] = {}
        for basis in BASES:
            errs = []
            for n in ns:
                f = modes(build_model(rig.with_model(n_modes=n, basis=basis)), [q0],
                          joints).frequencies_hz
                errs.append([float((f[k] - ex[k]) / ex[k]) if len(f) > k else None
                             for k in range(2)])
            rel[joints][basis] = errs
            color = f"C{BASES.index(basis)}"
            for k, ls in ((0, "-"), (1, "--")):
                pts = [(n, abs(e[k])) for n, e in zip(ns, errs) if e[k] is not None]
                if pts:
                    ax.semilogy(*zip(*[(n, max(v, 1e-16)) for n, v in pts]), "o" + ls,
                                color=color, label=f"{basis} f{k + 1}")
        ax.set_title(f"table1, joint {joints}: exact {ex[0]:.4f}, {ex[1]:.3f} Hz")
        ax.set_xlabel("number of assumed modes N")
        ax.set_ylabel("|relative frequency error| [-]")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    sec.figures["Relative frequency error against the exact continuum solution "
                "(solid: first mode, dashed: second)"] = _save(fig, out / "convergence.png")
    sec.numbers["convergence"] = {"rig": "table1", "ns": list(ns), "exact_hz": exact,
                                  "relative_error": rel}
    sec.body.append(_p("Rig table1 (Table 1, the link a uniform rod), formulation full. The "
                       "reference is the frequency equation of the clamped beam carrying the "
                       "link as a rigid tip body (fsms.report.exact_beam)."))
    for joints in ("locked", "free"):
        header = ["N"] + [f"{b} f{k + 1}" for b in BASES for k in range(2)]
        rows = []
        for i, n in enumerate(ns):
            rows.append([n] + [_Raw("—") if rel[joints][b][i][k] is None
                               else _Raw(f"{rel[joints][b][i][k]:+.2e}")
                               for b in BASES for k in range(2)])
        sec.body += [f"<h3>joint {joints}, q0 = 0: exact {exact[joints][0]:.6f} Hz, "
                     f"{exact[joints][1]:.5f} Hz</h3>", _table(header, rows)]
    return sec


def section_transfer(out: Path) -> Section:
    """Linear model of the unitau rig: modes and Bode plots from Va to each sensor."""
    sec = Section("transfer", "Linear model and transfer functions of the unitau rig "
                  "(sec. 3, eqs. 13-14; Figs. 5-7)")
    freqs: dict[str, dict[str, list[float]]] = {}
    damp: dict[str, dict[str, list[float]]] = {}
    for preset, n in (("paper-eq17", None), ("paper", None), ("table1", 8), ("unitau", None)):
        m = build_model(load_params(preset).with_model(n_modes=n))
        freqs[preset], damp[preset] = {}, {}
        for joints in ("locked", "free"):
            md = modes(m, None, joints)
            freqs[preset][joints] = md.frequencies_hz.tolist()
            damp[preset][joints] = md.damping_ratios.tolist()
    rig = load_params("unitau")
    m = build_model(rig)
    tfs = {}
    for s in SENSORS:
        h = transfer_function(m, "Va", s)
        key = f"Va->{s}"
        freqs["unitau"][key] = [md["f_hz"] for md in h.modes()]
        damp["unitau"][key] = [md["zeta"] for md in h.modes()]
        tfs[s] = h
        _figure(sec, f"model transfer function {s} / Va of the unitau rig (linearised; "
                f"the model curve of Fig. {FIG_NO[s]}), every mode marked",
                bode_plot(h, title=f"unitau: {s} / Va (model)"), out / f"tf_{s}.png")
    sec.numbers["frequencies_hz"] = freqs
    sec.numbers["damping"] = damp
    rows = []
    for preset in freqs:
        for key, fl in freqs[preset].items():
            z = damp[preset][key]
            rows.append([preset, key, ", ".join(f"{v:.4g}" for v in fl[:4]),
                         ", ".join(f"{v:.3g}" for v in z[:4])])
    sec.body += [
        _p("Eqs. 13-14 as fsms re-derives them for one link and one mode (the velocity servo "
           "with motor constant k_t, amplifier gain K_v, tachometer gain K_tach, back-emf "
           "K_e, gear ratio eta, armature resistance R_a, joint and beam damping c_r, c_f; "
           "fsms tf --symbolic prints the LaTeX):"),
        *_servo_tf_blocks(),
        _p("Modes of the linear models (Hz; first four) with the joint locked or free, and the "
           "poles of the transfer functions from the servo reference Va to each sensor of the "
           "unitau rig (velocity servo, pot, accelerometer with charge amplifier, strain gauge)."),
        _table(["model", "joint / transfer function", "f [Hz]", "zeta"], rows),
        _p("The stiff velocity servo holds the joint nearly still against the beam: the sensor "
           "transfer functions show the locked-joint modes, about 2 Hz and 25 Hz (the paper "
           "measures 2 Hz and 26 Hz)."),
    ]
    return sec


def section_simulation(out: Path, zeta: float = SIM_ZETA, deflection: float = SIM_DEFLECTION,
                       duration: float = SIM_DURATION) -> Section:
    """Sec. 4, Figs. 2-4: the printed model (eqs. 17-18) under the control law of eq. 19."""
    sec = Section("simulation", "Simulation of the control law (sec. 4, eqs. 17-19; Figs. 2-4)")
    m = build_model(load_params("paper-eq17"))
    dt = 1e-3
    law = CouplingDamping(m, dt, zeta=zeta, form="acceleration", estimator="ideal",
                          k_home=0.0)
    x0 = tip_deflection(m, deflection)
    runs = {"controlled": closed_loop(m, law, duration, x0=x0),
            "locked": closed_loop(m, open_loop_controller(law), duration, x0=x0)}
    est = {}
    for name, res in runs.items():
        if not res.sim.success:
            raise RuntimeError(f"simulation '{name}' failed: {res.sim.status}")
        est[name] = decay_metrics(res)
    g = float(law.g[0])
    controlled = runs["controlled"].sim
    sec.numbers["simulation"] = {
        "model": "paper-eq17", "law": "eq. 19 (coupling-momentum damping, acceleration form)",
        "zeta_design": zeta, "gain_per_s": g,
        "G_f": g * float(m.mass_matrix(x0[:m.n])[1, 1]),
        "tip_deflection_m": deflection, "duration_s": duration, "dt_s": dt,
        "estimated": est, "q_r_final_rad": float(controlled["q_r1"][-1]),
        "qd_r_final_rad_s": float(controlled["qd_r1"][-1]),
    }
    t = np.asarray(controlled["t"])
    # Fig. 2 from the loop that ran: the law's command, the model's coordinates, the rate
    cmd = ", ".join(law.outputs)
    dofs = ", ".join(m.dofs)
    _figure(sec, "Fig. 2: simulation scheme (the closed loop simulated for Figs. 3-4)",
            scheme_figure({
                "title": f"{m.params.name}: eq. 19 law prescribing the joint acceleration of "
                         "eqs. 17-18",
                "law": ("eq. 19 control law", f"{type(law).__name__}, {law.form} form\n"
                        f"G_f = {sec.numbers['simulation']['G_f']:.4g} N s/m, "
                        "at every RK4 stage"),
                "plant": ("eqs. 17-18 (eq. 8)", f"preset {m.params.name}\ncoordinates "
                          f"{dofs}"),
                "integrator": ("integrate", f"RK4, dt = {dt * 1e3:g} ms\n"
                               f"{m.params.model.formulation} model"),
                "signals": {"command": f"{cmd} [rad/s\u00b2]\n(joint prescribed)",
                            "accel": "q\u0308_f [m/s\u00b2]",
                            # closed_loop evaluates an acceleration-level law at each
                            # stage (continuous, as the paper's scheme), not sampled
                            "state": f"state ({dofs}, rates), ideal estimator, fed back "
                                     "continuously",
                            "outputs": "q_f: Fig. 3\nq_r: Fig. 4"}}),
            out / "fig2_scheme.png")
    _figure(sec, "Fig. 3: flexible link tip displacement q_f(t) (modal coordinate)",
            time_figure(t, {"joint held (law off)": np.asarray(runs["locked"].sim["q_f1"]) * 1e3,
                            f"eq. 19 control (design zeta {zeta:g})":
                            np.asarray(controlled["q_f1"]) * 1e3},
                        ylabel="q_f [mm]"), out / "fig3_qf.png")
    _figure(sec, "Fig. 4: angular displacement of the micro manipulator joint q_r(t)",
            time_figure(t, {"joint held (law off)": np.asarray(runs["locked"].sim["q_r1"]),
                            f"eq. 19 control (design zeta {zeta:g})":
                            np.asarray(controlled["q_r1"])},
                        ylabel="q_r [rad]"), out / "fig4_qr.png")
    rows = [[k, v["f_hz"], v["zeta"], v["peak_joint_rad"]] for k, v in est.items()]
    sec.body += [
        _p(f"The model of eqs. 17-18 (preset paper-eq17) released from a {deflection * 1e3:g} mm "
           "tip deflection, with the joint held and under eq. 19 (N_fr q'_r is the "
           "velocity term of eq. 9d),"),
        _law_block("\\ddot{q}_r = M_{fr}^{+}\\left(G_f \\dot{q}_f - N_{fr}\\dot{q}_r\\right)",
                   "19"),
        _p("sampled at "
           f"{1 / dt:g} Hz (fsms.control.run.closed_loop), with G_f chosen for a damping ratio "
           f"of {zeta:g} (the paper does not print its gain): G_f = "
           f"{sec.numbers['simulation']['G_f']:.4g} N s/m. The joint's acceleration is "
           "prescribed (a stiff servo), as in the paper's simulation scheme (Fig. 2). Damping "
           "estimated from the simulated q_f (fsms.control.run.decay_metrics):"),
        _table(["run", "f [Hz]", "zeta", "peak joint motion [rad]"], rows),
        _p("Under eq. 19 the joint keeps the rate it has when the vibration has died out "
           f"({sec.numbers['simulation']['qd_r_final_rad_s']:.3g} rad/s here, Fig. 4): with "
           "one joint and one mode the law has no freedom left to bring the arm to rest; a "
           "slow homing term needs a second joint or a compromise on the damping."),
    ]
    return sec


IDENT_RATE_HZ = 500.0     # sampling rate of the identification record
IDENT_DURATION = 120.0    # s of random noise: 9 lines in the 2 Hz mode's half-power band
IDENT_NOISE_V = 1e-3      # V rms of white noise added to each sensor record
IDENT_ORDERS = {"acc": (6, 5), "gauge": (6, 4)}  # (poles, zeros) of the fits
IDENT_BAND_HZ = (0.5, 40.0)  # Hz, the lines fitted
PLANT_SUBSTEP_HZ = 5000.0  # RK4 rate of the virtual rig (h |lambda_max| < 1 for unitau)


def _virtual_plant(rig):
    return VirtualPlant(rig, substep_hz=PLANT_SUBSTEP_HZ)


def _frf_figures(sec: Section, out: Path, data: Path, model, fits: dict[str, dict],
                 excitation: tuple[float, float]) -> None:
    """Figs. 5-7: the record's FRFs (Welch H1, fine lines) with coherence, the rig's model
    and the identified fit, over the excitation band; the fitted band shaded."""
    rec = read_record(data)
    frf = frf_from_record(rec, "Va", list(SENSORS), nperseg=FRF_DISPLAY_NPERSEG)
    lo, hi = IDENT_BAND_HZ
    f_dense = np.geomspace(excitation[0], excitation[1], 1500)
    for i, s in enumerate(SENSORS):
        h = transfer_function(model, "Va", s)
        model_hz = tuple(md["f_hz"] for md in h.modes())
        fit, note = None, ""
        if s in fits:
            d = fits[s]
            npol, nzer = IDENT_ORDERS[s]
            sd = 2j * np.pi * f_dense
            G = np.polyval(d["num"], sd) / np.polyval(d["den"], sd) * np.exp(-sd * d["delay"])
            fit = (f_dense, G, f"identified {npol} poles / {nzer} zeros: FRF fit "
                   f"{d['frf_fit_percent']:.2f} %, simulation fit {d['fit_percent']:.2f} %")
        else:
            # the rigid-body integrator carries the 25 Hz pair as a pole-zero dipole
            w = 2 * np.pi * np.linspace(15, 35, 801)
            mag = np.abs(h(1j * w) * 1j * w)
            note = (f"no fit (see text); model: {model_hz[1]:.1f} Hz pole-zero pair, "
                    f"{20 * np.log10(mag.max() / mag.min()):.2g} dB deep")
        fig = frf_figure(frf.f, frf.H[i], frf.coherence[i], output_label=f"{s}/Va",
                         unit="V/V", band=(lo, hi) if fit is not None else None,
                         excitation=excitation,
                         model=(f_dense, h(2j * np.pi * f_dense)), fit=fit,
                         paper_hz=PAPER_FRF_HZ[s], model_hz=model_hz, note=note,
                         title=f"Fig. {FIG_NO[s]}: {s} / Va, virtual unitau rig")
        _figure(sec, f"Fig. {FIG_NO[s]}: {PAPER_FRF_CAPTION[s]} ({s} / Va)", fig,
                out / f"fig{FIG_NO[s]}_{s}_frf.png")


def section_identification(out: Path, duration: float = IDENT_DURATION,
                           seed: int = 1) -> Section:
    """Sec. 5, Figs. 5-7: random-noise identification on the virtual unitau rig."""
    import warnings


    sec = Section("identification", "Random-noise identification on the virtual unitau rig "
                  "(sec. 5; Figs. 5-7)")
    rig = load_params("unitau")
    plant = _virtual_plant(rig)
    fs = IDENT_RATE_HZ
    n = int(round(duration * fs))
    exc = NoiseExcitation(rms=1.0, f_lo=0.5, f_hi=60.0, seed=seed)
    exc.prepare(fs, duration, rig)
    # the experiment as samples: its noise (at() with the joint at 0 adds no centering) and
    # its centering on the joint angle read from the pot (the K_tach-scaled rate of
    # NoiseExcitation); Va of sample k is held over [k, k+1)/fs, the sensors are recorded
    # at the end of each hold
    noise = np.array([exc.at(k, k / fs, {"q_r1": 0.0})[0] for k in range(n + 1)])
    run = plant.run(1.0 / fs, duration, experiment=Excitation(
        va=noise, centering=exc.centering * rig.servo.tach_gain), samples=n + 1)
    u = np.asarray(run.outputs["Va"][:n])
    y = np.array([run.outputs[s][1:] for s in SENSORS])
    y += IDENT_NOISE_V * np.random.default_rng(seed).standard_normal(y.shape)
    rec = Record(fs, {"Va": u, **{s: y[i] for i, s in enumerate(SENSORS)}},
                 units={"Va": "V", **{s: "V" for s in SENSORS}}, source="virtual unitau rig")
    data = write_record(rec, out / "identification.h5")
    # the same calls as `fsms frf` and `fsms identify` on that file
    identified: dict[str, list[dict]] = {}
    fit_percent = {}
    fit_warnings: dict[str, list[str]] = {}
    fits = {}
    frf_fit_percent = {}
    for s in IDENT_ORDERS:
        npol, nzer = IDENT_ORDERS[s]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            d = identify_file(data, "Va", s, npol, nzer, fmin_hz=IDENT_BAND_HZ[0],
                              fmax_hz=IDENT_BAND_HZ[1])
        identified[s] = d["modes"]
        fit_percent[s] = d["fit_percent"]
        frf_fit_percent[s] = d["frf_fit_percent"]
        fit_warnings[s] = d["warnings"]
        fits[s] = d
    model = build_model(rig)
    _frf_figures(sec, out, data, model, fits, (exc.f_lo, exc.f_hi))
    # the identified mode nearest each of the model's two lowest modes, if one is within
    # 20 % (a fit may add spare pole pairs: they stay in identified_modes only)
    ref = [md["f_hz"] for md in transfer_function(model, "Va", "gauge").modes()[:2]]

    def nearest(ms, f):
        ok = [md for md in ms if abs(md["f_hz"] - f) < 0.2 * f]
        return min(ok, key=lambda md: abs(md["f_hz"] - f), default=None)

    matched = {s: [nearest(ms, f) for f in ref] for s, ms in identified.items()}
    sec.numbers["identified_modes"] = identified
    sec.numbers["identification"] = {
        "rig": "unitau", "data": data.name, "fs_hz": fs, "duration_s": duration,
        "excitation": exc.config(), "sensor_noise_V": IDENT_NOISE_V,
        "band_hz": list(IDENT_BAND_HZ), "orders": {k: list(v) for k, v in IDENT_ORDERS.items()},
        "fit_percent": fit_percent, "frf_fit_percent": frf_fit_percent,
        "fit_percent_metric": "time-domain simulation fit 100 (1 - ||y - y_model|| / "
                              "||y - mean(y)||) of the identified model on the record",
        "frf_fit_percent_metric": "FRF fit 100 (1 - ||H - G|| / ||H - mean(H)||) over the "
                                  "fitted lines",
        "warnings": fit_warnings, "matched": matched,
        "model_hz": ref,
        "commands": {s: f"fsms identify {data.name} --input Va --output {s} --poles "
                        f"{IDENT_ORDERS[s][0]} --zeros {IDENT_ORDERS[s][1]} --fmin "
                        f"{IDENT_BAND_HZ[0]:g} --fmax {IDENT_BAND_HZ[1]:g}"
                     for s in IDENT_ORDERS},
    }
    rows = []
    for s, modes_ in identified.items():
        for md in modes_:
            rows.append([s, md["f_hz"], format_interval(md["f_ci"]),
                         md["zeta"], format_interval(md["zeta_ci"], ".3g")])
    sec.body += [
        _p(f"The virtual unitau rig (nonlinear model, velocity servo, sensor chain; "
           f"fsms.simulate.plant.VirtualPlant) excited by {duration:g} s of band-limited "
           "random noise on Va (fsms.realtime.experiments.NoiseExcitation, 1 V rms, 0.5-60 Hz), "
           f"sampled at {fs:g} Hz with {IDENT_NOISE_V * 1e3:g} mV of sensor noise, saved as "
           f"{data.name}. FRFs and rational fits are what `fsms frf` and `fsms identify` give "
           "on that file (fsms.identify.frf_file, identify_file); modes with 90 % confidence "
           "intervals:"),
        _table(["sensor", "f [Hz]", "90 % confidence interval", "zeta",
                "90 % confidence interval"], rows),
        _table(["sensor", "FRF fit [%] (over the fitted lines)",
                "time-domain simulation fit [%] (as fsms identify reports fit_percent)"],
               [[s, f"{frf_fit_percent[s]:.2f}", f"{fit_percent[s]:.2f}"]
                for s in IDENT_ORDERS]),
        _p("FRF fit = 100 (1 - ||H - G|| / ||H - mean H||) over the lines of the fitted band; "
           "simulation fit = 100 (1 - ||y - y_model|| / ||y - mean y||), the fitted model "
           "driven by the recorded Va against the recorded sensor signal (the number "
           "summary.json keeps as identification.fit_percent). The figures show the FRF "
           f"with {FRF_DISPLAY_NPERSEG}-sample Welch segments (H1) over the excited band "
           f"{exc.f_lo:g}-{exc.f_hi:g} Hz, lines of coherence below {COHERENCE_MIN:g} left "
           "out."),
        *[_p(f"Warning ({s}): {w}") for s, ws in fit_warnings.items() for w in ws],
        _p("A pole pair far from the model's modes, or with an interval reaching zero "
           "damping, is the fit's spare order. The potentiometer FRF (a rigid-body integrator "
           "carrying a weak 25 Hz pair) is shown without a fit: a rational fit of pot / Va "
           "does not converge reliably yet."),
        _p("Why the pot / Va curve is a straight -20 dB/decade line (physics, not a bug): the "
           "potentiometer reads the joint angle, and the unitau velocity servo (loop pole at "
           "-12510 rad/s, about 2 kHz) makes the joint rate follow Va almost exactly, so the "
           "beam modes hardly reach the joint. In eq. 14 the denominator term K_v K_b (b_2 s^2 "
           "+ b_1 s + b_0) dominates s (a_2 s^2 + a_1 s + a_0): the 25.1 Hz pole pair is "
           "nearly cancelled by a zero pair (zeros at -2.68 +/- 157.76j rad/s, poles at "
           "-2.82 +/- 157.75j rad/s), a dip of a fraction of a dB. The paper's pot FRF shows "
           "the 26 Hz resonance clearly, so its servo was softer (lower loop gain) than the "
           "unitau preset's; the preset's servo gains are not printed in the paper."),
    ]
    return sec


DECAY_DURATION = 32.29   # s: the record length of the paper's Figs. 8-9
DECAY_IMPULSE = 0.15     # N s tap on the beam tip
DECAY_RATE_HZ = 1000.0


def section_decay(out: Path, duration: float = DECAY_DURATION) -> Section:
    """Sec. 5, Fig. 8: impulse decay of the virtual unitau rig with the controller off."""
    sec = Section("decay", "Impulse decay of the virtual unitau rig (sec. 5; Fig. 8)")
    rig = load_params("unitau")
    plant = _virtual_plant(rig)
    fs = DECAY_RATE_HZ
    n = int(round(duration * fs))
    t_tap = 0.5
    # the tap (the plant's half-sine pulse) at sample int(t_tap fs); the gauge recorded at
    # the end of each sample period
    run = plant.run(1.0 / fs, duration, experiment=Excitation(
        taps=((int(t_tap * fs) / fs, DECAY_IMPULSE, None),)), samples=n + 1)
    g = np.array(run.outputs["gauge"][1:])
    g += IDENT_NOISE_V * np.random.default_rng(2).standard_normal(n)
    data = write_record(Record(fs, {"gauge": g}, units={"gauge": "V"},
                               source="virtual unitau rig"), out / "decay_open.h5")
    d = damping_file(data, "gauge", method="nls")  # what `fsms damping` does
    mode = d["modes"][0]
    # the fitted damped sinusoid, as damping_file computed it, for the figure
    rec = read_record(data)
    x = rec.signal("gauge")
    fit = damping_from_decay(x, rec.fs, method="nls")
    tt = np.arange(x.size) / rec.fs
    span = tt[fit.start:fit.stop]
    _figure(sec, "Fig. 8: disturbance response of the FSMS without the active control, "
            f"{duration:g} s (strain gauge)",
            decay_figure(tt, x, span, fit.model[:span.size], ylabel="strain gauge signal [V]",
                         fit_label=f"damped-sinusoid fit: {mode['f_hz']:.3f} Hz, zeta = "
                                   f"{mode['zeta']:.4f}", paper_zeta=0.018,
                         title=f"Fig. 8: tip tap {DECAY_IMPULSE:g} N s, controller off"),
            out / "fig8_decay_open.png")
    sec.numbers["zeta_open"] = float(mode["zeta"])
    sec.numbers["decay"] = {"rig": "unitau", "duration_s": duration, "fs_hz": fs,
                            "impulse_Ns": DECAY_IMPULSE, "t_tap_s": t_tap, "signal": "gauge",
                            "data": data.name, "open": {**mode, "method": d["method"]},
                            "command": f"fsms damping {data.name} --signal gauge --method nls"}
    sec.body += [
        _p(f"The beam tip of the virtual unitau rig tapped with {DECAY_IMPULSE:g} N s (a "
           f"half-sine pulse) at {t_tap:g} s, Va = 0 (the velocity servo holds the joint), "
           f"recorded {duration:g} s at {fs:g} Hz (saved as decay_open.h5). Damping from a "
           "damped-sinusoid fit of the strain-gauge signal, as `fsms damping` gives it "
           "(fsms.identify.damping_file):"),
        _table(["run", "f [Hz]", "zeta", "90 % confidence interval"],
               [["controller off", mode["f_hz"], mode["zeta"],
                 format_interval(mode["zeta_ci"])]]),
    ]
    return sec


CONTROL_TARGET = 0.025   # design damping ratio of the law (the paper's gain is not printed)
CONTROL_TARGET_HIGH = 0.3
CONTROL_DURATION = 8.0


def mismatched_unitau():
    """The paper's kind of mismatch: the controller's model has +15 % beam stiffness, a
    tachometer gain 20 % low and a velocity-loop gain 20 % high."""
    import dataclasses as dc


    rig = load_params("unitau")
    return dc.replace(replace_beam(rig, E=rig.beam.E * 1.15), name="unitau-mismatched",
                      servo=dc.replace(rig.servo, tach_gain=rig.servo.tach_gain * 0.8,
                                       velocity_gain=rig.servo.velocity_gain * 1.2))


def _fig9(sec: Section, out: Path, rig, design, numbers: dict) -> dict[str, Any]:
    """Fig. 9 as the paper draws it: the strain gauge over the paper's 32.29 s, open and
    closed loop (the mismatched design, the paper's case), and the joint angle."""
    plant = build_model(rig)
    dt = 1.0 / DECAY_RATE_HZ
    law = CouplingDamping(build_model(design), dt, None, zeta=CONTROL_TARGET, form="velocity",
                          estimator="kalman")  # what `fsms control --law coupling` builds
    closed = closed_loop(plant, law, DECAY_DURATION, tip_impulse=CONTROL_IMPULSE)
    opened = closed_loop(plant, ZeroController(dt, law.outputs), DECAY_DURATION,
                         tip_impulse=CONTROL_IMPULSE)
    t = np.asarray(closed.sim.t)
    qr = np.asarray(closed.sim["q_r1"])
    k = int(np.searchsorted(t, KICK_SETTLE_S))
    kick = float(qr[k])
    lo = f"open loop (mode-1 zeta = {numbers['zeta_open']:.4g}, fsms control)"
    cl = (f"eq. 20 law, mismatched design (mode-1 zeta = {numbers['zeta_closed']:.4g}, "
          "fsms control)")
    note = (f"t = 0: the ideal {CONTROL_IMPULSE * 1e3:g} mN s tip impulse\nback-drives the "
            f"joint to {kick:.3f} rad in {KICK_SETTLE_S * 1e3:g} ms;\nthe velocity servo "
            "stops it, with no position to return to")
    fig = control_figure(
        t, {lo: opened.sim.outputs["gauge"], cl: closed.sim.outputs["gauge"]},
        {"open loop": opened.sim["q_r1"], "closed loop": qr},
        gauge_label="strain gauge signal [V]", joint_label="joint angle q_r [rad]",
        title=f"Fig. 9: {CONTROL_IMPULSE * 1e3:g} mN s tip impulse, paper: zeta = 0.018 open, "
              "0.038 closed", joint_note=(t[k], kick, note))
    _figure(sec, "Fig. 9: disturbance response with the active control, "
            f"{DECAY_DURATION:g} s (strain gauge and joint angle)", fig, out / "fig9_control.png")
    return {"duration_s": DECAY_DURATION, "design": design.name, "signal": "gauge",
            "tip_impulse_Ns": CONTROL_IMPULSE, "joint_kick_rad": kick,
            "joint_kick_at_s": KICK_SETTLE_S, "figure": "fig9_control.png"}


CONTROL_IMPULSE = 0.005  # N s: fsms control's default tip impulse
KICK_SETTLE_S = 0.01     # s after the impulse at which the servo has stopped the joint


def section_control(out: Path, duration: float = CONTROL_DURATION) -> Section:
    """Sec. 5, Fig. 9: impulse decays with the coupling-momentum law (velocity-servo form)."""
    sec = Section("closed-loop decays", "Impulse decays with the active control (sec. 5; "
                  "Fig. 9)")

    rig = load_params("unitau")
    mismatched = mismatched_unitau()
    design_file = out / "design_mismatched.toml"  # so `fsms control` can redo the row
    design_file.write_text(to_toml(mismatched))
    runs = {}
    for label, design, target in (("mismatched", mismatched, CONTROL_TARGET),
                                  ("matched", rig, CONTROL_TARGET),
                                  ("matched, high gain", rig, CONTROL_TARGET_HIGH)):
        runs[label] = control_run(rig, "coupling", design_params=design, zeta=target,
                                  duration=duration)
    fig_run = _fig9(sec, out, rig, mismatched, runs["mismatched"])
    sec.numbers["zeta_closed_mismatched"] = runs["mismatched"]["zeta_closed"]
    sec.numbers["zeta_closed_matched"] = runs["matched"]["zeta_closed"]
    sec.numbers["zeta_closed_matched_high_gain"] = runs["matched, high gain"]["zeta_closed"]
    sec.numbers["decay_closed"] = {
        "duration_s": duration, "law": "coupling (velocity-servo form)",
        "runs": {k: {kk: v[kk] for kk in ("zeta_open", "zeta_closed", "f_closed_hz",
                                           "peak_command", "design_params")}
                 for k, v in runs.items()},
        "design_file": design_file.name, "figure_run": fig_run,
        "command": f"fsms control --params unitau --design-params {design_file.name} "
                   f"--zeta {CONTROL_TARGET:g} --duration {duration:g} --json"}
    sec.body += [
        _p("The coupling-momentum law in its velocity-servo form (the re-derived eq. 20: "
           "V_a = K_tach C^+ g eta, fsms.control.laws.CouplingDamping), run at 1 kHz on the "
           "nonlinear unitau plant with its servo and sensors, from a 5 mN s tip impulse; "
           "the state comes from a Kalman filter on the potentiometer and strain gauge of "
           "the design model; damping from the decay of q_f1 (fsms control):"),
        _table(["design", "target zeta", "zeta open", "zeta closed", "f [Hz]"],
               [[k, CONTROL_TARGET_HIGH if "high" in k else CONTROL_TARGET, v["zeta_open"],
                 v["zeta_closed"], v["f_closed_hz"]] for k, v in runs.items()]),
        _p("As in the paper, a modest gain on a mismatched model raises the damping from "
           "0.018 to about 0.035-0.04; the matched model reaches far more (see "
           "docs/control.md for the gain sweep and where spillover into the 25 Hz mode "
           "limits the single-joint law)."),
        _p(f"Fig. 9 repeats the mismatched run (and its open-loop twin) over the paper's "
           f"{DECAY_DURATION:g} s record and shows the strain-gauge signal, as the paper does; "
           "the damping ratios in its legend are those of the table (8 s runs, the numbers "
           "fsms control gives). The joint angle opens with a step of "
           f"{fig_run['joint_kick_rad']:.3f} rad: the tip impulse is ideal (an instantaneous "
           "velocity jump, fsms.simulate.tip_impulse with the joint free for a servo run), so "
           "during it the link keeps its inertial angle while the beam tip turns under it, and "
           "the potentiometer, which reads the angle relative to the tip, sees the joint "
           "back-driven; the velocity servo brakes it within a few ms but, having no position "
           "loop, does not bring it back. The initial state does not include the motor's "
           "reflected rotor inertia (gear_ratio^2 rotor_inertia = 2e-3 kg m^2 for unitau), "
           "which would make the step smaller."),
    ]
    return sec


#: The sections in report order: (key, function).
SECTIONS: tuple[tuple[str, Callable[[Path], Section]], ...] = (
    ("equations", section_equations),
    ("simulation", section_simulation),
    ("transfer", section_transfer),
    ("identification", section_identification),
    ("decay", section_decay),
    ("closed-loop decays", section_control),
    ("convergence", section_convergence),
)

# ----------------------------------------------------------------------------- output

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:70em;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{border-bottom:2px solid #444}h2{border-bottom:1px solid #aaa;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:90%}
th,td{border:1px solid #bbb;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#eee}tr.pending td{color:#777;background:#fafafa}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;white-space:pre-wrap;font-size:85%}
figure{margin:1em 0}figcaption{font-size:90%;color:#444}img{max-width:100%}
.note{font-size:85%;color:#555}
.eq{display:flex;align-items:center;gap:1em;overflow-x:auto;margin:.6em 0}
.eq math{flex:1;font-size:120%}.eqno{color:#555;font-size:90%;white-space:nowrap}
"""

#: The reference paper as its text prints it (fsms-paper.txt): the title, the laboratory
#: and the section list; authors, venue, year and pages are not printed in that text.
PAPER_CITATION = {
    "title": "Dynamic modelling and experimental identification of micro/macro hybrid "
             "manipulator system",
    "institution": "Mechatronics Laboratory, University of Taubaté (UNITAU)",
    "keywords": "Robotics, Modelling, Flexible Structure, Micro/Macro Manipulator",
    "not_printed": "authors, venue, year, pages and DOI (the text as fsms has it prints none "
                   "of them; its latest reference is from 1997, so it is 1997 or later)",
}
#: The paper's own references (its sec. 7), as printed.
PAPER_REFERENCES = (
    "Lew, J. Y. & Trudnowski, D. J., 1996, Vibration Control of a Micro/Macro-Manipulator "
    "System, IEEE Control Systems, 1 (2).",
    "Nenchev, D. N., Yoshida, K. & Uchiyama, M., 1996, Reaction null space based control of "
    "flexible structures mounted manipulating systems, in Proceedings of the 35th IEEE CDC, "
    "Kobe, Japan.",
    "Junkins, J. L. & Kim, Y., 1993, Introduction to dynamics and control of flexible "
    "structures. AIAA, Inc., Washington, DC.",
    "Soares, A. M. S., Góes, L. C. S. & Gadelha, L. C., 1997, Modeling, Experimental "
    "identification and control of a multibody system with flexible appendages, COB679, "
    "XIV COBEM, Bauru, SP.",
    "Nenchev, D. N., et al., 1997, Experiments on reaction null-space based decoupled "
    "control of a flexible structure mounted manipulator system, IEEE Robotics and "
    "Automation Conference, Albuquerque, New Mexico, pp. 2528-2534.",
)


def _references() -> list[str]:
    c = PAPER_CITATION
    return [
        "<h2 id='references'>References</h2>",
        "<p>[1] <i>" + _esc(c["title"]) + "</i>. " + _esc(c["institution"]) + ". Keywords: "
        + _esc(c["keywords"]) + ". Not printed in the paper's text: " + _esc(c["not_printed"])
        + ".</p>",
        _p("The paper's own references (its sec. 7, as printed):"),
        "<ol>" + "".join(f"<li>{_esc(r)}</li>" for r in PAPER_REFERENCES) + "</ol>",
    ]


def _png_data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode()


def _paper_table(rows: list[dict[str, Any]]) -> str:
    head = ["where", "quantity", "paper", "fsms", "difference (fsms - paper)",
            "relative difference (fsms - paper) / paper", "fsms source", "note"]
    out = []
    for r in rows:
        cls = "" if r["status"] == "computed" else " class='pending'"
        fsms_v = (_fmt(r["fsms"]) + (f" {r['unit']}" if r["unit"] != "-" else "")
                  if r["fsms"] is not None else r["status"])
        also = "; ".join(f"{a['label']}: {_fmt(a['value'])}" for a in r["also"])
        cells = [r["where"], r["quantity"], r["printed"], fsms_v, _fmt(r["difference"], 4),
                 "—" if r["relative"] is None else f"{100 * r['relative']:+.2f} %",
                 r["fsms_source"] + (f" (also {also})" if also else ""), r["note"]]
        out.append(f"<tr{cls}>" + "".join(f"<td>{_esc(c)}</td>" for c in cells) + "</tr>")
    h = "".join(f"<th>{_esc(c)}</th>" for c in head)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{''.join(out)}</tbody></table>"


def _html(sections: list[Section], rows: list[dict[str, Any]], summary: dict[str, Any]) -> str:
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>fsms: reproduction of the reference paper</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Reproduction of <i>Dynamic modelling and experimental identification of "
        "micro/macro hybrid manipulator system</i> [1]</h1>",
        f"<p class='note'>fsms {_esc(__version__)}; generated in "
        f"{summary['timing_s']['total']:.1f} s. Every number below is computed by fsms in "
        "this run; numbers of sections not yet in fsms are marked <i>not yet computed</i>."
        "</p>",
        "<h2>Contents</h2><ul>",
        *[f"<li><a href='#{s.key}'>{_esc(s.title)}</a></li>" for s in sections],
        "<li><a href='#paper-vs-fsms'>Paper vs fsms: every number the paper states</a></li>",
        "<li><a href='#references'>References</a></li>",
    ]
    if summary["sections"]["pending"]:
        parts.append("<li><a href='#pending'>Not yet in this report</a></li>")
    parts.append("</ul>")
    for s in sections:
        parts.append(f"<h2 id='{s.key}'>{_esc(s.title)}</h2>")
        parts += s.body
        for caption, path in s.figures.items():
            parts.append(f"<figure><img alt='{_esc(caption)}' src='{_png_data_uri(path)}'>"
                         f"<figcaption>{_esc(caption)} ({_esc(Path(path).name)})</figcaption>"
                         "</figure>")
    n_done = sum(r["status"] == "computed" for r in rows)
    parts += [
        "<h2 id='paper-vs-fsms'>Paper vs fsms: every number the paper states</h2>",
        _p(f"{len(rows)} numbers from the text, eqs. 17-19, the figure captions and Table 1; "
           f"{n_done} computed by fsms in this run. Difference = fsms - paper."),
        _paper_table(rows),
    ]
    if summary["sections"]["pending"]:
        parts.append("<h2 id='pending'>Not yet in this report</h2><ul>")
        parts += [f"<li><b>{_esc(k)}</b>: {_esc(v)}</li>"
                  for k, v in summary["sections"]["pending"].items()]
        parts.append("</ul>")
    parts += _references()
    parts.append("</body></html>")
    return "\n".join(parts)


def paper_report(out_dir: str | Path, progress: Callable[[str, int, int], None] | None = None,
                 sections: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Run every section, write ``report.html``, the PNG figures and ``summary.json``.

    Parameters
    ----------
    out_dir : path
        Output directory (created if needed).
    progress : callable, optional
        Called as ``progress(section_title, done, total)`` before each section and once at
        the end with ``done == total``.
    sections : tuple of str, optional
        Run only these section keys (default: all of :data:`SECTIONS`).

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    chosen = [(k, fn) for k, fn in SECTIONS if sections is None or k in sections]
    if sections is not None:
        unknown = set(sections) - {k for k, _ in SECTIONS}
        if unknown:
            raise InputError(f"unknown report section(s): {', '.join(sorted(unknown))}; "
                             f"expected some of {', '.join(k for k, _ in SECTIONS)}")
    t_start = time.perf_counter()
    done: list[Section] = []
    total = len(chosen) + 1
    for i, (_, fn) in enumerate(chosen):
        if progress is not None:
            progress(fn.__doc__.splitlines()[0] if fn.__doc__ else fn.__name__, i, total)
        t0 = time.perf_counter()
        sec = fn(out)
        sec.seconds = time.perf_counter() - t0
        done.append(sec)
    if progress is not None:
        progress("writing report.html and summary.json", len(chosen), total)
    summary: dict[str, Any] = {}
    for sec in done:
        summary.update(sec.numbers)
    summary["sections_done"] = [s.key for s in done]
    summary["sections_not_run"] = [k for k, _ in SECTIONS if k not in summary["sections_done"]]
    summary["figure_structure"] = {k: v for s in done for k, v in s.structure.items()}
    summary["citation"] = {**PAPER_CITATION, "references": list(PAPER_REFERENCES)}
    summary["sections"] = {
        "done": {s.key: {"title": s.title, "figures": [p.name for p in s.figures.values()],
                         "seconds": round(s.seconds, 3)} for s in done},
        "pending": dict(PENDING),
    }
    summary["timing_s"] = {"total": time.perf_counter() - t_start}
    summary = jsonable(summary)
    rows = compare(summary)
    summary["paper_vs_fsms"] = rows
    (out / "report.html").write_text(_html(done, rows, summary), encoding="utf-8")
    summary["timing_s"]["total"] = time.perf_counter() - t_start
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2,
                                                 allow_nan=False) + "\n")
    if progress is not None:
        progress("done", total, total)
    return summary
