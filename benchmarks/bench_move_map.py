"""The settling-time map of issue 20 (acceptance 4): 400 cells, table1, in <= 60 s.

    python benchmarks/bench_move_map.py [--cells 20] [--out docs/bench-move-map.md]

Rig ``table1`` (1 link, full formulation, 4 modes, undamped), 90 deg quintic slews, micro
joint locked, end point settling to 1 mm, 3 s simulated after each move; q_r in [0, pi/2]
x move time in [0.3, 3] s on an N x N grid.  Measured in this one run:

1. the command as a user runs it: ``fsms move-map -p table1 --plot ... --json`` in a fresh
   process (start-up, model load, every cell, the heat map), unshaped and ZVD-shaped: wall
   time, the CPU time it received, the load average;
2. :func:`fsms.control.move_map.settling_map` on 1 thread and on every core (the
   threads' speed-up: the compiled integrator releases the GIL);
3. the peer: a Python loop over ``fsms.cli.move.run_move`` (what one would write without
   the map; it also runs the unshaped move beside each shaped one), and that the map's
   cells equal its results.

The machine is shared (other sessions run beside it): the load average before and after
each step is reported, and the CPU time beside every wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import write_section  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _load() -> str:
    a = os.getloadavg()
    return f"{a[0]:.1f} / {a[1]:.1f} / {a[2]:.1f}"


def _cli(args: list[str]) -> tuple[float, float, dict]:
    """Wall and CPU time (the child's user + system) of one ``fsms`` process, its JSON."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fsms.cli", *args], capture_output=True,
                          text=True, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(proc.stdout)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=20, help="grid points per axis")
    ap.add_argument("--out", default=str(ROOT / "docs" / "bench-move-map.md"))
    a = ap.parse_args()
    n = a.cells

    from fsms.cli.move import run_move
    from fsms.control.move_map import settling_map
    from fsms.errors import InputError
    from fsms.model.compile import build_model
    from fsms.params import load_params

    lines = []
    rows = []
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for shaper in ("none", "zvd"):
            load0 = _load()
            png = Path(tmp) / f"map-{shaper}.png"
            wall, cpu, res = _cli(["move-map", "-p", "table1", "--q-r", f"0:pi/2:{n}",
                                   "--times", f"0.3:3:{n}", "--shaper", shaper,
                                   "--plot", str(png), "--json"])
            assert png.stat().st_size > 10_000
            rows.append((f"`fsms move-map --shaper {shaper} --plot` (whole process)",
                         res["workers"], wall, cpu, load0, _load(), res["settled"],
                         sum(map(sum, res["outside_envelope"]))))
    model = build_model(load_params("table1"))
    kw = dict(q_r=np.linspace(0, math.pi / 2, n), move_times=np.linspace(0.3, 3.0, n))
    settling_map(model, q_r=[0.0], move_times=[1.0], threads=1)  # warm: kernel load
    maps = {}
    for shaper in ("none", "zvd"):  # the speed-up of threads: on the unshaped map
        for threads in ((1, os.cpu_count() or 1) if shaper == "none" else
                        (os.cpu_count() or 1,)):
            load0 = _load()
            m = settling_map(model, shaper=shaper, threads=threads, **kw)
            maps[shaper] = m
            rows.append((f"`settling_map(shaper={shaper!r})`", m.workers, m.wall_s, m.cpu_s,
                         load0, _load(), int(m.settled.sum()), int(m.outside.sum())))
    # the peer: the single-move function in a loop (shaped: it runs the unshaped move too)
    load0 = _load()
    t0, c0 = time.perf_counter(), time.process_time()
    worst, refused = 0.0, 0
    for i, q in enumerate(kw["q_r"]):
        for j, t in enumerate(kw["move_times"]):
            try:
                s, _ = run_move(model, math.pi / 2, float(t), shaper="zvd", q0=[float(q)],
                                tolerances=(1e-3,))
            except InputError:  # outside the validity envelope: the map marks it
                # run_move runs the unshaped move beside the shaped one, and refuses if
                # either leaves the envelope
                assert maps["zvd"].outside[i, j] or maps["none"].outside[i, j], (q, t)
                refused += 1
                continue
            assert not (maps["zvd"].outside[i, j] or maps["none"].outside[i, j]), (q, t)
            ref = s["strategies"]["shaping"]
            st = ref["settling_time_s"]["0.001"]
            got = maps["zvd"].settling_s[i, j]
            assert (st is None) == math.isnan(got), (q, t)
            if st is not None:
                worst = max(worst, abs(got - st))
            worst = max(worst, abs(maps["zvd"].residual_m[i, j] - ref["residual_end_point_m"]))
    rows.append(("peer: loop of `fsms.cli.move.run_move(shaper='zvd')`", "1 thread",
                 time.perf_counter() - t0, time.process_time() - c0, load0, _load(), None,
                 None))
    total = time.perf_counter() - t_start

    import numba

    cells = n * n
    lines += [
        f"`python benchmarks/bench_move_map.py --cells {n}` on {time.strftime('%Y-%m-%d')}; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba "
        f"{numba.__version__}; a shared machine (other sessions ran beside it: see the load "
        "averages, 1 / 5 / 15 min).",
        "",
        f"Rig `table1` (4 modes, undamped), {cells} cells: q_r in [0, π/2] x move time in "
        f"[0.3, 3] s ({n} x {n}), 90° quintic slew, micro joint locked, settling of the end "
        "point to 1 mm, 3 s simulated after each move; ZVD designed on the locked mode at "
        "each q_r (scheduled).",
        "",
        "| run | workers | wall [s] | CPU [s] | load before | load after | settled | outside "
        "envelope |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, workers, wall, cpu, l0, l1, settled, outside in rows:
        lines.append(f"| {name} | {workers} | {wall:.1f} | {cpu:.1f} | {l0} | {l1} | "
                     f"{'' if settled is None else settled} | "
                     f"{'' if outside is None else outside} |")
    lines += [
        "",
        f"Acceptance 4 (≤ 60 s for {cells} cells with the plot): the whole `fsms move-map` "
        f"process took {rows[0][2]:.1f} s (unshaped) and {rows[1][2]:.1f} s (ZVD) wall. "
        f"The map's cells equal the loop of `run_move` to {worst:.1e} (settling time s, "
        "residual m; the same simulation), and `run_move` refused exactly the "
        f"{refused} cells the unshaped or the ZVD map marks *outside envelope* (it runs the "
        "unshaped move beside the shaped one): their tip slope leaves the "
        "small-deflection envelope of `fsms.simulate.scenarios` (docs/bench-stiffening.md); "
        "the map computes and marks them (`fsms move` refuses them; the peer's time counts "
        "their simulations too).",
        "",
        f"Run time {total:.0f} s.",
    ]
    out = Path(a.out)
    if not out.exists():  # the file's title; the section below is what a run replaces
        out.write_text("# Settling-time map (fsms move-map)\n\nGenerated by "
                       "`benchmarks/bench_move_map.py`.\n")
    write_section(out, "move-map", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
