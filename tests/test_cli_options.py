"""One CLI vocabulary: every command's --help runs, shared options agree everywhere (name,
short flag, type, default), every command takes --json, -o is always an output file, one
default rig, one set of control laws; errors map to exit 2 (the user's) or exit 1 (fsms's);
``fsms --help`` imports nothing heavy."""

import json
import os
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

import fsms.cli
from fsms.cli import app, main
from fsms.cli.control import CONTROL_LAWS, TUNE_LAWS
from fsms.cli.options import DEFAULT_RIG, LAWS
from fsms.cli.rt import RT_LAWS
from fsms.errors import InputError

SRC = Path(fsms.cli.__file__).resolve().parents[2]

# Same long name, a meaning of its own in each command (a data column, a plant signal, a
# command's own method list): only the short flag must agree.
PER_COMMAND = {
    "--input": "a data column (frf, identify, greybox) or a plant input (tf)",
    "--output": "data/sensor column(s) or a plant output; several where a command takes several",
    "--estimator": "the FRF estimators each command offers, with its own default",
    "--method": "decay fitting methods (damping) vs integrators (simulate)",
    "--joint": "modes: the linear joint condition; simulate: also torque/prescribed/servo",
}


def leaf_commands():
    """(path, click command) of every command that runs (groups excluded)."""
    out = []

    def walk(cmd, path):
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                walk(sub, [*path, name])
        else:
            out.append((tuple(path), cmd))

    walk(typer.main.get_command(app), [])
    return out


COMMANDS = leaf_commands()


def options(cmd):
    return [p for p in cmd.params if p.param_type_name == "option" and not p.hidden]


def long_name(p):
    return next(o for o in p.opts if o.startswith("--"))


def _type_of(p):
    # typer >= 0.29 describes a parameter's type by its annotation, earlier ones by a click
    # ParamType: either way the same option must have the same type everywhere
    desc = getattr(p, "type_descriptor", None)
    if desc is not None:
        return repr(desc.annotation)
    return type(p.type).__name__ + repr(sorted(getattr(p.type, "choices", None) or []))


def signature(p):
    return {"short": sorted(o for o in p.opts if not o.startswith("--")),
            "type": _type_of(p), "multiple": p.multiple,
            "default": p.default, "required": p.required}


def test_the_tree_is_complete():
    names = {" ".join(path) for path, _ in COMMANDS}
    assert {"model", "modes", "params", "demo", "tf", "frf", "identify", "damping", "greybox",
            "simulate", "paper", "control", "tune", "rt run", "rt replay"} <= names


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=" ".join)
def test_every_command_help_runs_and_offers_json(path):
    res = CliRunner().invoke(app, [*path, "--help"])
    assert res.exit_code == 0, res.output
    assert "--json" in res.output
    cmd = dict(COMMANDS)[path]
    js = [p for p in options(cmd) if long_name(p) == "--json"]
    assert len(js) == 1 and js[0].is_flag and js[0].default is False, path


def test_shared_options_agree_everywhere():
    seen = defaultdict(dict)
    for path, cmd in COMMANDS:
        for p in options(cmd):
            seen[long_name(p)][" ".join(path)] = signature(p)
    problems = []
    for name, where in seen.items():
        if len(where) < 2:
            continue
        sigs = list(where.values())
        keys = ["short"] if name in PER_COMMAND else list(sigs[0])
        for key in keys:
            values = {cmd: s[key] for cmd, s in where.items()}
            if len({repr(v) for v in values.values()}) > 1:
                problems.append(f"{name} {key}: {values}")
    assert problems == []
    # the options most commands share are there (the check above is not vacuous)
    assert len(seen["--params"]) >= 7 and len(seen["--q0"]) >= 5 and len(seen["--out"]) >= 8


def test_short_o_is_always_an_output_file_and_params_the_one_rig():
    for path, cmd in COMMANDS:
        for p in options(cmd):
            if "-o" in p.opts:
                assert long_name(p) == "--out", path
                assert "Path" in _type_of(p), path
            assert long_name(p) != "--rig", f"{path}: --rig is only a hidden alias"
            if long_name(p) == "--params":
                assert p.default == DEFAULT_RIG == "unitau", path
                assert DEFAULT_RIG in p.help, path


def test_one_set_of_laws():
    from fsms.control.workflow import LAWS as control_laws
    from fsms.realtime.laws import LAWS as rt_laws

    assert set(CONTROL_LAWS) == set(control_laws)
    assert set(RT_LAWS) == set(rt_laws)
    assert set(CONTROL_LAWS) | set(RT_LAWS) | set(TUNE_LAWS) == set(LAWS)
    from fsms.control.workflow import GAIN_LAWS

    assert set(TUNE_LAWS) == set(GAIN_LAWS)
    helps = {" ".join(path): next(p.help for p in options(cmd) if long_name(p) == "--law")
             for path, cmd in COMMANDS if any(long_name(p) == "--law" for p in options(cmd))}
    assert set(helps) == {"control", "tune", "rt run", "move"}
    from fsms.cli.move import MOVE_LAWS
    from fsms.control.move import LAWS as move_laws

    assert set(MOVE_LAWS) == set(move_laws) and set(MOVE_LAWS) <= set(LAWS)


@pytest.mark.parametrize("args, fragment", [
    (["tune", "--law", "lqr"],
     "`fsms tune` cannot run law 'lqr' (it runs coupling, velocity, rns)"),
    (["control", "--law", "strain"], "`fsms control` cannot run law 'strain'"),
    (["rt", "run", "--law", "place", "-T", "1", "--log", "x.h5"],
     "`fsms rt run` cannot run law 'place'"),
    (["rt", "run", "--law", "sliding", "-T", "1", "--log", "x.h5"], "unknown law 'sliding'"),
])
def test_a_law_a_command_cannot_run_is_one_line(capsys, args, fragment):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err


# ------------------------------------------------------------------ errors: user vs internal


def _boom(exc):
    def f(*a, **k):
        raise exc
    return f


def test_user_error_is_one_line_exit_2(capsys, monkeypatch):
    monkeypatch.setattr("fsms.params.list_presets", _boom(InputError("the rig is\n odd")))
    assert main(["params"]) == 2
    err = capsys.readouterr().err
    assert err == "error: the rig is odd\n"


@pytest.mark.parametrize("exc", [KeyError("boom"), ValueError("boom")])
def test_internal_error_is_one_line_exit_1(capsys, monkeypatch, exc):
    # a ValueError that is not an FsmsError is a bug in fsms, not bad input
    monkeypatch.delenv("FSMS_DEBUG", raising=False)
    monkeypatch.setattr("fsms.params.list_presets", _boom(exc))
    assert main(["params"]) == 1
    err = capsys.readouterr().err
    name = type(exc).__name__
    assert err == (f"internal error: {name}: {exc} (run with --debug for the traceback)\n")


def test_debug_shows_the_traceback(capsys, monkeypatch):
    monkeypatch.setattr("fsms.params.list_presets", _boom(KeyError("boom")))
    assert main(["--debug", "params"]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err
    assert err.rstrip().endswith("internal error: KeyError: 'boom'")
    monkeypatch.setenv("FSMS_DEBUG", "1")
    assert main(["params"]) == 1
    assert "Traceback" in capsys.readouterr().err
    monkeypatch.setenv("FSMS_DEBUG", "0")
    assert main(["params"]) == 1
    assert "Traceback" not in capsys.readouterr().err


def test_usage_error_and_missing_file_are_exit_2(capsys, tmp_path):
    assert main(["modes", "--no-such-option"]) == 2
    assert capsys.readouterr().err.startswith("error: No such option")
    assert main(["damping", str(tmp_path / "none.csv"), "--signal", "x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


# ------------------------------------------------------------------ renamed spellings


def test_deprecated_spellings_still_work(capsys, monkeypatch):
    seen = {}

    def capture(**kw):
        seen.update(kw)
        raise InputError("captured")

    monkeypatch.setattr("fsms.realtime.commands.rt_run", capture)
    assert main(["rt", "run", "--rig", "table1", "-T", "1", "--log", "x.h5"]) == 2
    err = capsys.readouterr().err
    assert seen["rig"] == "table1" and "--rig` is deprecated, use --params" in err
    assert main(["rt", "run", "-p", "two-link", "-T", "1", "--log", "x.h5",
                 "--fault", "dropout@0.1,stuck@0.2", "--fault", "spike@0.3"]) == 2
    assert seen["rig"] == "two-link"
    assert seen["faults"] == ["dropout@0.1", "stuck@0.2", "spike@0.3"]

    def capture_tf(model, inp, out, q0, spin=0.0):
        seen.update(tf=(inp, out))
        raise InputError("captured")

    monkeypatch.setattr("fsms.lti.transfer.transfer_function", capture_tf)
    monkeypatch.setattr("fsms.model.compile.build_model", lambda rig: rig)
    assert main(["tf", "-i", "torque", "-o", "tip"]) == 2
    assert seen["tf"] == ("torque", "tip")
    assert "-o SIGNAL` is deprecated, use --output" in capsys.readouterr().err
    assert main(["tf", "--output", "pot"]) == 2
    assert seen["tf"] == ("Va", "pot") and "deprecated" not in capsys.readouterr().err

    def capture_id(data, inp, out, n_poles, n_zeros, **kw):
        seen.update(orders=(n_poles, n_zeros))
        raise InputError("captured")

    monkeypatch.setattr("fsms.identify.identify_file", capture_id)
    assert main(["identify", "d.csv", "-i", "u", "--output", "y", "--poles", "4",
                 "--zeros", "2"]) == 2
    assert seen["orders"] == (4, 2) and capsys.readouterr().err.count("deprecated") == 2
    assert main(["identify", "d.csv", "-i", "u", "--output", "y", "--n-poles", "6",
                 "--n-zeros", "3"]) == 2
    assert seen["orders"] == (6, 3) and "deprecated" not in capsys.readouterr().err
    assert main(["identify", "d.csv", "-i", "u", "--output", "y"]) == 2
    assert "--n-poles and --n-zeros are required" in capsys.readouterr().err


def test_lists_repeat_or_comma(capsys, monkeypatch):
    seen = {}

    def capture(rig, law, **kw):
        seen.update(kw, law=law)
        raise InputError("captured")

    monkeypatch.setattr("fsms.control.workflow.control_run", capture)
    assert main(["control", "--law", "place", "--poles", "-2+13j,-2-13j", "--poles",
                 "-5", "--q0", "0.1", "--q0", "pi/2"]) == 2
    assert seen["law"] == "place" and seen["poles"] == [-2 + 13j, -2 - 13j, -5]
    assert seen["q0"] == pytest.approx([0.1, 1.5707963267948966])
    assert "duration" not in seen and "tip_impulse" not in seen  # the workflow's defaults
    assert main(["control", "--poles", "x"]) == 2
    assert "--poles: cannot read 'x'" in capsys.readouterr().err


# ------------------------------------------------------------------ fast and light


HEAVY = ("sympy", "scipy", "numba", "matplotlib", "h5py", "control")

# Imports fsms.cli without running fsms/__init__.py (which imports the model layer), so the
# check sees what the CLI itself pulls in; `import fsms` is made light separately.
_PROBE = r"""
import sys
sys.path.insert(0, sys.argv[1])  # the fsms package under test, imported as a user would
from fsms.cli import main
codes = [main(args) for args in (["--help"], ["--version"], ["params"], ["params", "--json"],
                                 ["simulate", "--help"], ["rt", "run", "--help"])]
heavy = sorted({m.split(".")[0] for m in sys.modules} & set(sys.argv[2].split(",")))
print("RESULT", codes, heavy)
"""


def test_help_version_params_import_nothing_heavy():
    res = subprocess.run([sys.executable, "-c", _PROBE, str(SRC), ",".join(HEAVY)],
                         capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, COLUMNS="100"))
    assert res.returncode == 0, res.stderr
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT")][-1]
    assert line == "RESULT [0, 0, 0, 0, 0, 0] []", line


def test_python_dash_m():
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    for mod in ("fsms", "fsms.cli"):
        res = subprocess.run([sys.executable, "-m", mod, "--version"], capture_output=True,
                             text=True, timeout=120, env=env)
        assert res.returncode == 0 and re.fullmatch(r"fsms \S+\n", res.stdout), res.stderr
    res = subprocess.run([sys.executable, "-m", "fsms", "params", "--json"],
                         capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["default"] == DEFAULT_RIG


@pytest.mark.parametrize("given, expect", [(None, "1"), ("3", "3")])
def test_the_command_line_runs_one_blas_thread_unless_told(given, expect):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given:
        env["OPENBLAS_NUM_THREADS"] = given
    code = ("import sys, fsms.cli, os; assert 'numpy' not in sys.modules; "
            "print(os.environ['OPENBLAS_NUM_THREADS'])")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout.strip()
    assert out == expect
