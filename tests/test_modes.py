"""The mode table is the one place a mode is described: ids, flags, docs and help follow it."""
from pathlib import Path

import numpy as np
import pytest

import pumasim
from pumasim import modes
from pumasim.sim import MODE_HELP, MODES, default_gains, load_gains, save_gains

ROOT = Path(__file__).resolve().parents[1]


def test_ids_are_stable_and_append_only():
    # the codes written in recordings and the order of the original's gains files
    assert modes.NAMES[:24] == (
        "nocontrol", "float", "open", "njhold", "jhold", "njmove", "jmove", "njgoto", "jgoto",
        "njtrack", "jtrack", "nxtrack", "xtrack", "nhold", "hold", "ngoto", "goto", "ntrack",
        "track", "pfmove", "line", "proj1", "proj2", "proj3")
    assert [m.id for m in modes.MODES.values()] == list(range(len(modes.MODES)))
    assert MODES == modes.NAMES


def test_docs_and_help_are_the_table():
    assert modes.markdown() in (ROOT / "docs" / "simulator.md").read_text()
    assert MODE_HELP == {m.name: m.help for m in modes.MODES.values()}


def test_flags_say_what_the_law_is():
    f = {m: dict(zip(modes.LAW_FLAGS, modes.law_flags(m))) for m in modes.NAMES}
    assert f["jmove"]["decoupled"] and not f["njmove"]["decoupled"]
    assert not f["njhold"]["gravity"] and f["njmove"]["gravity"]
    assert f["track"]["feedforward"] and not f["ntrack"]["feedforward"]
    assert f["pfmove"]["obstacles"] and f["line"]["line"] and f["proj1"]["float_after_end"]
    assert modes.MODES["goto"].needs == {"A", "B", "Lambda", "mu", "p"}
    assert modes.MODES["jgoto"].needs == {"A", "B"} and not modes.MODES["ngoto"].needs


@pytest.mark.parametrize("robot", ["rrr", "puma1", "puma3", "puma4", "puma560"])
def test_every_mode_runs_with_its_goal_kind(robot):
    """Walk the table: each mode is entered with a goal of its kind and runs 50 ticks."""
    sim = pumasim.Simulator(robot)
    sim.warn = False
    r = sim.robot
    for m in modes.MODES.values():
        sim.reset(q=np.linspace(0.1, 0.3, r.dof) if robot != "puma3" else [0.1, 0.9, -1.0])
        if m.course and r.model.opspace != "planar":
            if m.name == "proj1":
                continue                 # the course's circle start is a puma3 / rrr goal
            with pytest.raises(ValueError, match="planar circle"):
                sim.set_mode(m.name)
            continue
        if m.name == "proj1" and robot == "rrr":
            # the course's rrr (L3 = 0.055) cannot reach the circle start with alpha = 0:
            # its wrist would be 0.853 m out, the arm reaches 0.845 m; said, not attempted
            with pytest.raises(ValueError, match="unreachable"):
                sim.set_mode("proj1")
            continue
        goal = {"joint": list(sim.q + 0.05), "op": list(r.x(sim.q + 0.05)),
                "none": [], "optional": []}[m.goal]
        if m.line:
            sim.line = None
            with pytest.raises(ValueError, match="needs a line"):   # (it dragged the tip
                sim.set_mode(m.name, *goal)                         # to the origin)
            tip = r.fk(sim.q)[:3, 3]
            sim.line = (tip, np.array([1.0, 0.0, 0.0]))
        sim.set_mode(m.name, *goal)
        rec = sim.run_ticks(50)
        assert len(rec) == 50 and rec.status == "ok", m.name
        assert np.all(np.isfinite(rec.tau)) and rec.mode_name(0) == m.name
        assert len(sim.gains[m.name][0]) == modes.gain_size(m, r)


def test_gains_files_follow_the_ids(tmp_path):
    g = default_gains("puma3")
    g["goto"] = (np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]))
    save_gains(g, tmp_path / "gains_puma3.txt")
    rows = (tmp_path / "gains_puma3.txt").read_text().split("\n")
    assert rows[0] == str(len(modes.NAMES))
    i = 1 + 3 * modes.MODES["goto"].id
    assert rows[i:i + 3] == ["3", "1 2 3", "4 5 6"]
    back = load_gains(tmp_path / "gains_puma3.txt", "puma3")
    np.testing.assert_array_equal(back["goto"][0], [1, 2, 3])
