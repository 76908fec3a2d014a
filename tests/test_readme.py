"""The README's commands, run in order as written, in a fresh copy of the checkout (issue 25).

Every line of the README's ``bash`` blocks is a command (blank and comment-only lines are not),
read as ``.ci/run`` reads the Quick start. Each is one test here, run with ``bash -c`` in a copy of
the checkout's tracked files (``git ls-files``: a fresh clone of the working tree, no output of an
earlier run in it), in README order; a test run alone (``-k``) first runs the commands before it,
as a user would have. A python or TOML block whose first line names a file (``# my_controller.py``)
is saved under that name when the test reaches it, as the README asks a reader to. A command passes
when it exits 0 and every file it names as an output (``--json``, ``--plot``, ...) is there.

What is altered, and why:

- Quick start, first command: run as written, except that between its ``python3 -m venv .venv``
  and the rest the new venv gets a ``.pth`` file putting this environment's installed packages
  after its own (hylos-sim's own entries left out), so that its ``pip install -c constraints.txt
  -e .`` finds mujoco, numpy, rerun-sdk, ... installed and downloads nothing: from the index they
  would be downloaded again on every run (pip's cache keeps nothing on this machine), about 90 s
  and a network dependency. Everything after it runs in that venv, as after its
  ``. .venv/bin/activate``, with this environment's bin folder next on PATH.
- Quick start, second command: not run. It is this test suite; ``.ci/run`` runs that very line
  (asserted: ``.ci/run --print``), and here it would run itself.
- Install from a wheel: its block runs in a venv of its own (packages borrowed the same way), so
  that its ``pip install dist/...whl`` installs the wheel, and nothing else, without replacing the
  editable install the other commands use.
- ``rerun RUN.rrd`` and ``run ... --spawn`` open a desktop viewer, which stays open for a person to
  close: never run here. Headless, ``rerun --version`` and ``rerun rrd verify RUN.rrd`` (the
  viewer's own loader) run instead, and ``--spawn`` is run as written and must be refused before
  anything is simulated (exit 2); both are then reported as skipped, with what was checked.
- ``--serve``: started as written, waited on until it prints that the viewer is up (no sleep), its
  page fetched, then stopped with SIGINT to its process group (a terminal's Ctrl-C): exit 0.
  BROWSER=true, so that no browser is opened where there is one.

The full ``hylos-sim check`` is the suite's only run of every shipped scenario's gates over its
seeds (tests/test_scenarios.py runs each over one seed, and flat_line alone over its seeds through
``hylos_sim.testing``): its test asserts that every scenario ran over its ``bounds.seeds.count`` (at
least 20) seeds, was judged on every seed and on the median, and held every gate.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import Lines, ctrl_c_works

REPO = Path(__file__).resolve().parent.parent
HANG = 3600.0  # s: a guard against a hung command only (the longest, the full check, takes 3.5 min)
OUTPUT_FLAGS = ("--json", "--plot", "--junit", "--markdown", "--save-baseline", "--rrd")  # each followed by a file
DISPLAY = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@dataclass(frozen=True)
class Step:
    """A README command (``kind`` "bash") or a file the README shows to save (``kind`` "file")."""

    section: str
    block: int  # which fenced block, counted over the whole README
    kind: str
    text: str  # the command, or the file's content
    name: str = ""  # the file's name


def readme_steps(text: str) -> list[Step]:
    """The bash commands and named files of a README, in order."""
    steps, section, fence, lines, block = [], "", None, [], -1
    for line in text.splitlines():
        if fence is None:
            if line.startswith("```"):
                fence, lines, block = line[3:].strip(), [], block + 1
            elif re.match(r"#+ ", line):
                section = line.lstrip("#").strip()
            continue
        if not line.startswith("```"):
            lines.append(line)
            continue
        if fence == "bash":
            joined = "\n".join(lines).replace("\\\n", " ")  # a continued line is one command
            steps += [Step(section, block, "bash", ln.strip()) for ln in joined.splitlines()
                      if ln.strip() and not ln.strip().startswith("#")]
        elif fence in ("python", "toml") and lines and (m := re.match(r"# ([\w.-]+\.(?:py|toml))\b", lines[0])):
            steps.append(Step(section, block, "file", "\n".join(lines) + "\n", m.group(1)))
        fence = None
    return steps


STEPS = readme_steps((REPO / "README.md").read_text())
COMMANDS = [s for s in STEPS if s.kind == "bash"]


def _id(step: Step) -> str:
    same = [s for s in COMMANDS if s.section == step.section]
    return f"{re.sub(r'[^a-z0-9]+', '-', step.section.lower()).strip('-')}-{same.index(step) + 1}"


def bare(command: str) -> str:
    """A command without its trailing comment."""
    return re.split(r"\s#", command, maxsplit=1)[0].strip()


def ci_command() -> str:
    """The README command .ci/run runs (the suite), as .ci/run reads it."""
    r = subprocess.run(["bash", str(REPO / ".ci" / "run"), "--print"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def wheel_block() -> int:
    (block,) = {s.block for s in COMMANDS if re.search(r"\bpip install dist/", s.text)}
    return block


# --- environments --------------------------------------------------------------------------------

OWN = re.compile(r"(__editable__[._]+)?hylos[_-]sim(?![a-z])", re.I)  # its package, dist-info, editable finder and .pth


def borrowed_packages(where: Path) -> Path:
    """A folder of links to this environment's installed packages, hylos-sim's own left out (pip
    in a venv borrowing them then sees no hylos-sim installed)."""
    where.mkdir()
    for site in dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]):
        for entry in Path(site).iterdir():
            if not OWN.match(entry.name) and entry.name != "__pycache__" and not (where / entry.name).exists():
                (where / entry.name).symlink_to(entry)
    return where


def borrow(venv: Path, packages: Path) -> None:
    """Put ``packages`` on the venv's path after its own site-packages (a .pth path line: the .pth
    files inside ``packages`` are not run)."""
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True, timeout=120).stdout.strip()
    Path(site, "borrowed-packages.pth").write_text(f"{packages}\n")


def environment(bin_first: Path | None, venv: Path | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    path = [str(Path(sys.executable).parent), env.get("PATH", os.defpath)]  # this environment's bin first
    if bin_first is not None:
        path.insert(0, str(bin_first))
    env["PATH"] = os.pathsep.join(path)
    if venv is not None:
        env["VIRTUAL_ENV"] = str(venv)  # as its bin/activate sets it
    env["BROWSER"] = "true"  # --serve opens no browser
    return env


# --- the run -------------------------------------------------------------------------------------

def bash(command: str, cwd: Path, env: dict, timeout: float = HANG) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", command], cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=timeout, preexec_fn=ctrl_c_works)


def explain(step: Step, r, why: str = "") -> str:
    tail = "\n".join(r.stdout.splitlines()[-40:]) if r is not None else ""
    code = f" (exit {r.returncode})" if r is not None else ""
    return f"README command in '{step.section}' failed{code}{': ' + why if why else ''}:\n  {step.text}\n{tail}"


class Readme:
    """The copy of the checkout and the state the commands leave, shared by the tests in order."""

    def __init__(self, root: Path):
        self.root = root
        self.work = root / "clone"
        files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True, timeout=120).stdout
        for name in filter(None, files.decode().split("\0")):
            src = REPO / name
            if src.is_file() or src.is_symlink():  # a tracked file deleted in the working tree is left out
                (self.work / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, self.work / name, follow_symlinks=False)
        self.packages = borrowed_packages(root / "packages")
        self.venv = self.work / ".venv"  # the Quick start's
        self.wheel_venv = root / "wheel-venv"
        self.suite = ci_command()
        self.wheel_block = wheel_block()
        self.done: dict[int, str | None] = {}  # step index -> None (passed), "skip: ..." or "fail: ..."
        self.log: list[str] = []

    def env(self, step: Step) -> dict:
        if step.block == self.wheel_block:
            return environment(self.wheel_venv / "bin", self.wheel_venv)
        return environment(self.venv / "bin", self.venv)

    def upto(self, index: int) -> list[str]:
        """Run the steps before ``index`` that have not run; what failed among them."""
        for j, step in enumerate(STEPS[:index]):
            if j not in self.done:
                try:
                    self.step(step)
                    self.done[j] = None
                except pytest.skip.Exception as exc:
                    self.done[j] = f"skip: {exc}"
                except (AssertionError, pytest.fail.Exception, subprocess.SubprocessError, OSError) as exc:
                    self.done[j] = f"fail: {str(exc).splitlines()[0]}"
        return [f"{STEPS[j].text}: {v}" for j, v in sorted(self.done.items()) if v and v.startswith("fail")]

    def step(self, step: Step) -> None:
        if step.kind == "file":
            (self.work / step.name).write_text(step.text)
            return
        start, cpu = time.perf_counter(), _children_cpu()
        try:
            self._command(step)
        finally:  # the CPU time of the processes it ran (ended and waited for): a loaded machine's wall time varies
            self.log.append(f"{time.perf_counter() - start:7.1f} s {_children_cpu() - cpu:7.1f} s  {step.text}")

    def _command(self, step: Step) -> None:
        c = step.text
        if c == self.suite:
            pytest.skip(f"`{c}`: the test suite itself, which .ci/run runs (run here, it would run itself)")
        if c.startswith("python3 -m venv .venv && "):
            return self._venv(step)
        if step.block == self.wheel_block and not self.wheel_venv.exists():
            subprocess.run([sys.executable, "-m", "venv", str(self.wheel_venv)], check=True, timeout=HANG)
            borrow(self.wheel_venv, self.packages)
        if "pip install" in c and step.block != self.wheel_block:
            pytest.fail(f"`{c}`: a pip install this test does not know how to run apart from its own environment")
        if c.split()[0] == "rerun":
            return self._viewer(step)
        if " --spawn" in c:
            return self._spawn(step)
        if " --serve" in c:
            return self._serve(step)
        r = bash(c, self.work, self.env(step))
        assert r.returncode == 0, explain(step, r)
        self._outputs(step, r)
        if step.block == self.wheel_block and re.search(r"\bpip install dist/", c):
            self._wheel_installed(step)
        if re.fullmatch(r"hylos-sim check(\s+--no-rrd)?", bare(c)):
            every_scenario_held_its_gates(step, r)

    def _outputs(self, step: Step, r) -> None:
        """Every file the command names as an output, and every recording it says it wrote, is there."""
        named = re.findall(rf"(?<!\S)({'|'.join(OUTPUT_FLAGS)}) ([^\s-]\S*)", bare(step.text))
        named += [("recording", name) for name in re.findall(r"^recording: (\S+)$", r.stdout, re.M)]
        for flag, name in named:
            f = self.work / name
            assert f.is_file() and f.stat().st_size > 0, explain(step, r, f"it wrote no {name} ({flag})")
        for folder in re.findall(r"(?<!\S)-w (\S+)", bare(step.text)):
            assert any((self.work / folder).glob("*.whl")), explain(step, r, f"no wheel in {folder}/")

    def _venv(self, step: Step) -> None:
        first, rest = step.text.split(" && ", 1)
        r = bash(first, self.work, environment(None, None))
        assert r.returncode == 0, explain(step, r, f"`{first}`")
        borrow(self.venv, self.packages)
        r = bash(rest, self.work, environment(None, None))
        assert r.returncode == 0, explain(step, r)
        self._outputs(step, r)
        where = self._python(self.venv, "import hylos_sim; print(hylos_sim.__file__)")  # the copy's own code
        assert Path(where).resolve().is_relative_to(self.work.resolve()), explain(step, r, f"hylos_sim from {where}")
        exe = shutil.which("hylos-sim", path=self.env(step)["PATH"])
        assert exe and Path(exe).parent == self.venv / "bin", explain(step, r, f"the next commands' hylos-sim is {exe}")

    def _python(self, venv: Path, code: str) -> str:
        r = subprocess.run([str(venv / "bin" / "python"), "-c", code], capture_output=True, text=True, cwd=self.root,
                           env=environment(venv / "bin", venv), timeout=HANG)
        assert r.returncode == 0, r.stderr
        return r.stdout.strip()

    def _wheel_installed(self, step: Step) -> None:
        """The wheel's hylos-sim is the one the block's next commands run, not the editable one."""
        env = self.env(step)
        exe = shutil.which("hylos-sim", path=env["PATH"])
        assert exe and Path(exe).parent == self.wheel_venv / "bin", f"{step.text}: hylos-sim is {exe}"
        where = Path(self._python(self.wheel_venv, "import hylos_sim; print(hylos_sim.__file__)")).resolve()
        assert where.is_relative_to(self.wheel_venv.resolve()) and "site-packages" in where.parts, where

    def _viewer(self, step: Step) -> None:
        env = self.env(step)
        rerun = shutil.which("rerun", path=env["PATH"])
        assert rerun, f"{step.text}: no `rerun` executable on PATH"
        r = bash("rerun --version", self.work, env, timeout=300)
        assert r.returncode == 0 and r.stdout.startswith("rerun"), explain(step, r, "`rerun --version`")
        files = [a for a in bare(step.text).split()[1:] if a.endswith(".rrd")]
        for f in files:
            r = bash(f"rerun rrd verify {f}", self.work, env, timeout=HANG)
            assert r.returncode == 0, explain(step, r, f"`rerun rrd verify {f}`")
        pytest.skip(f"`{bare(step.text)}`: opens a desktop viewer that stays open for a person "
                    f"to close{'' if DISPLAY else ' (and there is no display)'}; checked instead: `rerun --version`"
                    + "".join(f", `rerun rrd verify {f}`" for f in files))

    def _spawn(self, step: Step) -> None:
        short = bare(step.text)
        if DISPLAY:
            pytest.skip(f"`{short}`: spawns a desktop viewer that stays open for a person to close")
        before = {p: p.stat().st_mtime_ns for p in self.work.glob("*.rrd")}
        r = bash(step.text, self.work, self.env(step), timeout=HANG)
        lines = r.stdout.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "--spawn: no display" in lines[0], explain(
            step, r, "headless, --spawn must be refused before the run (exit 2, one line)")
        assert {p: p.stat().st_mtime_ns for p in self.work.glob("*.rrd")} == before, "a refused --spawn wrote a recording"
        pytest.skip(f"`{short}`: needs a display for the viewer it spawns; checked instead: headless it is "
                    "refused before anything is simulated (exit 2, one line)")

    def _serve(self, step: Step) -> None:
        proc = subprocess.Popen(["bash", "-c", step.text], cwd=self.work, env=self.env(step), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                preexec_fn=ctrl_c_works, start_new_session=True)
        lines = Lines(proc.stdout)
        try:
            up = lines.wait_for("serving the web viewer at ", timeout=600)
            assert up, explain(step, None, f"it never said the viewer was up:\n{''.join(lines.lines)[-3000:]}")
            url = next(ln for ln in lines.lines if "serving the web viewer at " in ln).split(" at ")[1].split()[0]
            with urllib.request.urlopen(url, timeout=60) as page:
                assert page.status == 200 and b"<html" in page.read().lower(), url
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C at a terminal: the foreground process group
            code = proc.wait(timeout=120)
            assert code == 0, explain(step, None, f"exit {code} after Ctrl-C:\n{lines.text()[-3000:]}")
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def every_scenario_held_its_gates(step: Step, r) -> None:
    """``hylos-sim check`` with no names: every shipped scenario over its ``bounds.seeds.count`` (at
    least 20) seeds, each judged on every seed and on its median, and every gate held."""
    from hylos_sim.gating.check import resolve
    from hylos_sim.scenario import load_scenario

    counts = {path.stem: load_scenario(path).bounds.seeds.count for _, path in resolve([])}
    assert counts and min(counts.values()) >= 20, counts
    out = r.stdout
    names = re.search(r"^hylos-sim check: (\d+) scenario\(s\) \((.*)\), (\d+) run\(s\)$", out, re.M)
    assert names and set(names.group(2).split(", ")) == set(counts), explain(step, r, "not every shipped scenario")
    m = re.search(r"^hylos-sim check: passed: (\d+) of (\d+) gates held over (\d+) run\(s\) of (\d+) scenario\(s\)", out, re.M)
    assert m and m.group(1) == m.group(2), explain(step, r, "not every gate held")
    assert (int(m.group(3)), int(m.group(4))) == (sum(counts.values()), len(counts)), explain(step, r, "not every seed ran")
    for name in counts:
        stats = {s for s in ("every seed", "median") if re.search(rf"^{name}\s+\S+\s+{s}\s", out, re.M)}
        assert stats == {"every seed", "median"}, explain(step, r, f"{name}: judged by {stats or 'nothing'}")


@pytest.fixture(scope="module")
def readme(tmp_path_factory):
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout: the fresh copy is made of its tracked files")
    state = Readme(tmp_path_factory.mktemp("readme"))
    yield state
    print("\nREADME commands, in order (wall, CPU):\n" + "\n".join(state.log))


def test_the_readme_has_what_the_suite_relies_on():
    """The Quick start's second command is the one .ci/run runs; one ``hylos-sim check`` names no
    scenario (the suite's only gate run of every scenario over its seeds); the wheel is installed
    in one block."""
    assert COMMANDS[1].text == ci_command() and COMMANDS[1].section == "Quick start"
    assert COMMANDS[0].text.startswith("python3 -m venv .venv && ")
    assert any(re.fullmatch(r"hylos-sim check(\s+--no-rrd)?", bare(c.text)) for c in COMMANDS)
    wheel_block()


@pytest.mark.parametrize("index", [i for i, s in enumerate(STEPS) if s.kind == "bash"], ids=[_id(s) for s in COMMANDS])
def test_readme_command(readme, index):
    failed = readme.upto(index)
    try:
        readme.step(STEPS[index])
        readme.done[index] = None
    except AssertionError as exc:
        readme.done[index] = "fail"
        if failed:
            raise AssertionError(f"{exc}\n(commands before it that failed: {failed})") from None
        raise
    except pytest.skip.Exception:
        readme.done[index] = "skip"
        raise
    except BaseException:
        readme.done[index] = "fail"
        raise
