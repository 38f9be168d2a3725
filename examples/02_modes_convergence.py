"""Linear modes and their convergence with the number of assumed modes, for each basis.

    python examples/02_modes_convergence.py [OUT_DIR]

Writes OUT_DIR/convergence.png: the first two locked-joint frequencies of the Table 1 rig
against N for the polynomial (default), clamped-free and the paper's eq. 3 (junkins) bases.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from _common import out_dir  # noqa: E402

import fsms  # noqa: E402
from fsms.params import BASES  # noqa: E402

out = out_dir()
rig = fsms.load_params("table1")
ns = range(1, 7)
fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
for basis in BASES:
    f = [fsms.modes(fsms.build_model(rig.with_model(modes=n, basis=basis)), [0.0],
                    "locked").frequencies_hz for n in ns]
    print(f"{basis:13s} f1 [Hz]: " + " ".join(f"{x[0]:.5f}" for x in f))
    for k, ax in enumerate(axes):
        pts = [(n, x[k]) for n, x in zip(ns, f) if len(x) > k]
        ax.plot(*zip(*pts), "o-", label=basis)
for k, ax in enumerate(axes):
    ax.set_xlabel("number of assumed modes N")
    ax.set_ylabel(f"f{k + 1} [Hz]")
    ax.grid(alpha=0.3)
axes[0].legend()
fig.suptitle("table1, joint locked at q0 = 0")
fig.tight_layout()
fig.savefig(out / "convergence.png", dpi=100)
print(f"plot written to {out / 'convergence.png'}")
