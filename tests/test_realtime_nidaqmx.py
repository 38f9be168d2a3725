"""The NI-DAQmx back end against a mock of the ``nidaqmx`` driver package (no device here),
and the calls it makes against the real package's signatures when that is installed."""

from __future__ import annotations

import importlib
import inspect
import json
import random
import sys
import types

import pytest

from fsms.realtime import read_log, run
from fsms.realtime.daq import DAQConfigError
from fsms.realtime.daq.nidaqmx import NIDAQ, parse_ni_config

CONFIG = {"daq": {
    "device": "Dev1",
    "inputs": [{"name": "pot", "channel": "Dev1/ai0", "range": 10.0, "terminal": "diff"},
               {"name": "gauge", "channel": "Dev1/ai1", "range": 5.0, "gain": 2.0,
                "offset": 0.5},
               {"name": "acc", "channel": "Dev1/ai2"}],
    "outputs": [{"name": "Va", "channel": "Dev1/ao0", "range": 10.0, "gain": 1.0}],
    "counters": [{"name": "enc", "channel": "Dev1/ctr0", "counts_per_rev": 4096}],
}}


def _mock_nidaqmx(journal, devices=("Dev1",), fail_after=None, driver=True):
    """A stand-in for the nidaqmx package: records every task, channel and write; writes go
    to ``journal`` (a file, so that the forked loop process's writes are visible)."""
    ni = types.ModuleType("nidaqmx")
    constants = types.ModuleType("nidaqmx.constants")
    errors = types.ModuleType("nidaqmx.errors")
    system = types.ModuleType("nidaqmx.system")

    class _Enum:
        def __init__(self, *names):
            for n in names:
                setattr(self, n, n)

    constants.TerminalConfiguration = _Enum("RSE", "NRSE", "DIFF", "PSEUDO_DIFF", "DEFAULT")
    constants.EncoderType = _Enum("X_1", "X_2", "X_4", "TWO_PULSE_COUNTING")
    constants.AngleUnits = _Enum("DEGREES", "RADIANS", "TICKS", "FROM_CUSTOM_SCALE")

    class DaqError(Exception):
        pass

    class DaqNotFoundError(DaqError):
        pass

    errors.DaqError, errors.DaqNotFoundError = DaqError, DaqNotFoundError
    state = {"reads": 0, "tasks": []}

    class _Channels:
        def __init__(self, task):
            self.task = task

        def add_ai_voltage_chan(self, physical_channel, name_to_assign_to_channel="",
                                terminal_config=None, min_val=-5.0, max_val=5.0, units=None,
                                custom_scale_name=""):
            self.task.channels.append(("ai", physical_channel, name_to_assign_to_channel,
                                       terminal_config, min_val, max_val))

        def add_ao_voltage_chan(self, physical_channel, name_to_assign_to_channel="",
                                min_val=-10.0, max_val=10.0, units=None, custom_scale_name=""):
            self.task.channels.append(("ao", physical_channel, min_val, max_val))

        def add_ci_ang_encoder_chan(self, counter, name_to_assign_to_channel="",
                                    decoding_type=None, zidx_enable=False, zidx_val=0,
                                    zidx_phase=None, units=None, pulses_per_rev=24,
                                    initial_angle=0.0, custom_scale_name=""):
            self.task.channels.append(("ci", counter, decoding_type, units, pulses_per_rev))

    class Task:
        def __init__(self, new_task_name=""):
            self.channels = []
            self.ai_channels = self.ao_channels = self.ci_channels = _Channels(self)
            self.started = self.closed = False
            state["tasks"].append(self)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.close()

        def start(self):
            self.started = True

        def close(self):
            self.closed = True

        def read(self, number_of_samples_per_channel=None, timeout=10.0):
            state["reads"] += 1
            if fail_after is not None and state["reads"] > fail_after:
                raise DaqError("-200279: the application is not able to keep up")
            kinds = {c[0] for c in self.channels}
            if kinds == {"ci"}:
                return 12.0
            vals = [1.0 + random.gauss(0, 1e-3) for _ in self.channels]
            return vals if len(vals) > 1 else vals[0]

        def write(self, data, auto_start=True, timeout=10.0):
            with open(journal, "a") as fh:
                fh.write(json.dumps({"ch": [c[1] for c in self.channels], "data": data}) + "\n")
            return 1

    class _System:
        @staticmethod
        def local():
            if not driver:
                raise DaqNotFoundError("Could not find an installation of NI-DAQmx.")
            obj = types.SimpleNamespace(devices=[types.SimpleNamespace(name=d)
                                                 for d in devices])
            return obj

    system.System = _System
    ni.Task, ni.constants, ni.errors, ni.system = Task, constants, errors, system
    ni._state = state
    return {"nidaqmx": ni, "nidaqmx.constants": constants, "nidaqmx.errors": errors,
            "nidaqmx.system": system}


@pytest.fixture()
def mock(monkeypatch, tmp_path):
    def install(**kw):
        journal = tmp_path / "writes.jsonl"
        mods = _mock_nidaqmx(journal, **kw)
        for name, mod in mods.items():
            monkeypatch.setitem(sys.modules, name, mod)
        return mods["nidaqmx"], journal
    return install


def _writes(journal):
    return [json.loads(line) for line in journal.read_text().splitlines()]


def test_channel_mapping_scaling_and_zeroing(mock):
    ni, journal = mock()
    d = NIDAQ(CONFIG)
    assert d.inputs == ("pot", "gauge", "acc", "enc") and d.outputs == ("Va",)
    d.prepare()
    d.open()
    ai = ni._state["tasks"][0]
    assert ai.channels[1] == ("ai", "Dev1/ai1", "gauge", "DEFAULT", -5.0, 5.0)
    assert ai.channels[0][3] == "DIFF"
    ci = ni._state["tasks"][2]
    assert ci.channels == [("ci", "Dev1/ctr0", "X_4", "TICKS", 4096)]
    y = d.read(0.0)
    assert y["gauge"] == pytest.approx(2.0 * 1.0 + 0.5, abs=0.01) and y["enc"] == 12.0
    d.write(0.0, {"Va": 12.0})  # clipped to the output range
    d.write(0.001, {"Va": 1.5})
    d.zero()
    d.close()
    assert all(t.closed for t in ni._state["tasks"])
    data = [w["data"] for w in _writes(journal) if w["ch"] == ["Dev1/ao0"]]
    assert data == [0.0, 10.0, 1.5, 0.0]  # zero at open, clipped, value, zero
    assert d.emergency_zero() == {"Va": 0.0}
    assert _writes(journal)[-1]["data"] == 0.0


def test_missing_driver_device_and_package(mock, monkeypatch):
    mock(driver=False)
    with pytest.raises(DAQConfigError, match="driver is not installed"):
        NIDAQ(CONFIG).prepare()
    mock(devices=("Dev7",))
    with pytest.raises(DAQConfigError, match=r"device\(s\) Dev1 not found \(present: Dev7\)"):
        NIDAQ(CONFIG).prepare()
    monkeypatch.setitem(sys.modules, "nidaqmx", None)  # import fails
    with pytest.raises(DAQConfigError, match=r"pip install 'fsms\[nidaq\]'"):
        NIDAQ(CONFIG).prepare()


@pytest.mark.parametrize("change, message", [
    (lambda c: c["daq"]["inputs"].pop(1), "missing an input named 'gauge'"),
    (lambda c: c["daq"]["outputs"].clear(), "missing an output named 'Va'"),
    (lambda c: c["daq"]["inputs"][0].pop("channel"), "missing key 'daq.inputs[0].channel'"),
    (lambda c: c["daq"]["inputs"][0].update(terminal="single"), "terminal must be one of"),
    (lambda c: c["daq"]["inputs"][0].update(rnage=5), "unknown key 'daq.inputs[0].rnage'"),
    (lambda c: c["daq"]["counters"][0].pop("counts_per_rev"), "counts_per_rev"),
    (lambda c: c["daq"]["outputs"][0].update(gain=0), "gain must not be 0"),
    (lambda c: c["daq"]["inputs"].append({"name": "pot", "channel": "Dev1/ai5"}),
     "used twice"),
    (lambda c: c.pop("daq"), "needs --daq-config FILE"),
])
def test_config_errors(change, message):
    cfg = json.loads(json.dumps(CONFIG))
    change(cfg)
    with pytest.raises(DAQConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_ni_config(cfg)


def test_the_loop_drives_the_board(mock, tmp_path):
    ni, journal = mock()
    cfg = json.loads(json.dumps(CONFIG))
    cfg["daq"]["inputs"][1]["offset"] = 0.0  # gauge 2 V -> strain 1e-3 (< 2e-3 limit)
    cfg["daq"]["inputs"][0]["gain"] = 0.0001  # pot ~0: joint angle inside its limits
    from fsms.realtime import builtin_controller

    res = run(backend="nidaqmx", daq_config=cfg, controller=builtin_controller(
        "strain", 0.1, 1e-3), duration=1.0, log=tmp_path / "ni.h5")
    assert res.stop_reason == "completed", res.stop_reason
    log = read_log(tmp_path / "ni.h5")
    assert log["gauge"][10] == pytest.approx(2.0, abs=0.02)
    assert log["Va"][100] == pytest.approx(0.2, abs=0.01)  # 0.1 V/V * 2 V
    writes = [w["data"] for w in _writes(journal) if w["ch"] == ["Dev1/ao0"]]
    assert len(writes) > 1000 and writes[-1] == 0.0
    assert max(writes) == pytest.approx(0.2, abs=0.01)
    assert log.config["daq"]["backend"] == "nidaqmx"


def test_a_driver_error_stops_the_run(mock, tmp_path):
    ni, journal = mock(fail_after=900)
    cfg = json.loads(json.dumps(CONFIG))
    cfg["daq"]["inputs"][1]["offset"] = 0.0
    cfg["daq"]["inputs"][0]["gain"] = 0.0001
    cfg["daq"]["counters"] = []
    res = run(backend="nidaqmx", daq_config=cfg, duration=3.0, log=tmp_path / "e.h5")
    assert res.stop_reason.startswith("DAQ error: read failed: -200279"), res.stop_reason
    assert res.outputs_at_stop == {"Va": 0.0}
    assert _writes(journal)[-1]["data"] == 0.0


def test_calls_match_the_real_nidaqmx_package():
    """Every keyword the back end passes exists in the installed package's API."""
    try:
        ni = importlib.import_module("nidaqmx")
        coll = importlib.import_module("nidaqmx.task.collections")
        constants = importlib.import_module("nidaqmx.constants")
    except ImportError:
        pytest.skip("nidaqmx not installed (pip install 'fsms[nidaq]')")
    ai = inspect.signature(coll.AIChannelCollection.add_ai_voltage_chan).parameters
    ao = inspect.signature(coll.AOChannelCollection.add_ao_voltage_chan).parameters
    ci = inspect.signature(coll.CIChannelCollection.add_ci_ang_encoder_chan).parameters
    for p in ("name_to_assign_to_channel", "terminal_config", "min_val", "max_val"):
        assert p in ai
    for p in ("name_to_assign_to_channel", "min_val", "max_val"):
        assert p in ao
    for p in ("name_to_assign_to_channel", "decoding_type", "units", "pulses_per_rev"):
        assert p in ci
    assert "auto_start" in inspect.signature(ni.Task.write).parameters
    for name in ("DIFF", "RSE", "NRSE", "PSEUDO_DIFF", "DEFAULT"):
        assert hasattr(constants.TerminalConfiguration, name)
    for name in ("X_1", "X_2", "X_4"):
        assert hasattr(constants.EncoderType, name)
    assert hasattr(constants.AngleUnits, "TICKS")
    assert hasattr(ni.errors, "DaqNotFoundError") and hasattr(ni.system.System, "local")
