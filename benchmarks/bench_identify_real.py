"""Identification on real records: fsms vs the peers a user would pick, validated on held-out data.

    python benchmarks/bench_identify_real.py [--order 4] [--repeat 3]
        [--out docs/bench-identify-real.md]

Records: every real record fsms can ship — the DaISy 96-009 flexible robot arm
(``docs/data/daisy-96-009-robot-arm.csv``, 1024 samples, fs = 1).  Protocol per record:
fit the first half, validate on the second; every model is scored the same way by
:func:`fsms.identify.validate_model` (NRMSE fit of the simulated output with the initial
state estimated on the validation half; also from rest), so the numbers compare models,
not scoring conventions.

Methods (order ``--order`` poles, as many zeros; discrete time, dt = 1 / fs):

* fsms OE: ``fsms.identify.identify_file(FIT, ..., method='oe', discrete=True,
  validate=VAL)`` — what ``fsms identify FIT --method oe --discrete --validate VAL``
  runs (time-domain output error, starts from the frequency fit, ARX,
  Steiglitz-McBride, PO-MOESP).
* fsms auto: the CLI's default ``method='auto'`` and continuous time.
* fsms frequency: ``method='frequency'`` (FRF -> ``fit_tf``), the previous default.
* nfoursid N4SID: ``NFourSID(df, ['y'], ['u'], num_block_rows=i).subspace_identification()``
  then ``system_identification(rank=order)``; ``i`` in {5, 10, 20, 40} chosen by the
  in-sample simulation fit on the fit half.
* scipy OE: the plain output-error fit a user writes — ``B(q)/A(q)`` coefficients
  started from an ARX least-squares fit, ``scipy.optimize.least_squares`` on the
  simulation error from rest (``lfilter``).
* sdypy-EMA LSCF: on fsms's LPM FRF of the fit half (0.005-0.25 of fs; the half record
  is not periodic, so the plain DFT ratio carries the transient's leakage),
  ``Model(frf, freq, lower, upper, pol_order_high=2 order + 20,
  frf_form='receptance').get_poles('lscf')``; at the highest order the stable pole nearest
  each of the most prominent peaks of ``|H|``, then ``get_constants(lower_r=False)`` (modal
  constants and an upper residual): ``G(s) = sum_r A_r / (s - l_r) + conj + UR``,
  simulated with a first-order hold.

Timing: the median wall time of ``--repeat`` runs of each fit (validation excluded).
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.signal as sg
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

from fsms.identify import TFFit, identify_file, validate_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RECORDS = {"DaISy 96-009 robot arm": ROOT / "docs" / "data" / "daisy-96-009-robot-arm.csv"}


def peer_fit(num, den, dt, name) -> TFFit:
    """A peer's model as a TFFit (no uncertainty) so that fsms scores it like its own."""
    num, den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))
    return TFFit(num / den[0], den / den[0], dt, 0.0, np.roots(den), np.roots(num), (),
                 np.zeros(0), np.zeros(0), np.zeros((0, 0)), (), math.nan, np.zeros(0),
                 np.zeros(0), math.nan, True, name)


def _from_rest_fit(u, y, b, a):
    ym = sg.lfilter(b, a, u)
    return 100 * (1 - np.linalg.norm(y - ym) / np.linalg.norm(y - y.mean()))


def n4sid(u, y, order):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    best = None
    for i in (5, 10, 20, 40):
        if 2 * i * 2 >= u.size // 4:
            continue
        nf = NFourSID(pd.DataFrame({"u": u, "y": y}), output_columns=["y"],
                      input_columns=["u"], num_block_rows=i)
        nf.subspace_identification()
        ss, _ = nf.system_identification(rank=order)
        b, a = sg.ss2tf(ss.a, ss.b, ss.c, ss.d)
        b = np.ravel(b)
        fp = _from_rest_fit(u, y, b, a)
        if best is None or fp > best[0]:
            best = (fp, b, a, i)
    return peer_fit(best[1], best[2], 1.0, f"nfoursid N4SID (block rows {best[3]})")


def scipy_oe(u, y, order):
    """The user's OE: ARX start, least_squares on the simulation error from rest."""
    n, nb = order, order + 1
    k0 = n
    P = np.column_stack([-y[k0 - i: y.size - i] for i in range(1, n + 1)]
                        + [u[k0 - j: u.size - j] for j in range(nb)])
    th = np.linalg.lstsq(P, y[k0:], rcond=None)[0]

    def resid(th):
        a = np.concatenate([[1.0], th[:n]])
        b = th[n:]
        return sg.lfilter(b, a, u) - y

    sol = least_squares(resid, th, method="lm", max_nfev=20000)
    a = np.concatenate([[1.0], sol.x[:n]])
    b = sol.x[n:]
    return peer_fit(b, a, 1.0, "scipy OE")


def lscf(u, y, order):
    import sdypy.EMA as EMA

    from fsms.identify import Record, frf_from_record

    # the FRF: fsms's LPM estimate of the fit half (the best one available: the half
    # record is not periodic, so the plain DFT ratio Y/U carries the transient's leakage)
    frf = frf_from_record(Record(1.0, {"u": u, "y": y}), "u", ["y"], estimator="LPM")
    f, H = frf.f, frf.H[0]
    s = (f > 0.005) & (f < 0.25) & np.isfinite(H)  # the README: resonances below fs/4
    f, H = f[s], H[s]
    pk, prop = sg.find_peaks(np.abs(H), prominence=0)
    targets = np.sort(f[pk[np.argsort(prop["prominences"])[::-1][: order // 2]]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = EMA.Model(frf=H[None, :], freq=f, lower=float(f[0]), upper=float(f[-1]),
                      pol_order_high=2 * order + 20, frf_form="receptance")
        m.get_poles(method="lscf", show_progress=False)
        # at the highest order, the stable pole nearest each peak (as in
        # bench_identify_lscf.py), then the documented LSFD for the modal constants
        top = len(m.all_poles) - 1
        p = np.asarray(m.all_poles[top])
        fp, zp = np.abs(p) / (2 * np.pi), -p.real / np.abs(p)
        ok = (p.imag > 0) & (zp > 0) & (zp < 0.2)
        m.pole_ind = np.array([[top, int(np.argmin(np.where(ok, np.abs(fp - ft), np.inf)))]
                               for ft in targets])
        m.get_constants(lower_r=False, upper_r=True)
    # H(w) = sum_r A_r / (iw - l_r) + conj + UR (the documented LSFD model, LR off)
    lam = np.asarray([m.all_poles[i][j] for i, j in np.asarray(m.pole_ind, int)])
    A = np.ravel(m.A[0])
    num, den = np.array([float(np.real(np.ravel(m.UR)[0]))]), np.ones(1)
    for r, a in zip(lam, A):
        d2 = np.real(np.poly([r, np.conj(r)]))
        n2 = np.real(np.array([a + np.conj(a), -(a * np.conj(r) + np.conj(a) * r)]))
        num = np.polyadd(np.polymul(num, d2), np.polymul(n2, den))
        den = np.polymul(den, d2)
    fit = peer_fit(num, den, None, "sdypy-EMA LSCF")
    fit.info["hold"] = "foh"
    return fit


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "docs" / "bench-identify-real.md"))
    a = ap.parse_args(argv)
    import tempfile

    from fsms.identify import read_record

    rows = []
    for rec_name, path in RECORDS.items():
        rec = read_record(path, 1.0)
        u, y = rec.signal("u"), rec.signal("y")
        h = u.size // 2
        uf, yf, uv, yv = u[:h], y[:h], u[h:], y[h:]
        with tempfile.TemporaryDirectory() as tmp:
            fit_csv, val_csv = Path(tmp) / "fit.csv", Path(tmp) / "val.csv"
            for p_, uu, yy in ((fit_csv, uf, yf), (val_csv, uv, yv)):
                np.savetxt(p_, np.column_stack([uu, yy]), delimiter=",", header="u,y",
                           comments="", fmt="%.10g")
            for label, method, disc in (("fsms OE (discrete)", "oe", True),
                                        ("fsms auto (continuous)", "auto", False),
                                        ("fsms frequency (discrete)", "frequency", True)):
                times = []
                for _ in range(a.repeat):
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        d = identify_file(fit_csv, "u", "y", a.order, a.order, fs=1.0,
                                          method=method, discrete=disc, validate=val_csv)
                    times.append(time.perf_counter() - t0)
                v = d["validation"]
                modes = ", ".join(f"{m['f_hz']:.4f} / {m['zeta']:.4f}" for m in d["modes"])
                rows.append((rec_name, label, v["fit_percent"], v["fit_percent_from_rest"],
                             v["whiteness"]["white"], v["cross_correlation"]["independent"],
                             float(np.median(times)), modes))
        for fn in (n4sid, scipy_oe, lscf):
            times = []
            for _ in range(a.repeat):
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fit = fn(uf, yf, a.order)
                times.append(time.perf_counter() - t0)
            v = validate_model(fit, uv, yv, 1.0)
            v0 = validate_model(fit, uv, yv, 1.0, initial_state="zero")
            rows.append((rec_name, fit.method, v.fit_percent, v0.fit_percent,
                         v.whiteness["white"], v.cross_correlation["independent"],
                         float(np.median(times)), _modes_of(fit)))
    peers = [r for r in rows if not r[1].startswith("fsms")]
    best_peer = max(peers, key=lambda r: r[2])
    ours = [r for r in rows if r[1].startswith("fsms auto")][0]
    date = datetime.date.today().isoformat()
    lines = ["## Real records: fsms vs N4SID, OE (scipy) and LSCF, validated on held-out data",
             "",
             f"`python benchmarks/bench_identify_real.py --order {a.order} --repeat "
             f"{a.repeat}` ({date}; 2-core machine shared with other jobs). "
             "First half fitted, second half validated; every model scored by "
             "`fsms.identify.validate_model`. Order "
             f"{a.order} poles / {a.order} zeros.", "",
             "| record | method | validation fit, x0 estimated [% NRMSE] | validation fit "
             "from rest [% NRMSE] | residuals white | no input-residual correlation | "
             "fit time [s] | modes f [cycles/sample] / zeta |",
             "|---|---|---:|---:|:-:|:-:|---:|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.1f} | {r[3]:.1f} | "
                     f"{'yes' if r[4] else 'no'} | {'yes' if r[5] else 'no'} | {r[6]:.3f} | "
                     f"{r[7]} |")
    ok = ours[2] >= best_peer[2] - 2
    lines += ["", f"fsms's default (auto) validation fit {ours[2]:.1f} % vs the best peer's "
                  f"({best_peer[1]}) {best_peer[2]:.1f} %: within 2 points or above: "
                  f"**{'yes' if ok else 'NO'}**.", "",
              "No other public flexible-structure record could be shipped offline with the "
              "repository; DaISy 96-009 is the only real record here."]
    text = "\n".join(lines)
    print(text)
    write_section(a.out, "bench_identify_real", text)
    return 0 if ok else 1


def _modes_of(fit):
    p = np.asarray(fit.poles, complex)
    s = p if fit.dt is None else np.log(p.astype(complex)) / fit.dt
    s = s[s.imag > 0]
    return ", ".join(f"{abs(x) / (2 * math.pi):.4f} / {-x.real / abs(x):.4f}"
                     for x in sorted(s, key=abs))


if __name__ == "__main__":
    sys.exit(main())
