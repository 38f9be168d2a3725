"""Move and settle (issue 20, acceptance 2): the five strategies of `fsms move` on `unitau`
and `table1`, a 90 deg quintic slew in 1 s, micro joint at q_r = 0.

For each rig and strategy: settling time of the end point to 1 mm and 0.1 mm (from the
start of the move), residual end-point amplitude after the command ends, peak joint
angle / rate / torque, move time; and the ratio of the settling times none / (shaping +
damping).  The same runs as

    fsms move -p RIG --slew 90 --time 1 --strategies all --shaper zvd --law coupling \\
        --zeta 0.1 --settle S --json

Writes the tables into docs/move.md (between ``<!-- bench-move -->`` markers) and
docs/bench-move.md (for benchmarks/collect.py).

    python benchmarks/bench_move.py [--quick]
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _report import write_section  # noqa: E402

from fsms import build_model, load_params  # noqa: E402
from fsms.control.move import STRATEGIES, MoveSpec, run_move  # noqa: E402

# simulated time after the move: long enough for `none` to settle where the beam's own
# damping lets it (unitau, zeta 0.017: 0.1 mm after about 30 s); table1's beam is
# undamped, so `none` never settles there and a longer window only costs time
SETTLE = {"unitau": 40.0, "table1": 10.0}


def _fmt_t(v) -> str:
    return "not settled" if v is None else f"{v:.3f} s"


def _ratio(none, best, window: float) -> str:
    if best is None:
        return "-"
    if none is None:
        return f"> {window / best:.1f} (none not settled in {window:g} s)"
    return f"{none / best:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="short settle windows (a check)")
    args = ap.parse_args()
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load0 = os.getloadavg()
    rows, ratios, info = [], [], []
    for name in ("unitau", "table1"):
        settle = 3.0 if args.quick else SETTLE[name]
        model = build_model(load_params(name))
        spec = MoveSpec(slew=math.pi / 2, move_time=1.0, shaper="zvd", law="coupling",
                        zeta=0.1, settle=settle, strategies=STRATEGIES)
        t0 = time.perf_counter()
        summary, _ = run_move(model, spec)
        wall = time.perf_counter() - t0
        st = summary["strategies"]
        for strat, r in st.items():
            s = r["settling_time_s"]
            rows.append(f"| `{name}` | {strat} | {_fmt_t(s['0.001'])} | {_fmt_t(s['0.0001'])} "
                        f"| {r['residual_end_point_m'] * 1e3:.3f} mm "
                        f"| {r['peak_end_point_error_m'] * 1e3:.2f} mm "
                        f"| {math.degrees(r['peak_joint_angle_rad']):.2f} deg "
                        f"| {r['peak_joint_rate_rad_s']:.3f} rad/s "
                        f"| {r['peak_joint_torque_nm']:.3f} N m | {r['move_time_s']:.3f} s "
                        f"| {r['micro_joint']} |")
        window = st["none"]["move_time_s"] + settle
        n, b = st["none"]["settling_time_s"], st["shaping+damping"]["settling_time_s"]
        ratios.append(f"| `{name}` | {_ratio(n['0.001'], b['0.001'], window)} "
                      f"| {_ratio(n['0.0001'], b['0.0001'], window)} |")
        info.append(f"`{name}`: first locked mode {summary['first_locked_mode_hz']:.3f} Hz, "
                    f"beam zeta {model.params.beam.damping_ratio:g}, {settle:g} s simulated "
                    f"after each move, {summary['plant']}; {wall:.0f} s wall for the five")
        print(info[-1], flush=True)
    load1 = os.getloadavg()
    text = "\n".join([
        f"Measured {stamp} by `python benchmarks/bench_move.py` (load average "
        f"{load0[0]:.2f} at the start, {load1[0]:.2f} at the end, 2 shared cores). 90 deg "
        "quintic slew in 1 s, q_r = 0, ZVD shaper on the first locked mode, coupling law "
        "at zeta 0.1 (`--law coupling --zeta 0.1`, estimator the `fsms control` default: "
        "Kalman on the pot and gauge with a servo, the true state without), controller at "
        "1 kHz. Settling times from the start of the move; residual = largest end-point "
        "error after the command ends; peaks over the whole run (joint angle from q0; "
        "torque: the servo's, or the torque the prescribed joint needs).",
        "",
        "| rig | strategy | settle to 1 mm | settle to 0.1 mm | residual | peak error "
        "| peak joint angle | peak joint rate | peak joint torque | move time | micro joint |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Settling time none / (shaping + damping):",
        "",
        "| rig | to 1 mm | to 0.1 mm |",
        "|---|---|---|",
        *ratios,
        "",
        *[f"- {v}" for v in info],
    ])
    if args.quick:
        print(text)
        return
    write_section(ROOT / "docs" / "move.md", "bench-move", text)
    (ROOT / "docs" / "bench-move.md").write_text(
        "# Move and settle (`benchmarks/bench_move.py`)\n\n" + text + "\n")
    print("wrote docs/move.md (bench-move section) and docs/bench-move.md")


if __name__ == "__main__":
    main()
