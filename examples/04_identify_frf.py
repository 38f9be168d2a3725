"""Identification from random-noise data: FRF estimate, rational fit, modes with intervals.

    python examples/04_identify_frf.py [OUT_DIR]

The "measured" record comes from the linear plant of the unitau rig driven by white noise on
Va (python-control), with sensor noise added; it is written to OUT_DIR/noise.csv and read
back as a user's file would be. Writes OUT_DIR/fit-gauge.png.
"""

import control
import numpy as np
from _common import out_dir

import fsms
from fsms.identify import Record, fit_tf, frf_from_record, read_record, write_record
from fsms.identify.plot import plot_frf
from fsms.lti import plant

out = out_dir()
m = fsms.build_model(fsms.load_params("unitau"))
fs, T = 500.0, 60.0
t = np.arange(int(T * fs)) / fs
rng = np.random.default_rng(0)
va = 0.5 * rng.standard_normal(t.size)
y = control.forced_response(plant(m)[["pot", "gauge"], "Va"], T=t, U=va).outputs
noise = 1e-3 * rng.standard_normal(y.shape)
write_record(Record(fs, {"Va": va, "pot": y[0] + noise[0], "gauge": y[1] + noise[1]},
                    units={"Va": "V", "pot": "V", "gauge": "V"}), out / "noise.csv")

rec = read_record(out / "noise.csv")
frf = frf_from_record(rec, "Va", ["pot", "gauge"], nperseg=4096)
fit = fit_tf(frf, 6, 4, output="gauge", fmax=40.0)
for md in fit.modes:
    lo, hi = md.f_ci
    print(f"mode {md.f_hz:7.3f} Hz (90 % CI {lo:.3f}..{hi:.3f}), zeta {md.zeta:.4f}")
fig = plot_frf(frf, [fit], output="gauge", title="gauge / Va")
fig.savefig(out / "fit-gauge.png", dpi=100)
print(f"fit {fit.fit_percent:.1f} %; plot written to {out / 'fit-gauge.png'}")
