"""Physical grey-box fit: beam stiffness and damping, tachometer gain, gauge gain and link
mass of the unitau rig, fitted jointly to the pot, accelerometer and strain-gauge FRFs.

    python examples/09_greybox.py [OUT_DIR]

The "measured" rig is unitau with EI +10 %, beam damping +30 %, tachometer gain -15 %,
gauge gain -5 % and link mass +10 %.  Its record (random Va through the rig's linear plant
with the input held between samples, 20 dB noise on each sensor) is written to
OUT_DIR/record.h5 and read back as a user's file would be; the fit starts from the nominal
unitau file.  Writes OUT_DIR/fitted.toml (the fitted rig) and OUT_DIR/fit-gauge.png.
"""

import control
import numpy as np
from _common import out_dir
from matplotlib.figure import Figure

import fsms
from fsms.identify import Record, fit_physical, frf_from_record, read_record, write_record
from fsms.identify.physical import with_parameters
from fsms.lti import plant

out = out_dir()
nominal = fsms.load_params("unitau")
true = with_parameters(nominal, {"beam.EI": nominal.beam.EI * 1.1,
                                "beam.damping_ratio": 0.017 * 1.3, "servo.tach_gain": 0.85,
                                "sensors.gauge_gain": 1900.0, "micro.links[0].mass": 0.495})

# --- the "measurement": 150 s of band-limited random Va at 500 Hz
fs, T = 500.0, 150.0
n = int(fs * T)
rng = np.random.default_rng(0)
U = np.fft.rfft(rng.standard_normal(n))
U[(np.fft.rfftfreq(n, 1 / fs) < 0.3) | (np.fft.rfftfreq(n, 1 / fs) > 60)] = 0
va = np.fft.irfft(U, n)
va *= 0.1 / va.std()
sensors = ["pot", "acc", "gauge"]
sysd = control.sample_system(plant(fsms.build_model(true))[sensors, "Va"], 1 / fs, "zoh")
y = control.forced_response(sysd, U=va).outputs
y += rng.standard_normal(y.shape) * y.std(axis=1, keepdims=True) / 10
write_record(Record(fs, {"Va": va, **dict(zip(sensors, y))}), out / "record.h5")

# --- identification from the file
rec = read_record(out / "record.h5")
frf = frf_from_record(rec, "Va", sensors, nperseg=int(15 * fs))
res = fit_physical(nominal, frf, ["beam.EI", "beam.damping_ratio", "servo.tach_gain",
                                  "sensors.gauge_gain", "micro.links[0].mass"],
                   sampling="zoh", fmin=0.3, fmax=40.0)
truth = [true.beam.EI, true.beam.damping_ratio, 0.85, 1900.0, 0.495]
print(f"{'parameter':22s} {'nominal':>10s} {'fitted':>10s} {'90 % CI':>23s} {'true':>10s}")
for name, x0, v, (lo, hi), t in zip(res.names, res.x0, res.values, res.ci, truth):
    print(f"{name:22s} {x0:10.5g} {v:10.5g} {lo:11.5g}..{hi:<11.5g} {t:10.5g}")
print("NRMSE " + ", ".join(f"{s} {res.nrmse[s]:.3f}" for s in res.sensors)
      + f"; chi2 {res.chi2_reduced:.2f}; {res.covariance} intervals")
(out / "fitted.toml").write_text(fsms.params.to_toml(res.params))

fig = Figure(figsize=(7, 5))  # outside pyplot: nothing to close, no backend needed
a1, a2 = fig.subplots(2, 1, sharex=True)
k = sensors.index("gauge")
f = res.f["gauge"]
band = (frf.f >= 0.3) & (frf.f <= 45)
fm, Hm = frf.f[band], frf.H[k, band]
a1.semilogx(fm, 20 * np.log10(np.abs(Hm)), ".", ms=2, label="measured")
a1.semilogx(f, 20 * np.log10(np.abs(res.response["gauge"])), "-", lw=1, label="grey-box fit")
a2.semilogx(fm, np.degrees(np.angle(Hm)), ".", ms=2)
a2.semilogx(f, np.degrees(np.angle(res.response["gauge"])), "-", lw=1)
a1.set_ylabel("|gauge / Va| [dB]")
a2.set_ylabel("phase [deg]")
a2.set_xlabel("frequency [Hz]")
a1.legend()
fig.tight_layout()
fig.savefig(out / "fit-gauge.png", dpi=100)
print(f"fitted rig and plot written to {out}")
