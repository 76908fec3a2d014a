import contextlib
import signal

import mujoco
import numpy as np
import pytest

from hylos_sim.control.kinematics import LEGS
from hylos_sim.plant.model import Indices, build_model, robot_params


def ctrl_c_works() -> None:
    """A ``preexec_fn``: the child starts with SIGINT at its default and unblocked, whatever this
    process holds (a job started in the background has it ignored, and a child inherits that)."""
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    signal.signal(signal.SIGINT, signal.SIG_DFL)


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
