"""`fsms compile`: warming the caches on purpose (issue 16)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fsms.errors import InputError
from fsms.warm import warm

ROOT = Path(__file__).resolve().parent.parent
NOTICE = "fsms: compiling kernels for"


def _fsms(args, env, tmp_path):
    return subprocess.run([sys.executable, "-m", "fsms.cli", *args], env=env,
                          capture_output=True, text=True, timeout=900, cwd=tmp_path)


def _env(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["FSMS_CACHE_DIR"] = str(tmp_path / "cache")  # empty: the compile must be real
    env.pop("FSMS_QUIET", None)
    return env


def test_compile_warms_what_simulate_then_uses(tmp_path):
    """A cold `fsms compile` announces its compile and reports it; the simulation it warmed
    for then runs without compiling anything (no notice, though the notice is on)."""
    env = _env(tmp_path)
    c = _fsms(["compile", "-p", "paper-eq17", "--only", "simulate", "--json"], env, tmp_path)
    assert c.returncode == 0, c.stderr[-2000:]
    (entry,) = json.loads(c.stdout)["compiled"]
    assert entry["params"] == "paper-eq17" and entry["command"] == "simulate"
    assert entry["status"] == "ok" and entry["seconds"] > 0
    assert NOTICE in c.stderr  # an empty cache: numba compiled, and said so
    s = _fsms(["simulate", "-p", "paper-eq17", "-T", "0.5", "--tip-impulse", "0.001",
               "--out", str(tmp_path / "r.csv")], env, tmp_path)
    assert s.returncode == 0, s.stderr[-2000:]
    assert NOTICE not in s.stderr, s.stderr


def test_compile_text_output_names_each_rig_and_command(python_backend, tmp_path):
    env = dict(os.environ, FSMS_CACHE_DIR=str(tmp_path / "cache"))
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    c = _fsms(["compile", "-p", "paper-eq17", "--only", "simulate"], env, tmp_path)
    assert c.returncode == 0, c.stderr[-2000:]
    assert c.stdout.startswith("paper-eq17 simulate: ok, ")
    # the derived model went to the cache the user's next command reads
    assert any((tmp_path / "cache").iterdir())


@pytest.mark.parametrize("args, message", [
    (["--only", "simulate,fly"], "unknown command 'fly' to compile"),
    (["-p", "no-such-rig"], "unknown preset 'no-such-rig'"),
    (["-p", " , "], "--params: name at least one rig"),
])
def test_bad_compile_requests_are_one_line_exit_2(tmp_path, args, message):
    c = _fsms(["compile", *args], _env(tmp_path), tmp_path)
    assert c.returncode == 2
    assert message in c.stderr and len(c.stderr.strip().splitlines()) == 1, c.stderr


def test_a_command_the_rig_cannot_run_is_reported_not_raised(python_backend, monkeypatch):
    import fsms.warm as w

    def refuse(params):
        raise InputError("this rig has no servo")

    monkeypatch.setitem(w._RUNS, "control", refuse)
    seen = []
    (entry,) = warm(["unitau"], ["control"], report=seen.append)
    assert entry["status"] == "not applicable" and entry["message"] == "this rig has no servo"
    assert seen == [entry]
