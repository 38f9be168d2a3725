"""Physical grey-box fit (fit_physical) of the unitau rig's parameters to several sensors.

Truth: unitau with known perturbations (EI x1.1, beam damping x1.3, tachometer gain x0.85,
gauge gain x0.95, link mass x1.1, in the first test also the velocity-loop gain x0.85);
every fit starts from the nominal values.  FRFs come from ``fsms.linear.transfer_function``
(zeros/poles/gain, a different evaluation than the fit's Schur resolvent), from noise drawn
in the frequency domain, and from simulated records through ``estimate_frf``.  The
50-seed calibration study is benchmarks/bench_identify_greybox.py.
"""

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_identify_greybox as bench  # noqa: E402

import fsms  # noqa: E402
from fsms.identify import FRF, PhysicalFit, estimate_frf, fit_physical, parameter_paths  # noqa: E402
from fsms.identify.physical import with_parameters  # noqa: E402

SENSORS = ("pot", "acc", "gauge")


def exact_frfs(rig, f, rel_sd=0.01, sensors=SENSORS, method="periodic"):
    m = fsms.build_model(rig)
    out = {}
    for s in sensors:
        H = fsms.linear.transfer_function(m, "Va", s)(2j * np.pi * f)
        out[s] = FRF(f, H, np.ones(f.size), (rel_sd * np.abs(H)) ** 2, fs=500.0,
                     n_averages=10, output_names=(s,), method=method)
    return out


def test_noise_free_recovery_to_1e6():
    free = bench.FREE + ("servo.velocity_gain",)
    rig, tv = bench.truth(free)
    nominal = bench.nominal()
    res = fit_physical(nominal, exact_frfs(rig, np.arange(0.3, 40.0, 0.1)), list(free))
    assert isinstance(res, PhysicalFit) and res.converged and not res.warnings
    np.testing.assert_allclose(res.values, tv, rtol=1e-6)
    # a new rig with the fitted values; the nominal one untouched
    assert res.params.beam.EI == pytest.approx(tv[0], rel=1e-6)
    assert res.params.links[0].mass == pytest.approx(tv[4], rel=1e-6)
    assert res.params.beam.I == nominal.beam.I  # EI is fitted through E
    assert nominal.beam.E == 7.1e10 and nominal.servo.tach_gain == 1.0
    assert fsms.params.params_from_dict(fsms.params.to_dict(res.params)) == res.params
    assert max(res.nrmse.values()) < 1e-6
    assert res.estimates["servo.tach_gain"] == pytest.approx(0.85, rel=1e-6)
    json.dumps(res.to_dict(), allow_nan=False)


def test_simulated_records_recovered_within_interval():
    """Seed 0 of the benchmark: dlsim of the truth's ZOH plant, 20 dB noise on every
    sensor, Welch H1 of 150 s -> every parameter within its 90 % interval and 1 %."""
    rig, tv = bench.truth()
    va, y = bench.simulate_zoh(rig, 0, 500.0, 150.0)
    frf = estimate_frf(va, y, 500.0, nperseg=7500, output_names=SENSORS)
    res = fit_physical(bench.nominal(), frf, list(bench.FREE), sampling="zoh", fmin_hz=0.3,
                       fmax_hz=40.0)
    assert res.covariance == "jackknife" and res.dof == 7
    rel = res.values / tv - 1
    assert np.all(np.abs(rel) < 0.01), rel
    assert np.all((res.ci[:, 0] <= tv) & (tv <= res.ci[:, 1])), (res.ci, tv)
    assert np.all(res.ci[:, 1] - res.ci[:, 0] < 0.05 * tv)  # and the intervals are narrow
    assert 0.8 < res.chi2_reduced < 2.0
    # continuous-time comparison of sampled data is a model error the fit cannot absorb
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        cont = fit_physical(bench.nominal(), frf, list(bench.FREE), fmin_hz=0.3, fmax_hz=40.0)
    assert cont.chi2_reduced > 2 * res.chi2_reduced


def test_interval_coverage_small_monte_carlo():
    """20 noise draws of 2 % complex Gaussian errors on exact FRFs (pot, gauge): the 90 %
    intervals cover the truth in a sane fraction of cases, and the spread matches the
    predicted standard deviations."""
    free = ("beam.EI", "beam.damping_ratio", "servo.tach_gain", "sensors.gauge_gain")
    rig, tv = bench.truth(free)
    f = np.arange(0.5, 40.0, 0.25)
    base = exact_frfs(rig, f, sensors=("pot", "gauge"))
    hits, z = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        frfs = {}
        for s, fr in base.items():
            sd = 0.02 * np.abs(fr.H[0])
            noise = sd / np.sqrt(2) * (rng.standard_normal(f.size)
                                       + 1j * rng.standard_normal(f.size))
            frfs[s] = FRF(f, fr.H + noise, np.ones(f.size), sd**2, fs=500.0, n_averages=10,
                          method="periodic")
        res = fit_physical(bench.nominal(), frfs, list(free))
        assert res.covariance == "sandwich"
        hits.append((res.ci[:, 0] <= tv) & (tv <= res.ci[:, 1]))
        z.append((res.values - tv) / res.std)
    cover = np.mean(hits)
    assert 0.78 <= cover <= 0.98, np.mean(hits, axis=0)
    assert np.all(np.mean(hits, axis=0) >= 0.65)
    assert 0.7 < np.std(z) < 1.3


# start points of the optimiser: the rig's own E and I, and the same EI split two other
# ways (the fit then ends at different points of the EI = const valley)
START_POINTS = ((None, None), (5.2e10, 21.087 / 5.2e10), (8.9e10, 21.087 / 8.9e10))


@pytest.mark.parametrize("blas_threads", [1, 2])
@pytest.mark.parametrize("start", START_POINTS, ids=["nominal", "low-E", "high-E"])
def test_product_parameters_are_flagged_not_silently_fitted(blas_threads, start):
    """E and I enter only as EI: the fit warns, the correlation is -1 and the intervals
    are unbounded instead of a confident wrong answer -- whatever the BLAS thread count
    (summation order) and wherever along the EI = const valley the optimiser stops."""
    from threadpoolctl import threadpool_limits

    rig, _ = bench.truth(("beam.EI",))
    frfs = exact_frfs(rig, np.arange(0.5, 40.0, 0.25), sensors=("gauge",))
    nominal = bench.nominal()
    if start[0] is not None:
        nominal = with_parameters(nominal, {"beam.E": start[0],
                                                          "beam.I": start[1]})
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        with pytest.warns(RuntimeWarning, match="beam.E and beam.I are strongly correlated"):
            res = fit_physical(nominal, frfs, {"beam.E": (5e10, 9e10),
                                               "beam.I": (1e-10, 1e-9)})
    assert res.corr[0, 1] < -0.999
    assert any("beam.EI" in w for w in res.warnings)
    assert np.all(res.std / res.values > 1)  # no claim of knowing either
    assert np.all(res.ci[:, 0] == 0) and np.all(np.isinf(res.ci[:, 1]))
    # the product itself is determined
    assert res.values[0] * res.values[1] == pytest.approx(rig.beam.EI, rel=1e-6)


def test_parameter_without_influence_is_flagged():
    """A parameter the response does not depend on (the input is Va, not the base)."""
    rig, _ = bench.truth(("beam.EI",))
    frfs = exact_frfs(rig, np.arange(0.5, 40.0, 0.25), sensors=("gauge",))
    with pytest.warns(RuntimeWarning, match="macro.radius does not affect"):
        res = fit_physical(bench.nominal(), frfs, {"beam.EI": None,
                                                    "macro.radius": (0.0, 1.0)})
    assert np.isinf(res.std[1])
    assert np.isfinite(res.std[0]) and res.std[0] < 0.01 * res.values[0]


def test_rank_decision_is_scale_aware():
    """The rank test sees column-scaled sensitivities: a well-determined parameter with a
    tiny column (units) is resolved; an exact combination with a big one is not."""
    from fsms.identify.greybox import conditioned_covariance

    rng = np.random.default_rng(0)
    a, b = rng.standard_normal(200), rng.standard_normal(200)
    J = np.column_stack([a, 1e-7 * b])  # independent, very different sensitivities
    c = conditioned_covariance(J, J.T @ J)
    assert not c.unbounded.any() and np.all(np.isfinite(np.diag(c.cov)))
    np.testing.assert_allclose(c.cov, np.linalg.inv(J.T @ J), rtol=1e-8)
    # columns 2 and 3 act only through their sum (up to rounding in the Jacobian)
    J3 = np.column_stack([a, 1e3 * b, 1e3 * b * (1 + 1e-12 * rng.standard_normal(200))])
    c = conditioned_covariance(J3, J3.T @ J3)
    assert c.unbounded.tolist() == [False, True, True]
    assert c.cov[1, 2] / np.sqrt(c.cov[1, 1] * c.cov[2, 2]) < -0.999
    # the resolved parameter's variance is the sandwich's, untouched by the lost direction
    assert c.cov[0, 0] == pytest.approx(1 / (a @ a - (a @ b) ** 2 / (b @ b)), rel=1e-9)


@pytest.mark.parametrize("free, frfs_key, match", [
    ({"beam.EIx": None}, "gauge", r"unknown parameter 'beam.EIx'; valid for this rig: .*"
                                  r"micro.links\[0\].mass"),
    ({"servo.gain": None}, "gauge", "unknown parameter 'servo.gain'"),
    ({"micro.links.0.mass": None}, "gauge", r"written micro.links\[0\].mass"),
    ({"micro.links[1].mass": None}, "gauge", "unknown parameter"),
    ({"beam.E": (9e10, 5e10)}, "gauge", "lower 9e.10 must be below upper 5e.10"),
    ({"beam.E": (8e10, 9e10)}, "gauge", "outside its bounds"),
    ({"beam.damping_ratio": (-0.1, 0.1)}, "gauge", "it must be >= 0"),
    ({"beam.EI": None, "beam.E": None}, "gauge", "not both"),
    ({"beam.E": None}, "foo", "sensor 'foo' is not an output of the model"),
])
def test_bad_input_is_one_clear_error(free, frfs_key, match):
    f = np.arange(1.0, 10.0)
    frf = FRF(f, np.ones(f.size), np.ones(f.size), np.ones(f.size), fs=100.0, n_averages=1)
    with pytest.raises(ValueError, match=match):
        fit_physical(bench.nominal(), {frfs_key: frf}, free)


def test_parameter_paths_follow_the_rig_file():
    paths = parameter_paths(fsms.load_params("unitau"))
    for p in ("beam.E", "beam.EI", "beam.damping_ratio", "micro.links[0].mass",
              "servo.velocity_gain", "servo.tach_gain", "sensors.gauge_gain", "sensors.delay"):
        assert p in paths
    assert "sensors.noise_gauge" not in paths and "beam.width" not in paths
    assert "servo.tach_gain" not in parameter_paths(fsms.load_params("table1"))  # no servo


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    from fsms.identify import Record, write_record

    rig, tv = bench.truth()
    va, y = bench.simulate_zoh(rig, 1, 500.0, 90.0)
    path = tmp_path_factory.mktemp("greybox") / "rec.h5"
    write_record(Record(500.0, {"Va": va, "pot": y[0], "acc": y[1], "strain_v": y[2]}),
                 path)
    return path, tv


def test_cli_greybox(record, tmp_path, capsys):
    from fsms.cli import main

    path, tv = record
    out = tmp_path / "fitted.toml"
    rc = main(["greybox", str(path), "--params", "unitau", "--input", "Va", "--output", "pot",
               "--output", "strain_v=gauge", "--free", "beam.EI", "--free",
               "servo.tach_gain=0.5:2", "--free", "sensors.gauge_gain", "--nperseg", "7500",
               "--fmin", "0.3", "--fmax", "40", "--json", "--out", str(out)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["sensors"]) == {"pot", "gauge"} and d["sampling"] == "zoh"
    est = {k: v["value"] for k, v in d["parameters"].items()}
    # the link mass and damping are off (held at nominal): a few % is what remains
    assert est["servo.tach_gain"] == pytest.approx(0.85, rel=0.05)
    fitted = fsms.load_params(out)
    assert fitted.servo.tach_gain == pytest.approx(est["servo.tach_gain"], rel=1e-12)
    rc = main(["greybox", str(path), "--output", "pot", "--free", "beam.EI"])
    assert rc == 0 and "beam.EI" in capsys.readouterr().out


@pytest.mark.parametrize("args, match", [
    (["--free", "beam.Ex"], "unknown parameter 'beam.Ex'; valid for this rig"),
    (["--free", "beam.E=9e10:5e10"], "lower 9e+10 must be below upper 5e+10"),
    (["--free", "beam.E=5e10"], "expected PATH or PATH=LO:HI"),
    (["--free", "beam.E", "--output", "foo"], "sensor 'foo' is not an output of the model"),
    (["--free", "beam.E", "--input", "Vx"], "unknown input 'Vx'"),
])
def test_cli_greybox_bad_input_exit_2(record, capsys, args, match):
    from fsms.cli import main

    path, _ = record
    if "--output" not in args:
        args = args + ["--output", "pot"]
    rc = main(["greybox", str(path)] + args)
    err = capsys.readouterr().err
    assert rc == 2 and match in err and err.count("\n") == 1, err


def test_greybox_file_default_band_is_the_excited_band(record):
    # without --fmin/--fmax the fit keeps to the lines the input excites: past it the
    # measured FRF is output noise over almost no input (a fit over all lines to Nyquist
    # went to NRMSE ~1 on the README's real-time noise run)
    from fsms.identify.physical import greybox_file

    path, tv = record
    d = greybox_file(path, "unitau", "Va", ["pot", "strain_v=gauge"],
                     ["beam.EI", "servo.tach_gain=0.5:2"], nperseg=7500)
    lo, hi = d["band_hz"]
    assert 0.0 < lo < 1.0 and 30.0 < hi < 100.0
    est = d["parameters"]["beam.EI"]["value"]
    assert est == pytest.approx(tv[0], rel=0.03)  # gauge gain, damping held: a few % left
