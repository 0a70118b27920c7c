"""Every file format pinned by its layout: the original's gather text against its real log
(tests/gather_sample.txt, the first 300 rows of a 3-DOF log of the original), and a written
file of every format read back field by field, by value, and read raw (columns, keys, header)
without pumasim's loader."""
import pathlib

import numpy as np
import pytest
import scipy.io

import pumasim
from pumasim.recording import Recording, load_recording

import reference as R

SAMPLE = pathlib.Path(__file__).with_name("gather_sample.txt")
FIELDS = ("t", "q", "dq", "tau", "qd", "x", "dx", "xd", "goal")
JOINT = ("q", "dq", "qd", "tau", "goal")
# the original's gather columns (PUMASIM.md): time, q(n), dq(n), qd(n), tau(n), x(m), dx(m),
# xd(m): 22 columns in the 3-DOF mode; its qd column holds the goal, not the setpoint
GATHER_ORDER = ("t", "q", "dq", "goal", "tau", "x", "dx", "xd")
GATHER_FIELDS = GATHER_ORDER


def blocks(data, n, m, order=GATHER_ORDER):
    out, c = {}, 0
    for f in order:
        w = 1 if f == "t" else (n if f in JOINT else m)
        out[f] = data[:, c] if f == "t" else data[:, c:c + w]
        c += w
    assert c == data.shape[1]
    return out


def test_original_log_columns_by_value():
    raw = np.loadtxt(SAMPLE)
    assert raw.shape == (300, 22)
    rec = load_recording(SAMPLE, robot="puma3")
    want = blocks(raw, 3, 3)
    for f in GATHER_FIELDS:
        np.testing.assert_array_equal(getattr(rec, f), want[f], err_msg=f)
    np.testing.assert_array_equal(rec.qd, rec.goal)     # the file has no setpoint column
    # what the columns mean, in SI: x is the tip of q (metres, radians) by the independent
    # model; the servo period is 2.014 ms; the arm rests in njmove with goal qd = 0
    pin = pytest.importorskip("pinocchio")
    ref = R.build(pin, "puma3")
    xs = np.array([ref.x(q) for q in rec.q])
    np.testing.assert_allclose(rec.x, xs, atol=1e-5)       # q is printed to 1e-6 rad
    np.testing.assert_allclose(np.diff(rec.t), 0.002014, atol=2e-6)
    np.testing.assert_array_equal(rec.qd, 0.0)
    np.testing.assert_array_equal(rec.dq, 0.0)
    # the logged torque is the arm's holding torque plus the PD pull towards qd = 0, and
    # joint 1's dominant term is gravity (about -43 N m minus the pull)
    assert -45 < rec.tau[0, 0] < -38


def distinct_recording(n=3, m=3, N=7, robot="puma3"):
    """Every field a different, recognisable number: field f, row k, column j ->
    100 * (index of f + 1) + 10 * k + j + 0.25."""
    vals = {}
    for i, f in enumerate(FIELDS):
        w = 1 if f == "t" else (n if f in JOINT else m)
        a = 100 * (i + 1) + 10 * np.arange(N)[:, None] + np.arange(w)[None, :] + 0.25
        vals[f] = a[:, 0] if f == "t" else a
    r = pumasim.robot(robot)
    return Recording(**vals, mode=np.arange(N) % 3, robot=robot,
                     mode_names=("float", "njmove", "proj2"), x_names=tuple(r.x_names))


@pytest.mark.parametrize("robot", ["puma3", "puma560"])
def test_gather_file_layout_is_the_originals(tmp_path, robot):
    r = pumasim.robot(robot)
    rec = distinct_recording(r.dof, r.m, robot=robot)
    path = rec.save(tmp_path / "data.txt")
    text = path.read_text().splitlines()
    assert len(text) == len(rec) and all("\t" in ln for ln in text)
    raw = np.loadtxt(path)
    assert raw.shape == (len(rec), 1 + 4 * r.dof + 3 * r.m)
    got = blocks(raw, r.dof, r.m)
    for f in GATHER_FIELDS:
        np.testing.assert_allclose(got[f], getattr(rec, f), atol=5e-7, err_msg=f)
    back = load_recording(path, robot=robot)
    for f in GATHER_FIELDS:
        np.testing.assert_allclose(getattr(back, f), getattr(rec, f), atol=5e-7, err_msg=f)
    # the original's qd column is the goal; the setpoint is not in the file
    np.testing.assert_allclose(back.qd, rec.goal, atol=5e-7)
    assert not np.allclose(rec.qd, rec.goal)


def test_csv_layout_header_names_and_columns(tmp_path):
    rec = distinct_recording()
    path = rec.save(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# pumasim recording") and "robot=puma3" in lines[0]
    names = lines[1].split(",")
    assert names == ["t", "q1", "q2", "q3", "dq1", "dq2", "dq3", "tau1", "tau2", "tau3",
                     "qd1", "qd2", "qd3", "x", "y", "alpha", "dx", "dy", "dalpha",
                     "x_d", "y_d", "alpha_d", "qgoal1", "qgoal2", "qgoal3", "mode"]
    data = np.loadtxt(path, delimiter=",", skiprows=2)
    col = {nm: data[:, i] for i, nm in enumerate(names)}
    for f in ("q", "dq", "tau", "qd"):
        for j in range(3):
            np.testing.assert_array_equal(col[f"{f}{j + 1}"], getattr(rec, f)[:, j])
            np.testing.assert_array_equal(col[f"qgoal{j + 1}"], rec.goal[:, j])
    for j, nm in enumerate(("x", "y", "alpha")):
        np.testing.assert_array_equal(col[nm], rec.x[:, j])
        np.testing.assert_array_equal(col["d" + nm], rec.dx[:, j])
        np.testing.assert_array_equal(col[nm + "_d"], rec.xd[:, j])
    np.testing.assert_array_equal(col["t"], rec.t)
    np.testing.assert_array_equal(col["mode"], rec.mode)
    # what other readers see: the first line is one field, the second the names (the first
    # line split into 26 fields at its commas, the data's count: csv, Excel and pandas took
    # it for the names, and "mode" was labelled "alpha")
    import csv
    rows = list(csv.reader(path.open()))
    assert len(rows[0]) == 1 and rows[1] == names and len(rows[2]) == len(names)
    t = np.genfromtxt(path, delimiter=",", names=True, comments="#", skip_header=1)
    assert list(t.dtype.names) == names
    np.testing.assert_array_equal(t["mode"], rec.mode)
    rec.meta["note"] = "a, b; c=d"
    back = load_recording(rec.save(tmp_path / "note.csv"))
    assert back.meta["note"] == "a, b; c=d" and back.mode_names == rec.mode_names
    assert "," not in (tmp_path / "note.csv").read_text().splitlines()[0]
    # a file of the earlier layout (names separated by commas) still reads
    old = tmp_path / "old.csv"
    first, rest = path.read_text().split("\n", 1)
    old.write_text(first.replace(";", ",") + "\n" + rest)
    back = load_recording(old)
    assert back.mode_names == rec.mode_names and back.x_names == ("x", "y", "alpha")


def test_npz_and_mat_keys_by_value(tmp_path):
    rec = distinct_recording()
    z = np.load(rec.save(tmp_path / "run.npz"))
    for f in FIELDS + ("mode",):
        np.testing.assert_array_equal(z[f], getattr(rec, f), err_msg=f)
    d = scipy.io.loadmat(rec.save(tmp_path / "run.mat"))
    for f in FIELDS + ("mode",):
        np.testing.assert_array_equal(d[f].reshape(getattr(rec, f).shape), getattr(rec, f),
                                      err_msg=f)
    assert d["t"].shape == (len(rec), 1)          # column vectors, as MATLAB users expect


@pytest.mark.parametrize("ext", [".csv", ".npz", ".mat", ".txt"])
@pytest.mark.parametrize("robot", ["puma3", "puma560", "puma4"])
def test_round_trip_every_field_by_value(tmp_path, ext, robot):
    r = pumasim.robot(robot)
    rec = distinct_recording(r.dof, r.m, robot=robot)
    back = load_recording(rec.save(tmp_path / f"run{ext}"), robot=robot)
    tol = 5e-7 if ext == ".txt" else 0
    for f in GATHER_FIELDS if ext == ".txt" else FIELDS:
        np.testing.assert_allclose(getattr(back, f), getattr(rec, f), atol=tol, rtol=0,
                                   err_msg=f)
    assert back.robot == robot
    if ext != ".txt":              # the original's format has no mode column or names
        np.testing.assert_array_equal(back.mode, rec.mode)
        assert tuple(back.mode_names) == rec.mode_names
        assert tuple(back.x_names) == rec.x_names


@pytest.mark.parametrize("ext", [".csv", ".npz", ".mat", ".txt"])
@pytest.mark.parametrize("robot", ["rrr", "puma560"])
def test_a_recording_of_no_rows_reads_back_in_every_format(tmp_path, ext, robot):
    """A run of duration 0 saves a recording of no rows; it reads back as one (a gather
    text then starts with its '%' line naming the robot: no rows name none)."""
    sim = pumasim.Simulator(robot)
    rec = sim.run(0.0)
    back = load_recording(rec.save(tmp_path / f"empty{ext}"))
    assert len(back) == 0 and back.robot == robot and back.status == "ok"
    assert back.q.shape == (0, sim.robot.dof) and back.x.shape == (0, sim.robot.m)
    if ext == ".txt":
        assert (tmp_path / "empty.txt").read_text().startswith(f"% pumasim robot={robot} ")
        (tmp_path / "blank.txt").write_text("")
        with pytest.raises(ValueError, match="the file is empty"):      # names no robot
            load_recording(tmp_path / "blank.txt")


def test_meta_comes_back_with_its_types(tmp_path):
    """int and float meta read back as numbers from a CSV too (they came back as strings);
    text that reads as a number or a bool stays text, keys with spaces or '=' stay whole;
    a gather text has no mode column: mode -1 on every row."""
    sim = pumasim.Simulator("puma3")
    sim.set_mode("jhold")
    rec = sim.run(0.01)
    rec.meta.update(note="a b = c, 'd'", n=7, gain=2.5e-3, text12="12", zeros="007",
                    flag=True, textflag="True", **{"my key": 1, "a=b": "c"})
    for ext in (".csv", ".npz", ".mat"):
        back = load_recording(rec.save(tmp_path / f"m{ext}"))
        assert back.meta == rec.meta, ext
        assert type(back.meta["dt"]) is float and type(back.meta["substeps"]) is int
    txt = load_recording(rec.save(tmp_path / "m.txt"))
    np.testing.assert_array_equal(txt.mode, np.full(len(rec), -1))


def test_simulated_recording_fields_mean_what_they_say():
    """A real run saved and reloaded: tau is the torque applied (float: G of the same row),
    qd the setpoint, x the tip of q, dx = J dq, xd the op-space setpoint."""
    sim = pumasim.Simulator("puma3", torque_limits=False)
    sim.reset(q=[0.1, 0.9, -0.8], dq=[0.3, -0.2, 0.1])
    rec = sim.run_ticks(30)
    r = sim.robot
    np.testing.assert_allclose(rec.tau, r.gravity(rec.q), atol=1e-12)
    np.testing.assert_allclose(rec.x, r.x(rec.q), atol=1e-14)
    dx = np.einsum("kij,kj->ki", r.jacobian(rec.q), rec.dq)
    np.testing.assert_allclose(rec.dx, dx, atol=1e-13)
    np.testing.assert_allclose(rec.qd, np.broadcast_to([0.1, 0.9, -0.8], rec.qd.shape))


def test_a_log_saved_as_data_mat_loads_by_its_content(tmp_path):
    """The original saves its tab-separated gather text as data.mat: loaded by content."""
    target = tmp_path / "data.mat"
    target.write_bytes(SAMPLE.read_bytes())
    rec = load_recording(target)
    np.testing.assert_array_equal(rec.q, np.loadtxt(SAMPLE)[:, 1:4])
    # and every format is recognised by its first bytes, whatever its name
    r = distinct_recording()
    for ext in (".csv", ".npz", ".mat", ".txt"):
        saved = r.save(tmp_path / f"run{ext}")
        renamed = saved.rename(tmp_path / f"renamed{ext}.dat")
        back = load_recording(renamed, robot="puma3")
        np.testing.assert_allclose(back.tau, r.tau, atol=5e-7, err_msg=ext)


def test_gather_files_of_every_robot_are_recognised_by_their_width(tmp_path):
    """1 + 4n + 3m columns: puma1 8, puma3 22, puma4 29, puma560 46."""
    for robot, width in (("puma1", 8), ("puma3", 22), ("puma4", 29), ("puma560", 46)):
        r = pumasim.robot(robot)
        rec = distinct_recording(r.dof, r.m, robot=robot)
        path = rec.save(tmp_path / f"{robot}.txt")
        assert np.loadtxt(path).shape[1] == width
        assert load_recording(path).robot == robot


def test_a_run_logs_the_commands_goal_beside_its_setpoint(tmp_path):
    """The original logs the goal in its qd column (PUMASIM.md); pumasim records the
    setpoint as qd and the goal as goal, and its gather file writes the goal there."""
    sim = pumasim.Simulator("puma3")
    sim.set_mode("njtrack", 0.3, 0.5, -0.4)
    sim.run(0.2)
    sim.set_mode("goto", 0.3, 0.4, 0.1)          # an op-space goal: no joint goal
    sim.run(0.02)
    rec = sim.recording
    j = rec.mode == rec.mode_names.index("njtrack")
    np.testing.assert_array_equal(rec.goal[j], np.broadcast_to([0.3, 0.5, -0.4], (j.sum(), 3)))
    assert abs(rec.qd[j][5] - rec.goal[j][5]).max() > 0.2       # the spline is still far
    assert np.isnan(rec.goal[~j]).all()
    raw = np.loadtxt(rec.save(tmp_path / "data.txt"))
    np.testing.assert_allclose(blocks(raw, 3, 3)["goal"], rec.goal, atol=5e-7)
    for ext in (".csv", ".npz", ".mat"):                 # the setpoint stays in the others
        back = load_recording(rec.save(tmp_path / f"run{ext}"))
        np.testing.assert_allclose(back.qd, rec.qd, rtol=1e-9, atol=1e-12, err_msg=ext)
        np.testing.assert_array_equal(back.goal, rec.goal)


def test_files_from_before_the_goal_columns_still_load(tmp_path):
    """A CSV or .part written without the goal columns loads, its goal the setpoint."""
    rec = distinct_recording()
    rec.save(tmp_path / "new.csv")
    lines = (tmp_path / "new.csv").read_text().splitlines()
    names = lines[1].split(",")
    keep = [i for i, nm in enumerate(names) if not nm.startswith("qgoal")]
    old = [lines[0], ",".join(names[i] for i in keep)]
    old += [",".join(ln.split(",")[i] for i in keep) for ln in lines[2:]]
    (tmp_path / "old.csv").write_text("\n".join(old) + "\n")
    back = load_recording(tmp_path / "old.csv")
    np.testing.assert_array_equal(back.qd, rec.qd)
    np.testing.assert_array_equal(back.goal, rec.qd)
    # a part file of format 1: rows without the goal columns
    import json
    head = {"robot": "puma3", "n": 3, "m": 3, "mode_names": list(rec.mode_names),
            "x_names": list(rec.x_names), "target": "x.csv", "meta": {}}
    data = rec.columns()[1][:, keep]
    (tmp_path / "x.csv.part").write_bytes(b"PUMASIM-PART 1 " + json.dumps(head).encode()
                                          + b"\n" + np.ascontiguousarray(data, "<f8").tobytes())
    back = load_recording(tmp_path / "x.csv.part")
    np.testing.assert_array_equal(back.tau, rec.tau)
    np.testing.assert_array_equal(back.goal, rec.qd)


def test_a_gather_file_in_another_orientation_reads_back(tmp_path):
    """The gather format has no header; a puma560 recording whose x is not in the robot's
    default orientation (43 columns, not 46) writes one '%' line with its x names, so it
    reads back (it could not: 'a puma560 gather file has 46'); the default stays bare."""
    sim = pumasim.Simulator("puma560", orientation="euler_zyx")
    sim.set_mode("njmove", *([0.1] * 6))
    rec = sim.run(0.02)
    rec.save(tmp_path / "e.txt")
    assert (tmp_path / "e.txt").read_text().startswith("% pumasim robot=puma560 x_names=")
    back = pumasim.load_recording(tmp_path / "e.txt")
    assert back.x_names == rec.x_names and back.x.shape == rec.x.shape
    np.testing.assert_allclose(back.x, rec.x, atol=1e-6)
    pumasim.Simulator("puma560").run(0.02).save(tmp_path / "q.txt")
    assert not (tmp_path / "q.txt").read_text().startswith("%")
    assert pumasim.load_recording(tmp_path / "q.txt").m == 7


def test_a_gather_file_of_a_robot_its_columns_would_not_name_reads_back(tmp_path):
    """rrr's gather text has puma3's 22 columns: it gets the header line, so it reads back
    as rrr (it read as puma3)."""
    sim = pumasim.Simulator("rrr")
    sim.set_mode("njmove", 0.1, 0.2, 0.3)
    sim.run(0.02).save(tmp_path / "r.txt")
    assert pumasim.load_recording(tmp_path / "r.txt").robot == "rrr"


def _two_link(name):
    link = {"alpha": 0, "a": 0, "d": 0, "theta": 0, "mass": 1.0, "com": [0.25, 0, 0],
            "inertia": [0, 0.005, 0.005]}
    return pumasim.model.from_dh(
        [link, dict(link, a=0.5)], end_effector=dict(link, a=0.5, mass=0, com=[0, 0, 0],
                                                     inertia=[0, 0, 0]),
        name=name, opspace="planar", position_axes=["x", "y"], angle_weights=[1, 1],
        gravity=(0, -9.81, 0))


@pytest.mark.parametrize("ext", [".csv", ".npz", ".mat"])
def test_what_pumasim_writes_it_reads_back(tmp_path, ext, monkeypatch):
    """Files the loader's checks must never refuse: a session's recording with a law added
    midway (its mode numbered past the first piece's names), a user robot's with a name of
    any text, meta of inf and nan, and a run streamed past the memory limit."""
    law = tmp_path / "laws.py"
    law.write_text("def mylaw(s):\n    return s.G\n")
    sim = pumasim.Simulator("puma3")
    sim.run(0.01)
    sim.load_controller(law)
    sim.set_mode("mylaw")
    sim.run(0.01)
    rec = sim.recording
    rec.meta.update(big=float("inf"), odd=float("nan"))
    back = load_recording(rec.save(tmp_path / f"session{ext}"))
    assert back.mode_name(-1) == "mylaw" and back.mode_name(0) == "float"
    assert back.meta["big"] == float("inf") and np.isnan(back.meta["odd"])
    for name in ("two link", "arm (v2)"):
        user = pumasim.Simulator(pumasim.robot(_two_link(name))).run(0.02)
        assert load_recording(user.save(tmp_path / f"user{ext}")).robot == name
    big = pumasim.Simulator("puma3")
    monkeypatch.setattr(big, "max_recording_bytes", big.recording_bytes(200))
    big.run(1.0, out=tmp_path / f"big{ext}")
    assert len(load_recording(tmp_path / f"big{ext}")) == 500


def test_a_gather_text_reads_as_a_model_files_robot(tmp_path):
    """The original's log of another robot: robot= names its model file (what the message
    for an unknown width says); the recording's robot is the model's name, not the path
    (which a robot's name check refused)."""
    from importlib import resources
    text = resources.files("pumasim.data").joinpath("rrr.toml").read_text()
    arm = tmp_path / "arm.toml"
    arm.write_text(text)
    r = pumasim.robot(str(arm))
    rec = pumasim.Simulator(r).run(0.02)
    (tmp_path / "log.txt").write_text("\n".join(
        "\t".join(f"{v:.9g}" for v in row) for row in rec.gather_columns()) + "\n")
    back = load_recording(tmp_path / "log.txt", robot=str(arm))
    assert back.robot == r.name != str(arm) and len(back) == 10
    np.testing.assert_allclose(back.q, rec.q, atol=1e-8)


def test_gather_texts_pumasim_wrote_before_read_back(tmp_path):
    """Logs with no '%' line: a puma560's in Euler angles (43 numbers a row, written before
    the header line existed) reads with robot="puma560", its orientation named o1..o3; an
    empty one reads with robot=; one of a model another session built reads by its header
    (robot and x names give the joint count)."""
    sim = pumasim.Simulator("puma560", orientation="euler_zyz")
    rec = sim.run(0.02)
    rows = rec.gather_columns()
    text = "\n".join("\t".join(f"{v:.12g}" for v in row) for row in rows) + "\n"
    (tmp_path / "old.txt").write_text(text)
    back = load_recording(tmp_path / "old.txt", robot="puma560")
    assert back.x_names == ("x", "y", "z", "o1", "o2", "o3")
    np.testing.assert_allclose(back.x, rec.x, atol=1e-10)
    (tmp_path / "empty.txt").write_text("")
    with pytest.raises(ValueError, match="give robot= to read it as an empty recording"):
        load_recording(tmp_path / "empty.txt")
    assert len(load_recording(tmp_path / "empty.txt", robot="puma3")) == 0
    (tmp_path / "other.txt").write_text("% pumasim robot=my%20arm x_names=x,y,alpha\n" +
                                        "0.0" + "\t0.5" * 17 + "\n0.002" + "\t0.5" * 17 + "\n")
    other = load_recording(tmp_path / "other.txt")
    assert other.robot == "my arm" and (other.n, other.m) == (2, 3)


def test_an_old_npz_with_inf_in_its_meta_reads(tmp_path):
    """Before meta was JSON it was repr(): inf and nan were written bare, and could not be
    read (literal_eval refuses names)."""
    rec = pumasim.Simulator("puma3").run(0.02)
    arrays = {a: getattr(rec, a) for a in ("t", "q", "dq", "tau", "qd", "x", "dx", "xd",
                                             "goal", "mode")}
    meta = dict(rec._file_meta(), big=float("inf"), odd=float("nan"), lst=[1.0, float("inf")])
    np.savez(tmp_path / "old.npz", **arrays, meta=np.array(repr(meta)))
    back = load_recording(tmp_path / "old.npz")
    assert back.meta["big"] == float("inf") and np.isnan(back.meta["odd"])
    assert back.meta["lst"] == [1.0, float("inf")]


def test_a_gather_names_the_modes_of_laws_loaded_while_it_ran(tmp_path):
    """A law loaded during a gather: its ticks are saved under its name (the stream's mode
    names were those of the gather's start, and the law's mode had only its number)."""
    from pumasim.live import LiveSim
    law = tmp_path / "laws.py"
    law.write_text("def mylaw(s):\n    return s.G\n")
    live = LiveSim("puma3", speed="max")
    live.gather_start(tmp_path / "g.csv")
    live.advance(50)
    with live.lock:
        live.sim.load_controller(law)
    live.set_mode("mylaw")
    live.advance(50)
    live.gather_stop()
    back = load_recording(tmp_path / "g.csv")
    assert back.mode_name(0) != "mylaw" and back.mode_name(-1) == "mylaw"
    live.stop()


def test_a_robot_that_contradicts_a_self_describing_file_is_refused(tmp_path):
    """load_recording(F, robot="puma560") of a puma3 CSV (or .npz, .mat) ignored robot=
    without a word; the same name is fine, and a gather text still takes it."""
    rec = distinct_recording()
    for ext in ("csv", "npz", "mat"):
        path = rec.save(tmp_path / f"r.{ext}")
        assert load_recording(path, robot="puma3").robot == "puma3"
        with pytest.raises(ValueError, match=f"is a recording of puma3, not of 'puma560': "
                                             f"robot= is for gather texts"):
            load_recording(path, robot="puma560")
    txt = rec.save(tmp_path / "r.txt")
    assert load_recording(txt, robot="puma3").robot == "puma3"
