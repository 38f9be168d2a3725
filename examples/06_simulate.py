"""Nonlinear simulation: the beam tip struck while the joint is held, then released.

    python examples/06_simulate.py [OUT_DIR]

Simulates the unitau rig (full kinematics, 4 modes) for 5 s after a 0.05 N s tip impulse,
estimates the damping of the decay, and writes OUT_DIR/impulse.csv and OUT_DIR/impulse.png.
"""

import numpy as np
from _common import out_dir

import fsms
from fsms.identify import damping_from_decay
from fsms.simulate import simulate, tip_impulse

out = out_dir()
m = fsms.build_model(fsms.load_params("unitau"))
x0 = tip_impulse(m, 0.05, joints="locked")           # state just after the impulse
res = simulate(m, 5.0, x0=x0, joints="locked", dt=1e-3)
print(res.status, f"{len(res['t'])} samples; peak tip displacement "
      f"{1e3 * np.max(np.abs(res['tip_displacement'])):.2f} mm")
fit = damping_from_decay(np.asarray(res["q_f1"]), 1000.0, method="nls")
print(f"decay: {fit.modes[0].f_hz:.3f} Hz, zeta {fit.modes[0].zeta:.4f} "
      f"(rig file: {m.params.beam.damping_ratio})")
res.save(out / "impulse.csv")
res.plot(out / "impulse.png")
print(f"written {out / 'impulse.csv'} and {out / 'impulse.png'}")
