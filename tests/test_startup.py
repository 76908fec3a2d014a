"""A lean start-up: each command imports only what it needs (checked in a fresh interpreter)."""

import json
import os
import subprocess
import sys

import pytest

from hylos_sim.scenario import SCENARIO_DIR

HEAVY = ("mujoco", "scipy", "rerun", "distributed", "dask", "pandas", "pyarrow", "matplotlib")

PROBE = """
import contextlib, io, json, os, sys
from hylos_sim.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        main(sys.argv[1:])
    except SystemExit:
        pass
print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} | {"MUJOCO_GL=" + os.environ.get("MUJOCO_GL", "")})))
"""


def imported(tmp_path, *argv, env=None) -> set[str]:
    """The top-level modules a command imported, and ``MUJOCO_GL=<value>`` as it left the environment."""
    out = subprocess.run([sys.executable, "-c", PROBE, *map(str, argv)], capture_output=True, text=True,
                         cwd=tmp_path, check=True, env=env)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("argv", [("list",), ("list", "--metrics"), ("--help",), ("sweep", "--help")])
def test_listing_and_help_import_nothing_heavy(tmp_path, argv):
    assert not imported(tmp_path, *argv) & set(HEAVY)


def test_run_without_recording_imports_neither_rerun_nor_dask_nor_pandas(tmp_path):
    mods = imported(tmp_path, "run", SCENARIO_DIR / "flat_line.toml", "--no-rrd", "--quiet", "--set", "run.duration=0.3")
    assert "mujoco" in mods  # it did run
    assert not mods & {"rerun", "distributed", "dask", "pandas", "pyarrow", "matplotlib"}


def test_simulating_commands_load_mujoco_without_opengl_and_leave_mujoco_gl_alone(tmp_path):
    """MuJoCo's import loads GLFW when MUJOCO_GL is unset; the CLI renders nothing unless a video is
    asked for, so it imports MuJoCo with no backend and unsets the variable again. A value the
    user set is kept, and MuJoCo loads that backend."""
    run = ("run", SCENARIO_DIR / "flat_line.toml", "--no-rrd", "--quiet", "--set", "run.duration=0.1")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    mods = imported(tmp_path, *run, env=env)
    assert "mujoco" in mods and "glfw" not in mods and "MUJOCO_GL=" in mods
    mods = imported(tmp_path, *run, env={**env, "MUJOCO_GL": "glfw"})
    assert "glfw" in mods and "MUJOCO_GL=glfw" in mods
