"""ruff, with the rules of pyproject.toml's [tool.ruff], finds nothing in the code, the tests, the
scripts, the benchmarks or the examples."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ["hylos_sim", "tests", "scripts", "benchmarks", "examples"]

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ruff") is None,
                                reason="ruff is not installed (pip install -e '.[test]' installs it)")


def ruff(*paths: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", *paths],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def test_ruff_finds_nothing():
    r = ruff(*FOLDERS, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_project_rules_find_what_they_name(tmp_path):
    """The gate can fail: with the project's pyproject.toml, an unused import (F) and a mutable
    default argument (bugbear's B006) are findings, and a zip() without strict= (B905) is not."""
    (tmp_path / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text())
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "bad.py").write_text("import os\n\n\ndef f(x=[]):\n    return list(zip(x, x))\n")
    r = ruff("tests", cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "F401" in r.stdout and "B006" in r.stdout and "B905" not in r.stdout, r.stdout
