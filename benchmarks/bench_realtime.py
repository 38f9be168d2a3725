"""Real-time loop benchmark: timing, closed-loop decay, crash safety, identification.

    python benchmarks/bench_realtime.py [--duration 60] [--rates 1000,2000,5000]
                                        [--out docs/bench-realtime.md] [--json FILE]

Everything runs on the virtual rig (preset ``unitau``) on this machine, in one go:

1. Timing.  ``fsms.realtime.run`` for ``--duration`` s at each rate (strain law G = 0.3, a
   tap at 1 s): period jitter |period - T| p50/p99/p99.9/max, lateness, computation time,
   overruns, stale virtual-rig samples, and the hypervisor's *steal* time on each CPU
   during the run (from /proc/stat: time the VM's CPUs were runnable but not running).
   Peers at 1 kHz, in the same run: the loop a user would write without fsms (absolute
   deadlines, ``time.sleep``, normal priority, the same computation time emulated by a
   busy wait), and fsms with ``realtime="off"`` (the documented fallback).
2. Closed-loop decay (paper Figs. 8-9).  Impulse-decay runs with the controller off, with
   the placeholder ``strain`` law (G = 0.3) and with ``fsms.control``'s coupling-momentum
   law (g = 1.0 1/s).  zeta of the 2 Hz mode from the real-time log (quick log-decrement
   of tip_displacement, and ``fsms.identify.damping_from_decay`` NLS) against (a) the linear
   prediction
   (python-control: the ZOH-sampled loop around ``fsms.linear.plant``; strain law only)
   and (b) the same controller object run offline against the same ``VirtualPlant`` with
   ideal timing (no real time, no processes).
3. SIGKILL.  ``fsms rt run --duration 12`` with the loop process (``fsms-rt-loop``) killed
   by SIGKILL after 10 s of run time; then the same with the logger process killed.
4. Identification.  A 60 s random-noise run, then ``fsms identify LOG --input Va --output
   gauge --n-poles 4 --n-zeros 3 --fmax 50``; modes against the rig's linear modes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RIG = "unitau"


def steal() -> dict[str, int]:
    """Steal jiffies per CPU (10 ms each on Linux)."""
    try:
        with open("/proc/stat") as fh:
            rows = [ln.split() for ln in fh if ln.startswith("cpu")]
        return {r[0]: int(r[8]) for r in rows}
    except OSError:
        return {}


def steal_ms(a, b) -> dict[str, float]:
    return {k: (b[k] - a[k]) * 10.0 for k in a if k != "cpu"}


# ---------------------------------------------------------------- 1. timing


def timing_run(rate: float, duration: float, tmp: Path, realtime="auto",
               law: str = "strain") -> dict:
    """``fsms.realtime.run`` on the virtual rig with a tap at 1 s: ``law`` ``strain``
    (G = 0.3) or ``coupling`` (g = 1 1/s, the paper's law with its Kalman estimate)."""
    from fsms import build_model, load_params
    from fsms.realtime import DecayTest, builtin_controller, run

    gain, model = (1.0, build_model(load_params(RIG))) if law == "coupling" else (0.3, None)
    s0 = steal()
    load0 = os.getloadavg()[0]
    log = tmp / f"timing_{int(rate)}_{law}_{realtime}.h5"
    res = run(rig=RIG, controller=builtin_controller(law, gain, 1 / rate, model=model),
              rate_hz=rate, duration=duration, log=log,
              experiment=DecayTest(impulse=0.15, t_tap=1.0), realtime=realtime)
    s = dict(res.summary)
    s.update(stop_reason=res.stop_reason, steal_ms=steal_ms(s0, steal()),
             load=[round(load0, 2), round(os.getloadavg()[0], 2)], law=law,
             policy=res.realtime["loop"].get("policy"), causes=attribute_misses(log))
    return s


def naive_peer(rate: float, duration: float, work_s: float) -> dict:
    """The loop without fsms: absolute deadlines, time.sleep, normal priority."""
    from fsms.realtime.log import timing_summary

    T = 1.0 / rate
    n = int(duration * rate)
    per, comp, late, over = (np.zeros(n) for _ in range(4))
    t0 = time.monotonic() + T
    prev = math.nan
    s0 = steal()
    for k in range(n):
        deadline = t0 + k * T
        d = deadline - time.monotonic()
        if d > 0:
            time.sleep(d)
        start = time.monotonic()
        while time.monotonic() - start < work_s:  # the cycle's computation
            pass
        end = time.monotonic()
        per[k], comp[k], late[k] = start - prev, end - start, start - deadline
        over[k] = end > deadline + T
        prev = start
    s = timing_summary(per, comp, late, over, rate)
    s["steal_ms"] = steal_ms(s0, steal())
    return s


_FLOOR = r"""
import ctypes, gc, json, os, sys, time
rate, duration, cpu = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
libc = ctypes.CDLL(None)
libc.prctl(29, 1, 0, 0, 0)
if cpu >= 0:  # pinned and memory-locked like the fsms loop; else neither
    os.sched_setaffinity(0, {cpu})
    libc.mlockall(3)
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
    policy = "SCHED_FIFO"
except OSError:
    policy = "SCHED_OTHER"
gc.disable()
T = int(1e9 / rate)
spin = min(200_000, T // 4)
n = int(duration * rate)
mono = time.monotonic_ns
late = [0] * n
t0 = mono() + T
for k in range(n):
    d = t0 + k * T
    rem = d - mono()
    if rem > spin:
        time.sleep((rem - spin) * 1e-9)
    while mono() < d:
        pass
    late[k] = mono() - d
late.sort()
missed = sum(1 for x in late if x > T)
print(json.dumps({"policy": policy, "late_p99_us": late[int(0.99 * n)] / 1e3,
                  "late_max_us": late[-1] / 1e3, "deadlines_missed": missed, "cycles": n,
                  "fraction": missed / n}))
"""


def machine_floor(rate: float, duration: float, pinned: bool) -> dict:
    """What this machine does to a bare SCHED_FIFO sleep/spin loop with no work (no I/O,
    no plant, no log): sleep until 0.2 ms (at most a quarter period) before each deadline,
    then spin; a deadline is missed when its cycle starts more than one period late.
    ``pinned``: pinned to the fsms loop's CPU and memory-locked like it; else neither."""
    cpu = max(os.sched_getaffinity(0)) if pinned and hasattr(os, "sched_getaffinity") else -1
    s0 = steal()
    r = subprocess.run([sys.executable, "-c", _FLOOR, str(rate), str(duration), str(cpu)],
                       capture_output=True, text=True, timeout=duration * 3 + 60)
    d = json.loads(r.stdout)
    d.update(steal_ms=steal_ms(s0, steal()), pinned=pinned, rate_hz=rate)
    return d


#: acceptance of the real-time loop: deadlines missed <= 1.5 x the better floor + this
SLACK = {1000.0: 0.0005, 5000.0: 0.002}


def attribute_misses(path) -> dict[str, int]:
    """Why each deadline of a run log was missed, from its per-cycle records: skipped after
    a stall before the cycle (the loop was off the CPU when it was due), or an overrun
    whose cycle waited for the virtual plant (stale sample), lost the CPU in the middle
    (``compute`` - ``compute_cpu`` is most of it), started late after an earlier stall, or
    computed for too long."""
    from fsms.realtime import read_log

    log = read_log(path)
    T = 1.0 / log.fs
    late, comp, cpu = (np.asarray(log[k]) for k in ("lateness", "compute", "compute_cpu"))
    over, skipped = np.asarray(log["overrun"]) > 0, np.asarray(log["missed"])
    stale = np.asarray(log["stale"]) > 0 if "stale" in log.samples else np.zeros_like(over)
    off = comp - cpu
    out = {"stall before the cycle (deadlines skipped)": int(skipped.sum()),
           "waited for the virtual plant": 0, "CPU taken during the cycle": 0,
           "started late after a stall": 0, "long computation": 0}
    for i in np.flatnonzero(over):
        if stale[i]:
            out["waited for the virtual plant"] += 1
        elif off[i] >= 0.5 * comp[i]:
            out["CPU taken during the cycle"] += 1
        elif late[i] > 0.5 * T:
            out["started late after a stall"] += 1
        else:
            out["long computation"] += 1
    return out


# ---------------------------------------------------------------- 2. decay


def linear_zeta(gain: float, rate: float) -> float:
    """zeta of the ~2 Hz pole of Va = gain * gauge around fsms.linear.plant, ZOH at rate."""
    import control as ct

    from fsms import build_model, load_params
    from fsms.linear import plant

    P = plant(build_model(load_params(RIG)))
    ig = P.output_labels.index("gauge")
    Pd = ct.c2d(ct.ss(P.A, P.B[:, [0]], P.C[[ig], :], P.D[[ig], [0]]), 1 / rate)
    s = np.log(ct.feedback(Pd, ct.tf([-gain], [1], 1 / rate)).poles().astype(complex)) * rate
    s = s[(s.imag > 0) & (np.abs(s) / (2 * np.pi) < 5)]
    return float(-s[0].real / abs(s[0]))


def offline_zeta(ctrl, rate: float, duration: float, t_tap: float, impulse: float,
                 delay: float) -> tuple[float, float, np.ndarray]:
    """The same controller against the same VirtualPlant, ideal timing, in-process: sample
    at k T, the command takes effect ``delay`` later (the loop's median read-to-write)."""
    from fsms import load_params
    from fsms.realtime.conditioning import Estimator, tip_per_strain
    from fsms.realtime.experiments import decay_damping
    from fsms.sensors import adc
    from fsms.simulate.plant import VirtualPlant

    rig = load_params(RIG)
    plant = VirtualPlant(rig)
    est = Estimator(rig.sensors, rate, tip_per_strain(plant.model))
    ctrl.reset()
    T = 1.0 / rate
    n = int(duration * rate)
    k_tap = int(math.ceil(t_tap * rate - 1e-9))
    u, qf = 0.0, np.zeros(n)
    for k in range(n):
        if k == k_tap:
            plant.tap(impulse)
        v = adc(plant.sample()[:3], rig.sensors)
        y = {"pot": float(v[0]), "acc": float(v[1]), "gauge": float(v[2])}
        e = est.update(y)
        cmd = float(np.clip(ctrl.update(k * T, {**y, **e})["Va"], -5.0, 5.0))
        plant.advance(delay, u)
        plant.advance(T - delay, cmd)
        u = cmd
        qf[k] = e["tip_displacement"]
    t = np.arange(n) * T
    f, z, _ = decay_damping(t, qf, t_tap, rate)
    return f, z, qf[t > t_tap]


def decay_runs(rate: float, tmp: Path, duration: float = 16.0) -> list[dict]:
    from fsms import build_model, load_params
    from fsms.identify.decay import damping_from_decay
    from fsms.realtime import DecayTest, builtin_controller, read_log, run
    from fsms.realtime.experiments import decay_damping

    model = build_model(load_params(RIG))
    rows = []
    for label, law, gain in (("off", "off", None), ("strain G=0.3", "strain", 0.3),
                             ("coupling g=1.0", "coupling", 1.0)):
        ctrl = builtin_controller(law, gain, 1 / rate, model=model if law == "coupling"
                                  else None)
        path = tmp / f"decay_{law}.h5"
        res = run(rig=RIG, controller=ctrl, rate_hz=rate, duration=duration, log=path,
                  experiment=DecayTest(impulse=0.15, t_tap=1.0))
        log = read_log(path)
        f_rt, z_rt, _ = decay_damping(log.t, log["tip_displacement"], 1.0, rate)
        sel = log.t > 1.0
        try:
            fit = damping_from_decay(np.asarray(log["tip_displacement"])[sel], rate, method="nls")
            z_nls = float(fit.modes[0].zeta)
        except Exception as exc:  # noqa: BLE001 - report, do not stop the benchmark
            z_nls = f"failed: {exc}"
        delay = float(np.median(log["compute"]))
        ctrl2 = builtin_controller(law, gain, 1 / rate, model=model if law == "coupling"
                                   else None)
        f_off, z_off, qf_off = offline_zeta(ctrl2, rate, duration, 1.0, 0.15, delay)
        try:
            z_off_nls = float(damping_from_decay(qf_off, rate, method="nls").modes[0].zeta)
        except Exception as exc:  # noqa: BLE001
            z_off_nls = f"failed: {exc}"
        # the acceptance's reference: the same law and gain in `fsms control` (closed_loop
        # on the servoed plant, its own Kalman estimate and decay analysis of the true q_f1).
        # Its tap is an ideal impulse: 0.15 N s would saturate the servo (joint ~6 rad), so
        # it runs at its default 5 mN s, in the linear regime like the loop's 8 ms tap.
        z_ctl = "–"
        if law in ("off", "coupling"):
            from fsms.control.workflow import control_run

            c = control_run(load_params(RIG), "coupling", gain=1.0 if law == "coupling"
                            else 0.0, duration=duration - 1.0, rate=rate)
            z_ctl = c["zeta_closed"] if law == "coupling" else c["zeta_open"]
        rows.append({"controller": label, "stop_reason": res.stop_reason,
                     "zeta_fsms_control": z_ctl,
                     "f_hz": f_rt, "zeta_rt": z_rt, "zeta_rt_nls": z_nls,
                     "zeta_offline": z_off, "zeta_offline_nls": z_off_nls,
                     "zeta_linear": linear_zeta(gain, rate)
                     if law == "strain" else (linear_zeta(0.0, rate) if law == "off"
                                              else None),
                     "overruns": res.overruns, "jitter_p99_us": res.jitter_p99_us})
    return rows


# ---------------------------------------------------------------- 3. SIGKILL


def _children(pid: int) -> dict[str, int]:
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                st = fh.read()
        except OSError:
            continue
        comm = st[st.index("(") + 1: st.rindex(")")]
        ppid = int(st[st.rindex(")") + 2:].split()[1])
        if ppid == pid:
            out[comm] = int(d)
    return out


def sigkill_run(tmp: Path, victim: str, after: float = 10.0, duration: float = 12.0) -> dict:
    from fsms.realtime import read_log

    log = tmp / f"kill_{victim}.h5"
    p = subprocess.Popen([sys.executable, "-m", "fsms.cli", "rt", "run", "--duration",
                          str(duration), "--log", str(log), "--law", "strain", "--gain", "0.3",
                          "--experiment", "decay", "--json"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    t_end = time.monotonic() + 120
    while not log.exists() and time.monotonic() < t_end:
        time.sleep(0.01)
    t_start = time.monotonic()
    time.sleep(after)
    kids = _children(p.pid)
    os.kill(kids[victim], signal.SIGKILL)
    out, err = p.communicate(timeout=120)
    d = read_log(log)
    return {"victim": victim, "killed_after_s": time.monotonic() - t_start,
            "exit_code": p.returncode, "samples": int(d.t.size),
            "seconds_logged": float(d["t_read"][-1]) if d.t.size else 0.0,
            "missed": int(np.sum(d["missed"])), "stop_reason": d.stop_reason,
            "status": d.attrs.get("status"),
            "cli_json": json.loads(out) if out.strip() else None, "stderr": err.strip()}


# ---------------------------------------------------------------- 4. identification


def noise_identify(tmp: Path, duration: float = 60.0) -> dict:
    from fsms import build_model, load_params
    from fsms.linear import transfer_function
    from fsms.realtime import NoiseExcitation, run

    log = tmp / "noise.h5"
    res = run(rig=RIG, rate_hz=1000.0, duration=duration, log=log,
              experiment=NoiseExcitation(rms=0.5, f_lo=0.5, f_hi=60.0, seed=1))
    r = subprocess.run([sys.executable, "-m", "fsms.cli", "identify", str(log), "--input",
                        "Va", "--output", "gauge", "--n-poles", "4", "--n-zeros", "3", "--fmax",
                        "50", "--json"], capture_output=True, text=True, timeout=600)
    ident = json.loads(r.stdout) if r.returncode == 0 else {"error": r.stderr}
    h = transfer_function(build_model(load_params(RIG)), "Va", "gauge")
    truth = [m["f_hz"] for m in h.modes()][:2]
    found = [m["f_hz"] for m in ident.get("modes", [])]
    errs = [min(abs(f - t) / t for f in found) if found else None for t in truth]
    return {"stop_reason": res.stop_reason, "overruns": res.overruns,
            "identified_hz": found, "identified_zeta": [m["zeta"] for m in
                                                       ident.get("modes", [])],
            "rig_hz": truth, "rel_error": errs, "fit_percent": ident.get("fit_percent")}


# ---------------------------------------------------------------- report


def fmt_us(v) -> str:
    return "–" if v is None else (f"{v:.0f}" if v >= 100 else f"{v:.1f}")


def report(data: dict) -> str:
    L = ["# Real-time loop", "",
         "## Real-time loop benchmark (`benchmarks/bench_realtime.py`)", "",
         f"Run on {data['host']} ({data['cpus']} CPUs), {data['date']}; virtual rig "
         f"`{RIG}`; load average at the start {data['load_start']}.  Other jobs shared the "
         "machine; *steal* is the time the hypervisor kept the VM's CPUs from running "
         "during each run (from /proc/stat), which is where the long stalls come from.", "",
         f"### 1. Timing, {data['duration']:g} s per run", "",
         "| loop | rate | policy | jitter p50 / p99 / p99.9 / max [µs] | lateness p99 / "
         "max [µs] | compute p50 / p99 [µs] | deadlines missed (overruns + skipped) | stale "
         "| steal cpu0 / cpu1 [ms] | stop |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in data["timing"]:
        st = s.get("steal_ms", {})
        law = f" ({s['law']} law)" if s.get("law") and "peer" not in name else ""
        L.append(f"| {name}{law} | {s['rate_hz']:g} Hz | {s.get('policy', '–')} | "
                 f"{fmt_us(s['jitter_p50_us'])} / {fmt_us(s['jitter_p99_us'])} / "
                 f"{fmt_us(s['jitter_p999_us'])} / {fmt_us(s['jitter_max_us'])} | "
                 f"{fmt_us(s['lateness_p99_us'])} / {fmt_us(s['lateness_max_us'])} | "
                 f"{fmt_us(s['compute_p50_us'])} / {fmt_us(s['compute_p99_us'])} | "
                 f"{s.get('deadlines_missed', s['overruns'])} "
                 f"({100 * s['overrun_fraction']:.3f} %: {s['overruns']} + "
                 f"{s.get('missed_periods', 0)}) | "
                 f"{s.get('stale_samples', '–')} | {st.get('cpu0', 0):.0f} / "
                 f"{st.get('cpu1', 0):.0f} | {s.get('stop_reason', '–')} |")
    if data.get("refused_off"):
        L += ["", f"*fsms, realtime off* (the fallback without SCHED_FIFO or pinning) at "
              f"1 kHz was refused by the dry run: {data['refused_off']}."]
    L += ["", "Jitter is |period - T| of consecutive cycle starts; an overrun is a cycle that "
          "ended after the next deadline; a cycle that starts more than a period late skips "
          "the deadlines it missed (counted: *skipped*), so one stall of L ms costs about "
          "L/T deadlines, as it does a loop that does nothing; *stale* counts virtual-rig "
          "samples served extrapolated because the plant process was late."]
    floors = data.get("floors", {})
    if floors:
        L += ["", "### Against the machine's floor", "",
              "Each fsms run follows, in the same run of this script, two bare SCHED_FIFO "
              "sleep/spin loops that do nothing (sleep until 0.2 ms - at most a quarter "
              "period - before the deadline, then spin; a deadline is missed when its cycle "
              "starts more than a period late), one pinned to the loop's CPU and "
              "memory-locked like the fsms loop, one neither: what the VM does to a loop "
              "with no work.  Acceptance: fsms misses <= 1.5 x the better floor + 0.05 % "
              "(1 kHz) / + 0.2 % (5 kHz).", "",
              "| fsms run | floor pinned | floor unpinned | fsms | fsms / better floor | "
              "limit | met | where fsms's misses came from |",
              "|---|---|---|---|---|---|---|---|"]
        for name, s in data["timing"]:
            fl = floors.get(str(s["rate_hz"]))
            if not fl or "realtime off" in name or "peer" in name:
                continue
            best = min(f["fraction"] for f in fl)
            frac = s["overrun_fraction"]
            slack = SLACK.get(s["rate_hz"])
            limit = f"{100 * (1.5 * best + slack):.3f} %" if slack is not None else "–"
            met = "–" if slack is None else ("yes" if frac <= 1.5 * best + slack else "no")
            ratio = f"{frac / best:.2f}" if best > 0 else "– (floor 0)"
            causes = ", ".join(f"{k} {v}" for k, v in s.get("causes", {}).items() if v)
            L.append(f"| {name} {s['rate_hz']:g} Hz ({s.get('law', 'strain')}) | "
                     f"{100 * fl[0]['fraction']:.3f} % | {100 * fl[1]['fraction']:.3f} % | "
                     f"{100 * frac:.3f} % | {ratio} | {limit} | {met} | {causes or '–'} |")
    if "decay" in data:
        L += ["",
              "### 2. Closed-loop decay of the 2 Hz mode (Figs. 8-9), 1 kHz", "",
              "zeta of tip_displacement after the tap, by `fsms.identify.damping_from_decay` "
              "(NLS, what `fsms damping LOG --signal tip_displacement` computes) and by a quick "
              "log-decrement, for the "
              "real-time run and for the same controller offline (the loop's timing, in "
              "process); *fsms control* is `fsms control --law coupling --gain 1` (its open-loop "
              "run for *off*; an ideal 5 mN s tap: linear regime, as the loop's 0.15 N s "
              "half-sine tap of 8 ms is); the ratios are real-time NLS over each.", "",
              "| controller | f [Hz] | zeta real-time NLS (log-dec) | zeta offline NLS "
              "(log-dec) | zeta fsms control | zeta linear theory | real-time / offline | "
              "real-time / fsms control |",
              "|---|---|---|---|---|---|---|---|"]

        def num(v):
            return v if isinstance(v, str) else f"{v:.4f}"

        for r in data["decay"]:
            lin = "–" if r["zeta_linear"] is None else f"{r['zeta_linear']:.4f}"
            a, b = r["zeta_rt_nls"], r.get("zeta_offline_nls", r["zeta_offline"])
            c = r.get("zeta_fsms_control", "–")

            def ratio(x, y):
                return f"{x / y:.3f}" if not isinstance(x, str) and not isinstance(y, str) else "–"

            L.append(f"| {r['controller']} | {r['f_hz']:.4f} | {num(a)} ({r['zeta_rt']:.4f}) | "
                     f"{num(b)} ({r['zeta_offline']:.4f}) | {num(c)} | {lin} | {ratio(a, b)} | "
                     f"{ratio(a, c)} |")
    if "sigkill" in data:
        L += ["", "### 3. SIGKILL during a 12 s run, 10 s after it started", "",
              "*seconds logged* is the measured time (`t_read`) of the last sample in the file.",
              "", "| process killed | samples in the log | deadlines skipped | seconds logged | "
              "stop reason | CLI exit |", "|---|---|---|---|---|---|"]
        for r in data["sigkill"]:
            L.append(f"| {r['victim']} | {r['samples']} | {r.get('missed', 0)} | "
                     f"{r['seconds_logged']:.3f} | {r['stop_reason']} | {r['exit_code']} |")
    if "identify" in data:
        n = data["identify"]
        L += ["", "### 4. Identification from a 60 s random-noise run", "",
              f"`fsms identify LOG --input Va --output gauge --n-poles 4 --n-zeros 3 --fmax 50`: "
              f"modes {', '.join(f'{f:.4f}' for f in n['identified_hz'])} Hz (zeta "
              f"{', '.join(f'{z:.4f}' for z in n['identified_zeta'])}); the rig's linear modes "
              f"{', '.join(f'{f:.4f}' for f in n['rig_hz'])} Hz; relative errors "
              f"{', '.join(f'{100 * e:.2f} %' for e in n['rel_error'] if e is not None)}; "
              f"simulation fit {n['fit_percent']:.1f} %.", ""]
    return "\n".join(L)


SECTIONS = ("timing", "decay", "kill", "identify")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rates", default="1000,2000,5000")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help="comma-separated subset of " + ", ".join(SECTIONS) + "; a subset "
                    "prints its report (and --json) instead of rewriting docs/bench-realtime.md")
    ap.add_argument("--out", default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    sections = [x.strip() for x in args.sections.split(",") if x.strip()]
    bad = [x for x in sections if x not in SECTIONS]
    if bad:
        ap.error(f"unknown section(s) {', '.join(bad)}; expected {', '.join(SECTIONS)}")
    out = args.out or (str(ROOT / "docs" / "bench-realtime.md")
                       if set(sections) == set(SECTIONS) else None)
    tmp = Path(tempfile.mkdtemp(prefix="fsms-bench-rt-"))
    data = {"host": platform.node() or "?", "cpus": os.cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M"), "duration": args.duration,
            "load_start": round(os.getloadavg()[0], 2), "timing": [], "floors": {}}
    if "timing" in sections:
        for rate in rates:
            # the floors right before the run they are compared with
            fl = [machine_floor(rate, args.duration, pinned=True),
                  machine_floor(rate, args.duration, pinned=False)]
            data["floors"][str(rate)] = fl
            law = "coupling" if rate == 1000.0 else "strain"
            s = timing_run(rate, args.duration, tmp, law=law)
            data["timing"].append(("fsms", s))
            print(f"{rate:g} Hz: floor pinned {100 * fl[0]['fraction']:.3f} %, unpinned "
                  f"{100 * fl[1]['fraction']:.3f} %; fsms ({law}) p99 "
                  f"{s['jitter_p99_us']:.1f} µs, deadlines missed {s['deadlines_missed']} "
                  f"({100 * s['overrun_fraction']:.3f} %), {s['causes']}, stop "
                  f"{s['stop_reason']}", flush=True)
        if 1000.0 in rates:
            try:
                s = timing_run(1000.0, args.duration, tmp, realtime="off")
                data["timing"].append(("fsms, realtime off", s))
                print(f"fsms realtime off: p99 {s['jitter_p99_us']:.1f} µs", flush=True)
            except ValueError as exc:  # the dry run refused the rate: that is the result
                data["refused_off"] = str(exc)
                print(f"fsms realtime off: refused: {exc}", flush=True)
            work = data["timing"][0][1]["compute_p50_us"] * 1e-6
            s = naive_peer(1000.0, args.duration, work)
            data["timing"].append(("peer: time.sleep loop", s))
            print(f"peer: p99 {s['jitter_p99_us']:.1f} µs", flush=True)
    if "decay" in sections:
        data["decay"] = decay_runs(1000.0, tmp)
        for r in data["decay"]:
            print(r, flush=True)
    if "kill" in sections:
        data["sigkill"] = [sigkill_run(tmp, "fsms-rt-loop"), sigkill_run(tmp, "fsms-rt-log")]
        for r in data["sigkill"]:
            print({k: v for k, v in r.items() if k != "cli_json"}, flush=True)
    if "identify" in sections:
        data["identify"] = noise_identify(tmp)
        print(data["identify"], flush=True)
    text = report(data)
    if out:
        Path(out).write_text(text + "\n")
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1, default=str))
    print(text)


if __name__ == "__main__":
    main()
