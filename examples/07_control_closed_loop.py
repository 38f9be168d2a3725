"""Vibration control in closed loop: coupling-momentum damping (paper eq. 19), designed on
one model and run on another (the paper's model mismatch).

    python examples/07_control_closed_loop.py [OUT_DIR]

The law is designed on the unitau rig and run on the same rig with a 10 % heavier arm;
prints the damping of the decay with the law off, matched and mismatched, and writes
OUT_DIR/closed_loop.png.
"""

import dataclasses

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from _common import out_dir  # noqa: E402

import fsms  # noqa: E402
from fsms.control.laws import CouplingDamping  # noqa: E402
from fsms.control.run import closed_loop, decay_metrics, open_loop_controller  # noqa: E402

out = out_dir()
rig = fsms.load_params("unitau")
heavy = dataclasses.replace(rig, name="unitau-heavy",
                            links=(dataclasses.replace(rig.links[0], mass=0.495),))
design, plant = fsms.build_model(rig), fsms.build_model(heavy)
fig, ax = plt.subplots(figsize=(7, 3.5))
for label, model in (("off", None), ("matched", plant), ("designed on unitau", design)):
    law = CouplingDamping(model or design, 1e-3, zeta=0.05, form="acceleration",
                          estimator="ideal")
    ctrl = open_loop_controller(law) if model is None else law
    res = closed_loop(plant, ctrl, 3.0, tip_impulse=0.05)
    d = decay_metrics(res)
    print(f"{label:20s} zeta {d['zeta']:.4f}  f {d['f_hz']:.3f} Hz  "
          f"peak joint {d['peak_joint_rad']:.4f} rad")
    ax.plot(res.sim["t"], 1e3 * res.sim["q_f1"], lw=0.8, label=f"{label}: zeta {d['zeta']:.3f}")
ax.set_xlabel("t [s]")
ax.set_ylabel("q_f1 [mm]")
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(out / "closed_loop.png", dpi=100)
print(f"plot written to {out / 'closed_loop.png'}")
