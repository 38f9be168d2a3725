"""The virtual rig offline: the nonlinear unitau plant with its servo and sensor chain,
stepped sample by sample as a data-acquisition loop would, with band-limited noise on Va.

    python examples/08_virtual_rig.py [OUT_DIR]

Records 30 s at 500 Hz (what `fsms rt run --experiment noise` does in real time), writes
OUT_DIR/noise.csv and prints the strongest resonances of the strain gauge's FRF.
"""

import numpy as np
from _common import out_dir

import fsms
from fsms.identify import Record, frf_from_record, write_record
from fsms.realtime.experiments import NoiseExcitation
from fsms.simulate.plant import VirtualPlant

out = out_dir()
rig = fsms.load_params("unitau")
plant = VirtualPlant(rig, substep_hz=5000.0)
fs, T = 500.0, 30.0
n = int(T * fs)
exc = NoiseExcitation(rms=1.0, f_lo=0.5, f_hi=60.0, seed=0)
exc.prepare(fs, T, rig)
va, y = np.zeros(n), {s: np.zeros(n) for s in VirtualPlant.sensors}
meas = {"pot": 0.0}
for k in range(n):
    va[k] = exc.at(k, k / fs, {"q_r1": meas["pot"] / rig.sensors.pot_gain})[0]
    meas = plant.step(1.0 / fs, va[k])                # sensor voltages after 1/fs s
    for s in y:
        y[s][k] = meas[s]
rec = Record(fs, {"Va": va, **y}, units={"Va": "V", **{s: "V" for s in y}})
write_record(rec, out / "noise.csv")
frf = frf_from_record(rec, "Va", ["gauge"], nperseg=2048)
mag = np.abs(frf.H[0])
band = (frf.f > 1.0) & (frf.f < 40.0)
peaks = [i for i in np.flatnonzero(band)[1:-1] if mag[i] > mag[i - 1] and mag[i] > mag[i + 1]]
top = sorted(sorted(peaks, key=lambda i: mag[i])[-2:])
print("gauge/Va resonances:", ", ".join(f"{frf.f[i]:.2f} Hz" for i in top))
print(f"record written to {out / 'noise.csv'}")
