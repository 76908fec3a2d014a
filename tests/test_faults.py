"""The fault suite (issue 14): nothing lost, nothing hung.

One test per class of fault: hangs, runs that end before their first sample, output paths,
signals, names, sizes, sweeps, recordings. Each asserts the exit code, one error line without a
traceback, that the outputs already there are byte-identical, and that no stray file is left.
Most cases call the CLI's ``main`` in this process (fast); signals and hangs run it in a
subprocess, as a user does.
"""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import FLAT, Lines, faulty_scenario, write_controller  # noqa: F401 (test_faults_hostile imports them from here)
from hylos_sim.cli import main
from hylos_sim.errors import ConfigError, HylosError
from hylos_sim.run import run_batch
from hylos_sim.scenario import load_scenario

SHORT = ["--set", "run.duration=1", "--quiet"]


# --- helpers ------------------------------------------------------------------------------------

@pytest.fixture(autouse=True)
def _restore_signals():
    """main() installs its SIGTERM handler in this process: put pytest's back."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def snapshot(folder: Path) -> dict[str, bytes | str]:
    """Every entry below ``folder``: file bytes, symlink targets, folders."""
    out: dict[str, bytes | str] = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_symlink():
            out[rel] = "-> " + os.readlink(p)
        elif p.is_dir():
            out[rel] = "dir"
        elif p.is_file():
            out[rel] = p.read_bytes()
    return out


def run_main(capsys, monkeypatch, cwd: Path, *args) -> tuple[int, str, str]:
    monkeypatch.chdir(cwd)
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def cli(*args, cwd, timeout=120, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hylos_sim", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, **kw)


def error_line(err: str, *words: str) -> str:
    """The one error line of stderr (the start-up banner aside); no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip() and " s on terrain '" not in ln
             and not ln.startswith("hylos-sim sweep ")]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def assert_fault(code: int, err: str, expected: int, before: dict, folder: Path, *words: str) -> None:
    assert code == expected, err
    error_line(err, *words)
    assert snapshot(folder) == before  # old outputs byte-identical, no stray files


@pytest.fixture
def old_rrd(tmp_path):
    """An old recording in the working folder that a failing run must leave byte-identical."""
    (tmp_path / "flat_line.rrd").write_bytes(b"old recording")
    return tmp_path / "flat_line.rrd"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- 1. no hang without a bound -------------------------------------------------------------------

def test_1_no_hang_viewer_scheduler_workers_and_slow_ticks(tmp_path, capsys, monkeypatch, old_rrd):
    before = snapshot(tmp_path)
    t0 = time.perf_counter()
    port = free_port()  # nothing listens there
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--connect", f"rerun+http://127.0.0.1:{port}/proxy")
    assert_fault(code, err, 2, before, tmp_path, "--connect", "nothing answers")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--spawn")
    assert_fault(code, err, 2, before, tmp_path, "--spawn", "no display")
    for bad in (["run.physics_dt=1e-9"], ["run.physics_dt=1e-5", "run.control_rate=2"]):  # minutes a tick: refused
        args = [a for b in bad for a in ("--set", b)]
        code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *args, "--quiet")
        assert_fault(code, err, 2, before, tmp_path, "run.physics_dt")
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nscenario = "{FLAT}"\n[vary]\n"run.seed" = [1]\n')
    before = snapshot(tmp_path)
    for workers in ("-1", "0"):
        code, _, err = run_main(capsys, monkeypatch, tmp_path, "sweep", sweep, "--workers", workers)
        assert_fault(code, err, 2, before, tmp_path, "--workers")
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "sweep", sweep, "--address", f"tcp://127.0.0.1:{port}")
    assert_fault(code, err, 2, before, tmp_path, "--address", "nothing answers")
    # every case is refused before anything is waited on: 0.2 s in all on a quiet machine, 100x
    # under this bound; one that waited for a timeout would take PROBE_TIMEOUT (3 s) or more
    assert time.perf_counter() - t0 < 30


def test_1_a_scheduler_address_that_is_not_dask_is_given_up_on():
    """An HTTP server accepts the connection but never speaks Dask: bounded by the timeout."""
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    from hylos_sim.campaign.executors import remote_executor

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    import distributed  # noqa: F401 (imported before the wait, not inside it)

    server = ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    got: list[BaseException] = []

    def connect() -> None:
        try:
            remote_executor(f"tcp://127.0.0.1:{server.server_address[1]}", timeout=1.0)
        except BaseException as exc:
            got.append(exc)

    try:
        # remote_executor gives up after timeout + 2 s (3 s); a connection that hangs would not
        # end at all: the wait is 10x the bound it keeps, and ends as soon as it gives up
        attempt = threading.Thread(target=connect, daemon=True)
        attempt.start()
        attempt.join(10 * (1.0 + 2.0))
        assert not attempt.is_alive(), "remote_executor did not give up on a server that is not Dask"
        assert len(got) == 1 and isinstance(got[0], HylosError) and "no Dask scheduler answered" in str(got[0]), got
    finally:
        server.shutdown()
        server.server_close()


def test_1_a_long_tick_is_stepped_in_chunks(monkeypatch):
    """Ctrl-C is serviced between MuJoCo calls: a tick's steps are split into calls of STEP_CHUNK."""
    import mujoco

    from hylos_sim.sim import simulation as simmod

    calls = []
    real = mujoco.mj_step
    monkeypatch.setattr(simmod.mujoco, "mj_step", lambda m, d, nstep=1: (calls.append(nstep), real(m, d, nstep=nstep)))
    # 1000 steps a tick, one sample a tick: the sample step, 998 steps without sensors, the last step
    sim = simmod.Simulation(load_scenario(FLAT, {"run.duration": 0.5, "run.physics_dt": 1e-4, "run.sample_rate": 10.0,
                                             "recording.truth_rate": 10.0, "recording.scene_rate": 10.0}))
    monkeypatch.setattr(simmod, "STEP_CHUNK", 300)
    sim.step_control()
    assert calls == [1, 300, 300, 300, 98, 1]


# --- 2. every run ends with a status --------------------------------------------------------------

def test_2_runs_that_end_before_their_first_sample(tmp_path, capsys, monkeypatch, old_rrd):
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, "--set", "run.duration=0.01", "--quiet")
    assert_fault(code, err, 2, before, tmp_path, "run.duration", "control period")
    # a NaN target at tick 0 stops the run before any sample
    work = tmp_path / "w"
    work.mkdir()
    sc = faulty_scenario(work, "if k == 0:\n    return np.full((4, 4), np.nan)")
    code, out, err = run_main(capsys, monkeypatch, work, "run", sc, "--quiet", "--json", "m.json", "--rrd", "r.rrd")
    assert code == 3, err
    error_line(err, "simulation stopped", "not finite (nan)")  # refused as the controller's fault (issue 23)
    data = json.loads((work / "m.json").read_text())
    assert data["metrics"]["pitch_error_max_deg"] is None and data["error"].startswith("simulation stopped")
    assert out == ""  # --quiet: the cause above is the run's one line; its metrics are in m.json
    from hylos_sim.record.readback import RecordingReader

    with RecordingReader(work / "r.rrd") as rec:  # a valid recording that says how the run ended
        assert rec.run_end["status"].startswith("stopped")
    code, out, err = run_main(capsys, monkeypatch, work, "inspect", work / "r.rrd")
    assert code == 0 and "nan" in out, err  # its metrics are absent, not a traceback
    made = sorted(p.name for p in work.iterdir() if p.name not in ("__pycache__", "MUJOCO_LOG.TXT"))  # MuJoCo logs its warning
    assert made == ["faulty.py", "faulty_run.toml", "m.json", "r.rrd"]
    assert snapshot(tmp_path)["flat_line.rrd"] == b"old recording"


def test_2_ctrl_c_in_the_first_tick(tmp_path):
    # the signal raises in the controller at once: the sleep is there only to be interrupted
    sc = faulty_scenario(tmp_path, "if k == 0:\n    os.kill(os.getpid(), signal.SIGINT)\n    time.sleep(600)")
    r = cli("run", sc, "--quiet", "--rrd", "r.rrd", "--json", "m.json", cwd=tmp_path)
    assert r.returncode == 130, r.stderr
    error_line(r.stderr, "interrupted at t = 0.000 s")
    assert json.loads((tmp_path / "m.json").read_text())["metrics"]["sim_time_s"] == 0.0
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


# --- 3. outputs checked before the run, written safely ------------------------------------------

def test_3_bad_output_paths_are_refused_before_the_run(tmp_path, capsys, monkeypatch, old_rrd):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("a file")
    (tmp_path / "old.json").write_text('{"old": true}\n')
    before = snapshot(tmp_path)
    cases = [
        (["--rrd", "adir"], "is a directory"),
        (["--rrd", "afile/x.rrd"], "which is a file"),
        (["--rrd", "missing/x.rrd"], "does not exist"),
        (["--rrd", "/proc/x.rrd"], "cannot write"),
        (["--json", "afile/m.json"], "which is a file"),  # the old flat_line.rrd is not replaced first
        (["--json", "adir"], "is a directory"),
        (["--rrd", ""], "is empty"),
    ]
    for extra, words in cases:
        code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, *extra)
        assert_fault(code, err, 2, before, tmp_path, words)
        assert out == ""  # refused before the run: nothing simulated


def test_3_symlinks_devices_stdout_and_concurrent_writers(tmp_path, capsys, monkeypatch):
    (tmp_path / "link.rrd").symlink_to("real.rrd")
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--rrd", "link.rrd", "--json", "/dev/null")
    assert code == 0, err
    assert (tmp_path / "link.rrd").is_symlink() and (tmp_path / "real.rrd").stat().st_size > 1000  # written through
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--no-rrd", "--json", "-")
    assert code == 0 and json.loads(out)["metrics"]["sim_time_s"] == pytest.approx(1.0), err  # stdout holds the JSON alone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.rrd", "real.rrd"]
    # two runs writing the same recording at once: both whole, no temporary left
    procs = [subprocess.Popen([sys.executable, "-m", "hylos_sim", "run", str(FLAT), *SHORT, "--rrd", "same.rrd"],
                              cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    from hylos_sim.record.readback import RecordingReader

    with RecordingReader(tmp_path / "same.rrd") as rec:
        assert rec.run_end["status"] == "complete" and len(rec.series("/posture/pitch/true")[0]) == 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.rrd", "real.rrd", "same.rrd"]


def test_3_a_full_disk_leaves_the_old_file_and_no_temporary(tmp_path):
    from hylos_sim.files import OutputError, atomic_path

    target = tmp_path / "results.json"
    target.write_text("old")
    with pytest.raises(OutputError, match="no space left"):
        with atomic_path(target, "--json") as tmp:
            tmp.write_text("partial")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["results.json"]


# --- 4. signals ---------------------------------------------------------------------------------

def test_4_sigterm_is_handled_as_ctrl_c(tmp_path):
    sc = faulty_scenario(tmp_path, "if k == 5:\n    os.kill(os.getpid(), signal.SIGTERM)\n    time.sleep(600)", duration=3.0)
    r = cli("run", sc, "--quiet", "--rrd", "r.rrd", cwd=tmp_path)
    assert r.returncode == 143, r.stderr
    error_line(r.stderr, "terminated (SIGTERM) at t = 0.500 s")
    assert r.stdout == ""  # --quiet: the cause above is the run's one line; the recording holds what ran
    from hylos_sim.record.readback import RecordingReader, verify_file

    assert verify_file(tmp_path / "r.rrd")
    with RecordingReader(tmp_path / "r.rrd") as rec:
        assert rec.run_end["status"].startswith("terminated") and rec.run_end["sim_time"] == pytest.approx(0.5)
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_4_a_burst_of_ctrl_c_does_not_abandon_the_clean_up(tmp_path):
    body = ("if k == 5:\n"
            "    def burst():\n"
            "        for _ in range(30):\n"
            "            os.kill(os.getpid(), signal.SIGINT)\n"
            "            time.sleep(0.01)\n"
            "    threading.Thread(target=burst, daemon=True).start()\n"
            "    time.sleep(600)")  # ended by the burst's first signal, however late the thread starts
    sc = faulty_scenario(tmp_path, body, duration=3.0)
    r = cli("run", sc, "--quiet", "--rrd", "r.rrd", cwd=tmp_path)
    assert r.returncode == 130, r.stderr
    assert "Traceback" not in r.stderr
    from hylos_sim.record.readback import RecordingReader

    with RecordingReader(tmp_path / "r.rrd") as rec:
        assert rec.run_end["status"].startswith("interrupted")
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


# Ctrl-C at a given point of the start-up, the same on a fast and a slow machine: the child
# sends itself SIGINT when it first imports a given module, then runs ``python -m hylos_sim``.
# (A signal sent after a fixed delay lands anywhere; on a busy machine, while CPython itself
# still imports ``site``, which no program can handle.)
INTERRUPT_AT_IMPORT = """
import os, runpy, signal, sys
stage = sys.argv.pop(1)
class InterruptAt:
    def find_spec(self, name, path=None, target=None):
        if name == stage:
            sys.meta_path.remove(self)
            print(f"test: Ctrl-C at the import of {name}", file=sys.stderr, flush=True)
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, InterruptAt())
runpy.run_module("hylos_sim", run_name="__main__", alter_sys=True)
"""


@pytest.mark.parametrize("stage", [
    "hylos_sim.cli",  # before main(): __main__'s own handler
    "hylos_sim.signals",  # main()'s first import, before its handlers are installed
    "mujoco._enums",  # inside MuJoCo's extension module's own import
    "hylos_sim.sim.simulation",  # the run command loading the simulation
    "rerun",  # the recorder, once the simulation is built
])
def test_4_ctrl_c_during_start_up_prints_no_traceback(tmp_path, stage):
    from conftest import ctrl_c_works

    r = subprocess.run([sys.executable, "-c", INTERRUPT_AT_IMPORT, stage, "run", str(FLAT), *SHORT, "--rrd", "r.rrd"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120, preexec_fn=ctrl_c_works)
    err = r.stderr.replace(f"test: Ctrl-C at the import of {stage}\n", "", 1)
    assert err != r.stderr, r.stderr  # the start-up reached that import
    assert r.returncode == 130, r.stderr
    assert error_line(err) == "hylos-sim: interrupted"
    assert r.stdout == "" and list(tmp_path.iterdir()) == []  # no recording, no temporary


# --- 5. names are names -------------------------------------------------------------------------

@pytest.mark.parametrize("name,words", [('"../../x"', "plain file name"), ('""', "must not be empty"),
                                        ('"a\\u0000b"', "control characters"), ('".hidden"', "leading '.'")])
def test_5_a_scenario_name_that_is_not_a_file_name_is_refused(tmp_path, capsys, monkeypatch, old_rrd, name, words):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, work, "run", FLAT, *SHORT, "--set", f"name={name}")
    assert_fault(code, err, 2, before, tmp_path, "name", words)


def test_5_sweep_names_and_replayed_recordings(tmp_path, capsys, monkeypatch):
    import rerun as rr

    from hylos_sim.config import dumps_toml
    from hylos_sim.scenario import load_scenario

    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (work / "s.toml").write_text(f'[sweep]\nname = "../../x"\nscenario = "{FLAT}"\n[vary]\n"run.seed" = [1]\n')
    data = load_scenario(FLAT, {"run.duration": 1.0}).as_run()
    data["name"] = "../../x"  # a received recording with a hostile name
    rec = rr.RecordingStream("hylos_sim", recording_id="x", send_properties=False)
    rec.set_sinks(rr.FileSink(str(work / "got.rrd")))
    rec.log("/meta/scenario", rr.TextDocument(dumps_toml(data)), static=True)
    rec.log("/meta/run_end", rr.TextDocument('status = "complete"\nsim_time = 1.0\n'), static=True)
    rec.flush()
    rec.disconnect()
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, work, "sweep", work / "s.toml")
    assert_fault(code, err, 2, before, tmp_path, "sweep.name", "plain file name")
    code, _, err = run_main(capsys, monkeypatch, work, "run", "--from-rrd", "got.rrd", "--quiet")
    assert_fault(code, err, 2, before, tmp_path, "got.rrd: name", "plain file name")


# --- 6. upper bounds on every size --------------------------------------------------------------

@pytest.mark.parametrize("sets,words", [
    (["path.length=1e12"], "path.length: must be at most"),
    (["path.kind='arc'", "path.length=-1", "path.radius=1e12"], "path.radius: must be at most"),
    (["path.start_delay=1e12"], "path.start_delay: must be at most"),
    (["path.kind='waypoints'", "path.length=-1", "path.points=[[1e9, 0, 0]]"], "path: is 1e+09 m long"),
    (["path.speed=1e-9"], "path: takes"),
])
def test_6_sizes_are_bounded(tmp_path, capsys, monkeypatch, old_rrd, sets, words):
    base = tmp_path / "flat_line.toml"  # flat_line without its line's length and heading, so that other kinds fit
    text = FLAT.read_text()
    line_only = re.compile(r"^(length|heading_deg) = .*$", re.M)
    base.write_text(line_only.sub("", text) if "path.length=-1" in sets else text)
    sets = [x for x in sets if x != "path.length=-1"]
    before = snapshot(tmp_path)
    args = [a for x in sets for a in ("--set", x)]
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", base, "--quiet", *args)
    assert_fault(code, err, 2, before, tmp_path, words)


def test_6_memory_and_heightmap_cells(tmp_path, monkeypatch):
    from hylos_sim.scenario import load_scenario
    from hylos_sim.sim import simulation as simmod
    from hylos_sim.world import terrain_kinds

    monkeypatch.setattr(simmod, "available_memory", lambda: 2**30)
    sc = load_scenario(FLAT, {"run.duration": 36000.0, "run.sample_rate": 1000.0})
    with pytest.raises(ConfigError, match=r"needs about 40\.2 GiB .* more than the 1\.0 GiB free"):
        simmod.Simulation(sc)
    np.save(tmp_path / "big.npy", np.zeros((30, 30)))
    monkeypatch.setattr(terrain_kinds, "MAX_CELLS", 800)
    sc = load_scenario(FLAT, {"terrain.kind": "heightmap", "terrain.file": str(tmp_path / "big.npy")})
    with pytest.raises(ConfigError, match="has 900 cells"):
        simmod.Simulation(sc)


# --- 7. sweeps ----------------------------------------------------------------------------------

SWEEP_HEAD = f'[sweep]\nscenario = "{FLAT}"\n'


@pytest.mark.parametrize("text,key", [
    ('fixed = 5\n' + SWEEP_HEAD + '[vary]\n"run.seed" = [1]', "fixed"),
    (SWEEP_HEAD + 'name = 5\n[vary]\n"run.seed" = [1]', "sweep.name"),
    (SWEEP_HEAD + '[vary]\n"run.seed" = {range = ["a"]}', "vary.run.seed.range"),
    (SWEEP_HEAD + '[vary]\n"run.seed" = {range = [0, 5, 0]}', "vary.run.seed.range"),
    (SWEEP_HEAD + '[vary]\n"run.seed" = {range = [0, 1e9]}', "vary.run.seed.range"),
    (SWEEP_HEAD + '[vary]\n"run.seed" = {linspace = [0, 1, 0]}', "vary.run.seed.linspace"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = 2\n[vary]\n"run.seed" = {normal = [3, -1]}', "vary.run.seed.normal"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = 2\n[vary]\n"run.seed" = {choice = []}', "vary.run.seed.choice"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = 2\n[vary]\n"run.seed" = {uniform = [2, 1]}', "vary.run.seed.uniform"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = 2\n[vary]\n"run.seed" = {randint = [1.5, 3]}', "vary.run.seed.randint"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = 2\n[vary]\n"run.seed" = {uniform = 3}', "vary.run.seed.uniform"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = 2\n[vary]\n"run.seed" = {bogus = [1]}', "vary.run.seed"),
    (SWEEP_HEAD + 'mode = "random"\nsamples = "many"\n[vary]\n"run.seed" = [1]', "sweep.samples"),
    (SWEEP_HEAD + 'mode = "random"\n[vary]\n"run.seed" = [1]', "sweep.samples"),
    (SWEEP_HEAD + 'mode = "both"\n[vary]\n"run.seed" = [1]', "sweep.mode"),
    (SWEEP_HEAD + 'seed = -1\n[vary]\n"run.seed" = [1]', "sweep.seed"),
    ('[sweep]\nscenario = 5\n[vary]\n"run.seed" = [1]', "sweep.scenario"),
    ('[sweep]\n[vary]\n"run.seed" = [1]', "sweep.scenario"),
    ('sweep = 5\n[vary]\n"run.seed" = [1]', "sweep"),
    ('vary = 5\n' + SWEEP_HEAD, "vary"),
    (SWEEP_HEAD + '[vary]', "vary"),
    (SWEEP_HEAD + '[vary]\n"run.seed" = 5', "vary.run.seed"),
    (SWEEP_HEAD + 'colour = "red"\n[vary]\n"run.seed" = [1]', "sweep.colour"),
    (SWEEP_HEAD + '[vary]\n"run.seed" = [1]\n[extra]\nx = 1', "extra"),
    # every point fully checked before the first run: path, terrain, heightmap, memory
    (SWEEP_HEAD + '[vary]\n"path.length" = [1.0, 50.0]', "vary (path)"),
    (SWEEP_HEAD + '[vary]\n"terrain.kind" = ["heightmap"]\n"terrain.file" = ["nope.npy"]', "vary (terrain.file)"),
    (SWEEP_HEAD + '[vary]\n"start.x" = [0.0, 100.0]', "vary (start)"),
])
def test_7_malformed_sweeps_are_one_line_before_any_run(tmp_path, capsys, monkeypatch, text, key):
    from hylos_sim.sweep import load_sweep

    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_sweep(tmp_path / "s.toml")
    assert exc.value.key == key, str(exc.value)
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "sweep", "s.toml", "--out", "out")
    assert_fault(code, err, 2, before, tmp_path, key)  # no out folder, no runs.jsonl


def test_7_runs_jsonl_lines_that_are_not_runs_are_skipped(tmp_path):
    from hylos_sim.sweep import SweepRun, load_sweep, run_id

    (tmp_path / "s.toml").write_text(SWEEP_HEAD + '[vary]\n"run.seed" = [1, 2]\n[fixed]\n"run.duration" = 1.0\n')
    spec = load_sweep(tmp_path / "s.toml")
    out = tmp_path / "out"
    out.mkdir()
    p1, p2 = spec.points()
    good = {"run_id": run_id(p1), "overrides": p1, "error": None, "failures": [], "metrics": {"x": 1.0},
            "passed": True, "wall_s": 1.0}
    lines = [b"5", b"{}", json.dumps({k: v for k, v in good.items() if k != "overrides"}).encode(),
             b"\xff\xfe not utf-8", b"[1, 2]", json.dumps({**good, "run_id": "0123456789ab"}).encode(),
             json.dumps(good).encode(), b'{"run_id": "torn", "overr']
    (out / "runs.jsonl").write_bytes(b"\n".join(lines))  # the last line torn
    runner = SweepRun(spec, out)
    done = runner.done()
    assert list(done) == [run_id(p1)] and len(runner.skipped) == 7
    from hylos_sim.sweep import journal

    journal.repair(runner.log_path)
    assert (out / "runs.jsonl").read_bytes().endswith(json.dumps(good).encode() + b"\n")  # torn line cut
    # appended rows land on lines of their own
    with (out / "runs.jsonl").open("a") as f:
        f.write(json.dumps({**good, "run_id": run_id(p2), "overrides": p2}) + "\n")
    assert set(SweepRun(spec, out).done()) == {run_id(p1), run_id(p2)}


def test_7_a_sweep_resumes_with_a_warning_and_runs_only_the_missing(tmp_path, capsys, monkeypatch):
    from hylos_sim.sweep import SweepRun, load_sweep

    (tmp_path / "s.toml").write_text(SWEEP_HEAD + '[vary]\n"run.seed" = [1, 2]\n[fixed]\n"run.duration" = 1.0\n')
    out = tmp_path / "out"
    out.mkdir()
    (out / "runs.jsonl").write_bytes(b'5\n{"torn')
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "sweep", "s.toml", "--out", "out", "--workers", "1", "--quiet")
    assert code == 0, err
    assert "Traceback" not in err and "skipped 2 line(s)" in err
    rows = SweepRun(load_sweep(tmp_path / "s.toml"), out).done()
    assert len(rows) == 2 and (out / "results.parquet").exists()
    assert (out / "runs.jsonl").read_bytes().startswith(b"5\n{")  # the torn line cut; the next rows on their own lines
    assert len((out / "runs.jsonl").read_bytes().splitlines()) == 3


def test_7_resume_is_linear(tmp_path):
    from hylos_sim.sweep import SweepRun, load_sweep, run_id

    (tmp_path / "s.toml").write_text(SWEEP_HEAD + '[vary]\n"run.seed" = {range = [0, 20000]}\n')
    spec = load_sweep(tmp_path / "s.toml", check_points=False)
    out = tmp_path / "out"
    out.mkdir()
    with (out / "runs.jsonl").open("w") as f:
        for p in spec.points():
            f.write(json.dumps({"run_id": run_id(p), "overrides": p, "error": None, "failures": [], "metrics": {},
                                "passed": True, "wall_s": 0.0}) + "\n")
    t0 = time.perf_counter()
    done = SweepRun(spec, out).done()
    # 0.6 s here (a shared 2-core machine); quadratic, as it once was (2000 rows: 40 s), 20000 rows take
    # over an hour: the bound sits 100x above the one and 60x below the other
    assert len(done) == 20000 and time.perf_counter() - t0 < 60


def test_7_a_run_that_kills_its_worker_is_recorded_and_the_sweep_goes_on(tmp_path):
    import dask

    from conftest import dask_executor
    from hylos_sim.sweep import SweepRun, load_sweep

    # a module name of its own: spawned workers inherit the parent's sys.path, where another faulty.py may sit
    write_controller(tmp_path, "if k == 2:\n    os._exit(1)", module="faulty_killer")
    sc = tmp_path / "base.toml"
    sc.write_text(FLAT.read_text())
    (tmp_path / "s.toml").write_text(f'[sweep]\nscenario = "{sc}"\n[vary]\n"controller.class" = ["faulty_killer:Faulty"]\n'
                                     '"run.seed" = [1, 2]\n[fixed]\n"run.duration" = 0.5\n')
    spec = load_sweep(tmp_path / "s.toml")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with dask_executor(1) as ex:
            rows = SweepRun(spec, tmp_path / "out").execute(ex, run_batch)
    assert len(rows) == 2 and all(not r["passed"] and "lost" in r["error"] for r in rows)
    assert len((tmp_path / "out" / "runs.jsonl").read_text().splitlines()) == 2


# --- 8. recordings ------------------------------------------------------------------------------

def _meta_only(path: Path, run_end: str) -> None:
    import rerun as rr

    from hylos_sim.config import dumps_toml
    from hylos_sim.scenario import load_scenario

    rec = rr.RecordingStream("hylos_sim", recording_id="x", send_properties=False)
    rec.set_sinks(rr.FileSink(str(path)))
    rec.log("/meta/scenario", rr.TextDocument(dumps_toml(load_scenario(FLAT).as_run())), static=True)
    rec.log("/meta/versions", rr.TextDocument('mujoco = "x"'), static=True)
    rec.log("/meta/run_end", rr.TextDocument(run_end), static=True)
    rec.flush()
    rec.disconnect()


def test_8_malformed_recordings_are_refused_in_one_line(tmp_path, capsys, monkeypatch):
    _meta_only(tmp_path / "noseries.rrd", 'status = "complete"\nsim_time = 20.0\n')
    _meta_only(tmp_path / "badend.rrd", "this = = not toml")
    _meta_only(tmp_path / "badtype.rrd", 'status = 5\nsim_time = "x"\n')
    (tmp_path / "adir").mkdir()
    before = snapshot(tmp_path)
    cases = [
        (["inspect", "noseries.rrd"], "has no series"),
        (["inspect", "badend.rrd"], "/meta/run_end is not valid TOML"),
        (["run", "--from-rrd", "badend.rrd", "--no-rrd"], "/meta/run_end is not valid TOML"),
        (["inspect", "badtype.rrd"], "/meta/run_end is malformed"),
        (["inspect", "noseries.rrd", "--json", "adir"], "is a directory"),
        (["inspect", "noseries.rrd", "--plot", "adir"], "is a directory"),
        (["inspect", "noseries.rrd", "--plot", "out.txt"], ".png, .pdf or .svg"),
    ]
    for args, words in cases:
        code, _, err = run_main(capsys, monkeypatch, tmp_path, *args)
        assert_fault(code, err, 2, before, tmp_path, words)


def test_7_a_run_that_kills_a_local_worker_takes_no_other_run_with_it(tmp_path):
    # the default local pool: a dead worker breaks every batch in flight; those are run again, each alone
    (tmp_path / "killer.py").write_text(
        "import dataclasses, os\nfrom hylos_sim.control.paper import PaperController\n"
        "class Killer:\n"
        "    def __init__(self, context):\n"
        "        self.inner = PaperController(dataclasses.replace(context, options={}))\n"
        "        self.kill, self.k = context.options.get('kill', False), 0\n"
        "    def step(self, m):\n"
        "        self.k += 1\n"
        "        if self.kill and self.k == 3:\n"
        "            os._exit(1)\n"
        "        return self.inner.step(m)\n")
    base = tmp_path / "base.toml"
    base.write_text(FLAT.read_text() + '\n[controller]\nclass = "killer:Killer"\n')
    (tmp_path / "s.toml").write_text('[sweep]\nscenario = "base.toml"\n[vary]\n"controller.options.kill" = [false, true]\n'
                                     '"run.seed" = [1, 2]\n[fixed]\n"run.duration" = 0.5\n"bounds.settle_time" = 0.0\n')
    r = subprocess.run([sys.executable, "-m", "hylos_sim", "sweep", "s.toml", "--workers", "2", "--batch", "1", "--quiet"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in (tmp_path / "results" / "s" / "runs.jsonl").read_text().splitlines()]
    by_kill = {}
    for row in rows:
        by_kill.setdefault(row["overrides"]["controller.options.kill"], []).append(row)
    assert len(rows) == 4
    assert all(row["error"] and "killed its worker" in row["error"] for row in by_kill[True])
    assert all(row["error"] is None and row["metrics"]["sim_time_s"] == pytest.approx(0.5) for row in by_kill[False])


def test_3_a_recording_on_a_full_disk_is_not_moved_over_the_old_one(tmp_path, monkeypatch):
    # Rerun's file sink writes on a thread of its own and reports no write error: a disk found full
    # after the flush means the file may be cut short, so the old recording stays
    from hylos_sim import load_scenario
    from hylos_sim.record import recording
    from hylos_sim.run import run_scenario

    old = tmp_path / "r.rrd"
    old.write_bytes(b"old recording")
    monkeypatch.setattr(recording, "_free_bytes", lambda folder: 4096)
    out = run_scenario(load_scenario(FLAT, {"run.duration": 0.5}), rrd=old)
    assert out.output_error is not None and "the disk is full" in out.output_error
    assert old.read_bytes() == b"old recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]  # no temporary left


def test_ctrl_c_stops_a_sweep_at_once_and_keeps_its_finished_runs(tmp_path):
    """SIGINT while the workers run: the batches not started are dropped and the running ones
    stopped, so the CLI exits (130) instead of computing the rest unseen; the finished runs are
    in runs.jsonl. Points 0 and 1 finish; every other point's run holds for 600 s at its fifth
    tick, so a sweep that waited for a running batch, or started the next, would not exit within
    the 60 s allowed (a stop takes about 1 s)."""
    (tmp_path / "hold.py").write_text(
        "import dataclasses, time\nfrom hylos_sim.control.paper import PaperController\n"
        "class Hold:\n"
        "    def __init__(self, context):\n"
        "        self.inner = PaperController(dataclasses.replace(context, options={}))\n"
        "        self.hold, self.k = context.options['n'] >= 2, 0\n"
        "    def step(self, m):\n"
        "        self.k += 1\n"
        "        if self.hold and self.k == 5:\n"
        "            time.sleep(600)\n"
        "        return self.inner.step(m)\n")
    (tmp_path / "base.toml").write_text(FLAT.read_text() + '\n[controller]\nclass = "hold:Hold"\n')
    spec = tmp_path / "long.toml"
    spec.write_text('[sweep]\nname = "long"\nscenario = "base.toml"\nmode = "grid"\n[fixed]\n"run.duration" = 1.0\n'
                    '[vary]\n"controller.options.n" = { range = [0, 20] }\n')
    log = tmp_path / "out" / "runs.jsonl"

    from conftest import ctrl_c_works

    # --workers 2 --batch 1: the points are handed out in order, so 0 and 1 run first, then two
    # that hold; the progress line after the second finished run (one a tenth of the runs) says
    # both are in runs.jsonl
    p = subprocess.Popen([sys.executable, "-m", "hylos_sim", "sweep", str(spec), "--out", str(tmp_path / "out"),
                          "--workers", "2", "--batch", "1"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, preexec_fn=ctrl_c_works, start_new_session=True)
    stderr = Lines(p.stderr)
    try:
        assert stderr.wait_for(" 2/20 runs"), stderr.text()
        os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: to the CLI and its workers
        p.wait(timeout=60)
    finally:  # a sweep that outlives the test is not left running
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    err = stderr.text()
    assert p.returncode == 130 and "sweep interrupted" in err and "Traceback" not in err, err
    done = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    assert sorted(d["overrides"]["controller.options.n"] for d in done) == [0, 1]
    assert all(d["error"] is None for d in done), done


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs Linux's /dev/full")
def test_a_recording_device_that_is_full_is_an_error_naming_rrd(tmp_path):
    """--rrd on a device that refuses the first write (the sink writes its header at once): exit 2
    and an error naming --rrd, not Rerun's RuntimeError traceback."""
    r = cli("run", FLAT, *SHORT, "--rrd", "/dev/full", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "hylos-sim: error: --rrd /dev/full: cannot be written: No space left on device" in r.stderr


def test_a_sweeps_result_paths_are_checked_before_its_runs(tmp_path):
    """results.parquet a folder, or rrd/ a file, is refused before any run (runs.jsonl stays empty),
    naming the option; before, every run was done first."""
    spec = tmp_path / "s.toml"
    spec.write_text(f'[sweep]\nname = "s"\nscenario = "{FLAT}"\nmode = "grid"\n'
                    '[vary]\n"run.seed" = [0, 1]\n')
    (tmp_path / "a" / "results.parquet").mkdir(parents=True)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "rrd").write_text("")
    for out, extra, words in (("a", [], "--out"), ("b", ["--rrd"], "--rrd")):
        r = cli("sweep", spec, "--out", tmp_path / out, "--quiet", *extra, cwd=tmp_path, timeout=60)
        assert r.returncode == 2 and words in error_line(r.stderr), r.stderr
        log = tmp_path / out / "runs.jsonl"
        assert not log.exists() or log.read_text() == ""


def test_a_recording_whose_flush_fails_keeps_the_old_file_and_the_results(tmp_path, monkeypatch, capsys):
    """Rerun's file flush failing or timing out (a full disk; it is bounded by FILE_FLUSH_TIMEOUT):
    an error naming --rrd, the metrics still printed, the recording that was there kept, no
    temporary left behind."""
    import rerun as rr

    import hylos_sim.record.recording as recording

    seen = []

    def flush(self, *, timeout_sec=1e38):
        seen.append(timeout_sec)
        raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rr.RecordingStream, "flush", flush)
    (tmp_path / "keep.rrd").write_bytes(b"old")
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(FLAT), *SHORT, "--rrd", "keep.rrd"])
    out, err = capsys.readouterr()
    assert code == 2 and seen == [recording.FILE_FLUSH_TIMEOUT]
    assert "--rrd keep.rrd: the recording could not be written (File-writer thread shut down prematurely)" in err
    assert out.startswith("flat_line: complete (1.0 s)")  # the results are kept and reported (--quiet: one line)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.rrd"] and (tmp_path / "keep.rrd").read_bytes() == b"old"
