"""fsms control: closed-loop runs on the velocity-servoed virtual rig, and its errors."""

import json

import pytest

from fsms.cli import main


def test_control_coupling_on_unitau(capsys, tmp_path):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    assert main(["control", "--params", "unitau", "--zeta", "0.05", "--duration", "6",
                 "--out", str(out), "--plot", str(png), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["zeta_open"] == pytest.approx(0.018, abs=0.002)   # paper's Fig. 8
    # the law adds about the requested 0.05 to the beam's own damping
    assert 0.05 < res["zeta_closed"] < 0.09
    for key in ("f_closed_hz", "peak_joint_rad", "peak_joint_rate", "peak_torque",
                "saturated_fraction"):
        assert key in res
    # 5 mN s: the amplifier saturates only for the few ms the servo brakes the kicked joint
    assert res["servo_saturated_fraction"] < 0.002 and not res["statuses"]
    header = out.read_text().splitlines()[0].split(",")
    assert {"t", "q_r1", "q_f1", "Va", "pot", "gauge", "cmd_Va"} <= set(header)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_a_tap_that_saturates_the_servo_is_reported():
    """An ideal 0.15 N s tip impulse kicks the light joint hard enough to drive the servo
    amplifier to its voltage limit: the run says so instead of passing the decay off as
    the linear one."""
    from fsms import load_params
    from fsms.control.workflow import control_run

    res = control_run(load_params("unitau"), "coupling", gain=1.0, duration=2.0,
                      tip_impulse=0.15)
    assert res["servo_saturated_fraction"] > 0.005
    assert any("servo amplifier saturated" in s for s in res["statuses"])


@pytest.mark.parametrize("args, fragment", [
    (["control", "--law", "sliding"], "unknown law 'sliding'"),
    (["control", "--law", "place", "--poles", "-1+5j"], "conjugate pairs"),
    (["control", "--law", "place", "--poles", "1+5j", "--poles", "1-5j"], "not stable"),
    (["control", "--gain", "-2"], "--gain must be >= 0"),
    (["control", "--law", "velocity", "--params", "paper-eq17"], "needs a rig with a [servo]"),
    (["control", "--rate", "0"], "--rate must be > 0"),
    (["control", "--law", "place", "--poles", "abc"], "cannot read"),
])
def test_control_bad_input(capsys, args, fragment):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err
