"""The report end to end, and the CLI."""
import json
import math

import numpy as np
import pytest

import pumasim
from pumasim.cli import main


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from pumasim.report import generate
    out = tmp_path_factory.mktemp("report")
    generate(out, progress=False)
    return out


def test_report_files(report):
    assert (report / "index.html").read_text().count("<img") >= 10
    for png in report.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list(report.glob("*.png"))) >= 11


def test_report_results_independent(report):
    res = json.loads((report / "results.json").read_text())
    L1, L2, L3 = res["kinematics"]["L"]
    c = res["kinematics"]["configs"]
    for key, q in (("q1", [0, 0, -math.pi / 2]), ("q2", [-math.pi / 2, math.pi / 2, 0.1]),
                   ("q3", [-math.pi / 2, -math.pi / 2, 0])):
        q1, q2, q3 = q
        x = [L1 * math.cos(q1) + L2 * math.sin(q1 + q2) + L3 * math.sin(q1 + q2 + q3),
             -L1 * math.sin(q1) + L2 * math.cos(q1 + q2) + L3 * math.cos(q1 + q2 + q3), sum(q)]
        np.testing.assert_allclose(c[key]["x"], x, atol=1e-12)
        assert c[key]["det"] == pytest.approx(L1 * L2 * math.cos(q2), abs=1e-12)
    assert [c[k]["singular"] for k in ("q1", "q2", "q3")] == [False, True, True]
    a = np.array(res["spline_via"]["zero"]["a"])
    np.testing.assert_allclose(a[2], [-3 * math.pi / 4 / 6.25, 3 * math.pi / 2 / 6.25, 0])
    b = np.array(res["spline_via"]["heuristic"]["b"])
    np.testing.assert_allclose(b[1], [-math.pi / 10, 0, 0])
    p3 = res["proj3"]
    assert (p3["tf"], p3["tb"]) == (20.0, pytest.approx(5.0))
    assert p3["tf_min"] == pytest.approx(10 * math.sqrt(3))
    D = np.abs(res["proj1"]["qd"])
    assert res["proj1"]["tf_cubic"] == pytest.approx(max(np.maximum(1.5 * D / 1.0, np.sqrt(6 * D / 2.0))))
    assert res["proj2_kp_div10"]["max_pos_error"] > 2 * res["proj2"]["max_pos_error"]
    assert res["rrr_vs_puma3_max_tip_difference"] > 0.105


def test_cli_run_plot_traj_urdf(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["run", "njmove", "10", "10", "10", "--deg", "--duration", "1", "--out",
                 str(out), "--quiet"]) == 0
    rec = pumasim.load_recording(out)
    np.testing.assert_allclose(rec.qd[-1], np.radians([10, 10, 10]))
    # the final state in the run's units: --deg gives degrees, x's positions in m
    line = capsys.readouterr().out.splitlines()[0]
    qs = [f"{v:.5f}".rstrip("0") for v in np.degrees(rec.q[-1])]
    assert line.startswith(f"njmove on puma3: {len(rec)} ticks, final q = [{qs[0]}"), line
    assert line.endswith(f"] deg, x: x {rec.x[-1, 0]:.5f} m, y {rec.x[-1, 1]:.5f} m, "
                         f"alpha {np.degrees(rec.x[-1, 2]):.5f} deg"), line
    assert main(["plot", str(out), "--what", "q,tau", "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["traj", "cubic-via", "--times", "0,2.5,5", "--deg", "--velocities", "zero",
                 "--plot", str(tmp_path / "t.png"), "--", "0,0,0", "-45,90,0", "-90,45,0"]) == 0
    assert "-0.376991" in capsys.readouterr().out
    # the course's via velocity: the mean of the two slopes, 0 where a joint reverses
    assert main(["traj", "cubic-via", "--times", "0,2.5,5", "--deg", "--",
                 "0,0,0", "-45,90,0", "-90,45,0"]) == 0
    out = capsys.readouterr().out
    v1 = -math.pi / 4 / 2.5
    assert f"  point at t = 2.5 s: [{v1:.6f}, 0.0, 0.0]\n" in out, out
    assert "  point at t = 0 s: [0.0, 0.0, 0.0]\n" in out and "-0.0" not in out
    assert main(["export-urdf", "puma3", "--out", str(tmp_path / "p.urdf")]) == 0
    assert "<robot" in (tmp_path / "p.urdf").read_text()
    assert main(["run", "fly"]) == 2
    assert "unknown mode 'fly'" in capsys.readouterr().err
    # a student's slips: a near miss is named, a wrong count shows the mode's usage, a
    # comma-separated goal gets the spaces hint
    assert main(["run", "njmov", "1", "2", "3"]) == 2
    assert "(did you mean njmove" in capsys.readouterr().err
    assert main(["run", "njmove", "1", "2"]) == 2
    assert "usage: pumasim run njmove q1 q2 q3 [options]" in capsys.readouterr().err
    assert main(["run", "njmove", "1,2,3"]) == 2
    assert "separate the values with spaces: 1 2 3" in capsys.readouterr().err


def test_bench_runs_from_anywhere_in_the_checkout(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "bench.json"
    p = subprocess.run([sys.executable, "-m", "pumasim.cli", "bench", "--quick", "--only",
                        "trajectory", "--json", str(out)], cwd=root / "docs",
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert [r["case"].split(",")[0] for r in doc["rows"]] == ["via-point trajectory",
                                                              "LSPB / trapezoidal"]
    assert all(r["pumasim_s"] > 0 for r in doc["rows"]) and doc["machine"]["cores"] >= 1
    p = subprocess.run([sys.executable, "-m", "pumasim.cli", "bench", "--quick"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "source tree" in p.stderr
