"""Shared test helpers. No test waits on the clock: a child process is waited on through a line
it prints (:class:`Lines`), a file, or its exit; a timeout here only keeps a broken test from
hanging, and is at least 10x what the wait takes on a loaded machine."""

import contextlib
import signal
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hylos_sim.control.kinematics import LEGS
from hylos_sim.plant.model import Indices, build_model, robot_params
from hylos_sim.scenario import SCENARIO_DIR

FLAT = SCENARIO_DIR / "flat_line.toml"


def ctrl_c_works() -> None:
    """A ``preexec_fn``: the child starts with SIGINT at its default and unblocked, whatever this
    process holds (a job started in the background has it ignored, and a child inherits that)."""
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Lines:
    """A child's text stream read line by line on a thread of its own, so that a test can wait
    for a line (a readiness message) without a sleep, then take the whole output at the end.
    Nothing else may read the stream: wait for the child with ``wait()``, not ``communicate()``."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._ended = False
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        try:
            for line in stream:
                with self._cond:
                    self.lines.append(line)
                    self._cond.notify_all()
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    def _seen(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def wait_for(self, text: str, timeout: float = 120.0) -> bool:
        """Block until a line containing ``text`` arrives; False when the stream ends first (or
        after ``timeout`` s, a guard against a hang only)."""
        with self._cond:
            self._cond.wait_for(lambda: self._ended or self._seen(text), timeout)
            return self._seen(text)

    def text(self, timeout: float = 120.0) -> str:
        """Everything the stream carried, once it has ended (call after the child exited)."""
        self._thread.join(timeout)
        with self._cond:
            return "".join(self.lines)


def write_controller(folder: Path, body: str, module: str = "faulty") -> None:
    """A controller module ``<module>.py`` with class ``Faulty`` whose ``step`` runs ``body`` (tick k)."""
    (folder / f"{module}.py").write_text(
        "import os, signal, sys, threading, time\nimport numpy as np\n"
        "from hylos_sim.control.paper import PaperController\n"
        "class Faulty:\n"
        "    def __init__(self, context):\n"
        "        self.inner = PaperController(context)\n"
        "        self.k = 0\n"
        "    def step(self, m):\n"
        "        k = self.k\n"
        "        self.k += 1\n"
        + "".join(f"        {ln}\n" for ln in body.splitlines())
        + "        return self.inner.step(m)\n")


def faulty_scenario(folder: Path, body: str, duration: float = 1.0) -> Path:
    """flat_line with the controller ``faulty:Faulty`` (the paper's, plus ``body`` at each tick)."""
    write_controller(folder, body)
    sc = folder / "faulty_run.toml"
    text = FLAT.read_text().replace("duration = 20.0", f"duration = {duration}")
    sc.write_text(text + '\n[controller]\nclass = "faulty:Faulty"\n')
    return sc


# a controller body that stops at tick 5 (t = 0.5 s) until a signal ends the run, saying so on stderr
HOLD_AT_TICK_5 = ("if k == 5:\n"
                  "    print('faulty: holding at tick 5', file=sys.stderr, flush=True)\n"
                  "    time.sleep(600)")


@pytest.fixture(scope="session")
def flat_model():
    return build_model(None, 0.001)


@pytest.fixture(scope="session")
def params(flat_model):
    return robot_params(flat_model)


def random_configuration(params, rng):
    """Random leg angles inside a well-conditioned part of the joint ranges, and a random steering."""
    alpha = rng.uniform(-0.3, 0.9, 4)
    beta = rng.uniform(0.6, 1.9, 4)
    gamma = rng.uniform(-1.0, 1.0, 4)
    return alpha, beta, gamma


def set_configuration(m, d, alpha, beta, gamma, quat=(1, 0, 0, 0), pos=(0.0, 0.0, 0.5)):
    idx = Indices(m)
    d.qpos[:] = m.qpos0
    d.qpos[idx.root_qpos:idx.root_qpos + 3] = pos
    d.qpos[idx.root_qpos + 3:idx.root_qpos + 7] = np.asarray(quat) / np.linalg.norm(quat)
    for i, leg in enumerate(LEGS):
        d.qpos[m.joint(f"{leg}_alpha").qposadr[0]] = alpha[i]
        d.qpos[m.joint(f"{leg}_beta").qposadr[0]] = beta[i]
        d.qpos[m.joint(f"{leg}_gamma").qposadr[0]] = gamma[i]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    return idx


@contextlib.contextmanager
def dask_executor(workers: int = 1):
    """An embedded Dask cluster on this machine (single-threaded worker processes, loopback only)
    for the duration of a block, shut down after it: the executor a sweep's ``--address`` gives."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=40)  # any free loopback port
    client = Client(cluster)
    ex = client.get_executor(pure=False)
    try:
        yield ex
    finally:
        ex.shutdown(wait=False)
        client.close()
        cluster.close()


@pytest.fixture
def cli(capsys):
    """``hylos-sim`` called in-process (``hylos_sim.cli.main``): ``cli(*args) -> (code, stdout, stderr)``,
    with the signal handlers the CLI installs put back after each call."""
    import signal

    from hylos_sim.cli import main

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def call(*args):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse's usage errors: the exit code a subprocess would give
            code = exc.code
        finally:
            for s, h in saved.items():
                signal.signal(s, h)
        out = capsys.readouterr()
        return code, out.out, out.err

    return call
