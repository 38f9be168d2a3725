"""Base motion against a geometrically exact beam: fsms's geometric stiffening (issue 21).

The reference is tests/reference/ancf_beam.py (planar ANCF cable elements, exact axial
strain and curvature, the link a rigid body on the tip, hub angle and radius prescribed),
checked in tests/test_stiffening.py against published rotating-cantilever results.  Rig
``table1``, joint locked, undamped.  Writes docs/bench-stiffening.md.

Metrics (tip deflection w = transverse position of the beam's end in the slewing frame):
- history: RMS(w_fsms - w_ref) / RMS(w_ref) over the slew and 2 s after;
- residual: largest |w| after the slew, fsms / reference - 1;
- spin: first frequency in the turning frame about the steady state, fsms / ref - 1.

    python benchmarks/bench_stiffening.py [--quick] [--out docs/bench-stiffening.md]
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from reference.ancf_beam import AncfBeam, Base, TipLink, quintic  # noqa: E402
from reference.inextensible_beam import from_params as reduced_beam  # noqa: E402

from fsms import build_model, load_params  # noqa: E402
from fsms.linear import modes, steady_state  # noqa: E402
from fsms.params import params_from_dict, to_dict  # noqa: E402
from fsms.simulate import BaseMotion, rest_to_rest, simulate  # noqa: E402

CONVERGED = (16, 5e-4)  # reference elements, step (checked in the convergence table)
FAST = (8, 1e-3)
SETTLE = 2.0


STIFF_FACTOR = 3.0  # the stiff rig: table1's beam STIFF_FACTOR times thicker


def rig(radius: float = 0.0, stiffening: bool = True, thicker: float = 1.0):
    """table1 (hub radius ``radius``); ``thicker`` > 1: its beam that many times thicker
    (mass x thicker, I x thicker^3), the stiff rig of acceptance 3's 0.3 s slew."""
    data = to_dict(load_params("table1"))
    data["macro"]["radius"] = radius
    data["model"]["stiffening"] = stiffening
    if thicker != 1.0:
        b = data["beam"]
        b["thickness"] *= thicker
        b["I"] *= thicker**3
        b["mass_per_length"] *= thicker
        data["name"] = f"table1, beam {thicker:g}x thicker"
    return params_from_dict(data, source="table1")


def reference(params, n_el: int, angle: float = 0.0) -> AncfBeam:
    b, lk = params.beam, params.links[0]
    return AncfBeam(b.length, b.EI, b.E * b.width * b.thickness, b.mass_per_length, n_el,
                    TipLink(lk.mass, lk.com, lk.inertia, angle))


def spin_profile(rate: float, ramp: float):
    """Constant angular acceleration from rest to ``rate`` over ``ramp`` s, then the rate."""
    def f(t):
        if t <= ramp:
            return 0.5 * rate / ramp * t * t, rate / ramp * t, rate / ramp
        return 0.5 * rate * ramp + rate * (t - ramp), rate, 0.0
    return f


def _move(slew, radial):
    """Duration of the motion; slew = ('quintic', deg, T) | ('spin', rate, T) | None,
    radial = (distance m, T) | None."""
    return max(slew[2] if slew else 0.0, radial[1] if radial else 0.0)


def ref_run(params, angle, slew, radial=None, setting=CONVERGED):
    n_el, h = setting
    dur = _move(slew, radial) + SETTLE
    prof = None
    if slew and slew[0] == "quintic":
        prof = quintic(math.radians(slew[1]), slew[2])
    elif slew:
        prof = spin_profile(slew[1], slew[2])
    rprof = quintic(*radial) if radial else None
    r0 = params.macro.radius

    def base(t):
        _, w, a = prof(t) if prof else (0.0, 0.0, 0.0)
        r, rd, rdd = rprof(t) if rprof else (0.0, 0.0, 0.0)
        return Base(r=r0 + r, rd=rd, rdd=rdd, thd=w, thdd=a)

    out = reference(params, n_el, angle).simulate(dur, h, base)
    step = int(round(1e-3 / h))
    return out["t"][::step], out["y_tip"][::step]


def fsms_run(params, angle, slew, radial=None):
    from fsms.simulate import spin_up

    m = build_model(params)
    dur = _move(slew, radial) + SETTLE
    sl = None
    if slew and slew[0] == "quintic":
        sl = rest_to_rest(math.radians(slew[1]), slew[2])
    elif slew:
        sl = spin_up(slew[1], slew[2], dur + 1.0)
    base = BaseMotion(slew=sl, radial=rest_to_rest(*radial) if radial else None)
    res = simulate(m, dur, q0=[angle], joints="locked", base=base, rtol=1e-10, dt=1e-3)
    return res.t, res.outputs["tip_displacement"], res.outputs["tip_slope"]


def metrics(t, y, yr, t_end_motion):
    n = min(y.size, yr.size)
    y, yr, t = y[:n], yr[:n], t[:n]
    hist = math.sqrt(np.mean((y - yr) ** 2) / np.mean(yr**2))
    after = t >= t_end_motion
    resid = np.max(np.abs(y[after])) / np.max(np.abs(yr[after])) - 1
    return hist, resid, float(np.max(np.abs(yr[after])))


def pct(x: float) -> str:
    return f"{100 * x:+.2f} %"


def convergence_section(quick: bool) -> list[str]:
    p = rig()
    settings = [(8, 1e-3), (8, 5e-4), (16, 5e-4)] + ([] if quick else [(32, 2.5e-4)])
    runs = {s: ref_run(p, 0.0, ("quintic", 90, 1.0), setting=s) for s in settings}
    best = runs[settings[-1]]
    lines = ["## Reference convergence", "",
             f"90° quintic slew in 1 s; each setting against the finest ({settings[-1][0]} "
             f"elements, step {settings[-1][1]:g} s). Spin: first frequency at 15 rad/s, joint "
             "at π/2.", "",
             "| elements | step [s] | history | residual | spin 15 rad/s, π/2 [Hz] |",
             "|---|---|---|---|---|"]
    for s in settings:
        t, y = runs[s]
        h, r, _ = metrics(t, y, best[1], 1.0)
        f = reference(p, s[0], math.pi / 2).first_frequency(Base(thd=15.0)) / (2 * math.pi)
        lines.append(f"| {s[0]} | {s[1]:g} | {100 * h:.4f} % | {pct(r)} | {f:.6f} |")
    return lines + [""]


def slew_section(quick: bool) -> list[str]:
    lines = ["## Acceptance 1: 90° quintic slews, joint at 0", "",
             f"Reference: {CONVERGED[0]} elements, step {CONVERGED[1]:g} s. fsms: 4 modes "
             "polynomial, adaptive DOP853, rtol 1e-10.", "",
             "| slew time [s] | reference residual [mm] | fsms history | fsms residual | "
             "without stiffening: history | residual |", "|---|---|---|---|---|---|"]
    for T in (1.0, 2.0, 3.0):
        t, yr = ref_run(rig(), 0.0, ("quintic", 90, T))
        row = [f"{T:g}"]
        for st in (True, False):
            tf, y, _ = fsms_run(rig(stiffening=st), 0.0, ("quintic", 90, T))
            h, r, ra = metrics(tf, y, yr, T)
            if st:
                row.append(f"{1e3 * ra:.2f}")
            row += [f"{100 * h:.3f} %", pct(r)]
        lines.append("| " + " | ".join(row) + " |")
    return lines + [""]


def spin_section() -> list[str]:
    lines = ["## Acceptance 2: constant spin", "",
             f"Turning-frame first frequency about the steady state (reference: "
             f"{CONVERGED[0]} elements). *slope*: steady tip slope w'(L) of fsms (the link's "
             "centrifugal load bends the beam when the joint is at π/2). *reduced*: "
             "`tests/reference/inextensible_beam.py`, an independent numeric model in fsms's "
             "admissible functions (energies by quadrature, linearised numerically), against "
             "the reference: *exact* with the inextensible beam's exact kinematics; "
             "*all orders in the link* with the shortening −½∫w′² kept to every order in the "
             "link's kinematics and to first order in the beam's own energy, tip angle w′(L) "
             "and curvature w″ (fsms keeps the link's terms to second order in the equations "
             "and adds the beam's third-order Coriolis/tangential terms).", "",
             "| joint | Ω [rad/s] | reference [Hz] | fsms [Hz] | error | without "
             "stiffening | slope [rad] | reduced: exact | all orders in the link |",
             "|---|---|---|---|---|---|---|---|---|"]
    p = rig()
    m, moff = build_model(p), build_model(rig(stiffening=False))
    for angle, name in ((0.0, "0"), (math.pi / 2, "π/2")):
        ref = reference(p, CONVERGED[0], angle)
        reduced = [reduced_beam(p, joint=angle, **kw)
                   for kw in (dict(order="exact"), dict(order="second", beam_first_order=True))]
        for W in (0.0, 2.0, 5.0, 10.0, 15.0):
            fr = ref.first_frequency(Base(thd=W)) / (2 * math.pi)
            md = modes(m, [angle], "locked", spin=W)
            f = md.frequencies_hz[0]
            q, _ = steady_state(m, [angle], W)
            slope = m.outputs(q, np.zeros(m.n))["tip_slope"]
            try:
                moff_md = modes(moff, [angle], "locked", spin=W)
                unstable = np.min(moff_md.damping_ratios) < -1e-9
                off = "unstable" if unstable else pct(moff_md.frequencies_hz[0] / fr - 1)
            except ValueError:
                off = "no steady state"
            red = " | ".join(f"{100 * (x.first_frequency(W) / (2 * math.pi) / fr - 1):+.3f} %"
                             for x in reduced)
            lines.append(f"| {name} | {W:g} | {fr:.6f} | {f:.6f} | {100 * (f / fr - 1):+.3f} % "
                         f"| {off} | {slope:+.4f} | {red} |")
    # the divergence of the model without stiffening, and stability with it, joint at 0
    lo, hi = 10.0, 20.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if np.min(modes(moff, [0.0], "locked", spin=mid).damping_ratios) < -1e-9:
            hi = mid
        else:
            lo = mid
    stable = all(np.min(modes(m, [a], "locked", spin=W).damping_ratios) > -1e-9
                 for a in (0.0, math.pi / 2) for W in np.linspace(0.5, 30.0, 60))
    lines += ["", f"Without stiffening the steady state at joint 0 diverges at Ω = {lo:.2f} "
              f"rad/s. With it, fsms is stable at every Ω in 0.5..30 rad/s for joint 0 and π/2: "
              f"{'yes' if stable else 'NO'} (the reference is stable throughout).", ""]
    return lines


ENVELOPE = [  # (joint angle, slew, radial, hub radius)
    (0.0, ("quintic", 45, 0.5), None, 0.0),
    (0.0, ("quintic", 90, 0.5), None, 0.0),
    (0.0, ("quintic", 90, 0.75), None, 0.0),
    (0.0, ("quintic", 90, 1.0), None, 0.0),
    (0.0, ("quintic", 180, 1.5), None, 0.0),
    (0.0, ("quintic", 180, 2.0), None, 0.0),
    (0.0, ("quintic", 360, 3.0), None, 0.0),
    (0.0, ("quintic", 90, 6.0), None, 0.0),
    (0.0, ("spin", 10.0, 2.0), None, 0.0),
    (0.0, ("quintic", 90, 1.5), (0.3, 1.0), 0.5),
    (math.pi / 2, ("quintic", 45, 1.0), None, 0.0),
    (math.pi / 2, ("quintic", 90, 1.0), None, 0.0),
    (math.pi / 2, ("quintic", 90, 2.0), None, 0.0),
    (math.pi / 2, ("quintic", 180, 2.0), None, 0.0),
    (math.pi / 2, ("quintic", 90, 3.0), None, 0.0),
    (math.pi / 2, ("spin", 2.0, 1.0), None, 0.0),
    (math.pi / 2, ("spin", 5.0, 1.0), None, 0.0),
    (math.pi / 2, None, (0.3, 0.3), 0.5),
    (math.pi / 2, None, (0.3, 1.0), 0.5),
]


def _describe(slew, radial, r0) -> tuple[str, float, float]:
    parts, rate, acc = [], 0.0, 0.0
    if r0:
        parts.append(f"r0 = {r0:g} m")
    if slew and slew[0] == "quintic":
        th = math.radians(slew[1])
        parts.append(f"{slew[1]}° in {slew[2]:g} s")
        rate, acc = 1.875 * th / slew[2], 5.7735 * th / slew[2] ** 2
    elif slew:
        parts.append(f"spin-up to {slew[1]:g} rad/s in {slew[2]:g} s")
        rate, acc = slew[1], slew[1] / slew[2]
    if radial:
        parts.append(f"{radial[0]:g} m radial in {radial[1]:g} s "
                     f"(peak r̈ {5.7735 * radial[0] / radial[1] ** 2:.1f} m/s²)")
    return ", ".join(parts), rate, acc


def envelope_section(quick: bool) -> list[str]:
    lines = ["## Validity envelope", "",
             f"Reference: {FAST[0]} elements, step {FAST[1]:g} s (within 0.02 % of the "
             "converged one, table above). Peak rate and acceleration of a quintic: "
             "1.875 θ/T and 5.77 θ/T². *peak |w|/L*, *peak |w'(L)|*: fsms.", "",
             "| joint | move | peak θ̇ [rad/s] | peak θ̈ [rad/s²] | peak |w|/L | "
             "peak |w'(L)| [rad] | ref. residual [mm] | history | residual | "
             "without: history | residual |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for angle, slew, radial, r0 in (ENVELOPE[:3] if quick else ENVELOPE):
        text, rate, acc = _describe(slew, radial, r0)
        t, yr = ref_run(rig(radius=r0), angle, slew, radial, setting=FAST)
        row = ["0" if angle == 0 else "π/2", text, f"{rate:.2f}", f"{acc:.1f}"]
        for st in (True, False):
            tf, y, slope = fsms_run(rig(radius=r0, stiffening=st), angle, slew, radial)
            h, r, ra = metrics(tf, y, yr, _move(slew, radial))
            if st:
                row += [f"{np.max(np.abs(y)) / rig().beam.length:.3f}",
                        f"{np.max(np.abs(slope)):.3f}", f"{1e3 * ra:.2f}"]
            row += [f"{100 * h:.2f} %", pct(r)]
        lines.append("| " + " | ".join(row) + " |")
    return lines + ["", "The residual's relative error means little where the reference's "
                    "residual is a fraction of a millimetre (a slew time near a zero of the "
                    "quintic's spectrum, e.g. 180° in 1.5 s); the history is the measure "
                    "there.", ""]


STIFF_SETTING = (8, 1.25e-4)  # the stiff rig's first mode is 9.3 Hz: a 4x finer step


def _refusal(params, angle, slew) -> str:
    """What `fsms move` says about this slew: "runs" or its refusal (the envelope check of
    fsms.simulate.scenarios, on fsms's own simulation)."""
    from fsms.errors import InputError
    from fsms.simulate.scenarios import check_move_envelope

    m = build_model(params)
    base = BaseMotion(slew=rest_to_rest(math.radians(slew[1]), slew[2]))
    res = simulate(m, slew[2] + SETTLE, q0=[angle], joints="locked", base=base, dt=1e-3,
                   rtol=1e-8)
    try:
        check_move_envelope(m, base, slew[2], [angle], res)
    except InputError:
        return "refuses"
    return "runs"


def acceptance3_section(quick: bool) -> list[str]:
    """Issue 20, acceptance 3: 90 deg slews in 1 s and 0.3 s, spin frequencies at 0.5 and
    1 times the first frequency at rest; errors with and without the stiffening term."""
    lines = ["## Issue 20, acceptance 3: slews in 1 s and 0.3 s, spin at 0.5 ω₁ and ω₁", "",
             "90° quintic slews, joint locked, undamped; *history* and *residual* as above, "
             "fsms with / without the stiffening term. On `table1` (and `unitau`, the same "
             "beam at 2.08 Hz) 90° in 0.3 s is a large-deflection move (peak |w'(L)| above "
             "1 rad; 90° in 0.5 s is already 64 % off, table below): `fsms move` refuses it. "
             f"The 0.3 s slew is checked on a stiff rig: `table1` with its beam "
             f"{STIFF_FACTOR:g}x thicker (first locked mode 9.32 Hz at joint 0, 10.94 Hz at "
             f"π/2). Reference: table1 {CONVERGED[0]} elements, step {CONVERGED[1]:g} s; stiff "
             f"rig {STIFF_SETTING[0]} elements, step {STIFF_SETTING[1]:g} s (its convergence: "
             "the *ref. step x2* column, the same against a twice coarser step). *fsms move*: "
             "whether the command runs the slew or refuses it (the validity envelope of "
             "`fsms.simulate.scenarios`, judged on fsms's simulation).", "",
             "| rig | joint | move | peak |w'(L)| [rad] | ref. residual [mm] | history | "
             "residual | without: history | residual | ref. step x2: history | fsms move |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    cases = [(1.0, 0.0, 1.0), (1.0, math.pi / 2, 1.0), (1.0, 0.0, 0.3),
             (STIFF_FACTOR, 0.0, 0.3), (STIFF_FACTOR, math.pi / 2, 0.3)]
    for thick, angle, T in (cases[:1] + cases[3:4] if quick else cases):
        slew = ("quintic", 90, T)
        stiff = thick != 1.0
        setting = STIFF_SETTING if stiff else CONVERGED
        p = rig(thicker=thick)
        row = [p.name if stiff else "table1", "0" if angle == 0 else "π/2", f"90° in {T:g} s"]
        try:
            t, yr = ref_run(p, angle, slew, setting=setting)
        except RuntimeError as exc:  # the reference itself fails in a large deflection
            t, yr = None, str(exc)
        for st in (True, False):
            tf, y, slope = fsms_run(rig(stiffening=st, thicker=thick), angle, slew)
            if st:
                row.append(f"{np.max(np.abs(slope)):.3f}")
            if t is None:
                row += (["-"] if st else []) + ["-", "-"]
                continue
            h, r, ra = metrics(tf, y, yr, T)
            if st:
                row.append(f"{1e3 * ra:.2f}")
            row += [f"{100 * h:.2f} %", pct(r)]
        if t is not None and stiff:
            t2, y2 = ref_run(p, angle, slew, setting=(setting[0], 2 * setting[1]))
            row.append(f"{100 * metrics(t2, y2, yr, T)[0]:.2f} %")
        else:
            row.append("")
        row.append(_refusal(p, angle, slew))
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "Turning-frame first frequency about the steady spin Ω, ω₁ the first locked "
              "frequency at rest at that joint angle (reference: "
              f"{CONVERGED[0]} elements). *slope*: fsms's steady tip slope.", "",
              "| rig | joint | ω₁ [rad/s] | Ω/ω₁ | reference [Hz] | fsms [Hz] | error | "
              "without stiffening | slope [rad] |", "|---|---|---|---|---|---|---|---|---|"]
    for thick in (1.0, STIFF_FACTOR):
        p = rig(thicker=thick)
        m, moff = build_model(p), build_model(rig(stiffening=False, thicker=thick))
        for angle in (0.0, math.pi / 2):
            w1 = modes(m, [angle], "locked").omega[0]
            ref = reference(p, CONVERGED[0], angle)
            for ratio in (0.5, 1.0):
                W = ratio * w1
                fr = ref.first_frequency(Base(thd=W)) / (2 * math.pi)
                f = modes(m, [angle], "locked", spin=W).frequencies_hz[0]
                q, _ = steady_state(m, [angle], W)
                slope = m.outputs(q, np.zeros(m.n))["tip_slope"]
                try:
                    md = modes(moff, [angle], "locked", spin=W)
                    off = ("unstable" if np.min(md.damping_ratios) < -1e-9
                           else pct(md.frequencies_hz[0] / fr - 1))
                except ValueError:
                    off = "no steady state"
                lines.append(f"| {'table1' if thick == 1 else p.name} | "
                             f"{'0' if angle == 0 else 'π/2'} | {w1:.3f} | {ratio:g} | "
                             f"{fr:.6f} | {f:.6f} | {100 * (f / fr - 1):+.3f} % | {off} | "
                             f"{slope:+.4f} |")
    return lines + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "bench-stiffening.md")
    ap.add_argument("--quick", action="store_true", help="fewer cases (smoke run)")
    ap.add_argument("--only-acceptance3", action="store_true",
                    help="rerun only the issue-20 acceptance-3 section of the output file")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.only_acceptance3:
        from _report import write_section

        lines = acceptance3_section(args.quick)
        lines += [f"Run time of this section {time.perf_counter() - t0:.0f} s "
                  f"({datetime.date.today().isoformat()})."]
        write_section(args.out, "acceptance-3", "\n".join(lines))
        print("\n".join(lines))
        return
    lines = ["# Base motion against a geometrically exact beam (geometric stiffening)", "",
             f"Generated by `python benchmarks/bench_stiffening.py` on "
             f"{datetime.date.today().isoformat()}. The reference is "
             "`tests/reference/ancf_beam.py` (planar ANCF cable elements: exact axial strain "
             "and curvature; the link a rigid body on the tip; hub angle and radius "
             "prescribed), checked in `tests/test_stiffening.py` against published "
             "rotating-cantilever results. Rig `table1`, joint locked, undamped.", "",
             "Metrics, on the tip deflection w (transverse position of the beam's end in the "
             "slewing frame): *history* = RMS(w_fsms − w_ref) / RMS(w_ref) over the move and "
             f"{SETTLE:g} s after; *residual* = largest |w| after the move, fsms / reference − 1.",
             ""]
    for section in (convergence_section, slew_section):
        lines += section(args.quick)
        print(f"{section.__name__} done, {time.perf_counter() - t0:.0f} s", flush=True)
    lines += spin_section()
    print(f"spin done, {time.perf_counter() - t0:.0f} s", flush=True)
    lines += envelope_section(args.quick)
    a3 = acceptance3_section(args.quick)
    lines += ["<!-- acceptance-3 -->", *a3, "<!-- /acceptance-3 -->", ""]
    lines += [f"Run time {time.perf_counter() - t0:.0f} s."]
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
