"""The README's tour runs verbatim, from a folder laid out as the repository root (its
examples/ beside it), and its commented results hold."""
import os
import re
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def tour():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has no python tour"
    return blocks[0]


def test_readme_tour_runs_verbatim(tmp_path, monkeypatch):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(tour(), "README.md tour", "exec"), ns)
    assert (tmp_path / "puma3.urdf").exists() and (tmp_path / "proj2.mat").exists()
    assert os.path.getsize(tmp_path / "proj2.mat") > 1000
    # the tour's commented results
    r, q = ns["r"], ns["q"]
    assert r.ik(r.x(q)).shape == (2, 3)
    assert ns["pumasim"].robot("puma560").ik(ns["pumasim"].robot("puma560").x([0.1] * 6)).shape \
        == (8, 6)
    tb = ns["LSPB"](0, 6 * ns["np"].pi, tf=20, amax=2 * ns["np"].pi / 25).tb
    assert type(tb) is float and abs(tb - 5.0) < 1e-12
