"""The command line: JSON outputs, the paper's coefficients, and one-line errors (exit 2)."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from fsms.cli import main


def run(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def run_json(capsys, *args):
    code, out, err = run(capsys, *args, "--json")
    assert code == 0, err
    return json.loads(out)


def test_eq17_coefficients(capsys):
    # acceptance: the lumped preset reproduces the numbers printed in eqs. 17-18
    data = run_json(capsys, "model", "--params", "paper-eq17")
    c = data["coefficients"]
    assert c["M_rr"] == pytest.approx(0.01125, rel=1e-12)
    assert c["M_rf"] == pytest.approx(0.26775, rel=1e-12)
    assert c["M_ff"] == pytest.approx(6.4138, rel=1e-12)
    assert c["K_ff"] == pytest.approx(1192.85, rel=1e-12)
    assert data["dofs"] == ["q_r1", "q_f1"]


def test_paper_coefficients_from_table1(capsys):
    # Independent evaluation of eqs. 9a-9f with Table 1 and eq. 3 (i = 1) by quadrature.
    m_r, L_r, L_f, EI, rho = 0.45, 0.30, 0.81, 7.1e10 * 2.97e-10, 0.320987654
    k = math.pi / L_f
    psi = lambda x: 1 - math.cos(k * x) + 0.5 * (k * x) ** 2  # noqa: E731
    dpsi = lambda x: k * math.sin(k * x) + k**2 * x  # noqa: E731
    ddpsi = lambda x: k**2 * math.cos(k * x) + k**2  # noqa: E731
    expected = {
        "M_rr": m_r * L_r**2 / 4,
        "M_rf": m_r * psi(L_f) * L_r / 2,
        "M_ff": rho * quad(lambda x: psi(x) ** 2, 0, L_f)[0] + m_r * psi(L_f) ** 2,
        "K_ff": EI * quad(lambda x: ddpsi(x) ** 2, 0, L_f)[0],
        "b": dpsi(L_f),
    }
    c = run_json(capsys, "model", "--params", "paper")["coefficients"]
    for key, value in expected.items():
        assert c[key] == pytest.approx(value, rel=1e-10), key
    assert c["psi_tip"] == pytest.approx(2 + math.pi**2 / 2, rel=1e-12)
    assert c["M_rf_offset"] == 0.0


def test_model_json_matrices(capsys):
    data = run_json(capsys, "model", "--params", "two-link", "--modes", "2", "--q0", "0.3,pi/4")
    M = np.array(data["M"])
    assert M.shape == (4, 4) and np.allclose(M, M.T)
    assert np.array(data["B"]).shape == (4, 2)
    assert data["q0"] == pytest.approx([0.3, math.pi / 4])
    assert "coefficients" not in data


def test_latex(capsys):
    code, out, _ = run(capsys, "model", "--params", "paper", "--latex")
    assert code == 0
    assert "\\cos{\\left(q_{r1} \\right)}" in out and "\\psi'_{1}(L_f)" in out


def test_modes_json(capsys):
    data = run_json(capsys, "modes", "--params", "paper-eq17", "--joint", "locked")
    # locked joint: M_ff q'' + K_ff q = 0
    assert data["frequencies_hz"] == pytest.approx([math.sqrt(1192.85 / 6.4138) / 2 / math.pi])
    free = run_json(capsys, "modes", "--params", "paper-eq17", "--joint", "free")
    # free joint at q_r = 0: condensed modal mass M_ff - M_rf^2 / M_rr
    m_eff = 6.4138 - 0.26775**2 / 0.01125
    assert free["frequencies_hz"] == pytest.approx([math.sqrt(1192.85 / m_eff) / 2 / math.pi])
    assert free["damping_ratios"] == [0.0]


def test_params_listing_and_print(capsys, tmp_path):
    code, out, _ = run(capsys, "params")
    assert code == 0 and "table1" in out and "paper-eq17" in out
    code, out, _ = run(capsys, "params", "table1")
    assert code == 0
    f = tmp_path / "copy.toml"
    f.write_text(out)
    a = run_json(capsys, "modes", "--params", str(f))
    b = run_json(capsys, "modes", "--params", "table1")
    assert a["frequencies_hz"] == b["frequencies_hz"]


@pytest.mark.parametrize("args, fragment", [
    (["modes", "--modes", "0"], "model.modes must be between 1 and 12"),
    (["modes", "--modes", "40"], "model.modes must be between 1 and 12"),
    (["modes", "--params", "nope"], "unknown preset 'nope'"),
    (["modes", "--basis", "spline"], "model.basis must be one of"),
    (["modes", "--formulation", "exact"], "model.formulation must be one of"),
    (["modes", "--joint", "welded"], "joints must be one of free, locked"),
    (["modes", "--q0", "abc"], "cannot read 'abc' as an angle"),
    (["modes", "--q0", "1,2"], "q0 has the wrong size"),
    (["model", "--q0", "1,2"], "needs 1 joint angle"),
    (["model", "--modes", "x"], "Invalid value for '--modes'"),
    (["params", "nope"], "unknown preset"),
    (["model", "--params", "/no/such/file.toml"], "not found"),
    (["modes", "--params", "paper", "--formulation", "paper", "--modes", "13"], "between 1 and 12"),
    (["nosuchcommand"], "No such command"),
])
def test_bad_input_one_line_exit_2(capsys, args, fragment):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert fragment in err


def test_demo(capsys, tmp_path):
    png = tmp_path / "demo.png"
    code, out, err = run(capsys, "demo", "--out", str(png))
    assert code == 0, err
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert "0.26775" in out and "1192.8" in out


def test_help_lists_units(capsys):
    code, out, _ = run(capsys, "modes", "--help")
    assert code == 0 and "rad" in out and "Hz" in out


def test_paper_sections_runs_a_subset_and_says_what_it_left_out(capsys, tmp_path):
    out = tmp_path / "rep"
    s = run_json(capsys, "paper", "--sections", "equations", "--out", str(out), "--json")
    assert s["sections_done"] == ["equations"]
    assert "decay" in s["sections_not_run"] and "equations" not in s["sections_not_run"]
    rows = {r["key"]: r for r in s["paper_vs_fsms"]}
    eq = [r for r in rows.values() if r["section"] == "equations"]
    other = [r for r in rows.values() if r["section"] == "decay"]
    assert eq and all(r["status"] == "computed" for r in eq)
    assert other and all(r["status"].startswith("not run") for r in other)
    assert (out / "report.html").exists() and (out / "summary.json").exists()


def test_paper_sections_bad_name_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "paper", "--sections", "equations,figs", "--out",
                       str(tmp_path / "rep"))
    assert code == 2 and "--sections: unknown section(s) figs" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "rep").exists()
