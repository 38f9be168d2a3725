"""Every number the reference paper states, and where fsms computes its counterpart.

:data:`PAPER_NUMBERS` lists each number printed in the paper's text, equations 17-19, the
figure captions and Table 1, with the key in the report's ``summary.json`` that holds the
number fsms computes for it.  :func:`compare` fills in the fsms value and the difference
from a summary; a number whose report section has not been computed yet is marked
``not yet computed`` with the section's name (never guessed).

``summary`` paths are dotted keys into ``summary.json``; ``[k]`` indexes a list and
``.key`` a mapping, e.g. ``frequencies_hz.unitau.Va->gauge[1]``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

__all__ = ["AUDIT", "PAPER_NUMBERS", "PaperNumber", "compare", "lookup"]


@dataclass(frozen=True)
class PaperNumber:
    """One number as printed in the paper, and the fsms value to compare it with.

    Attributes
    ----------
    key : str
        Stable identifier (used in ``summary.json``'s ``paper_vs_fsms`` rows).
    where : str
        Where the paper prints it (``"Table 1"``, ``"eq. 17"``, ``"sec. 5, Fig. 5"``).
    quantity : str
        What it is.
    printed : str
        The number exactly as printed (with the paper's unit).
    value : float
        Its value in the unit ``unit`` (SI, Hz for frequencies).
    unit : str
    summary : str or None
        Path in ``summary.json`` of the fsms counterpart (None: nothing to compute).
    section : str
        The report section that computes it.
    fsms_source : str
        What the fsms number is (which rig / formulation / experiment).
    note : str
        Why they differ, or how the number is used.
    also : tuple of (label, path)
        Further fsms numbers worth showing next to it.
    """

    key: str
    where: str
    quantity: str
    printed: str
    value: float
    unit: str
    summary: str | None
    section: str
    fsms_source: str
    note: str = ""
    also: tuple[tuple[str, str], ...] = field(default_factory=tuple)


_P = PaperNumber

PAPER_NUMBERS: tuple[PaperNumber, ...] = (
    # ------------------------------------------------------------------ Table 1
    _P("E", "Table 1", "aluminium Young's modulus E", "7.1e10 N/m", 7.1e10, "Pa",
       "inputs.table1.E", "equations", "rig input (presets table1, paper, unitau)",
       "used as printed; the unit is a misprint for N/m^2"),
    _P("I", "Table 1", "flexible link moment of inertia I", "2.97e-10 m^4", 2.97e-10, "m^4",
       "inputs.I_from_section", "equations", "h_b e_b^3 / 12 from Table 1's section",
       "the second moment of area for bending across the 5.2 mm thickness; fsms uses the "
       "printed value"),
    _P("Fi", "Table 1", "flexible link shape function Fi = psi(L_f)", "3.57 m", 3.57, "-",
       "coefficients.paper.psi_tip", "equations", "eq. 3 with i = 1 at x = L_f",
       "eq. 3 gives psi_1(L_f) = 2 + pi^2/2 = 6.935; 3.57 is what eqs. 17-18 use (with "
       "m_r = 0.5 kg). psi is dimensionless when q_f is in metres",
       also=(("paper-eq17 preset", "coefficients.paper-eq17.psi_tip"),)),
    _P("m_r", "Table 1", "rigid link mass m_r", "0.45 Kg", 0.45, "kg",
       "inputs.table1.m_r", "equations", "rig input",
       "eq. 17's M_rr = 0.01125 needs m_r = 0.5 kg"),
    _P("L_r", "Table 1", "rigid link length L_r", "0.30 m", 0.30, "m",
       "inputs.table1.L_r", "equations", "rig input"),
    _P("L_f", "Table 1", "flexible link length L_f", "0.81 m", 0.81, "m",
       "inputs.table1.L_f", "equations", "rig input"),
    _P("rho", "Table 1", "flexible link density per unit length rho", "0.26/0.81 Kg/m",
       0.26 / 0.81, "kg/m", "inputs.table1.rho", "equations", "rig input",
       "solid aluminium of Table 1's section would be 0.357 kg/m"),
    _P("e_b", "Table 1", "flexible link thickness e_b", "5.20 mm", 5.20e-3, "m",
       "inputs.table1.e_b", "equations", "rig input (strain lever arm e_b/2, eq. 12)"),
    _P("h_b", "Table 1", "flexible link width h_b", "25.4 mm", 25.4e-3, "m",
       "inputs.table1.h_b", "equations", "rig input"),
    # ------------------------------------------------------------------ eqs. 17-19
    _P("eq17_M_rr", "eq. 17", "M_rr = m_r L_r^2 / 4 (eq. 9a)", "0.01125", 0.01125, "kg m^2",
       "coefficients.paper.M_rr", "equations", "Table 1 in eq. 9a (preset paper)",
       "0.01125 = 0.5 * 0.3^2 / 4: m_r = 0.5 kg instead of Table 1's 0.45 kg",
       also=(("paper-eq17", "coefficients.paper-eq17.M_rr"),)),
    _P("eq17_M_rf", "eq. 17", "M_rf amplitude m_r psi(L_f) L_r / 2 (eq. 9c)", "0.26775",
       0.26775, "kg m", "coefficients.paper.M_rf", "equations",
       "Table 1 and eq. 3 in eq. 9c (preset paper)",
       "0.26775 = 0.5 * 3.57 * 0.15: m_r = 0.5 kg and psi(L_f) = 3.57; eq. 17 also prints "
       "its sign opposite to eq. 18's (audit item 1)",
       also=(("paper-eq17", "coefficients.paper-eq17.M_rf"),)),
    _P("eq18_M_ff", "eq. 18", "M_ff = rho int psi^2 + m_r psi(L_f)^2 (eq. 9b)", "6.4138",
       6.4138, "kg", "coefficients.paper.M_ff", "equations",
       "Table 1 and eq. 3 in eq. 9b (preset paper)",
       "with psi(L_f) = 3.57 and m_r = 0.5 the printed value leaves 0.041 kg for the beam "
       "integral; eq. 3 gives 3.03 kg",
       also=(("paper-eq17", "coefficients.paper-eq17.M_ff"),)),
    _P("eq18_K_ff", "eq. 18", "K_ff = EI int psi''^2 (eq. 9e)", "1192.85", 1192.85, "N/m",
       "coefficients.paper.K_ff", "equations", "Table 1 and eq. 3 in eq. 9e (preset paper)",
       "eq. 3 gives 1.5 pi^4 EI / L_f^3; no single rescaling of psi reproduces both printed "
       "M_ff and K_ff",
       also=(("paper-eq17", "coefficients.paper-eq17.K_ff"),)),
    _P("eq18_N_fr", "eq. 18", "N_fr coefficient m_r psi(L_f) L_r / 2 (eq. 9d)", "0.26775",
       0.26775, "kg m", "coefficients.paper.M_rf", "equations",
       "Table 1 and eq. 3 (preset paper)", "the same coefficient as M_rf (eq. 9d)"),
    _P("eq19_N_fr", "eq. 19", "N_fr coefficient in the control law", "0.26775", 0.26775,
       "kg m", "coefficients.paper.M_rf", "equations", "Table 1 and eq. 3 (preset paper)",
       "the same coefficient as M_rf"),
    # ------------------------------------------------------------------ sec. 5-6
    _P("f_pot_26", "sec. 5, Fig. 5", "resonance in the potentiometer FRF (joint angle / Va)",
       "26 Hz", 26.0, "Hz", "frequencies_hz.unitau.Va->pot[1]", "transfer",
       "unitau rig, model Va -> pot, second mode",
       "the paper's rig values for the servo and the link's centre of mass are not "
       "printed; unitau assumes them",
       also=(("paper-eq17, joint free", "frequencies_hz.paper-eq17.free[0]"),)),
    _P("f_acc_26", "sec. 5, Fig. 6", "resonance in the accelerometer FRF", "26 Hz", 26.0,
       "Hz", "frequencies_hz.unitau.Va->acc[1]", "transfer",
       "unitau rig, model Va -> acc, second mode",
       also=(("identified", "identification.matched.acc[1].f_hz"),)),
    _P("f_gauge_26", "sec. 5, Fig. 7", "resonance in the strain-gauge FRF", "26 Hz", 26.0,
       "Hz", "frequencies_hz.unitau.Va->gauge[1]", "transfer",
       "unitau rig, model Va -> gauge, second mode",
       also=(("identified", "identification.matched.gauge[1].f_hz"),)),
    _P("f_gauge_2", "sec. 5, Fig. 7", "lower mode in the strain-gauge FRF", "2 Hz", 2.0,
       "Hz", "frequencies_hz.unitau.Va->gauge[0]", "transfer",
       "unitau rig, model Va -> gauge, first mode",
       also=(("identified", "identification.matched.gauge[0].f_hz"),
             ("paper-eq17, joint locked", "frequencies_hz.paper-eq17.locked[0]"))),
    _P("f_clamped_free", "sec. 5", "the 2 Hz mode 'coincides with the clamped-free mode' of "
       "the beam (arm as tip body)", "2 Hz", 2.0, "Hz", "frequencies_hz.table1.locked[0]",
       "transfer", "table1, exact kinematics, joint locked, converged",
       "the bare beam's clamped-free mode is 6.9 Hz: the arm's inertia brings it to 2 Hz",
       also=(("exact continuum solution", "convergence.exact_hz.locked[0]"),)),
    _P("f_identified_201", "sec. 6", "dominant identified mode", "2.01 Hz", 2.01, "Hz",
       "identification.matched.gauge[0].f_hz", "identification",
       "random-noise identification on the virtual unitau rig, strain gauge",
       also=(("unitau model", "frequencies_hz.unitau.Va->gauge[0]"),)),
    _P("zeta_open", "sec. 5, Fig. 8", "damping ratio of the open-loop impulse decay",
       "xi = 0.018", 0.018, "-", "zeta_open", "decay",
       "impulse decay of the virtual unitau rig, controller off",
       also=(("unitau model, Va -> gauge mode 1", "damping.unitau.Va->gauge[0]"),)),
    _P("zeta_closed", "sec. 5, Fig. 9", "damping ratio with the active control",
       "xi = 0.038", 0.038, "-", "zeta_closed_mismatched", "closed-loop decays",
       "controlled impulse decay, control law designed on a mismatched model",
       also=(("matched design", "zeta_closed_matched"),)),
    _P("t_fig8", "Fig. 8 caption", "record length of the open-loop decay", "32.29 sec",
       32.29, "s", "decay.duration_s", "decay", "length of the simulated record"),
    _P("t_fig9", "Fig. 9 caption", "record length of the controlled decay", "32.29 sec",
       32.29, "s", "decay_closed.figure_run.duration_s", "closed-loop decays",
       "length of the simulated record of Fig. 9 (its damping ratios are the 8 s runs' of "
       "fsms control)"),
    # ------------------------------------------------------------------ structure
    _P("macro_dof", "sec. 1", "degrees of freedom of the cylindrical macro manipulator",
       "three", 3, "-", "structure.macro_dof", "equations",
       "macro coordinates in fsms.simulate.BaseMotion (slew, radial)",
       "z moves the beam vertically, out of its bending plane: fsms leaves it out"),
    _P("micro_dof", "sec. 1", "joints of the polar micro manipulator on the rig", "two", 2,
       "-", "structure.micro_links_two_link", "equations", "preset two-link",
       "fsms models 1-3 links; the paper models one (next row)"),
    _P("micro_dof_model", "sec. 2", "joints of the micro manipulator in the paper's model",
       "one", 1, "-", "structure.paper_links", "equations", "preset paper"),
    _P("n_modes", "sec. 2, eq. 8", "assumed modes in the paper's model", "one", 1, "-",
       "structure.paper_modes", "equations", "preset paper",
       "one eq. 3 function is 2.3 % off the exact locked mode of the Table 1 rig; see the "
       "convergence section"),
)

#: The discrepancies between the printed paper and its physics, as resolved by fsms
#: (the same list as ``docs/paper.md``, kept here so the installed package can print it).
AUDIT: tuple[tuple[str, str], ...] = (
    ("Eq. 17 sign",
     "Eq. 17 prints -0.26775 cos(q_r) q_f'' while eq. 18 moves -M_fr q_r'' to the right side "
     "(+M_fr on the left). A kinetic energy gives a symmetric mass matrix: fsms uses +M_fr "
     "cos q_r in both rows."),
    ("Eq. 9e label",
     "Eq. 9e is labelled K_rr with an integral to L_r; it is the beam stiffness "
     "K_ff = int_0^L_f EI psi''^2 dx."),
    ("Eq. 12 at x = L_f is zero",
     "Every eq. 3 function has psi''(L_f) = 0, so a gauge at the tip measures nothing; fsms "
     "evaluates eq. 12 at beam.gauge_position (0.05 m from the clamp), for N modes: "
     "eps = (e_b/2) sum psi_i''(x_g) q_fi."),
    ("Eq. 7 generalized force",
     "A joint torque u acts on the link and -u on the beam tip: Q_f = -u psi'(L_f) if q_r is "
     "absolute, 0 if relative (reaction through the kinematics). The printed +u psi'(L_f) "
     "is neither; formulation 'paper' keeps it, 'full' uses relative angles and B = [1, 0]^T."),
    ("Eq. 2 kinematics",
     "Eq. 2 omits the tip rotation (no psi'(L_f) q_f' in the link's velocity) and the link's "
     "rotary inertia; 'full' includes both (locked mode 2.44 Hz -> 1.92 Hz for Table 1)."),
    ("Units in Table 1",
     "'Fi = 3.57 m': psi is dimensionless with q_f in metres. 'I = 2.97e-10 m^4' is the "
     "second moment of area (25.4 * 5.2^3 / 12 mm^4 = 2.976e-10 m^4). E's unit N/m is N/m^2. "
     "rho = 0.26/0.81 kg/m is used as printed."),
    ("Eqs. 17-18 vs Table 1",
     "No consistent set of Table 1 values and one scaling of eq. 3 reproduces eqs. 17-18 "
     "(M_rr needs m_r = 0.5 kg, M_rf needs psi(L_f) = 3.57, and then M_ff and K_ff imply "
     "different scalings of psi). fsms keeps both: preset paper-eq17 (as printed) and paper "
     "(Table 1 in eqs. 8-9)."),
    ("Eq. 3's convergence",
     "Eq. 3 functions (and the clamped-free eigenfunctions) have zero tip curvature; with a "
     "tip body of rotary inertia they converge like 1/N. fsms's default polynomial basis "
     "converges spectrally (convergence section)."),
    ("Eqs. 11, 15, 16, 20 garbled",
     "Re-derived: the servo transfer functions (eqs. 13-14) from the linearized eq. 8 with "
     "the servo; the control law as coupling-momentum damping, eq. 19 as its acceleration "
     "form (fsms.control.laws)."),
)

_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def lookup(summary: dict[str, Any], path: str | None) -> Any:
    """The value at dotted ``path`` in ``summary`` (``[k]`` indexes lists), or None if any
    part is missing.  Keys may contain ``-`` and ``>`` (``Va->pot``)."""
    if path is None:
        return None
    cur: Any = summary
    for name, index in _TOKEN.findall(path):
        if name:
            if not isinstance(cur, dict) or name not in cur:
                return None
            cur = cur[name]
        else:
            k = int(index)
            if not isinstance(cur, (list, tuple)) or k >= len(cur):
                return None
            cur = cur[k]
    return cur


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def compare(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per paper number: printed value, fsms value, difference, status.

    ``status`` is ``computed``, or ``not yet computed (section S)`` when the section that
    computes it is not in ``summary`` (no value is made up).  ``difference`` is fsms minus
    paper in ``unit``; ``relative`` divides it by the paper's value.
    """
    done = set(summary.get("sections_done", ()))
    not_run = set(summary.get("sections_not_run", ()))
    rows = []
    for pn in PAPER_NUMBERS:
        v = _number(lookup(summary, pn.summary))
        row: dict[str, Any] = {
            "key": pn.key, "where": pn.where, "quantity": pn.quantity, "printed": pn.printed,
            "paper": pn.value, "unit": pn.unit, "fsms": v, "fsms_source": pn.fsms_source,
            "summary_key": pn.summary, "section": pn.section, "note": pn.note,
        }
        if v is None:
            row.update(difference=None, relative=None,
                       status=("not computed" if pn.section in done else
                               f"not run (section {pn.section}, --sections)"
                               if pn.section in not_run else
                               f"not yet computed (section {pn.section})"))
        else:
            d = v - pn.value
            row.update(difference=d, relative=d / pn.value if pn.value else None,
                       status="computed")
        also = []
        for label, path in pn.also:
            a = _number(lookup(summary, path))
            if a is not None:
                also.append({"label": label, "value": a, "summary_key": path})
        row["also"] = also
        rows.append(row)
    return rows
