"""The hostile fault suite (issue 23): hostile inputs, hostile peers, received recordings.

One parametrised test per class of fault. Each case asserts the exit code, the one error line
without a traceback, and that what was there before is untouched (``snapshot``), as the fault
suite of issue 14 (``test_faults.py``) does, whose helpers are used here.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from hylos_sim.scenario import SCENARIO_DIR
from test_faults import _restore_signals, assert_fault, run_main, snapshot, write_controller  # noqa: F401 (a fixture)

FLAT = SCENARIO_DIR / "flat_line.toml"
SHORT = ["--set", "run.duration=1", "--quiet"]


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


TERRAIN_NAMES = ["{abs}", "../elsewhere/t", "../elsewhere/t.toml", "sub/../../elsewhere/t"]


@pytest.mark.parametrize("name", TERRAIN_NAMES)
def test_a_terrain_name_resolves_inside_the_known_folders(tmp_path, capsys, monkeypatch, name):
    """A name is looked up beside the scenario and in terrains/; an absolute path or '..' is refused
    (each of these names a real terrain definition that the old loader read)."""
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "t.toml").write_text('kind = "flat"\n')
    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    (work / "s.toml").write_text(FLAT.read_text())
    name = name.format(abs=tmp_path / "elsewhere" / "t.toml")
    before = snapshot(tmp_path)
    code, _, err = run_main(capsys, monkeypatch, work, "run", "s.toml", "--no-rrd", *SHORT, "--set", f'terrain.name="{name}"')
    assert_fault(code, err, 2, before, tmp_path, "terrain.name", "'..'")
