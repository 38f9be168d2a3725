"""Transfer functions from the servo reference Va to the three sensors of the unitau rig.

    python examples/03_transfer_functions.py [OUT_DIR]

Prints the modes seen by each sensor and writes OUT_DIR/bode-{pot,acc,gauge}.png.
"""

from _common import out_dir

import fsms
from fsms.lti import transfer_function
from fsms.report.plots import bode_plot

out = out_dir()
m = fsms.build_model(fsms.load_params("unitau"))
for sensor in ("pot", "acc", "gauge"):
    h = transfer_function(m, "Va", sensor)          # zeros/poles/gain, s in rad/s
    modes = ", ".join(f"{md['f_hz']:.2f} Hz (zeta {md['zeta']:.3f})" for md in h.modes()[:2])
    print(f"{sensor:5s}/Va: {len(h.poles)} poles, {len(h.zeros)} zeros; modes {modes}")
    bode_plot(h, out / f"bode-{sensor}.png", title=f"unitau: {sensor} / Va")
G = transfer_function(m, "Va", "gauge").to_control()  # a python-control TransferFunction
print("as python-control:", type(G).__name__, "with", len(G.poles()), "poles")
print(f"plots written to {out}")
