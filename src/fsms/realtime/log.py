"""Run logs: a shared-memory sample ring, the streaming HDF5 writer, and the reader.

The loop process appends one row per cycle to a :class:`SampleRing` (shared memory, no
locks: one writer, readers follow its counter).  A separate logger process
(:func:`logger_main`) drains the ring into HDF5 and flushes at least every
``flush_interval`` (default 50 ms), so a run killed at any moment leaves a file that opens
with everything up to the last flush; when the loop process dies the logger is still
alive and finishes the file properly.

File layout (``format = "fsms-rt-run"``)::

    /samples/<signal>   1-D float64, one value per loop cycle, attrs unit, description;
                        the names and units are :mod:`fsms.names`' (the same as in a
                        simulation result): :func:`signal_schema` lists them
                        (t in s is the nominal sample time k/fs; t_read the measured one)
    /config             JSON text: the run's full configuration (rig, DAQ, controller,
                        safety, experiment, loop, real-time settings)
    root attributes     format, version, fs (Hz; ``rate_hz`` kept as a copy for readers of
                        version 1), started, status (running | done),
                        n_samples (valid samples at the last flush), stop_reason,
                        summary (JSON: timing statistics), events (JSON list)

Every 1-D dataset under ``/samples`` has ``n_samples`` valid entries; a file whose writer
was killed between a resize and the next flush may hold a few more in some datasets —
:func:`read_log` (and :func:`repair_log`) cut them to the common length.

Version 1 logs named the strain-gauge estimate of the tip displacement ``q_f`` (the name
of a modal coordinate); version 2 calls it ``tip_displacement``.  :func:`read_log` reads
both under the new name, and ``log['q_f']`` still works with a DeprecationWarning.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .. import names as sn
from .._jsonable import dumps as json_dumps
from ..errors import InputError
from .rtos import set_process_name

__all__ = ["ESTIMATES", "FORMAT", "LogData", "SampleRing", "check_log_path", "read_log",
           "repair_log", "signal_schema", "timing_summary"]

FORMAT = "fsms-rt-run"
VERSION = 2

# ---------------------------------------------------------------- schema

#: bookkeeping written before the inputs, and the loop's estimates and commands after them
TIMING = ("t", "t_read", "period", "lateness", "compute", "compute_cpu", "overrun", "missed",
          "state")
ESTIMATES = ("q_r1", "qd_r1", "strain", "tip_displacement")
COMMANDS = ("u_ctrl", "excitation", "Va", "controller_on", "tap")

# what a run log's signal is when it differs from the registry's general description
_LOG_DESCRIPTIONS = {
    "t": "nominal sample time k/fs",
    "pot": "potentiometer (ADC)", "acc": "accelerometer chain (ADC)",
    "gauge": "strain-gauge bridge (ADC)",
    "q_r1": "joint angle estimate", "qd_r1": "joint rate estimate",
    "strain": "strain at the gauge",
    "tip_displacement": "tip displacement estimated from the gauge (the first locked "
                        "mode's tip displacement per strain)",
    "Va": "command written to the DAC (servo reference)",
}


def signal_schema(inputs: Sequence[str], units: Mapping[str, str] | None = None
                  ) -> tuple[tuple[str, ...], dict[str, dict[str, str]]]:
    """The columns of a run log and each one's unit and description.

    ``inputs`` are the DAQ's input channels (``units`` their units when the DAQ says);
    every other column is a registered signal.  Returns ``(names, {name: {unit,
    description}})`` in column order.
    """
    units = dict(units or {})
    names = TIMING + tuple(inputs) + ESTIMATES + COMMANDS
    out = {}
    for n in names:
        if sn.is_known(n):
            unit, desc = sn.unit(n), _LOG_DESCRIPTIONS.get(n, sn.describe(n))
        else:  # a DAQ channel the registry does not know (its own name and unit)
            unit, desc = "", "input"
        if n in inputs and units.get(n):
            unit = units[n]
        out[n] = {"unit": unit, "description": desc}
    return names, out


# ---------------------------------------------------------------- shared-memory ring


class SampleRing:
    """Fixed-size ring of float64 rows in shared memory (one writer, many readers).

    ``count`` (total rows ever pushed) lives in the header; a row is complete before the
    counter moves past it.  A reader whose cursor falls more than ``capacity`` rows behind
    has lost data (:meth:`read_since` reports it).
    """

    def __init__(self, names: Sequence[str], capacity: int, *, _shm=None):
        from multiprocessing import shared_memory

        self.names = tuple(names)
        self.width = len(self.names)
        self.capacity = int(capacity)
        size = 8 * (8 + self.capacity * self.width)
        self._owner = _shm is None
        self.shm = _shm or shared_memory.SharedMemory(create=True, size=size)
        self._header = np.ndarray((8,), dtype=np.int64, buffer=self.shm.buf)
        self.data = np.ndarray((self.capacity, self.width), dtype=np.float64,
                               buffer=self.shm.buf, offset=64)
        if self._owner:
            self._header[:] = 0

    @property
    def count(self) -> int:
        return int(self._header[0])

    def push(self, row) -> None:
        n = self._header[0]
        self.data[n % self.capacity] = row
        self._header[0] = n + 1

    def read_since(self, cursor: int, limit: int | None = None) -> tuple[np.ndarray, int, int]:
        """Rows from ``cursor`` to the current count: (rows, new cursor, rows lost)."""
        end = self.count
        lost = 0
        if end - cursor > self.capacity:
            lost = end - cursor - self.capacity
            cursor = end - self.capacity
        if limit is not None and end - cursor > limit:
            end = cursor + limit
        if end <= cursor:
            return np.empty((0, self.width)), cursor, lost
        i0, i1 = cursor % self.capacity, end % self.capacity
        if i0 < i1 or end - cursor == 0:
            rows = self.data[i0:i1].copy()
        else:
            rows = np.concatenate([self.data[i0:], self.data[:i1]])
        return rows, end, lost

    def latest(self, n: int) -> tuple[np.ndarray, int]:
        """The last ``n`` rows (fewer at the start) and the count they end at."""
        end = self.count
        start = max(0, end - min(n, self.capacity))
        rows, end2, _ = self.read_since(start)
        return rows, end2

    def column(self, name: str) -> int:
        return self.names.index(name)

    def close(self) -> None:
        del self._header, self.data
        try:
            self.shm.close()
            if self._owner:
                self.shm.unlink()
        except (FileNotFoundError, BufferError):
            pass

    def __reduce__(self):  # for spawned processes: attach by name
        return (_attach_ring, (self.names, self.capacity, self.shm.name))


def _attach_ring(names, capacity, shm_name):
    from multiprocessing import shared_memory

    return SampleRing(names, capacity, _shm=shared_memory.SharedMemory(name=shm_name))


# ---------------------------------------------------------------- timing statistics


def timing_summary(period: np.ndarray, compute: np.ndarray, lateness: np.ndarray,
                   overrun: np.ndarray, fs: float, missed=None) -> dict[str, Any]:
    """Per-run timing statistics (µs) from the per-cycle records.

    Period jitter is ``|period - 1/fs|`` (``fs`` the loop rate, Hz) over every cycle after
    the first; lateness is how long after its deadline a cycle started; an overrun is a
    cycle that finished after the next deadline; ``missed`` counts the deadlines skipped
    after long stalls.  ``deadlines_missed`` = overruns + missed is what ``fsms rt run
    --json`` reports as ``overruns``.
    """
    T = 1.0 / fs
    per = np.asarray(period, float)[1:]
    per = per[np.isfinite(per)]
    jit = np.abs(per - T) * 1e6
    comp = np.asarray(compute, float) * 1e6
    late = np.asarray(lateness, float) * 1e6
    n = int(np.size(overrun))

    def pct(a, q):
        return float(np.percentile(a, q)) if np.size(a) else 0.0

    ov = int(np.nansum(np.asarray(overrun, float)))
    ms = int(np.nansum(np.asarray(missed, float))) if missed is not None else 0
    return {
        "cycles": n, "rate_hz": float(fs), "period_us": T * 1e6,
        "overruns": ov, "missed_periods": ms, "deadlines_missed": ov + ms,
        "overrun_fraction": (ov + ms) / (n + ms) if n else 0.0,
        "jitter_p50_us": pct(jit, 50), "jitter_p99_us": pct(jit, 99),
        "jitter_p999_us": pct(jit, 99.9), "jitter_max_us": float(np.max(jit)) if jit.size
        else 0.0,
        "lateness_p50_us": pct(late, 50), "lateness_p99_us": pct(late, 99),
        "lateness_max_us": float(np.max(late)) if late.size else 0.0,
        "compute_p50_us": pct(comp, 50), "compute_p99_us": pct(comp, 99),
        "compute_max_us": float(np.max(comp)) if comp.size else 0.0,
        "period_mean_us": float(np.mean(per) * 1e6) if per.size else 0.0,
    }


# ---------------------------------------------------------------- writer (logger process)


def check_log_path(path: str | os.PathLike) -> Path:
    """The log path if a file can be created there, else ``ValueError`` (one line)."""
    p = Path(path)
    if p.suffix.lower() not in (".h5", ".hdf5"):
        raise InputError(f"--log: the run log is HDF5; give a .h5 path (got '{p}')")
    if p.is_dir():
        raise InputError(f"--log: '{p}' is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--log: cannot write '{p}': directory '{parent}' does not exist")
    existed = p.exists()
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise InputError(f"--log: cannot write '{p}': {exc.strerror or exc}") from None
    if not existed:
        try:
            p.unlink()
        except OSError:
            pass
    return p


class _Writer:
    """Streaming HDF5 writer used inside the logger process."""

    def __init__(self, path: Path, names: Sequence[str], meta: Mapping[str, Mapping],
                 fs: float, config: Mapping[str, Any], chunk: int):
        import h5py

        self.path = path
        self.fh = h5py.File(path, "w")  # default (earliest) format: readable after a kill
        fh = self.fh
        fh.attrs["format"] = FORMAT
        fh.attrs["version"] = VERSION
        fh.attrs["fs"] = float(fs)
        fh.attrs["rate_hz"] = float(fs)  # version-1 name of fs, for old readers
        fh.attrs["started"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        fh.attrs["status"] = "running"
        fh.attrs["n_samples"] = 0
        fh.attrs["stop_reason"] = ""
        fh.attrs["events"] = "[]"
        fh.attrs["summary"] = "{}"
        fh.create_dataset("config", data=json_dumps(config))
        g = fh.create_group("samples")
        self.names = tuple(names)
        self.ds = []
        for name in self.names:
            d = g.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8",
                                 chunks=(chunk,))
            m = meta.get(name, {})
            d.attrs["unit"] = m.get("unit", "")
            d.attrs["description"] = m.get("description", "")
            self.ds.append(d)
        self.n = 0
        self.events: list[dict] = []
        fh.flush()

    def append(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        m = len(rows)
        for j, d in enumerate(self.ds):
            d.resize((self.n + m,))
            d[self.n:self.n + m] = rows[:, j]
        self.n += m

    def flush(self) -> None:
        self.fh.attrs["n_samples"] = self.n
        self.fh.flush()

    def event(self, ev: Mapping[str, Any]) -> None:
        self.events.append(dict(ev))
        self.fh.attrs["events"] = json_dumps(self.events)

    def finish(self, stop_reason: str, summary: Mapping[str, Any]) -> None:
        fh = self.fh
        fh.attrs["stop_reason"] = stop_reason
        fh.attrs["summary"] = json_dumps(summary)
        fh.attrs["status"] = "done"
        fh.attrs["n_samples"] = self.n
        fh.attrs["events"] = json_dumps(self.events)
        fh.flush()
        fh.close()


def logger_main(path: str, ring: SampleRing, meta: Mapping[str, Mapping], fs: float,
                config: Mapping[str, Any], conn, flush_interval: float = 0.05,
                parent_pid: int | None = None, cpus=None) -> None:
    """Main of the logger process: drain ``ring`` into ``path`` until told to finish.

    Messages on ``conn`` (from the supervisor): ``("event", dict)``, ``("config", dict)``
    (replaces /config), ``("finish", stop_reason, extra_summary)``.  Replies
    ``("done", summary)`` after closing the file.  Finishes on its own when the
    supervisor disappears.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the supervisor's handler
    set_process_name("fsms-rt-log")
    if cpus:  # off the loop's CPU: file I/O there would delay the loop's wake-ups
        try:
            os.sched_setaffinity(0, cpus)
        except OSError:
            pass
    names = ring.names
    w = _Writer(Path(path), names, meta, fs, config,
                chunk=max(256, min(65536, int(fs))))
    cols = {n: i for i, n in enumerate(names)}
    keep = {k: [] for k in ("period", "compute", "lateness", "overrun", "missed", "stale")
            if k in cols}
    cursor = 0
    lost = 0
    buf: list[np.ndarray] = []  # rows read from the ring since the last flush
    last_flush = time.monotonic()
    finish = None
    try:
        while True:
            if conn.poll(flush_interval / 2):
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    msg = ("finish", "supervisor process died", {})
                if msg[0] == "event":
                    w.event(msg[1])
                elif msg[0] == "config":
                    del w.fh["config"]
                    w.fh.create_dataset("config", data=json_dumps(msg[1]))
                elif msg[0] == "finish":
                    finish = msg
            elif parent_pid is not None and os.getppid() != parent_pid:
                finish = ("finish", "supervisor process died", {})
            rows, cursor, l = ring.read_since(cursor)
            if finish is not None and finish[1] == "supervisor process died":
                rows, cursor, l = _drain_to_stop(ring, cursor, rows, l, cols, w)
            lost += l
            if len(rows):
                buf.append(rows)
                for k, v in keep.items():
                    v.append(rows[:, cols[k]].copy())
            now = time.monotonic()
            if finish is not None or now - last_flush >= flush_interval:
                # the rows go to the file once per flush, not per read of the ring: half
                # the HDF5 calls, and this process's CPU is time the other CPU of a small
                # VM is busy while the loop runs (docs/decisions.md RT22-4)
                if buf:
                    w.append(buf[0] if len(buf) == 1 else np.concatenate(buf))
                    buf = []
                w.flush()
                last_flush = now
            if finish is not None:
                break
        arrays = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in keep.items()}
        summary = timing_summary(arrays.get("period", np.zeros(0)),
                                 arrays.get("compute", np.zeros(0)),
                                 arrays.get("lateness", np.zeros(0)),
                                 arrays.get("overrun", np.zeros(0)), fs,
                                 arrays.get("missed"))
        summary["samples"] = w.n
        summary["lost_samples"] = lost
        if "stale" in arrays:
            summary["stale_samples"] = int(np.nansum(arrays["stale"]))
        summary.update(finish[2] if len(finish) > 2 else {})
        w.finish(finish[1], summary)
        try:
            conn.send(("done", summary))
        except (OSError, EOFError):
            pass
    except BaseException as exc:  # keep what we have
        try:
            if buf:
                w.append(np.concatenate(buf))
            w.flush()
            w.fh.attrs["stop_reason"] = f"logger error: {type(exc).__name__}: {exc}"
            w.fh.close()
        except Exception:  # noqa: BLE001
            pass
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:  # noqa: BLE001
            pass
        raise


def _drain_to_stop(ring, cursor, rows, lost, cols, w, wait_s: float = 2.0):
    """The supervisor died: the loop zeroes the outputs by itself (parent death); keep
    reading until its last row (state 2, done) or ``wait_s``, then log a stop event with
    the outputs' last state."""
    parts = [rows] if len(rows) else []
    t_end = time.monotonic() + wait_s
    i_state = cols.get("state")

    def done():
        return i_state is not None and parts and parts[-1][-1, i_state] >= 2

    while not done() and time.monotonic() < t_end:
        time.sleep(0.01)
        more, cursor, l = ring.read_since(cursor)
        lost += l
        if len(more):
            parts.append(more)
    rows = np.concatenate(parts) if parts else rows
    ev = {"t": None, "kind": "stop", "reason": "supervisor process died"}
    if len(rows):
        last = rows[-1]
        ev["t"] = float(last[cols["t"]]) if "t" in cols else None
        ev["outputs"] = {"Va": float(last[cols["Va"]])} if "Va" in cols else None
        ev["state"] = ("running", "ramp", "zero")[min(int(last[i_state]), 2)] \
            if i_state is not None else None
    ev["loop_zeroed"] = bool(done())
    w.event(ev)
    return rows, cursor, lost


# ---------------------------------------------------------------- reader


@dataclass(frozen=True)
class LogData:
    """A run log read back (arrays read-only)."""

    path: Path
    fs: float
    samples: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    attrs: Mapping[str, Any]
    config: Mapping[str, Any]
    events: tuple[dict, ...] = ()
    summary: Mapping[str, Any] = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.samples["t"]

    @property
    def stop_reason(self) -> str:
        return str(self.attrs.get("stop_reason", ""))

    @property
    def duration(self) -> float:
        t = self.t
        return float(t[-1] - t[0] + 1.0 / self.fs) if t.size else 0.0

    def __getitem__(self, name: str) -> np.ndarray:
        name = sn.canonical(name)  # q_f (version 1) -> tip_displacement
        if name not in self.samples:
            raise KeyError(f"signal '{name}' not in {self.path.name}; available: "
                           f"{', '.join(self.samples)}")
        return self.samples[name]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready): the samples as lists, units, attributes, config."""
        return {"path": str(self.path), "fs": self.fs,
                "samples": {k: v.tolist() for k, v in self.samples.items()},
                "units": dict(self.units), "attrs": json.loads(json_dumps(dict(self.attrs))),
                "config": json.loads(json_dumps(dict(self.config))),
                "events": [dict(e) for e in self.events], "summary": dict(self.summary)}


def _attr(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _log_json(text: Any, what: str, where: str) -> Any:
    try:
        return json.loads(text or ("[]" if what == "events" else "{}"))
    except (TypeError, ValueError):
        raise InputError(f"{where}attribute {what!r} is not valid JSON") from None


def read_log(path: str | os.PathLike) -> LogData:
    """Read a run log written by the real-time loop (also a crashed one).

    A file that is not such a log, or whose structure is damaged (no ``/samples`` group,
    a signal that is not a 1-D dataset, no ``t``, a rate that is not positive), is an
    :class:`~fsms.errors.InputError` naming the problem."""
    import h5py

    p = Path(path)
    where = f"{p.name}: "
    try:
        with h5py.File(p, "r") as fh:
            attrs = {k: _attr(v) for k, v in fh.attrs.items()}
            if attrs.get("format") != FORMAT:
                raise InputError(f"{where}not an fsms real-time run log "
                                 f"(format {attrs.get('format')!r})")
            g = fh.get("samples")
            if not isinstance(g, h5py.Group):
                raise InputError(f"{where}damaged run log: no /samples group")
            bad = [k for k in g if not (isinstance(g[k], h5py.Dataset) and g[k].ndim == 1
                                        and g[k].dtype.kind in "fiub")]
            if bad:
                raise InputError(f"{where}damaged run log: /samples/{bad[0]} is not a 1-D "
                                 "numeric dataset")
            if "t" not in g:
                raise InputError(f"{where}damaged run log: no /samples/t")
            try:
                fs = float(attrs.get("fs", attrs.get("rate_hz", 0.0)))  # version 1: rate_hz
            except (TypeError, ValueError):
                fs = math.nan
            if not (math.isfinite(fs) and fs > 0):
                raise InputError(f"{where}damaged run log: rate fs must be positive and "
                                 f"finite in Hz (got {attrs.get('fs')!r})")
            lengths = [g[k].shape[0] for k in g]
            n = min(lengths) if lengths else 0
            try:
                n_ok = int(attrs.get("n_samples", n))
            except (TypeError, ValueError):
                raise InputError(f"{where}damaged run log: n_samples must be a whole number "
                                 f"(got {attrs.get('n_samples')!r})") from None
            if attrs.get("status") == "done":
                n = max(0, min(n, n_ok))
            samples, units = {}, {}
            try:
                old = int(attrs.get("version", 1)) < 2
            except (TypeError, ValueError):
                raise InputError(f"{where}damaged run log: version must be a whole number "
                                 f"(got {attrs.get('version')!r})") from None
            for k in g:
                a = np.array(g[k][:n], dtype=float)
                a.setflags(write=False)
                name = sn.canonical(k, warn=False) if old else k  # version-1 names
                samples[name] = a
                units[name] = _attr(g[k].attrs.get("unit", ""))
            config = {}
            if "config" in fh:
                if not isinstance(fh["config"], h5py.Dataset):
                    raise InputError(f"{where}damaged run log: /config is not a dataset")
                config = _log_json(_attr(fh["config"][()]), "config", where)
    except OSError as exc:
        raise InputError(f"{where}cannot read the run log ({' '.join(str(exc).split())})") \
            from None
    events = _log_json(attrs.get("events"), "events", where)
    summary = _log_json(attrs.get("summary"), "summary", where)
    if not (isinstance(events, list) and all(isinstance(e, dict) for e in events)
            and isinstance(summary, dict) and isinstance(config, dict)):
        raise InputError(f"{where}damaged run log: events, summary or config has the wrong "
                         "shape")
    return LogData(path=p, fs=fs, samples=MappingProxyType(samples),
                   units=MappingProxyType(units), attrs=MappingProxyType(attrs),
                   config=MappingProxyType(config), events=tuple(events),
                   summary=MappingProxyType(summary))


def repair_log(path: str | os.PathLike, stop_reason: str | None = None) -> int:
    """Cut every /samples dataset of a killed run's log to their common length; mark the
    file done with ``stop_reason``.  Returns the number of samples kept."""
    import h5py

    with h5py.File(path, "r+") as fh:
        g = fh["samples"]
        n = min(g[k].shape[0] for k in g) if len(g) else 0
        for k in g:
            if g[k].shape[0] != n:
                g[k].resize((n,))
        fh.attrs["n_samples"] = n
        if stop_reason is not None and not fh.attrs.get("stop_reason", ""):
            fh.attrs["stop_reason"] = stop_reason
        fh.attrs["status"] = "done"
    return n
