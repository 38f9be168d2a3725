"""What the real-time processes ask of the operating system (a leaf: no fsms imports but
the errors).

* :class:`RealtimeSettings` and :func:`realtime_setup`: ``SCHED_FIFO`` priority, CPU
  pinning, ``mlockall``, 1 ns timer slack, applied by each real-time process to itself.
  Where the OS refuses (no ``CAP_SYS_NICE``/rtprio limit, one CPU, not Linux) the process
  runs at normal priority and the report says why; mode ``on`` makes that an error,
  ``off`` skips it.
* :func:`wait_until`: hybrid sleep/spin to a ``CLOCK_MONOTONIC`` deadline.
* :func:`set_process_name`, :func:`parent_death_signal`: names that ``ps`` shows, and a
  signal from Linux when the parent process dies.
* :func:`mp_context`: the multiprocessing start method of every helper process.
* :func:`machine_lock` / :func:`release_lock`: one real-time run per machine.
"""

from __future__ import annotations

import errno
import multiprocessing as mp
import os
import signal
import stat
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import InputError

__all__ = ["RealtimeSettings", "machine_lock", "mp_context", "parent_death_signal",
           "realtime_setup", "release_lock", "set_process_name", "wait_until"]

_PR_SET_PDEATHSIG, _PR_SET_NAME, _PR_SET_TIMERSLACK = 1, 15, 29


def mp_context():
    """``fork`` where available (children inherit compiled kernels), else ``spawn``."""
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


def _libc():
    """The C library through ctypes, or None where it cannot be loaded."""
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True)
    except Exception:  # noqa: BLE001
        return None


def set_process_name(name: str) -> None:
    """Name the process (``/proc/<pid>/comm``) so that it can be found and killed."""
    try:
        _libc().prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except Exception:  # noqa: BLE001 - cosmetic
        pass


def parent_death_signal(sig: int = signal.SIGTERM) -> None:
    """Ask Linux to send ``sig`` to this process when its parent dies (no-op elsewhere)."""
    try:
        _libc().prctl(_PR_SET_PDEATHSIG, sig, 0, 0, 0)
    except Exception:  # noqa: BLE001
        pass


@dataclass(frozen=True)
class RealtimeSettings:
    """How hard the OS is asked for real time (see the module docstring)."""

    mode: str = "auto"           # auto | on | off
    priority: int = 80           # SCHED_FIFO priority of the loop
    plant_priority: int = 70     # ... and of the virtual plant
    loop_cpu: int | None = None  # default: the last allowed CPU
    plant_cpu: int | None = None  # default: the first allowed CPU
    spin_us: float | None = None  # spin before each deadline; default min(150 µs, T/4)
                                  # with SCHED_FIFO, min(400 µs, T/2) without
    lock_memory: bool = True
    max_catchup: int = 1         # a cycle starting later than this many periods skips the
                                 # deadlines it missed instead of catching up on them

    def __post_init__(self):
        if self.mode not in ("auto", "on", "off"):
            raise InputError(f"--realtime must be auto, on or off (got {self.mode!r})")
        if not 1 <= self.priority <= 99 or not 1 <= self.plant_priority <= 99:
            raise InputError("real-time priorities must be 1..99")
        if self.spin_us is not None and not (0 <= self.spin_us <= 1e5):
            raise InputError(f"spin_us must be 0..100000 (got {self.spin_us})")
        if not (isinstance(self.max_catchup, int) and self.max_catchup >= 1):
            raise InputError(f"max_catchup must be an integer >= 1 (got {self.max_catchup})")

    def for_process(self, role: str) -> dict[str, Any] | None:
        """The settings of the ``loop`` or the ``plant`` process (None: mode off)."""
        if self.mode == "off":
            return None
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        if role == "loop":
            cpu = self.loop_cpu if self.loop_cpu is not None else (cpus[-1] if cpus else None)
            prio = self.priority
        else:
            # the first CPU, away from the loop's: sharing the loop's CPU (plant_cpu = the
            # loop's) was measured and rejected, docs/decisions.md RT22-2
            cpu = self.plant_cpu if self.plant_cpu is not None else (cpus[0] if cpus else None)
            prio = self.plant_priority
        return {"mode": self.mode, "priority": prio, "cpu": cpu, "n_cpus": len(cpus),
                "lock_memory": self.lock_memory}


def realtime_setup(rt: Mapping[str, Any] | None, *, name: str) -> dict[str, Any]:
    """Apply real-time settings to the calling process; a report of what took effect.

    Raises ``RuntimeError`` when ``rt['mode'] == 'on'`` and the OS refuses.
    """
    set_process_name(name)
    report: dict[str, Any] = {"process": name, "pid": os.getpid(), "policy": "SCHED_OTHER",
                              "priority": 0, "cpu": None, "mlock": False, "notes": []}
    libc = _libc()
    try:  # 1 ns timer slack: sleeps end when asked, not up to 50 µs later
        if libc is not None and libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
            report["timer_slack_ns"] = 1
    except Exception:  # noqa: BLE001
        libc = None
    if not rt:
        report["notes"].append("real-time settings off")
        return report
    strict = rt.get("mode") == "on"
    problems = []
    if rt.get("n_cpus", 2) < 2:
        problems.append("only one CPU: a SCHED_FIFO loop would starve the other processes")
    else:
        if rt.get("cpu") is not None and hasattr(os, "sched_setaffinity"):
            try:
                os.sched_setaffinity(0, {int(rt["cpu"])})
                report["cpu"] = int(rt["cpu"])
            except OSError as exc:
                problems.append(f"CPU pinning refused ({exc.strerror})")
        if hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(rt["priority"])))
                report["policy"] = "SCHED_FIFO"
                report["priority"] = int(rt["priority"])
            except OSError as exc:
                problems.append(f"SCHED_FIFO refused ({exc.strerror}; needs root, "
                                "CAP_SYS_NICE or an rtprio limit)")
        else:
            problems.append("no SCHED_FIFO on this OS")
    if rt.get("lock_memory") and libc is not None:
        try:
            if libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
                report["mlock"] = True
            else:
                import ctypes

                problems.append(f"mlockall refused (errno {ctypes.get_errno()})")
        except Exception:  # noqa: BLE001
            problems.append("mlockall unavailable")
    report["notes"] += problems
    if strict and report["policy"] != "SCHED_FIFO":
        raise RuntimeError("real-time scheduling not available: " + "; ".join(problems))
    return report


def wait_until(deadline_ns: int, spin_ns: int) -> None:
    """Sleep until ``spin_ns`` before ``deadline_ns`` (monotonic ns), then spin."""
    rem = deadline_ns - time.monotonic_ns()
    if rem > spin_ns:
        time.sleep((rem - spin_ns) * 1e-9)
    while time.monotonic_ns() < deadline_ns:
        pass


# ---------------------------------------------------------------- one run per machine


LOCK_NAME = "fsms-realtime.lock"


def _open_lock(path: str) -> tuple[int, bool]:
    """Open the lock file without following a symlink, without truncating, without
    blocking on a FIFO; ``(fd, ours)``, ``ours`` when we may write our pid into it (a
    regular file of ours with one link).  Another user's lock file is opened read-only
    (``flock`` works on that too).  A symlink or a non-regular file: :class:`InputError`."""
    base = os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, base | os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            fd = None
        elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            try:
                fd = os.open(path, base | os.O_RDONLY)
            except OSError as exc2:
                if exc2.errno != errno.ELOOP:
                    raise InputError(f"cannot open the real-time lock {path} "
                                     f"({exc2.strerror})") from None
                fd = None
        else:
            raise InputError(f"cannot open the real-time lock {path} ({exc.strerror})") \
                from None
    if fd is None:
        raise InputError(f"the real-time lock {path} is a symbolic link: refusing to "
                         "follow it (remove it if it is not yours)")
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise InputError(f"the real-time lock {path} is not a regular file: refusing it")
    ours = hasattr(os, "getuid") and st.st_uid == os.getuid() and st.st_nlink == 1
    return fd, ours


def machine_lock(timeout: float, on_event=None):
    """One real-time run per machine: an exclusive ``flock`` on ``fsms-realtime.lock`` in
    the temp dir, shared by all users (two SCHED_FIFO loops pinned to the same CPU would
    starve each other).  Opened with ``O_NOFOLLOW`` and never truncated through a link
    (:func:`_open_lock`).  Waits up to ``timeout`` s for another run to finish; the open
    file (None where there is no ``flock``), for :func:`release_lock`."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    path = os.path.join(tempfile.gettempdir(), LOCK_NAME)
    fd, ours = _open_lock(path)
    mode = os.O_ACCMODE & fcntl.fcntl(fd, fcntl.F_GETFL)
    ours = ours and mode == os.O_RDWR
    fh = os.fdopen(fd, "r+" if mode == os.O_RDWR else "r")
    t_end = time.monotonic() + timeout
    told = False
    while True:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() > t_end:
                fh.seek(0)
                holder = fh.read(32).strip() or "?"
                fh.close()
                raise InputError(f"another real-time run (pid {holder}) holds this machine "
                                 f"({path}); waited {timeout:g} s") from None
            if not told and on_event is not None:
                on_event({"t": None, "kind": "waiting",
                          "reason": "another real-time run is active; waiting for it"})
                told = True
            time.sleep(0.1)
    if ours:  # our own single-link file: the pid of the holder, for the message above
        try:
            fh.seek(0)
            fh.truncate()
            fh.write(str(os.getpid()))
            fh.flush()
        except OSError:
            pass
    return fh


def release_lock(lock) -> None:
    """Release what :func:`machine_lock` returned (None is fine)."""
    if lock is None:
        return
    try:
        import fcntl

        fcntl.flock(lock, fcntl.LOCK_UN)
    except (ImportError, OSError):
        pass
    lock.close()
