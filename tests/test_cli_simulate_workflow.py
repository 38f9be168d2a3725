"""`fsms simulate`'s scenarios from Python: fsms.simulate.workflow has the CLI's defaults."""

import numpy as np
import pytest

from fsms import build_model, load_params
from fsms.cli import main
from fsms.errors import InputError
from fsms.simulate import SimulationResult
from fsms.simulate.workflow import DEFAULTS, default_joint, simulate_run


@pytest.fixture(scope="module")
def model():
    return build_model(load_params("paper-eq17"))


def test_python_and_cli_run_the_same_scenario(model, tmp_path, capsys):
    res = simulate_run(model, 2.0, excite="sweep")
    assert res.metadata["joints"] == ["torque"]  # an excitation drives the joint torque
    u = res.u[:, 0]
    # the default sweep: amplitude 0.01 N m; it starts at 0.5 Hz, so samples reach the peak
    assert np.max(np.abs(u)) == pytest.approx(DEFAULTS["amplitude_torque"], rel=1e-4)
    assert DEFAULTS["band_hz"] == (0.5, 50.0)
    out = tmp_path / "run.csv"
    assert main(["simulate", "-p", "paper-eq17", "-T", "2", "--excite", "sweep",
                 "-o", str(out)]) == 0
    back = SimulationResult.read(out)
    assert np.allclose(back.u[:, 0], u, rtol=0, atol=1e-12)
    # the same scenario; the CLI's progress bar integrates in chunks, so the adaptive steps
    # differ: agreement to the integrator's tolerance (rtol 1e-8), not to the last bit
    assert np.allclose(back.q, res.q, rtol=0, atol=1e-6 * np.abs(res.q).max(axis=0))


def test_scenario_rules(model):
    assert default_joint() == "free" and default_joint(excite="random") == "torque"
    assert default_joint(motion="m.csv") == "prescribed"
    with pytest.raises(InputError, match="exclude each other"):
        simulate_run(model, 1.0, tip_impulse=1e-3, tip_deflection=1e-3)
    with pytest.raises(InputError, match="base_slew and spin_up"):
        simulate_run(model, 1.0, base_slew=0.1, spin_up=1.0)
    with pytest.raises(InputError, match="excite: expected random or sweep"):
        simulate_run(model, 1.0, excite="noise")
