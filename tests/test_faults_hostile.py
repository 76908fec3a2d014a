"""The hostile fault suite (issue 23): hostile inputs, hostile peers, received recordings.

One parametrised test per class of fault. Each case asserts the exit code, the one error line
without a traceback, and that what was there before is untouched (``snapshot``), as the fault
suite of issue 14 (``test_faults.py``) does, whose helpers are used here.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from hylos_sim.control.paper import PaperController
from hylos_sim.scenario import SCENARIO_DIR
from test_faults import _restore_signals, assert_fault, run_main, snapshot, write_controller  # noqa: F401 (a fixture)

FLAT = SCENARIO_DIR / "flat_line.toml"
SHORT = ["--set", "run.duration=1", "--quiet"]


def run_cli(capsys, monkeypatch, cwd: Path, child: bool, *args) -> tuple[int, str, str]:
    """The CLI's main in this process, or (``child``: where the old code hung, on a FIFO) in a child
    process with a timeout, so that a hang fails the test instead of holding the suite."""
    import subprocess

    if not child:
        return run_main(capsys, monkeypatch, cwd, *args)
    r = subprocess.run([sys.executable, "-m", "hylos_sim", *map(str, args)], cwd=cwd, capture_output=True,
                       text=True, timeout=60)
    return r.returncode, r.stdout, r.stderr


def meta_recording(path: Path, scenario: dict) -> None:
    """A recording holding only ``scenario`` and a complete end of run: what a received file may say."""
    import rerun as rr

    from hylos_sim.config import dumps_toml

    rec = rr.RecordingStream("hylos_sim", recording_id="x", send_properties=False)
    rec.set_sinks(rr.FileSink(str(path)))
    rec.log("/meta/scenario", rr.TextDocument(dumps_toml(scenario)), static=True)
    rec.log("/meta/versions", rr.TextDocument('mujoco = "x"'), static=True)
    rec.log("/meta/run_end", rr.TextDocument('status = "complete"\nsim_time = 1.0\n'), static=True)
    rec.flush()
    rec.disconnect()


def flat_as_run(**controller) -> dict:
    from hylos_sim.scenario import load_scenario

    data = load_scenario(FLAT, {"run.duration": 1.0}).as_run()
    data["controller"].update(controller)
    return data


# --- item 7: a received recording runs no code without consent -----------------------------------

@pytest.fixture
def planted(tmp_path, monkeypatch):
    """A module ``planted.py`` (a working controller) that leaves ``ran.txt`` when imported, in
    folder ``mods``; it is not imported yet in this process."""
    mods = tmp_path / "mods"
    mods.mkdir()
    write_controller(mods, "pass", module="planted")
    text = (mods / "planted.py").read_text()
    (mods / "planted.py").write_text(f"open({str(tmp_path / 'ran.txt')!r}, 'a').write('ran')\n" + text)
    monkeypatch.delitem(sys.modules, "planted", raising=False)
    monkeypatch.setattr(sys, "path", list(sys.path))  # a folder the loader appends is gone after the test
    return mods


RECEIVED = {  # case: (the recorded controller, where the recording lies: "mods" beside the module or "work")
    "module beside the recording": ({"class": "planted:Faulty", "search_path": ""}, "mods"),
    "recorded search_path": ({"class": "planted:Faulty", "search_path": "{mods}"}, "work"),
    "standard module with import side effects": ({"class": "unittest.__main__:TestProgram", "search_path": ""}, "work"),
}


@pytest.mark.parametrize("command", ["run --from-rrd", "inspect --video"])
@pytest.mark.parametrize("case", RECEIVED)
def test_a_received_recording_runs_no_code_without_consent(tmp_path, capsys, monkeypatch, planted, case, command):
    ctl, where = RECEIVED[case]
    ctl = {k: v.format(mods=planted) for k, v in ctl.items()}
    folder = planted if where == "mods" else tmp_path / "work"
    folder.mkdir(exist_ok=True)
    meta_recording(folder / "got.rrd", flat_as_run(**ctl))
    monkeypatch.delitem(sys.modules, "unittest.__main__", raising=False)
    before = snapshot(tmp_path)
    args = (["run", "--from-rrd", "got.rrd", "--no-rrd", *SHORT] if command == "run --from-rrd"
            else ["inspect", "got.rrd", "--video", "out.mp4"])
    code, out, err = run_main(capsys, monkeypatch, folder, *args)
    assert_fault(code, err, 2, before, tmp_path, ctl["class"], "--trust-controller", "not a built-in controller")
    assert not (tmp_path / "ran.txt").exists() and "unittest.__main__" not in sys.modules
    assert out == ""  # inspect refused before its summary


def test_a_trusted_recording_runs_its_controller(tmp_path, capsys, monkeypatch, planted):
    """The consent works: with --trust-controller the recorded search_path is searched and the run is done."""
    meta_recording(tmp_path / "got.rrd", flat_as_run(**{"class": "planted:Faulty", "search_path": str(planted)}))
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", "--from-rrd", "got.rrd", "--no-rrd", "--trust-controller", "--quiet")
    assert code == 0, err
    assert (tmp_path / "ran.txt").read_text() == "ran"


TERRAIN_NAMES = ["../elsewhere/t", "../elsewhere/t.toml", "sub/../../elsewhere/t"]


@pytest.mark.parametrize("name", TERRAIN_NAMES)
def test_a_terrain_name_resolves_inside_the_known_folders(tmp_path, capsys, monkeypatch, name):
    """A name is looked up beside the scenario and in terrains/ (an absolute path is a path given
    explicitly); '..' is refused (each of these names a real terrain definition the old loader read)."""
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "t.toml").write_text('kind = "flat"\n')
    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    (work / "s.toml").write_text(FLAT.read_text())
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, work, "run", "s.toml", "--no-rrd", *SHORT, "--set", f'terrain.name="{name}"')
    assert_fault(code, err, 2, before, tmp_path, "terrain.name", "'..'")


def test_a_received_recording_names_no_terrain_file(tmp_path, capsys, monkeypatch):
    """A recording's terrain is inlined: an absolute terrain.name in one was planted; it is refused."""
    (tmp_path / "t.toml").write_text('kind = "flat"\n')
    data = flat_as_run()
    data["terrain"] = {"name": str(tmp_path / "t.toml")}
    meta_recording(tmp_path / "got.rrd", data)
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", "--from-rrd", "got.rrd", "--no-rrd", "--quiet")
    assert_fault(code, err, 2, before, tmp_path, "got.rrd: terrain.name", "is a path")


# --- item 6: the controller sandbox ----------------------------------------------------------------

BROKEN_STR = ("class E(Exception):\n    def __str__(self):\n        raise RuntimeError('no message')\n")
SANDBOX = {  # case: (the body run in step() from tick 3 on, words of the error line)
    "GeneratorExit": ("raise GeneratorExit", ["the controller raised GeneratorExit"]),
    "a BaseException of its own": ("class Stop(BaseException):\n    pass\nraise Stop('x')", ["the controller raised Stop: x"]),
    "an exception whose __str__ raises": (BROKEN_STR + "raise E()", ["the controller raised E", "could not be read"]),
    "infinite targets": ("return np.full((4, 4), np.inf)", ["not finite", "inf"]),
    "NaN targets": ("return np.full((4, 4), np.nan)", ["not finite", "nan"]),
    "one infinite wheel speed": ("t = self.inner.step(m)\nt = np.array(getattr(t, 'targets', t))\nt[2, 3] = -np.inf\nreturn t",
                                 ["not finite", "-inf"]),
}


@pytest.mark.parametrize("case", SANDBOX)
def test_a_failing_controller_stops_the_run_with_exit_3_and_the_metrics_kept(tmp_path, capsys, monkeypatch, case):
    import json

    from test_faults import error_line, faulty_scenario

    body, words = SANDBOX[case]
    sc = faulty_scenario(tmp_path, "if k >= 3:\n" + "".join(f"    {ln}\n" for ln in body.splitlines()))
    monkeypatch.delitem(sys.modules, "faulty", raising=False)
    monkeypatch.setattr(sys, "path", list(sys.path))
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", sc, "--no-rrd", "--quiet", "--json", "out.json")
    assert code == 3, err
    error_line(err, "simulation stopped at t = 0.300 s", *words)
    report = json.loads((tmp_path / "out.json").read_text())
    assert report["status"].startswith("stopped") and report["metrics"]["sim_time_s"] == pytest.approx(0.3)


class Meddler(PaperController):
    """The paper's controller, which then overwrites the measurement it was given."""

    def step(self, m):
        out = super().step(m)
        m.phi = m.psi = m.x = m.theta = 0.5
        return out


def test_the_controller_sees_a_copy_and_its_prints_stay_out_of_json_stdout(tmp_path, capsys, monkeypatch):
    """A controller that overwrites its measurement after using it and prints: the tick log keeps
    what the sensors gave (the same as a run whose controller does neither), and ``--json -`` is
    JSON alone."""
    import json

    import numpy as np

    from hylos_sim.scenario import load_scenario
    from hylos_sim.sim.simulation import Simulation
    from test_faults import faulty_scenario

    logs = []
    for cls in (PaperController, Meddler):
        sim = Simulation(load_scenario(FLAT, {"run.duration": 1.0}), controller=cls)
        sim.run()
        logs.append((sim.ticks.array("measured"), sim.ticks.array("localisation")))
    assert not (logs[0][0] == 0.5).any()
    np.testing.assert_array_equal(logs[1][0], logs[0][0])
    np.testing.assert_array_equal(logs[1][1], logs[0][1])

    sc = faulty_scenario(tmp_path, "print('controller says hi', k)\nimport sys\nsys.stdout.close()")
    text = (tmp_path / "faulty.py").read_text().replace("        self.k = 0\n", "        self.k = 0\n        print('built')\n")
    (tmp_path / "faulty.py").write_text("print('imported')\n" + text)
    monkeypatch.delitem(sys.modules, "faulty", raising=False)
    monkeypatch.setattr(sys, "path", list(sys.path))
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", sc, "--no-rrd", "--quiet", "--json", "-")
    assert code == 0, err
    assert json.loads(out)["status"] == "complete"  # stdout: the JSON, and nothing else
    assert "imported" in err and "built" in err and "controller says hi 0" in err


def test_the_console_script_has_the_start_up_guards(tmp_path):
    """The console script pyproject names, run as pip's wrapper runs it, with a Ctrl-C landing while
    the CLI's modules are imported: one line and exit 130, no traceback (as ``python -m``)."""
    import subprocess
    import tomllib

    entry = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["scripts"]["hylos-sim"]
    module, func = entry.split(":")
    code = ("import sys\n"
            "class Interrupt:\n"  # a Ctrl-C inside the import of the CLI's module
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'hylos_sim.cli':\n"
            "            raise KeyboardInterrupt\n"
            "sys.meta_path.insert(0, Interrupt())\n"
            f"from {module} import {func}\n"
            f"sys.exit({func}())\n")
    r = subprocess.run([sys.executable, "-c", code, "list"], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert r.returncode == 130 and "Traceback" not in r.stderr and r.stderr.strip() == "hylos-sim: interrupted", r.stderr


# --- item 1: one safe-output path ------------------------------------------------------------------

@pytest.fixture
def inputs(tmp_path, monkeypatch):
    """A scenario in ``work`` that reads a terrain definition, a heightmap and a controller module
    lying beside it (hm.toml -> hm.npy, ctl.py)."""
    import shutil

    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(SCENARIO_DIR.parent / "terrains" / "hill.npy", work / "hm.npy")
    (work / "hm.toml").write_text('kind = "heightmap"\nfile = "hm.npy"\nsize = [12.0, 6.0]\n')
    write_controller(work, "pass", module="ctl")
    (work / "s.toml").write_text(FLAT.read_text().replace('name = "flat"', 'name = "hm.toml"')
                                 + '\n[controller]\nclass = "ctl:Faulty"\n')
    monkeypatch.delitem(sys.modules, "ctl", raising=False)
    monkeypatch.setattr(sys, "path", list(sys.path))
    return work


def _device(folder: Path) -> str:
    import os

    try:
        os.mknod(folder / "mynull", 0o666 | __import__("stat").S_IFCHR, os.makedev(1, 3))  # /dev/null's numbers
    except PermissionError:
        pytest.skip("making a device node needs root")
    return "mynull"


OUTPUTS = {  # case: (the options, words of the error line); "{dev}": a device node made in the folder
    "--video onto a device": (["--no-rrd", "--video", "{dev}"], ["--video mynull", "is a device"]),
    "--video - ": (["--no-rrd", "--video", "-"], ["--video -", "takes only --json"]),
    "--rrd -": (["--rrd", "-"], ["--rrd -", "takes only --json"]),
    "--rrd onto a FIFO": (["--rrd", "{fifo}"], ["--rrd ff", "is a FIFO"]),
    "--video onto a FIFO": (["--no-rrd", "--video", "{fifo}"], ["--video ff", "is a FIFO"]),
    "--json onto a FIFO without a reader": (["--no-rrd", "--json", "{fifo}"], ["--json ff", "no process reads"]),
    "--json onto the heightmap": (["--no-rrd", "--json", "hm.npy"], ["--json hm.npy", "the scenario's heightmap"]),
    "--json onto the terrain definition": (["--no-rrd", "--json", "hm.toml"], ["--json hm.toml", "terrain definition"]),
    "--rrd onto the controller's module": (["--rrd", "ctl.py"], ["--rrd ctl.py", "controller module"]),
    "--video onto the scenario": (["--no-rrd", "--video", "s.toml"], ["--video s.toml", "the same file as the scenario"]),
}


@pytest.mark.parametrize("case", OUTPUTS)
def test_an_output_that_would_replace_a_special_file_or_an_input_is_refused_before_the_run(inputs, capsys, monkeypatch, case):
    import os

    extra, words = OUTPUTS[case]
    if "{fifo}" in extra:
        os.mkfifo(inputs / "ff")
    dev = _device(inputs) if "{dev}" in extra else ""
    extra = [a.format(fifo="ff", dev=dev) for a in extra]
    before = snapshot(inputs)
    code, out, err = run_cli(capsys, monkeypatch, inputs, "{fifo}" in OUTPUTS[case][0], "run", "s.toml", *SHORT, *extra)
    assert_fault(code, err, 2, before, inputs, *words)
    assert out == ""  # refused before the run
    assert not (inputs / "-").exists() and (not dev or not (inputs / dev).is_file())


def test_json_onto_a_fifo_with_a_reader_and_onto_a_device(inputs, capsys, monkeypatch):
    """Where a stream makes sense it is written into: --json onto a FIFO that a process reads (it
    sees no end of file before the JSON), and onto a device."""
    import json
    import os

    os.mkfifo(inputs / "ff")
    reader = os.open(inputs / "ff", os.O_RDONLY | os.O_NONBLOCK)  # the reader is there before the run
    try:
        code, _, err = run_main(capsys, monkeypatch, inputs, "run", "s.toml", *SHORT, "--no-rrd", "--json", "ff")
        assert code == 0, err
        os.set_blocking(reader, True)
        data = b"".join(iter(lambda: os.read(reader, 1 << 16), b""))
    finally:
        os.close(reader)
    assert json.loads(data)["status"] == "complete"
    dev = _device(inputs)
    code, _, err = run_main(capsys, monkeypatch, inputs, "run", "s.toml", *SHORT, "--no-rrd", "--json", dev)
    assert code == 0 and not (inputs / dev).is_file(), err


# --- item 2: every wait on a peer is bounded and interruptible -------------------------------------

@pytest.fixture
def deaf_viewer():
    """A local server that accepts connections and never reads them: its address."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    held = []

    def accept():
        while True:
            try:
                held.append(server.accept()[0])
            except OSError:  # closed: the test is over
                return

    threading.Thread(target=accept, daemon=True).start()
    yield f"rerun+http://127.0.0.1:{server.getsockname()[1]}/proxy"
    server.close()
    for c in held:
        c.close()


@pytest.mark.parametrize("stop", ["run to its end", "Ctrl-C during the run", "SIGTERM during the run"])
def test_a_viewer_that_never_reads_does_not_hold_the_run(tmp_path, deaf_viewer, stop):
    """--connect to a peer that accepts and never reads: the command ends (Rerun's disconnect, and
    its set_sinks once the layout outgrew the socket's buffers, waited for ever, deaf to Ctrl-C and
    SIGTERM): refused before the run in one line, or run with a valid recording and one warning."""
    import signal
    import subprocess

    from conftest import ctrl_c_works

    duration = "1" if stop == "run to its end" else "600"
    child = subprocess.Popen([sys.executable, "-m", "hylos_sim", "run", FLAT, "--set", f"run.duration={duration}",
                              "--rrd", "a.rrd", "--connect", deaf_viewer], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, preexec_fn=ctrl_c_works)
    seen = []
    try:
        if stop != "run to its end":
            for line in child.stderr:  # a progress line: the run is streaming to the viewer
                seen.append(line)
                if line.startswith("  t = "):
                    break
            child.send_signal(signal.SIGINT if stop.startswith("Ctrl-C") else signal.SIGTERM)
        out, err = child.communicate(timeout=90)
        err = "".join(seen) + err
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert "Traceback" not in err
    if child.returncode == 2:  # the stream's start (its layout) not taken: refused before the run, in one line
        assert "--connect rerun+http://127.0.0.1:" in err and "the viewer does not take the stream" in err, err
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # no temporary left
        return
    assert child.returncode == {"run to its end": 0, "Ctrl-C during the run": 130}.get(stop, 143), err
    assert "the viewer did not take the recording" in err
    assert "recording: a.rrd" in out and (tmp_path / "a.rrd").stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.rrd"]  # no temporary left


# --- item 4: the recorded scenario round-trips exactly ---------------------------------------------

EXAMPLES = Path(__file__).parents[1] / "examples"
KEY_CHARS = "ab._ =#\"'\\[]\n\r\t\x01\x7f\u00e9\u2028-"  # what a key may hold that a bare TOML key may not


def _text(rng, alphabet: str, longest: int = 8) -> str:
    return "".join(rng.choice(list(alphabet)) for _ in range(int(rng.integers(0, longest + 1))))


def _value(rng, depth: int = 0):
    kind = int(rng.integers(0, 8 if depth < 3 else 5))
    if kind == 0:
        return bool(rng.integers(0, 2))
    if kind == 1:
        return int(rng.integers(-2**63, 2**63 - 1, dtype="int64"))
    if kind == 2:
        return float(rng.choice([0.0, -0.0, 1e-310, 1e308, float("inf"), -float("inf"), float("nan"), rng.normal()]))
    if kind in (3, 4):
        return _text(rng, KEY_CHARS + "xyz\x00\x1f", 12)
    if kind == 5:
        return [_value(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))]
    return _table(rng, depth + 1)


def _table(rng, depth: int = 0) -> dict:
    return {_text(rng, KEY_CHARS, 5): _value(rng, depth) for _ in range(int(rng.integers(0, 4)))}


def _canonical(data) -> str:
    import json

    return json.dumps(data, sort_keys=True)  # NaN written as NaN: compared as text


@pytest.mark.parametrize("seed", range(40))
def test_the_recorded_scenario_round_trips_for_generated_scenarios(seed):
    """Generated scenarios (descriptions and [controller.options] of any text, keys of any text,
    nested tables and arrays, extreme numbers): dumped as a recording writes them and read back,
    they are the scenario as run, and load as the same scenario."""
    import tomllib

    import numpy as np

    from hylos_sim.config import dumps_toml
    from hylos_sim.scenario import load_scenario, scenario_from_dict

    rng = np.random.default_rng(seed)
    for _ in range(10):
        over = {"description": _text(rng, KEY_CHARS + "xyz\x00\x1b", 30), "controller.class": "level_hold:LevelHold",
                "controller.search_path": str(EXAMPLES), "controller.options": _table(rng), "run.seed": int(rng.integers(0, 2**31))}
        as_run = load_scenario(FLAT, over).as_run()
        text = dumps_toml(as_run)
        back = tomllib.loads(text)
        assert _canonical(back) == _canonical(as_run), text
        assert _canonical(scenario_from_dict(back, str(FLAT)).as_run()) == _canonical(as_run)


def test_a_recording_replays_the_scenario_it_was_given(tmp_path, capsys, monkeypatch):
    """The cases the review found, end to end through a recording: the replay's scenario as run is
    the run's (it was a different scenario for {"a.b": 1} and {"k = 1 #": 2}, refused for the rest)."""
    import json

    options = {"a.b": 1, "k = 1 #": 2, "": 3, "with space": 4, "new\nline": 5, "tab\tand\x7f": [{"x.y": "\r\x01"}]}
    sc = tmp_path / "s.toml"
    sc.write_text(FLAT.read_text().replace("20 s straight", "a \\r, \\u0001 and \\u007f in a 20 s straight")
                  + f'\n[controller]\nclass = "level_hold:LevelHold"\nsearch_path = "{EXAMPLES}"\n')
    monkeypatch.setattr(sys, "path", list(sys.path))
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", sc, *SHORT, "--rrd", "a.rrd", "--json", "a.json",
                            "--set", f"controller.options={_inline(options)}")
    assert code == 0, err
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", "--from-rrd", "a.rrd", "--no-rrd", "--quiet",
                            "--trust-controller", "--json", "b.json")
    assert code == 0, err
    first, again = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    assert first["as_run"]["controller"]["options"] == options and "\r" in first["as_run"]["description"]
    assert again["as_run"] == first["as_run"] and again["metrics"] == first["metrics"]


def _inline(table: dict) -> str:
    from hylos_sim.config import toml_value

    return toml_value(table)


NOT_RECORDABLE = {  # case: (--set, the key the error names)
    "a date in the options": ("controller.options.when=1979-05-27", "controller.options.when"),
    "a local time": ("controller.options.t=07:32:00", "controller.options.t"),
    "a datetime in an array": ("controller.options.l=[1, 1979-05-27T07:32:00Z]", "controller.options.l[1]"),
    "a date as the description": ("description=1979-05-27", "description"),
}


@pytest.mark.parametrize("case", NOT_RECORDABLE)
def test_what_a_recording_cannot_write_back_is_refused_before_the_run(tmp_path, capsys, monkeypatch, case):
    setting, key = NOT_RECORDABLE[case]
    sc = tmp_path / "s.toml"
    sc.write_text(FLAT.read_text() + f'\n[controller]\nclass = "level_hold:LevelHold"\nsearch_path = "{EXAMPLES}"\n')
    (tmp_path / "flat_line.rrd").write_bytes(b"old")
    monkeypatch.setattr(sys, "path", list(sys.path))
    before = snapshot(tmp_path)
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", sc, *SHORT, "--json", "m.json", "--set", setting)
    assert_fault(code, err, 2, before, tmp_path, f"s.toml: {key}:", "date or time")
    assert out == ""


# --- item 5: bounded input reads -------------------------------------------------------------------

SWEEP = f'[sweep]\nscenario = "{FLAT}"\n[fixed]\n"run.duration" = 0.3\n[vary]\n"run.seed" = [1, 2]\n'
DEEP = "[" * 1000 + "]" * 1000
INPUTS = {  # case: (what to make in the folder, the command, words of the error line, run in a child)
    "/dev/zero as the scenario": ({}, ["run", "/dev/zero", "--no-rrd"], ["/dev/zero", "not a regular file"], False),
    "a FIFO as the scenario": ({"s.toml": "fifo"}, ["run", "s.toml", "--no-rrd"], ["s.toml", "is a FIFO"], True),
    "a scenario of 5 MiB": ({"s.toml": "# x\n" * (5 << 18)}, ["run", "s.toml", "--no-rrd"], ["s.toml", "larger than 4 MiB"], False),
    "arrays nested 1000 deep": ({"s.toml": f"description = {DEEP}\n"}, ["run", "s.toml", "--no-rrd"],
                                ["s.toml", "nested more than 32 deep"], False),
    "--set nested 1000 deep": ({}, ["run", FLAT, "--no-rrd", "--set", f"controller.options.x={DEEP}"],
                               ["--set: controller.options.x", "nested more than 32 deep"], False),
    "a FIFO as the sweep": ({"w.toml": "fifo"}, ["sweep", "w.toml"], ["w.toml", "is a FIFO"], True),
    "a FIFO as runs.jsonl": ({"w.toml": SWEEP, "out/runs.jsonl": "fifo"}, ["sweep", "w.toml", "--out", "out"],
                             ["runs.jsonl", "is a FIFO"], True),
    "runs.jsonl linked to /dev/full": ({"w.toml": SWEEP, "out/runs.jsonl": "->/dev/full"}, ["sweep", "w.toml", "--out", "out"],
                                       ["runs.jsonl", "is a device"], True),
    "sweep --plot p.txt": ({"w.toml": SWEEP}, ["sweep", "w.toml", "--out", "out", "--plot", "p.txt"], ["--plot p.txt", ".png, .pdf or .svg"], False),
}


@pytest.mark.parametrize("case", INPUTS)
def test_inputs_are_read_bounded_and_only_from_regular_files(tmp_path, capsys, monkeypatch, case):
    import os

    files, args, words, child = INPUTS[case]
    for name, content in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content == "fifo":
            os.mkfifo(path)
        elif content.startswith("->"):
            path.symlink_to(content[2:])
        else:
            path.write_text(content)
    before = snapshot(tmp_path)
    code, out, err = run_cli(capsys, monkeypatch, tmp_path, child, *args, "--quiet")
    assert_fault(code, err, 2, before, tmp_path, *words)
    assert out == ""


# --- item 8: recordings cut short ------------------------------------------------------------------

@pytest.fixture(scope="module")
def whole_recording(tmp_path_factory):
    """A 2 s recording (written in a child: main() here would leave its signal handlers)."""
    import subprocess

    folder = tmp_path_factory.mktemp("whole")
    subprocess.run([sys.executable, "-m", "hylos_sim", "run", FLAT, "--set", "run.duration=2", "--set",
                    "recording.flush_period=0.5", "--rrd", "a.rrd", "--quiet"], cwd=folder, check=True,
                   capture_output=True, timeout=120)
    return (folder / "a.rrd").read_bytes()


@pytest.mark.parametrize("command", ["inspect", "run --from-rrd"])
@pytest.mark.parametrize("percent", [5, 12, 30, 45, 50, 60, 70])
def test_a_recording_cut_short_is_reported_as_cut_short(tmp_path, capsys, monkeypatch, whole_recording, percent, command):
    """A file cut at a fraction of its length: inspect says it is cut short and how much is there,
    --from-rrd refuses it; neither calls it complete or "not a hylos-sim recording" (they did at
    50-99 % and at 12-45 %: Rerun wrote the small metadata chunks last)."""
    (tmp_path / "cut.rrd").write_bytes(whole_recording[: len(whole_recording) * percent // 100])
    before = snapshot(tmp_path)
    args = ["inspect", "cut.rrd"] if command == "inspect" else ["run", "--from-rrd", "cut.rrd", "--no-rrd", "--quiet"]
    code, out, err = run_main(capsys, monkeypatch, tmp_path, *args)
    line = err.strip().splitlines()[-1]
    assert code == 2 and "Traceback" not in err and "cut short" in line, err
    assert "not a hylos-sim recording" not in err and "complete" not in out
    assert any(w in line for w in ("samples", "KiB")), line  # how much is there
    assert snapshot(tmp_path) == before


# --- item 3: sweeps lose nothing and reuse nothing stale -------------------------------------------

def test_a_controller_module_is_imported_per_search_path(tmp_path, monkeypatch):
    """Two folders with a ctl.py each: the class comes from the folder asked for, each time, in any
    order (sys.modules cached the first folder's, which ran for every row of a sweep varying
    controller.search_path)."""
    from hylos_sim.control.loading import load_controller_class

    monkeypatch.setattr(sys, "path", list(sys.path))
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "ctlx.py").write_text(f"class C:\n    WHERE = {name!r}\n    def step(self, m):\n        pass\n")
    monkeypatch.delitem(sys.modules, "ctlx", raising=False)
    got = [load_controller_class("ctlx:C", "s.toml", tmp_path / w).WHERE for w in "abba"]
    assert got == list("abba")
    monkeypatch.delitem(sys.modules, "ctlx", raising=False)


SWEEP_RESUME = {  # case: (what changes between the two sweeps, options of the second, runs done again)
    "nothing": ("", [], 0),
    "the controller's code": ("code", [], 2),
    "the base scenario": ("scenario", [], 2),
    "a lost row": ("lost", [], 1),
    "a failed row, with --retry-failed": ("failed", ["--retry-failed"], 1),
    "a failed row, without": ("failed", [], 0),
}


@pytest.mark.parametrize("case", SWEEP_RESUME)
def test_a_resumed_sweep_runs_again_what_is_lost_or_stale(tmp_path, capsys, monkeypatch, case):
    import json

    change, options, again = SWEEP_RESUME[case]
    write_controller(tmp_path, "pass", module="swctl")
    (tmp_path / "s.toml").write_text(FLAT.read_text() + '\n[controller]\nclass = "swctl:Faulty"\n')
    (tmp_path / "w.toml").write_text('[sweep]\nscenario = "s.toml"\n[fixed]\n"run.duration" = 0.3\n[vary]\n"run.seed" = [1, 2]\n')
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.delitem(sys.modules, "swctl", raising=False)
    sweep = ["sweep", "w.toml", "--out", "out", "--workers", "1", "--quiet"]
    code, _, err = run_main(capsys, monkeypatch, tmp_path, *sweep)
    assert code == 0, err
    log = tmp_path / "out" / "runs.jsonl"
    rows = [json.loads(ln) for ln in log.read_text().splitlines()]
    if change == "code":
        (tmp_path / "swctl.py").write_text((tmp_path / "swctl.py").read_text() + "\n# changed\n")
    elif change == "scenario":
        (tmp_path / "s.toml").write_text((tmp_path / "s.toml").read_text().replace("[start]", "[start]\ny = 0.01"))
    elif change in ("lost", "failed"):
        rows[0]["error"] = "the run was lost: KilledWorker" if change == "lost" else "simulation stopped at t = 0.1 s: x"
        rows[0]["passed"] = False
        log.write_text("".join(json.dumps(r) + "\n" for r in rows))
    monkeypatch.delitem(sys.modules, "swctl", raising=False)
    code, _, err = run_main(capsys, monkeypatch, tmp_path, *sweep, *options)
    assert code == 0, err
    assert len(log.read_text().splitlines()) == 2 + again
    if again:
        assert "finished runs done again" in err


def test_a_varied_controller_modules_change_makes_its_rows_stale(tmp_path, capsys, monkeypatch):
    """A sweep varying controller.class over two modules: a change to the second module's code is
    seen on resume (the identity hashed only the base scenario's own controller)."""
    import json

    write_controller(tmp_path, "pass", module="vctl_a")
    write_controller(tmp_path, "pass", module="vctl_b")
    (tmp_path / "s.toml").write_text(FLAT.read_text())
    (tmp_path / "w.toml").write_text('[sweep]\nscenario = "s.toml"\n[fixed]\n"run.duration" = 0.3\n[vary]\n'
                                     '"controller.class" = ["vctl_a:Faulty", "vctl_b:Faulty"]\n')
    monkeypatch.setattr(sys, "path", list(sys.path))
    sweep = ["sweep", "w.toml", "--out", "out", "--workers", "1", "--quiet"]
    code, _, err = run_main(capsys, monkeypatch, tmp_path, *sweep)
    assert code == 0, err
    log = tmp_path / "out" / "runs.jsonl"
    code, _, err = run_main(capsys, monkeypatch, tmp_path, *sweep)  # nothing changed: nothing runs again
    assert code == 0 and len(log.read_text().splitlines()) == 2, err
    (tmp_path / "vctl_b.py").write_text((tmp_path / "vctl_b.py").read_text() + "\n# changed\n")
    code, _, err = run_main(capsys, monkeypatch, tmp_path, *sweep)
    assert code == 0, err
    assert len(log.read_text().splitlines()) == 4 and "2 stale" in err
    assert {json.loads(ln)["identity"] for ln in log.read_text().splitlines()[2:]} != \
        {json.loads(ln)["identity"] for ln in log.read_text().splitlines()[:2]}


def _dask_scheduler(cwd: Path):
    """A real Dask scheduler in a process group of its own, on a free loopback port: (process, address)."""
    import subprocess
    import threading

    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                             "--no-dashboard"], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    found, box = threading.Event(), {}

    def drain():  # its log, read to the end (a full pipe would stall it); the address from its line
        for line in proc.stderr:
            if "Scheduler at:" in line and not found.is_set():
                box["address"] = line.split("Scheduler at:")[1].strip()
                found.set()
        found.set()

    threading.Thread(target=drain, daemon=True).start()
    found.wait(120)
    assert "address" in box, "the scheduler did not start"
    return proc, box["address"]


def _kill_group(proc) -> None:
    import os
    import signal

    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(60)


@pytest.mark.skipif(__import__("importlib").util.find_spec("distributed") is None, reason="needs dask.distributed")
def test_a_scheduler_lost_mid_sweep_stops_it_in_one_line_and_a_resume_does_the_rest(tmp_path):
    """kill -9 of the Dask scheduler once the journal has its first row: the sweep ends at once with
    exit 3 and one line naming the scheduler (it exited 0 with distributed's asyncio tracebacks and
    every unfinished run recorded as lost), the finished row kept; a resume does the other five.
    The first run to start runs; each later one waits until release.txt exists (made for the resume),
    so the kill comes while the second run is in the worker, whatever the machine's speed."""
    import json
    import os
    import subprocess
    import time

    from test_faults import cli

    write_controller(tmp_path, "if k == 0:\n"
                               "    try:\n"
                               "        os.close(os.open('first.txt', os.O_CREAT | os.O_EXCL | os.O_WRONLY))\n"
                               "    except FileExistsError:\n"
                               "        if not os.path.exists('release.txt'):\n"
                               "            threading.Event().wait()", module="holdctl")
    (tmp_path / "s.toml").write_text(FLAT.read_text() + '\n[controller]\nclass = "holdctl:Faulty"\n')
    (tmp_path / "w.toml").write_text('[sweep]\nscenario = "s.toml"\n[fixed]\n"run.duration" = 0.3\n[vary]\n"run.seed" = [1, 2, 3, 4, 5, 6]\n')
    log = tmp_path / "out" / "runs.jsonl"
    scheduler, address = _dask_scheduler(tmp_path)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--nworkers", "1", "--no-dashboard"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    sweep = subprocess.Popen([sys.executable, "-m", "hylos_sim", "sweep", "w.toml", "--out", "out", "--address", address,
                              "--batch", "1", "--quiet"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not (log.exists() and log.read_bytes().endswith(b"\n")):  # the first run's row, whole
            assert sweep.poll() is None and time.monotonic() < deadline, sweep.communicate(timeout=60)
            time.sleep(0.05)
        _kill_group(scheduler)
        out, err = sweep.communicate(timeout=120)
    finally:
        if sweep.poll() is None:
            sweep.kill()
        for proc in (scheduler, worker):
            if proc.poll() is None:
                _kill_group(proc)
    assert sweep.returncode == 3, err
    assert "Traceback" not in err and "distributed" not in err and "asyncio" not in err, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("hylos-sim sweep ")]
    assert len(lines) == 1 and lines[0].startswith(f"hylos-sim: error: --address {address}: "), err
    assert "Dask scheduler was lost mid-sweep; 1 of 6 runs finished" in lines[0] and "runs.jsonl" in lines[0], lines[0]
    rows = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["error"] is None and not rows[0].get("lost"), rows  # the finished row, no lost ones
    assert out == ""
    (tmp_path / "release.txt").write_text("")
    r = cli("sweep", "w.toml", "--out", "out", "--workers", "1", "--quiet", cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "1 already done (resuming)" in r.stderr and "Traceback" not in r.stderr
    rows = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert len(rows) == 6 and sorted(r["overrides"]["run.seed"] for r in rows) == [1, 2, 3, 4, 5, 6]
    assert all(r["error"] is None for r in rows) and os.path.exists(tmp_path / "out" / "results.parquet")


def test_two_sweeps_into_one_folder_the_second_is_refused(tmp_path, capsys, monkeypatch):
    """The output folder's lock (a process holding it stands for a sweep writing there)."""
    import subprocess

    (tmp_path / "out").mkdir()
    (tmp_path / "w.toml").write_text(f'[sweep]\nscenario = "{FLAT}"\n[fixed]\n"run.duration" = 0.3\n[vary]\n"run.seed" = [1]\n')
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, os, sys\nfd = os.open(sys.argv[1], os.O_RDONLY)\n"
                               "fcntl.flock(fd, fcntl.LOCK_EX)\nprint('locked', flush=True)\nsys.stdin.read()\n",
                               str(tmp_path / "out")], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = snapshot(tmp_path)
        code, out, err = run_main(capsys, monkeypatch, tmp_path, "sweep", "w.toml", "--out", "out", "--quiet")
        assert_fault(code, err, 2, before, tmp_path, "--out out", "another sweep is writing into this folder")
    finally:
        holder.communicate("", timeout=30)


@pytest.mark.skipif(not hasattr(__import__("os"), "pidfd_open"), reason="waits on a pidfd (Linux)")
def test_the_workers_die_with_their_sweep(tmp_path):
    """kill -9 of a sweep: its forked worker dies with it (it lived on)."""
    import os
    import select
    import signal
    import subprocess

    write_controller(tmp_path, "if k == 0:\n    print('worker pid', os.getpid(), flush=True)", module="pidctl")
    (tmp_path / "s.toml").write_text(FLAT.read_text() + '\n[controller]\nclass = "pidctl:Faulty"\n')
    (tmp_path / "w.toml").write_text('[sweep]\nscenario = "s.toml"\n[fixed]\n"run.duration" = 600.0\n[vary]\n"run.seed" = [1]\n')
    sweep = subprocess.Popen([sys.executable, "-m", "hylos_sim", "sweep", "w.toml", "--out", "out", "--workers", "1", "--quiet"],
                             cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    worker = None
    try:
        for line in sweep.stdout:  # the controller's print, from the worker
            if line.startswith("worker pid"):
                worker = int(line.split()[-1])
                break
        assert worker is not None and worker != sweep.pid
        fd = os.pidfd_open(worker)
        sweep.send_signal(signal.SIGKILL)
        sweep.wait(timeout=30)
        poller = select.poll()
        poller.register(fd, select.POLLIN)  # readable when the process has ended
        assert poller.poll(30_000), f"worker {worker} outlived its sweep"
        os.close(fd)
    finally:
        if sweep.poll() is None:
            sweep.kill()
        if worker is not None:
            try:
                os.kill(worker, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_temporary_files_of_a_killed_writer_are_removed_by_the_next_run(tmp_path, capsys, monkeypatch):
    """kill -9 (or SIGQUIT, os._exit) leaves the writer's .<name>.<pid>-<random>.tmp.rrd beside the
    recording; the next write of that file removes those whose process is gone, not a live one's."""
    import os
    import subprocess

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(gone.stdout)
    (tmp_path / f".flat_line.rrd.{dead}-abc123.tmp.rrd").write_bytes(b"left by a killed run")
    (tmp_path / f".flat_line.rrd.{os.getppid()}-def456.tmp.rrd").write_bytes(b"a live writer's")
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".flat_line.rrd.{os.getppid()}-def456.tmp.rrd", "flat_line.rrd"]


@pytest.mark.parametrize("signalled", [True, False])
def test_a_failed_read_of_a_recording_is_not_called_a_foreign_file(tmp_path, monkeypatch, signalled):
    """Rerun's reader turns a Ctrl-C inside a query into a RuntimeError (DataFusion not available):
    that read said "not a hylos-sim recording" of a valid file. A signal taken meanwhile is raised
    again; a failure without one is a failed read, said so."""
    import signal

    from hylos_sim import signals
    from hylos_sim.record.readback import RecordingError, RecordingReader

    class Query:
        def filter_contents(self, entities):
            if signalled:
                signals.RECEIVED.append(signal.SIGINT)  # as the CLI's handler notes it
            raise RuntimeError("DataFusion context not available")

    monkeypatch.setattr(signals, "RECEIVED", [])
    reader = RecordingReader(tmp_path / "a.rrd")
    reader._signals, reader._dataset = 0, Query()
    if signalled:
        with pytest.raises(KeyboardInterrupt):
            reader._static_text("/meta/scenario")
    else:
        with pytest.raises(RecordingError, match="/meta/scenario could not be read .RuntimeError: DataFusion"):
            reader._static_text("/meta/scenario")


@pytest.mark.parametrize("body,words", [
    ("if k == 0:\n    import threading\n    threading.Thread(target=threading.Event().wait, name='left-behind').start()",
     "left-behind"),
    ("if k == 0:\n    os.chdir(os.path.dirname(os.getcwd()))", ""),
], ids=["a thread left running", "the working folder moved"])
def test_a_controller_that_leaves_a_thread_or_moves_the_folder(tmp_path, body, words):
    """A non-daemon thread left running held the exit for ever; a controller that changed the working
    folder sent --json (written after the run) to another folder. The run ends, its outputs where asked."""
    import json
    import subprocess

    from test_faults import faulty_scenario

    work = tmp_path / "work"
    work.mkdir()
    sc = faulty_scenario(work, body)
    r = subprocess.run([sys.executable, "-m", "hylos_sim", "run", sc, "--quiet", "--json", "m.json", "--rrd", "r.rrd"],
                       cwd=work, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert words in r.stderr
    assert json.loads((work / "m.json").read_text())["status"] == "complete" and (work / "r.rrd").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]


def test_a_recording_cut_only_of_its_footer_is_read_whole_and_said_so(tmp_path, capsys, monkeypatch, whole_recording):
    """The end-of-run record comes after every sample: a file cut after it lost only Rerun's index."""
    (tmp_path / "cut.rrd").write_bytes(whole_recording[: len(whole_recording) * 97 // 100])
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "inspect", "cut.rrd")
    assert code == 0 and "(complete, 2.0 of 2 s)" in out and "no Rerun footer" in out, err
