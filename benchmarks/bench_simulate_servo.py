"""Speed of ``fsms simulate --joint servo`` (the sampled-plant runner) next to the free-joint
path, in one run: simulated seconds per CPU second.

    python benchmarks/bench_simulate_servo.py [--duration 120] [--repeat 2] [--src DIR]
                                              [--out docs/bench-simulate.md]

For each path the command

    fsms simulate --params unitau [--joint servo] --excite random --duration T -o run.h5

runs ``--repeat`` times in fresh processes (the first one may compile; the last one is the
warm number) and its CPU time (user + system, of the child process) is taken from
``getrusage``; the same command for 0.01 s gives the fixed cost of a command.  Then, in
this process, the same simulation is called twice through the Python API
(``simulate_servo`` / ``simulate`` with the same random excitation) and the CPU time of the
second call is taken: the run alone, without interpreter start-up, imports and
file writing.  ``--src`` measures another source tree (e.g. an older checkout's ``src``)
for the commands.  The section ``## Servo joint and free joint, simulated s per CPU s`` of
``--out`` is replaced (or appended) with the numbers, date, machine and load average.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TITLE = "## Servo joint and free joint, simulated s per CPU s"


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def command(src: Path, servo: bool, duration: float, out: Path) -> tuple[float, float, dict]:
    """(CPU s, wall s, --json summary) of one ``fsms simulate`` in a fresh process."""
    args = [sys.executable, "-m", "fsms.cli", "simulate", "--params", "unitau", "--excite",
            "random", "--duration", f"{duration:g}", "-o", str(out), "--json"]
    if servo:
        args[4:4] = ["--joint", "servo"]
    env = {**os.environ, "PYTHONPATH": str(src) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "FSMS_QUIET": "1"}
    c0, w0 = _cpu_children(), time.perf_counter()
    res = subprocess.run(args, capture_output=True, text=True, env=env, timeout=7200)
    wall, cpu = time.perf_counter() - w0, _cpu_children() - c0
    if res.returncode != 0:
        raise RuntimeError(res.stderr)
    return cpu, wall, json.loads(res.stdout)


def in_process(duration: float) -> dict[str, tuple[float, float]]:
    """(CPU s, wall s) of the second call of each path through the Python API."""
    import fsms
    from fsms import simulate as sim
    from fsms.simulate.servo import simulate_servo

    rig = fsms.load_params("unitau")
    m = fsms.build_model(rig)
    lo, hi, dt = 0.5, 50.0, 1e-3
    out = {}
    for name in ("servo", "free"):
        for _ in range(2):
            # the excitation as the CLI builds it (its defaults: 0.1 V rms on V_a for the
            # servo, 0.01 N m rms on the joint torque otherwise)
            c0, w0 = time.process_time(), time.perf_counter()
            if name == "servo":
                va = sim.random_signal(0.1, (lo, hi), duration, 1.0 / dt, seed=0, interp="zoh")
                simulate_servo(m, duration, va, dt=dt)
            else:
                tq = sim.random_signal(0.01, (lo, hi), duration, 1.0 / dt, seed=0,
                                       interp="zoh")
                sim.simulate(m, duration, joints="torque", torque=tq, dt=dt,
                             method="adaptive", rtol=1e-8)
            out[name] = (time.process_time() - c0, time.perf_counter() - w0)
    return out


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def report(duration: float, cmd: dict, api: dict, src: Path) -> str:
    load = os.getloadavg()
    lines = [TITLE, "",
             f"{_dt.datetime.now().strftime('%Y-%m-%d %H:%M')}, {platform.node()} "
             f"({_cpu_model()}, {os.cpu_count()} CPUs), "
             f"load average at the end {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} "
             "(the machine is shared: CPU time is the measure, wall time is shown too).",
             "",
             f"`python benchmarks/bench_simulate_servo.py --duration {duration:g}` (source: "
             f"`{src.relative_to(ROOT) if src.is_relative_to(ROOT) else src}`).  "
             f"`fsms simulate --params unitau [--joint servo] --excite random --duration "
             f"{duration:g}`: the whole command (fresh process: start-up, imports, model "
             "load, run, HDF5 file), warm (last of the repetitions); and the run alone "
             "through the Python API (second call in one process).",
             "",
             "| path | command CPU [s] | command wall [s] | sim. s per CPU s (command) "
             "| same command, 0.01 s [CPU s] | run CPU [s] | run wall [s] "
             "| sim. s per CPU s (run) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, label in (("servo", "`--joint servo` (sampled plant, RK4 at 10 kHz)"),
                        ("free", "free joint, torque excitation (DOP853)")):
        c_cpu, c_wall, fixed = cmd[name]
        r_cpu, r_wall = api[name]
        lines.append(f"| {label} | {c_cpu:.2f} | {c_wall:.2f} | {duration / c_cpu:.1f} "
                     f"| {fixed:.2f} | {r_cpu:.3f} | {r_wall:.3f} | {duration / r_cpu:.0f} |")
    lines += ["", "The same command for 0.01 s is what every run of the command pays besides "
              "the simulation (interpreter start-up, imports, model and kernel loading, the "
              "file)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--src", type=Path, default=ROOT / "src")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "bench-simulate.md")
    a = ap.parse_args()
    sys.path.insert(0, str(a.src.resolve()))  # the in-process runs measure the same tree
    cmd = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("servo", "free"):
            for i in range(a.repeat):
                cpu, wall, summary = command(a.src.resolve(), name == "servo", a.duration,
                                             Path(tmp) / f"{name}.h5")
                print(f"{name} command {i + 1}: {cpu:.2f} s CPU, {wall:.2f} s wall, run "
                      f"{summary.get('wall_time_s', float('nan')):.3f} s wall", flush=True)
            fixed, _, _ = command(a.src.resolve(), name == "servo", 0.01,
                                  Path(tmp) / f"{name}_short.h5")
            print(f"{name} command for 0.01 s: {fixed:.2f} s CPU", flush=True)
            cmd[name] = (cpu, wall, fixed)
    api = in_process(a.duration)
    import fsms

    print(f"in-process runs: {fsms.__file__}", flush=True)
    for name, (cpu, wall) in api.items():
        print(f"{name} run: {cpu:.3f} s CPU, {wall:.3f} s wall", flush=True)
    text = report(a.duration, cmd, api, a.src.resolve())
    print(text)
    doc = a.out.read_text() if a.out.exists() else ""
    if TITLE in doc:
        head, _, rest = doc.partition(TITLE)
        nxt = rest.find("\n## ")
        doc = head + text + (rest[nxt + 1:] if nxt >= 0 else "")
    else:
        doc = doc.rstrip("\n") + "\n\n" + text
    a.out.write_text(doc)


if __name__ == "__main__":
    main()
