"""Hostile and careless inputs (issue 18): every case ends with one line on stderr, no
traceback, exit 2 for bad input or exit 1 for a run that failed (partial result kept),
and within 60 s.

Each case is a command line run in-process through :func:`fsms.cli.main`; the files it
reads are built in a temporary directory by :func:`_files`. The simulation cases use the
default rig (unitau), whose kernels the other simulate tests compile already.
"""

import math
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from fsms.cli import main
from fsms.errors import InputError
from fsms.params import ParamsWarning, load_params, params_from_dict, to_dict

PRESETS = Path(__file__).resolve().parent.parent / "src" / "fsms" / "presets"
T = np.arange(2000) / 1000.0


def _h5(path: Path, **attrs) -> None:
    with h5py.File(path, "w") as fh:
        fh["u"] = np.sin(40 * T)
        fh["y"] = np.cos(40 * T)
        for k, v in attrs.items():
            fh.attrs[k] = v


def _rt_log(path: Path, *, samples: bool = True, t_group: bool = False, fs=1000.0,
            **extra) -> None:
    """A file shaped like an fsms run log (format attribute set), damaged as asked."""
    with h5py.File(path, "w") as fh:
        fh.attrs["format"] = "fsms-rt-run"
        fh.attrs["version"] = 2
        fh.attrs["fs"] = fs
        fh.attrs["status"] = "done"
        fh.attrs["n_samples"] = T.size
        for k, v in extra.items():
            fh.attrs[k] = v
        if samples:
            g = fh.create_group("samples")
            if t_group:
                g.create_group("t")
            else:
                g["t"] = T
            g["q_f1"] = np.zeros(T.size)


def _rig(path: Path, section: str, key: str, value: str) -> None:
    """unitau.toml with one value of one section replaced (the line 'key = ...')."""
    lines, inside = [], False
    for line in (PRESETS / "unitau.toml").read_text().splitlines():
        if line.startswith("["):
            inside = line.split("#")[0].strip().strip("[]") == section
        if inside and line.split("=")[0].strip() == key:
            line = f"{key} = {value}"
        lines.append(line)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def d(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("hostile")
    _h5(d / "dt0.h5", dt=0.0)
    _h5(d / "dtneg.h5", dt=-1e-3)
    _h5(d / "fsempty.h5", fs=np.array([], dtype=float))
    _h5(d / "fsstr.h5", fs="abc")
    _h5(d / "fsnan.h5", fs=math.nan)
    (d / "garbage.h5").write_bytes(b"not an HDF5 file at all")
    mat = d / "full.mat"
    with h5py.File(mat, "w", userblock_size=512) as fh:
        fh["u"] = np.sin(40 * T)
        fh["y"] = np.cos(40 * T)
    data = mat.read_bytes()
    (d / "trunc.mat").write_bytes(data[:len(data) // 3])
    (d / "zeroresp.csv").write_text("t,Va,pot\n" + "\n".join(
        f"{t},{a},0" for t, a in zip(T, np.random.default_rng(1).standard_normal(T.size)))
        + "\n")
    rows = "\n".join(f"{t},{math.sin(40 * t)}" for t in T)
    (d / "noresp.csv").write_text("t,u\n" + rows + "\n")
    u = np.random.default_rng(0).standard_normal(T.size)  # broadband: every line excited
    y = np.convolve(u, [0.5, 0.3, 0.2])[:T.size]
    rows2 = "\n".join(f"{t},{a},{b}" for t, a, b in zip(T, u, y))
    (d / "ok.csv").write_text("t,u,y\n" + rows2 + "\n")
    _rt_log(d / "log_nosamples.h5", samples=False)
    _rt_log(d / "log_tgroup.h5", t_group=True)
    _rt_log(d / "log_fs0.h5", fs=0.0)
    _rt_log(d / "log_fsstr.h5", fs="fast")
    _rt_log(d / "log_events.h5", events="{not json")
    _rt_log(d / "log_nsamples.h5", n_samples="many")
    (d / "nested_arrays.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "nested_tables.toml").write_text("a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n")
    _rig(d / "E308.toml", "beam", "E", "1e308")
    _rig(d / "I200.toml", "beam", "I", "1e-200")
    _rig(d / "mass_huge.toml", "micro.links", "mass", "1e300")
    ctl = {"zeta": 'law = "coupling"\nzeta = "abc"',
           "modes": 'law = "coupling"\nzeta = 0.05\nmodes = [99]',
           "zeta_len": 'law = "coupling"\nzeta = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]',
           "form": 'law = "coupling"\nzeta = 0.05\nform = 3',
           "k_home": 'law = "coupling"\nzeta = 0.05\nk_home = "x"',
           "cutoff": 'law = "strain-rate"\ngain = 1.0\ncutoff_hz = "abc"',
           "gain": 'law = "strain"\ngain = "x"'}
    for name, body in ctl.items():
        (d / f"ctl_{name}.toml").write_text(f"[controller]\n{body}\n")
    (d / "ctl_nested.toml").write_text("[controller]\nlaw = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "daq_seed.toml").write_text('[virtual]\nseed = "abc"\n')
    (d / "daq_seed_float.toml").write_text("[virtual]\nseed = 1.5\n")
    (d / "daq_nested.toml").write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "textcol.csv").write_text("t,u,y\n0,1,abc\n0.001,2,3\n")
    (d / "binary.toml").write_bytes(b"\xff\xfe\x00bad")
    (d / "syntax.toml").write_text("name = \n")
    (d / "E_str.toml").write_text('[beam]\nE = "steel"\n')
    return d


def _q0(text):
    return ["model", "--q0", text]


ID = ["--input", "u", "--output", "y", "--n-poles", "2", "--n-zeros", "0"]
RT = ["rt", "run", "--duration", "0.1"]

# (case id, arguments ({d} is the directory of the files above), exit code, text the one
# error line must contain)
CASES = [
    # --q0 parsing
    ("q0-400-digits", _q0("1" * 400), 2, "too long"),
    ("q0-5000-minus", _q0("-" * 5000 + "1"), 2, "too long"),
    ("q0-unbalanced-parens", _q0("(" * 45 + "1" + ")" * 44), 2, "cannot read"),
    ("q0-99-digit-int", _q0("9" * 99), 2, "outside"),
    ("q0-overflow-product", _q0("1e300*1e300"), 2, "finite"),
    ("q0-inf", _q0("1e400"), 2, "finite"),
    ("q0-power", _q0("9**9**9"), 2, "--q0"),
    ("q0-name", _q0("__import__('os')"), 2, "--q0"),
    ("q0-divzero", _q0("1/0"), 2, "--q0"),
    # rig files
    ("toml-nested-arrays", ["model", "--params", "{d}/nested_arrays.toml"], 2, "nested"),
    ("toml-nested-tables", ["model", "--params", "{d}/nested_tables.toml"], 2, "nested"),
    ("toml-binary", ["model", "--params", "{d}/binary.toml"], 2, "binary.toml"),
    ("toml-syntax", ["model", "--params", "{d}/syntax.toml"], 2, "TOML syntax"),
    ("toml-directory", ["model", "--params", "{d}"], 2, "not found"),
    ("beam-E-string", ["model", "--params", "{d}/E_str.toml"], 2, "beam.E must be a number"),
    ("beam-E-1e308", ["modes", "--params", "{d}/E308.toml"], 2, "beam.E"),
    ("beam-I-1e-200", ["modes", "--params", "{d}/I200.toml"], 2, "beam.I"),
    ("link-mass-1e300", ["modes", "--params", "{d}/mass_huge.toml"], 2, "mass"),
    ("seed-not-int", ["simulate", "-T", "0.01", "--seed", "abc", "-o", "{d}/o.csv"], 2,
     "--seed"),
    # simulate budgets: memory refused before allocating (2), runaway runs end (1)
    ("simulate-dt-1e-10", ["simulate", "-T", "0.01", "--dt", "1e-10", "-o", "{d}/o.csv"],
     2, "GiB"),
    ("simulate-duration-1e9", ["simulate", "-T", "1e9", "-o", "{d}/o.csv"], 2, "GiB"),
    ("simulate-out-missing-dir", ["simulate", "-T", "0.01", "-o", "{d}/nodir/o.csv"], 2,
     "--out"),
    ("simulate-plot-missing-dir", ["simulate", "-T", "0.01", "-o", "{d}/o.csv", "--plot",
                                   "{d}/nodir/p.png"], 2, "--plot"),
    ("simulate-tip-impulse-1e9", ["simulate", "-T", "0.05", "--tip-impulse", "1e9", "-o",
                                  "{d}/imp.csv"], 1, "partial result saved"),
    ("simulate-base-slew-1e9", ["simulate", "-T", "0.05", "--base-slew", "1e9",
                                "--slew-time", "0.01", "-o", "{d}/slew.csv"], 1,
     "partial result saved"),
    ("simulate-rk4-1e9-substeps", ["simulate", "-T", "0.01", "--method", "rk4",
                                   "--substeps", "1000000000", "-o", "{d}/o.csv"], 2,
     "step budget"),
    ("simulate-excite-sweep-1e9-hz", ["simulate", "-T", "0.01", "--excite", "sweep", "--band",
                                      "1e9,1e10", "-o", "{d}/sweep.csv"], 1,
     "partial result saved"),
    ("simulate-spin-up-1e12", ["simulate", "-T", "0.01", "--spin-up", "1e12", "--spin-time",
                               "1e-9", "-o", "{d}/spin.csv"], 1, "partial result saved"),
    ("simulate-amplitude-1e300", ["simulate", "-T", "0.01", "--excite", "random",
                                  "--amplitude", "1e300", "-o", "{d}/amp.csv"], 1,
     "partial result saved"),
    ("model-modes-99999", ["model", "--modes", "99999"], 2, "model.modes"),
    ("tf-q0-1e300", ["tf", "--q0", "1e300"], 2, "outside"),
    ("frf-fs-negative", ["frf", "{d}/zeroresp.csv", "-i", "Va", "--output", "Va", "--fs",
                         "-1"], 2, "fs"),
    ("frf-nperseg-1e9", ["frf", "{d}/ok.csv", "-i", "u", "--output", "y", "--nperseg",
                         "1000000000"], 2, "nperseg"),
    ("rt-duration-1e9", ["rt", "run", "--duration", "1e9", "--log", "{d}/l.h5"], 2,
     "--duration"),
    ("rt-rate-1e9", [*RT, "--rate", "1e9", "--log", "{d}/l.h5"], 2, "--rate"),
    # control / tune sizes
    ("control-duration-1e9", ["control", "--duration", "1e9"], 2, "--duration"),
    ("control-rate-1e7", ["control", "--rate", "1e7"], 2, "--rate"),
    ("control-rate-0", ["control", "--rate", "0"], 2, "--rate"),
    ("control-duration-nan", ["control", "--duration", "nan"], 2, "--duration"),
    ("tune-rate-1e7", ["tune", "--rate", "1e7"], 2, "--rate"),
    ("tune-duration-1e9", ["tune", "--duration", "1e9"], 2, "--duration"),
    ("control-out-missing-dir", ["control", "--out", "{d}/nodir/c.csv"], 2, "--out"),
    # measured data
    ("h5-dt-0", ["identify", "{d}/dt0.h5", *ID], 2, "'dt'"),
    ("h5-dt-negative", ["identify", "{d}/dtneg.h5", *ID], 2, "'dt'"),
    ("h5-fs-empty", ["identify", "{d}/fsempty.h5", *ID], 2, "'fs'"),
    ("h5-fs-string", ["identify", "{d}/fsstr.h5", *ID], 2, "'fs'"),
    ("h5-fs-nan", ["identify", "{d}/fsnan.h5", *ID], 2, "'fs'"),
    ("csv-text-in-column", ["identify", "{d}/textcol.csv", *ID], 2, "line 2"),
    ("simulate-torque-text", ["simulate", "-T", "0.01", "--torque", "{d}/textcol.csv", "-o",
                              "{d}/o.csv"], 2, "not a number"),
    ("simulate-duration-nan", ["simulate", "-T", "nan", "-o", "{d}/o.csv"], 2, "finite"),
    ("simulate-dt-0", ["simulate", "-T", "0.01", "--dt", "0", "-o", "{d}/o.csv"], 2, "dt"),
    ("h5-garbage", ["identify", "{d}/garbage.h5", *ID], 2, "garbage.h5"),
    ("mat73-truncated", ["identify", "{d}/trunc.mat", *ID], 2, "trunc.mat"),
    ("record-no-response", ["identify", "{d}/noresp.csv", *ID], 2, "'y'"),
    ("frf-no-response", ["frf", "{d}/noresp.csv", "--input", "u", "--output", "y"], 2, "'y'"),
    ("greybox-zero-response", ["greybox", "{d}/zeroresp.csv", "--output", "pot", "--free",
                               "beam.E"], 2, "no response"),
    ("identify-zero-response", ["identify", "{d}/zeroresp.csv", "-i", "Va", "--output", "pot",
                                "--n-poles", "2", "--n-zeros", "0"], 2, "no response"),
    ("frf-zero-response", ["frf", "{d}/zeroresp.csv", "-i", "Va", "--output", "pot"], 2,
     "no response"),
    ("identify-500-poles", ["identify", "{d}/ok.csv", "--input", "u", "--output", "y",
                            "--n-poles", "500", "--n-zeros", "2"], 2, "n_poles"),
    ("identify-plot-missing-dir", ["identify", "{d}/ok.csv", *ID, "--plot",
                                   "{d}/nodir/p.png"], 2, "--plot"),
    ("frf-out-is-dir", ["frf", "{d}/ok.csv", "--input", "u", "--output", "y", "--out",
                        "{d}"], 2, "directory"),
    # run logs
    ("log-no-samples", ["rt", "replay", "{d}/log_nosamples.h5"], 2, "/samples"),
    ("log-t-group", ["rt", "replay", "{d}/log_tgroup.h5"], 2, "/samples/t"),
    ("log-fs-0", ["rt", "replay", "{d}/log_fs0.h5"], 2, "fs"),
    ("log-fs-string", ["rt", "replay", "{d}/log_fsstr.h5"], 2, "fs"),
    ("log-events-not-json", ["rt", "replay", "{d}/log_events.h5"], 2, "events"),
    ("log-n-samples-string", ["rt", "replay", "{d}/log_nsamples.h5"], 2, "n_samples"),
    ("log-garbage", ["rt", "replay", "{d}/garbage.h5"], 2, "garbage.h5"),
    ("log-missing", ["rt", "replay", "{d}/none.h5"], 2, "not found"),
    ("replay-out-missing-dir", ["rt", "replay", "{d}/log_fs0.h5", "--out",
                                "{d}/nodir/x.png"], 2, "--out"),
    # controller and DAQ files
    ("ctl-zeta-string", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_zeta.toml"], 2,
     "zeta"),
    ("ctl-modes-list", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_modes.toml"], 2,
     "modes"),
    ("ctl-zeta-wrong-length", [*RT, "--log", "{d}/l.h5", "--controller",
                               "{d}/ctl_zeta_len.toml"], 2, "coupling"),
    ("ctl-form-number", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_form.toml"], 2,
     "form"),
    ("ctl-k-home-string", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_k_home.toml"],
     2, "k_home"),
    ("ctl-cutoff-string", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_cutoff.toml"],
     2, "cutoff_hz"),
    ("ctl-gain-string", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_gain.toml"], 2,
     "gain"),
    ("ctl-nested", [*RT, "--log", "{d}/l.h5", "--controller", "{d}/ctl_nested.toml"], 2,
     "nested"),
    ("daq-seed-string", [*RT, "--log", "{d}/l.h5", "--daq-config", "{d}/daq_seed.toml"], 2,
     "virtual.seed"),
    ("daq-seed-float", [*RT, "--log", "{d}/l.h5", "--daq-config",
                        "{d}/daq_seed_float.toml"], 2, "virtual.seed"),
    ("daq-nested", [*RT, "--log", "{d}/l.h5", "--daq-config", "{d}/daq_nested.toml"], 2,
     "nested"),
]


@pytest.mark.parametrize("args, code, text", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_hostile_command_line(d, capsys, args, code, text):
    argv = [a.replace("{d}", str(d)) for a in args]
    t0 = time.perf_counter()
    got = main(argv)
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, err
    assert text in errors[0], err
    assert got == code, err
    assert elapsed < 60, f"{elapsed:.1f} s"


def test_runaway_simulation_keeps_its_partial_result(d, capsys):
    # the failed run wrote the samples it had (at least the initial state)
    main(["simulate", "-T", "0.05", "--tip-impulse", "1e9", "-o", str(d / "imp2.csv")])
    capsys.readouterr()
    rows = [r for r in (d / "imp2.csv").read_text().splitlines() if not r.startswith("#")]
    assert len(rows) >= 2 and rows[0].startswith("t,")  # header and the initial state


def test_plausibility_warns_between_the_limits(tmp_path):
    # rubber-soft (1e7 Pa) is possible but not a lab beam: a warning, and the rig loads
    _rig(tmp_path / "soft.toml", "beam", "E", "1e7")
    with pytest.warns(ParamsWarning, match="beam.E"):
        p = load_params(tmp_path / "soft.toml")
    assert p.beam.E == 1e7


def test_presets_raise_no_plausibility_warning(recwarn):
    for name in ("unitau", "table1", "paper", "two-link", "paper-eq17"):
        load_params(name)
    assert not [w for w in recwarn if issubclass(w.category, ParamsWarning)]


def test_impossible_values_listed_together():
    data = to_dict(load_params("unitau"))
    data["beam"]["E"] = 1e308
    data["beam"]["I"] = 1e-200
    with pytest.raises(InputError, match=r"beam\.E.*beam\.I"):
        params_from_dict(data)


def test_library_readers_raise_input_errors(d):
    from fsms.identify.data import read_record
    from fsms.realtime.log import read_log

    for name in ("dt0.h5", "fsempty.h5", "fsstr.h5", "trunc.mat"):
        with pytest.raises(InputError, match=name.split(".")[0]):
            read_record(d / name)
    for name in ("log_nosamples.h5", "log_tgroup.h5", "log_fs0.h5"):
        with pytest.raises(InputError, match="damaged run log"):
            read_log(d / name)


def test_simulate_memory_budget_is_checked_before_allocating():
    from fsms.model.compile import build_model
    from fsms.simulate.engine import simulate

    m = build_model(load_params("unitau"))
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="GiB"):
        simulate(m, 1e6, dt=1e-6)
    assert time.perf_counter() - t0 < 5
