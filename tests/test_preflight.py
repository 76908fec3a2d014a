"""The one output preflight every command shares (hylos_sim.commands.outputs.preflight): each rule
refused before anything runs, on the function and end to end through ``run`` and ``inspect``."""

from __future__ import annotations

import ast
import json
import os
import signal
import sys
from pathlib import Path

import pytest

from hylos_sim.cli import main
from hylos_sim.commands.outputs import FILE, FOLDER, PLOT_SUFFIXES, STREAM, Output, preflight
from hylos_sim.errors import HylosError
from hylos_sim.files import name_max, remove_stale_temps, temp_prefix, unique_temp

ROOT = Path(__file__).resolve().parent.parent
FLAT = ROOT / "scenarios" / "flat_line.toml"
SHORT = ["--set", "run.duration=0.3", "--quiet"]


@pytest.fixture(autouse=True)
def _restore_signals():
    """main() installs its SIGTERM handler in this process: put pytest's back."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def run_main(capsys, monkeypatch, cwd: Path, *args) -> tuple[int, str, str]:
    monkeypatch.chdir(cwd)
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def refused(capsys, monkeypatch, cwd: Path, *args) -> str:
    """The one error line of a command refused (exit 2) before anything ran or was written."""
    before = sorted(os.listdir(cwd))
    code, out, err = run_main(capsys, monkeypatch, cwd, *args)
    assert code == 2 and out == "", err
    (line,) = err.strip().splitlines()
    assert line.startswith("hylos-sim: error: ") and sorted(os.listdir(cwd)) == before, (line, os.listdir(cwd))
    return line


@pytest.fixture
def no_run(monkeypatch):
    """Any simulation that starts fails the test: a refusal must come before it."""
    import hylos_sim.run as run

    monkeypatch.setattr(run, "run_scenario", lambda *a, **k: pytest.fail("a run started"))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    where = tmp_path_factory.mktemp("rec")
    saved = os.getcwd()
    try:
        os.chdir(where)
        assert main(["run", str(FLAT), *SHORT, "--rrd", "r.rrd"]) == 0
    finally:
        os.chdir(saved)
    return where / "r.rrd"


# --- distinct outputs, none on an input -------------------------------------------------------------

def test_two_outputs_on_one_file_and_an_output_on_an_input_are_refused(tmp_path):
    (tmp_path / "in.toml").write_text("x = 1\n")
    with pytest.raises(HylosError, match=r"^--json .*a\.json: the same file as --rrd$"):
        preflight([Output("--rrd", tmp_path / "a.json"), Output("--json", tmp_path / "a.json", STREAM)])
    with pytest.raises(HylosError, match=r"the same file as the scenario; it would be overwritten"):
        preflight([Output("--json", tmp_path / "in.toml", STREAM)], [("the scenario", tmp_path / "in.toml")])
    # a symlink to another output is the same file
    (tmp_path / "link.json").symlink_to(tmp_path / "b.json")
    with pytest.raises(HylosError, match="the same file as --json"):
        preflight([Output("--json", tmp_path / "b.json", STREAM), Output("--plot", tmp_path / "link.json")])
    checked = preflight([Output("--rrd", tmp_path / "a.rrd"), Output("--json", tmp_path / "a.json", STREAM), Output("--video", None)])
    assert checked.paths == (tmp_path / "a.rrd", tmp_path / "a.json", None) and checked.stdout is None


def test_inspect_refuses_its_json_onto_the_recording_it_reads(recording, capsys, monkeypatch):
    line = refused(capsys, monkeypatch, recording.parent, "inspect", recording.name, "--json", recording.name)
    assert line.endswith("--json r.rrd: the same file as the recording; it would be overwritten"), line


# --- folders where a file is wanted, files where a folder is ----------------------------------------

def test_a_folder_is_refused_where_a_file_is_wanted_and_a_file_where_a_folder_is(tmp_path):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    for kind in (FILE, STREAM):
        with pytest.raises(HylosError, match=r"adir: is a directory$"):
            preflight([Output("--json", tmp_path / "adir", kind)])
        with pytest.raises(HylosError, match=r"new/: names a folder \(it ends with '/'\): give a file name$"):
            preflight([Output("--json", f"{tmp_path}/new/", kind)])
    with pytest.raises(HylosError, match=r"afile: is a file, not a folder$"):
        preflight([Output("--out", tmp_path / "afile", FOLDER)])
    assert preflight([Output("--out", tmp_path / "adir", FOLDER)]).path("--out") == tmp_path / "adir"
    assert not (tmp_path / "new").exists()


def test_run_refuses_a_name_ending_in_a_slash_before_the_run(tmp_path, capsys, monkeypatch, no_run):
    line = refused(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--no-rrd", "--json", "out/")
    assert line == "hylos-sim: error: --json out/: names a folder (it ends with '/'): give a file name"


# --- '-': standard output, for the outputs written in one go, and then nothing else on it -----------

def test_stdout_is_for_streams_alone_and_for_one_of_them(tmp_path):
    with pytest.raises(HylosError, match=r"^--rrd -: standard output \('-'\) takes only --json or --junit: give a file name$"):
        preflight([Output("--rrd", "-", FILE), Output("--json", None, STREAM), Output("--junit", None, STREAM)])
    with pytest.raises(HylosError, match=r"^--json - and --junit -: one standard output holds one output"):
        preflight([Output("--json", "-", STREAM), Output("--junit", "-", STREAM)])
    checked = preflight([Output("--json", "-", STREAM), Output("--junit", tmp_path / "j.xml", STREAM)])
    assert checked.stdout == "--json" and checked.path("--json") == Path("-") and checked.report is sys.stderr
    assert preflight([Output("--json", tmp_path / "j.json", STREAM)]).report is sys.stdout


def test_inspect_json_to_stdout_holds_the_json_alone(recording, capsys, monkeypatch):
    """The summary goes to stderr then (it used to print on stdout before the JSON)."""
    code, out, err = run_main(capsys, monkeypatch, recording.parent, "inspect", recording.name, "--json", "-")
    assert code == 0, err
    data = json.loads(out)  # stdout is the JSON, nothing before or after it
    assert data["scenario"] == "flat_line"
    assert err.startswith("r.rrd: scenario flat_line (complete, 0.3 of 0.3 s)") and "metrics recomputed" in err
    # without '-', the summary is on stdout as before
    code, out, err = run_main(capsys, monkeypatch, recording.parent, "inspect", recording.name)
    assert code == 0 and out.startswith("r.rrd: scenario flat_line") and err == ""


def test_inspect_plot_to_stdout_is_a_png_alone(recording):
    """--plot takes '-' too (a PNG written in one go); the summary then goes to stderr."""
    import subprocess

    r = subprocess.run([sys.executable, "-m", "hylos_sim", "inspect", recording.name, "--plot", "-"], cwd=recording.parent,
                       capture_output=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(b"\x89PNG\r\n\x1a\n") and r.stdout.endswith(b"IEND\xaeB`\x82")  # one whole PNG, nothing else
    assert r.stderr.decode().startswith("r.rrd: scenario flat_line") and r.stderr.decode().splitlines()[-1] == "plot: -"


def test_run_json_to_stdout_holds_the_json_alone(tmp_path, capsys, monkeypatch):
    code, out, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, "--set", "run.duration=0.3", "--no-rrd", "--json", "-")
    assert code == 0, err
    assert json.loads(out)["status"] == "complete" and "0.3 s simulated" in err


# --- names up to the file system's limit -------------------------------------------------------------

def test_a_name_as_long_as_the_file_system_allows_is_written(tmp_path, capsys, monkeypatch):
    """A 246-byte --rrd name failed "File name too long": its temporary file beside it was longer."""
    name = "r" * 242 + ".rrd"
    code, _, err = run_main(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--rrd", name, "--json", "j" * 250 + ".json")
    assert code == 0, err
    assert sorted(os.listdir(tmp_path)) == ["j" * 250 + ".json", name]  # no temporary file left either
    assert (tmp_path / name).stat().st_size > 1000


def test_a_name_longer_than_the_file_system_allows_is_refused_before_the_run(tmp_path, capsys, monkeypatch, no_run):
    limit = name_max(tmp_path)
    line = refused(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--rrd", "r" * (limit - 3) + ".rrd")
    assert line.endswith(f"is {limit + 1} bytes, longer than the {limit} bytes a file name may have there"), line
    line = refused(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--no-rrd", "--json", f"{'d' * (limit + 1)}/m.json")
    assert f"is {limit + 1} bytes" in line, line


@pytest.mark.parametrize("name", ["x" * 251 + ".rrd", "é" * 125 + ".png", "short.rrd", "a" * 200 + "." + "s" * 40])
def test_temporary_names_fit_the_file_system_and_stale_ones_are_still_found(tmp_path, name):
    target = tmp_path / name
    assert len(os.fsencode(target.name)) <= name_max(tmp_path)
    tmp = unique_temp(target)
    assert len(os.fsencode(tmp.name)) <= name_max(tmp_path) and tmp.name.startswith(temp_prefix(target))
    if len(name.encode()) < 200:  # a short name keeps the format the docs give
        assert tmp.name.startswith(f".{name}.{os.getpid()}-") and tmp.name.endswith(f".tmp{target.suffix}")
    elif len(target.suffix) < 10:
        assert tmp.name.endswith(f".tmp{target.suffix}")  # the suffix kept: a writer infers the format from it
    tmp.unlink()
    dead = tmp_path / f"{temp_prefix(target)}4194303-abcdefgh.tmp"  # the widest pid there is, not running
    dead.write_bytes(b"left by a killed writer")
    assert remove_stale_temps(target) == [dead]


# --- options that need a missing package ---------------------------------------------------------------

def test_video_without_pyav_is_refused_before_the_run(tmp_path, capsys, monkeypatch, no_run):
    monkeypatch.setitem(sys.modules, "av", None)  # as an install without PyAV
    line = refused(capsys, monkeypatch, tmp_path, "run", FLAT, *SHORT, "--video", "v.mp4")
    assert line == "hylos-sim: error: --video v.mp4: needs PyAV, which is not installed: pip install av"


def test_inspect_plot_and_video_without_their_packages_are_refused_before_the_recording_is_read(recording, capsys, monkeypatch):
    import hylos_sim.record.readback as readback

    monkeypatch.setattr(readback, "RecordingReader", lambda *a, **k: pytest.fail("the recording was read"))
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    line = refused(capsys, monkeypatch, recording.parent, "inspect", recording.name, "--plot", "p.png")
    assert line == "hylos-sim: error: --plot p.png: needs matplotlib, which is not installed: pip install matplotlib"
    monkeypatch.setitem(sys.modules, "av", None)
    line = refused(capsys, monkeypatch, recording.parent, "inspect", recording.name, "--video", "v.mp4")
    assert line == "hylos-sim: error: --video v.mp4: needs PyAV, which is not installed: pip install av"


def test_a_path_fault_is_reported_before_a_missing_package(tmp_path, monkeypatch):
    """The message does not depend on what is installed when the path is wrong anyway."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(HylosError, match=r"is written as \.png, \.pdf or \.svg \(got '\.jpg'\)$"):
        preflight([Output("--plot", tmp_path / "p.jpg", FILE, suffixes=PLOT_SUFFIXES, needs=("matplotlib",))])
    with pytest.raises(HylosError, match=r"folder .* does not exist$"):
        preflight([Output("--plot", tmp_path / "no" / "p.png", FILE, suffixes=PLOT_SUFFIXES, needs=("matplotlib",))])
    for path in (tmp_path / "p.png", "-"):  # standard output too
        with pytest.raises(HylosError, match="needs matplotlib"):
            preflight([Output("--plot", path, STREAM, suffixes=PLOT_SUFFIXES, needs=("matplotlib",))])


# --- the commands' shape -----------------------------------------------------------------------------

PENDING = {"sweep.py", "check.py"}  # issue 32: their split is the campaign engine's branch; remove when merged


def test_no_function_of_the_commands_is_over_60_lines():
    long = []
    for path in [*sorted((ROOT / "hylos_sim" / "commands").glob("*.py")), ROOT / "hylos_sim" / "cli.py"]:
        if path.name in PENDING:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 60:
                long.append(f"{path.name}:{node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not long, long


def test_the_commands_run_from_python_without_argparse(recording, tmp_path, capsys, monkeypatch):
    """A Python caller's way in: a frozen options object and a plain function, no argparse."""
    import dataclasses

    from hylos_sim.commands.inspect import InspectOptions, inspect_command
    from hylos_sim.commands.listing import ListOptions, listing
    from hylos_sim.commands.run import RunOptions, run_command

    monkeypatch.chdir(tmp_path)
    opts = RunOptions(scenario="flat_line", overrides={"run.duration": 0.3}, rrd="py.rrd", json="py.json", quiet=True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.quiet = False
    assert run_command(opts) == 0
    assert json.loads((tmp_path / "py.json").read_text())["as_run"]["run"]["duration"] == 0.3
    assert inspect_command(InspectOptions(recording="py.rrd", compare=recording)) == 0
    out = capsys.readouterr().out
    assert "py.rrd: scenario flat_line (complete, 0.3 of 0.3 s)" in out and "the two runs' scenarios are the same" in out
    assert "flat_line" in listing(ListOptions()) and "sim_time_s" in listing(ListOptions(metrics=True))
