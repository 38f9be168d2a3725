"""Equations of motion: load a preset, derive the model, print its matrices and LaTeX.

    python examples/01_model.py [OUT_DIR]

Writes OUT_DIR/paper-eqs.tex (the paper's eqs. 8-9 as derived by fsms).
"""

import numpy as np
from _common import out_dir

import fsms
from fsms.model.summary import coefficients

out = out_dir()
rig = fsms.load_params("paper")        # Table 1, eq. 3 basis, 1 mode, eqs. 2 and 6-9
m = fsms.build_model(rig)              # derived once, then cached on disk
print("coordinates:", m.dofs)
print("M(q_r = 0.3) =\n", np.round(m.mass_matrix([0.3, 0.0]), 6))
print("K =\n", np.asarray(m.K))
print("B =\n", np.asarray(m.B))
print("eq. 9 coefficients:", {k: round(v, 6) for k, v in coefficients(m).items()})

# the same rig with exact planar kinematics and 4 modes of the default basis
full = fsms.build_model(fsms.load_params("table1").with_model(modes=4))
print("table1, 4 modes: M(0) is", full.mass_matrix(np.zeros(full.n)).shape)

tex = out / "paper-eqs.tex"
tex.write_text(m.latex() + "\n")
print(f"LaTeX written to {tex}")
