"""Recordings: what is recorded is the truth, inspect recomputes the run's metrics, runs replay."""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from hylos_sim.scenario import load_scenario
from hylos_sim import Simulation
from hylos_sim.sim.metrics import finite_or_none, compute_series, time_ns, traces
from hylos_sim.record.readback import RecordingError, RecordingReader, inspect_metrics, recorded_metrics
from hylos_sim.record.recording import Recorder
from hylos_sim.scenario import SCENARIO_DIR

SHORT = {"run.duration": 8.0, "terrain.kind": "slope", "terrain.pitch_deg": -8.0, "terrain.roll_deg": 5.0,
         "terrain.size": [12.0, 6.0], "path.length": 1.0}


def cli(*args, cwd=None, **kw):
    return subprocess.run([sys.executable, "-m", "hylos_sim", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300, **kw)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One short run recorded through the Recorder, with the simulation kept for comparison."""
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    sim = Simulation(load_scenario(SCENARIO_DIR / "flat_line.toml", SHORT))
    rec = Recorder(sim.log, path)
    while sim.step_control():
        rec.update()
    assert rec.close() == path
    return sim, path


def test_recorded_true_attitude_equals_the_ground_truth(recorded):
    sim, path = recorded
    tr = traces(sim.log)
    with RecordingReader(path) as rec:
        for angle in ("pitch", "roll"):
            t, v = rec.series(f"/posture/{angle}/true")
            np.testing.assert_array_equal(t, time_ns(tr["time"]))
            np.testing.assert_array_equal(v, np.degrees(tr[angle]))
        t, v = rec.series("/posture/pitch/measured")
        np.testing.assert_array_equal(v, np.degrees(sim.ticks.array("measured")[:, 1]))
        t, v = rec.series("/joints/angle")
        assert v.shape == (sim.truth.n, 16)
        np.testing.assert_allclose(v[:, 0], np.degrees(sim.truth.view("qpos")[:, sim.model.joint("fl_alpha").qposadr[0]]))
        assert rec.versions["mujoco"] and rec.run_end["status"] == "complete"


def test_inspect_metrics_equal_the_run_metrics(recorded):
    sim, path = recorded
    metrics, _ = compute_series(sim.log)
    with RecordingReader(path) as rec:
        again = recorded_metrics(rec)
    for name in inspect_metrics():
        assert again[name] == metrics[name], name


def test_the_recording_carries_the_scenario_as_run(recorded):
    sim, path = recorded
    with RecordingReader(path) as rec:
        assert rec.scenario["run"]["duration"] == 8.0 and rec.scenario["terrain"]["pitch_deg"] == -8.0
        assert "name" not in rec.scenario["terrain"]  # self-contained


def test_from_rrd_reproduces_the_metrics_exactly(recorded, tmp_path):
    sim, path = recorded
    r = cli("run", "--from-rrd", path, "--json", tmp_path / "m.json", "--quiet", cwd=path.parent)
    assert r.returncode == 0, r.stderr
    metrics, _ = compute_series(sim.log)
    again = json.loads((tmp_path / "m.json").read_text())["metrics"]
    assert again == finite_or_none(metrics)  # exactly; NaN (a metric of another plant) is JSON's None
    assert (path.parent / f"{sim.scenario.name}.rrd").exists() or (path.parent / "flat_line.rrd").exists()


def test_inspect_cli_prints_compares_and_writes_json(recorded, tmp_path):
    _, path = recorded
    r = cli("inspect", path, "--compare", path, "--json", tmp_path / "i.json")
    assert r.returncode == 0, r.stderr
    assert "flat_line" in r.stdout and "mujoco" in r.stdout and "pitch_error_max_deg" in r.stdout
    data = json.loads((tmp_path / "i.json").read_text())
    assert data["metrics"] == data["compare"]["metrics"] and data["scenario_differences"] == []
    assert all(v == 0 for v in data["difference"].values())


@pytest.mark.parametrize("content,words", [
    (b"definitely not an rrd file", "not a valid recording (corrupt)"),
    (None, "no such recording"),
])
def test_corrupt_or_missing_files_are_refused_in_one_line(tmp_path, content, words):
    f = tmp_path / "bad.rrd"
    if content is not None:
        f.write_bytes(content)
    r = cli("inspect", f)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_truncated_recording_is_refused(recorded, tmp_path):
    _, path = recorded
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    r = cli("inspect", cut)
    assert r.returncode == 2 and "truncated" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_foreign_recording_is_refused(tmp_path):
    import rerun as rr

    f = tmp_path / "foreign.rrd"
    rec = rr.RecordingStream("someone_else", recording_id="x", send_properties=False)
    rec.set_sinks(rr.FileSink(str(f)))
    rec.log("/points", rr.Points3D([[0, 0, 0]]))
    rec.flush()
    rec.disconnect()
    with pytest.raises(RecordingError, match="not a hylos-sim recording"):
        with RecordingReader(f):
            pass


def test_ctrl_c_leaves_a_valid_recording_and_the_metrics_so_far(tmp_path):
    """Ctrl-C from outside while the run is under way (its controller holds at tick 5 and says so):
    exit 130, the metrics of the 0.5 s simulated, and a valid recording that says it was interrupted."""
    from conftest import HOLD_AT_TICK_5, Lines, ctrl_c_works, faulty_scenario

    sc = faulty_scenario(tmp_path, HOLD_AT_TICK_5, duration=20.0)
    proc = subprocess.Popen([sys.executable, "-m", "hylos_sim", "run", str(sc), "--rrd", str(tmp_path / "cut.rrd")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            preexec_fn=ctrl_c_works)
    stdout, stderr = Lines(proc.stdout), Lines(proc.stderr)  # each pipe read by its own thread alone
    try:
        assert stderr.wait_for("holding at tick 5"), stderr.text()
        assert list(tmp_path.glob(".cut.rrd.*.tmp.rrd"))  # the recording is being written
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out, err = stdout.text(), stderr.text()
    assert proc.returncode == 130, err
    assert "interrupted at t = 0.500 s" in err and "pitch_error_max_deg" in out
    assert (tmp_path / "cut.rrd").exists() and not list(tmp_path.glob(".cut.rrd.*"))
    from hylos_sim.record.readback import verify_file

    verify_file(tmp_path / "cut.rrd")  # rerun rrd verify accepts it
    with RecordingReader(tmp_path / "cut.rrd") as rec:
        assert rec.run_end["status"].startswith("interrupted")
        assert rec.run_end["sim_time"] == pytest.approx(0.5)
        t, _ = rec.series("/posture/pitch/true")
        assert len(t) > 0 and t[-1] <= 0.5e9  # what was simulated is in it


def test_matrix_to_quaternion_round_trip():
    import mujoco
    from hylos_sim.record.telemetry import matrix_to_xyzw

    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mats = np.zeros((50, 9))
    for i in range(50):
        mujoco.mju_quat2Mat(mats[i], q[i])
    xyzw = matrix_to_xyzw(mats.reshape(50, 3, 3))
    wxyz = xyzw[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(np.abs(np.sum(wxyz * q, axis=1)), 1.0, atol=1e-12)  # same rotation, up to sign


def test_connect_streams_to_a_running_viewer_server(tmp_path):
    """--connect URL: a headless Rerun server (`rerun --save`, on loopback) receives the run."""
    import socket

    from hylos_sim.record.readback import rerun_command

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "received.rrd"
    from conftest import Lines, ctrl_c_works

    # its own process group, stopped as a terminal's Ctrl-C stops it: SIGINT to the group reaches
    # the server binary itself, not only the Python launcher in front of it
    server = subprocess.Popen([rerun_command(), "--save", str(out), "--port", str(port), "--bind", "127.0.0.1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                              preexec_fn=ctrl_c_works)
    log = Lines(server.stderr)
    try:
        assert log.wait_for(f"Listening for gRPC connections on 127.0.0.1:{port}"), log.text()
        r = cli("run", SCENARIO_DIR / "flat_line.toml", "--set", "run.duration=2", "--no-rrd", "--quiet",
                "--connect", f"rerun+http://127.0.0.1:{port}/proxy", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    finally:
        # the run has flushed its stream to the server; SIGINT makes the server write what it
        # received and exit (the wait on its exit is the wait for the file)
        os.killpg(server.pid, signal.SIGINT)
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            raise
    with RecordingReader(out) as rec:
        t, v = rec.series("/posture/pitch/true")
        assert len(t) == 200 and rec.run_end["status"] == "complete"
