"""Start-up cost of fsms: CPU time of a fresh process that imports it or runs a light command.

Each case runs ``--repeat`` times (default 10) after one warm-up run (byte code and the OS
file cache warm); the CPU time of a run is the user + system time the child used
(``resource.getrusage(RUSAGE_CHILDREN)`` before and after).  The median is reported with
the range, side by side with ``python -c "import control"`` (python-control, which fsms
depends on, as a yardstick).  The fsms commands are run as the ``fsms`` console script does
(``fsms.cli.main``), from this tree's ``src``.

    python benchmarks/bench_startup.py [--repeat 10] [--out docs/bench-startup.md]
    git archive <commit> src | tar -x -C /tmp/base      # another commit, measured alongside
    python benchmarks/bench_startup.py --baseline /tmp/base/src --baseline-label 'main <commit>'

Prints a markdown table and writes it, with the date, machine and load average, to
``--out``.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_CLI = "import sys; from fsms.cli import main; sys.argv[0] = 'fsms'; sys.exit(main())"

CASES = [
    ('python -c "import fsms"', ["-c", "import fsms"]),
    ('python -c "import fsms.params"', ["-c", "import fsms.params"]),
    ("fsms --help", ["-c", _CLI, "--help"]),
    ("fsms --version", ["-c", _CLI, "--version"]),
    ("fsms params", ["-c", _CLI, "params"]),
    ('python -c "import control"', ["-c", "import control"]),
]


def cpu_seconds(args: list[str], env: dict[str, str]) -> float:
    """User + system CPU time of one child process running ``python *args``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    res = subprocess.run([sys.executable, *args], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, timeout=300)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{res.stderr}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "bench-startup.md")
    ap.add_argument("--src", type=Path, default=ROOT / "src",
                    help="the fsms source tree to measure (e.g. an export of another commit)")
    ap.add_argument("--print-only", action="store_true", help="do not write --out")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a second source tree measured alongside (e.g. an export of main)")
    ap.add_argument("--baseline-label", default="baseline")
    opts = ap.parse_args(argv)
    trees = [opts.src] + ([opts.baseline] if opts.baseline else [])
    load_before = os.getloadavg()
    rows = []
    for label, args in CASES:
        row = [label]
        for tree in trees:
            env = dict(os.environ, PYTHONPATH=str(tree))
            cpu_seconds(args, env)  # warm-up
            times = [cpu_seconds(args, env) for _ in range(opts.repeat)]
            row.append((statistics.median(times), min(times), max(times)))
        rows.append(row)
    load_after = os.getloadavg()
    ref = rows[-1][1][0]
    head = "| command | CPU median | range | / `import control` |"
    if opts.baseline:
        head += f" {opts.baseline_label}: median | range |"
    table = [head, "|" + "---|" * (head.count("|") - 1)]
    for label, (med, lo, hi), *base in rows:
        line = (f"| `{label}` | {med * 1e3:.0f} ms | {lo * 1e3:.0f}–{hi * 1e3:.0f} ms "
                f"| {med / ref:.2f} |")
        for bmed, blo, bhi in base:
            line += f" {bmed * 1e3:.0f} ms | {blo * 1e3:.0f}–{bhi * 1e3:.0f} ms |"
        table.append(line)
    text = "\n".join(table)
    print(text)
    if opts.print_only:
        return 0
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load = lambda la: " / ".join(f"{x:.2f}" for x in la)  # noqa: E731
    opts.out.write_text(
        "# Start-up benchmark\n\n"
        "`benchmarks/bench_startup.py`: CPU time (user + system, "
        "`resource.getrusage(RUSAGE_CHILDREN)`) of a fresh Python process, median of "
        f"{opts.repeat} runs after one warm-up, from this tree's `src`.  The `fsms` commands "
        "run `fsms.cli.main` as the console script does."
        + (f"  Baseline: {opts.baseline_label}, the same commands from another tree."
           if opts.baseline else "") + "\n\n"
        f"- date: {stamp}\n- machine: {machine()}\n"
        f"- load average (1/5/15 min) before: {load(load_before)}, after: "
        f"{load(load_after)} (other sessions share the machine: CPU time, not wall "
        "time, is measured for that reason)\n\n" + text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
