"""Damping ratio from a free decay (the paper's Fig. 8: zeta = 0.018 open loop).

    python examples/05_decay_damping.py [OUT_DIR]

The beam of the unitau rig (joint held by its velocity servo) is released from a 1 mm
deflection of its first assumed mode; the strain-gauge signal, with noise, is analysed with
two estimators. Writes OUT_DIR/decay.png.
"""

import control
import numpy as np
from _common import out_dir

import fsms
from fsms.identify import damping_from_decay
from fsms.identify.plot import plot_decay
from fsms.lti import plant

out = out_dir()
sys = plant(fsms.build_model(fsms.load_params("unitau")))
fs = 500.0
t = np.arange(int(20 * fs)) / fs
x0 = np.zeros(sys.nstates)
x0[sys.state_labels.index("q_f1")] = 1e-3
y = control.initial_response(sys["gauge", "Va"], T=t, X0=x0).outputs
y = y + 1e-4 * np.random.default_rng(1).standard_normal(t.size)
for method, n in (("nls", 1), ("pencil", 2)):
    res = damping_from_decay(y, fs, method=method, n_modes=n)
    print(f"{method:7s}: " + "; ".join(f"{md.f_hz:.3f} Hz, zeta {md.zeta:.4f} "
                                       f"({md.zeta_ci[0]:.4f}..{md.zeta_ci[1]:.4f})"
                                       for md in res.modes))
plot_decay(y, fs, res).savefig(out / "decay.png", dpi=100)
print(f"plot written to {out / 'decay.png'}")
