"""Where a campaign's batches run: worker processes forked from this one (:func:`local_pool`), or a
Dask scheduler (:func:`remote_executor`). Each gives a ``concurrent.futures`` executor and its
close function (``close(abort=True)`` on Ctrl-C: the running batches are stopped, not waited for).
"""

from __future__ import annotations

import concurrent.futures as cf
from typing import Any

from ..errors import EXIT_STOPPED, HylosError

CONNECT_TIMEOUT = 10.0  # s: the longest the connection to a Dask scheduler is waited for
CLOSE_TIMEOUT = 5.0  # s: the longest a client whose scheduler is gone is waited for as it closes
QUIET_LOGGERS = ("distributed", "tornado", "asyncio")  # a lost scheduler's tracebacks, logged by the client's loop


class ExecutorLost(HylosError):
    """The executor itself went away mid-sweep (its Dask scheduler lost): the sweep stops there,
    exit 3 (:data:`hylos_sim.errors.EXIT_STOPPED`: what ran is kept, in runs.jsonl, and a resume
    does the rest). Unlike a run that kills its worker, recorded as lost and the sweep going on."""

    exit_code = EXIT_STOPPED


def lost(executor: cf.Executor, exc: BaseException) -> str | None:
    """Why a batch's failure ``exc`` means the executor is gone (one line naming it), or None: the
    batch alone failed. Only an executor that can tell (:class:`RemoteExecutor`) is ever gone."""
    tell = getattr(executor, "lost", None)
    return tell(exc) if tell is not None else None


class RemoteExecutor(cf.Executor):
    """The executor of a Dask client (``Client.get_executor``) that can tell when its scheduler is
    gone (:meth:`lost`), and keeps distributed's loggers quiet meanwhile: a lost scheduler made the
    client's event loop log asyncio tracebacks onto the sweep's one-line error."""

    def __init__(self, client, address: str):
        self.client, self.address = client, address
        self.inner = client.get_executor(pure=False)
        self._levels = _quiet(QUIET_LOGGERS)
        self.gone = False
        try:  # the batches the cluster runs at once (the campaign's tail is split for them)
            self.workers = max(1, sum(client.nthreads().values()))
        except Exception:  # a scheduler that will not say: the plan's default
            self.workers = None

    def submit(self, fn, /, *args, **kwargs):
        return self.inner.submit(fn, *args, **kwargs)

    def lost(self, exc: BaseException) -> str | None:
        """The client cancels every future when its connection to the scheduler breaks (and tries
        to connect again for CONNECT_TIMEOUT): a cancelled batch, or a client no longer running,
        is the scheduler lost."""
        status = getattr(self.client, "status", "running")
        if isinstance(exc, cf.CancelledError) or status != "running":
            self.gone = True
            return f"--address {self.address}: the connection to the Dask scheduler was lost mid-sweep"
        return None

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self.close()

    def close(self, abort: bool = False) -> None:
        """The futures not done are cancelled on the cluster and the client closed; a client whose
        scheduler is gone is closed without waiting for it (at most CLOSE_TIMEOUT), quietly."""
        if self.gone or self.client.status != "running":
            self.gone = True
            try:
                self.client.close(timeout=CLOSE_TIMEOUT)
            except Exception:  # a client that cannot even close: the sweep is stopping anyway
                pass
            return  # the loggers stay quiet: the client's loop may still log as the process ends
        try:
            self.inner.shutdown(wait=False)
            self.client.close()
        finally:
            _restore(self._levels)


def _quiet(names) -> dict:
    """Silence the loggers ``names`` and those below them; their levels before, to restore."""
    import logging

    levels = {}
    for name in [*names, *(n for n in logging.root.manager.loggerDict if n.split(".")[0] in names)]:
        logger = logging.getLogger(name)
        levels.setdefault(name, logger.level)
        logger.setLevel(logging.CRITICAL + 1)
    return levels


def _restore(levels: dict) -> None:
    import logging

    for name, level in levels.items():
        logging.getLogger(name).setLevel(level)


def remote_executor(address: str, timeout: float = CONNECT_TIMEOUT):
    """An executor on the Dask scheduler at ``address`` (:class:`RemoteExecutor`) and its close
    function; a one-line HylosError when none answers within ``timeout`` (something else
    listening there, an HTTP server say, included)."""
    import threading

    from distributed import Client

    box: dict[str, Any] = {}

    def connect():
        try:
            box["client"] = Client(address, timeout=f"{timeout}s")
        except BaseException as exc:  # reported by the caller
            box["error"] = exc

    worker = threading.Thread(target=connect, name="dask-connect", daemon=True)
    worker.start()
    worker.join(timeout + 2.0)
    if "client" in box:
        executor = RemoteExecutor(box["client"], address)
        return executor, executor.close
    why = box.get("error")
    why = f"{type(why).__name__}: {str(why).splitlines()[0] if str(why) else ''}" if why is not None else f"no answer within {timeout:g} s"
    raise HylosError(f"--address {address}: no Dask scheduler answered ({why})")


def _quiet_worker(parent: int | None = None) -> None:
    """A worker process leaves Ctrl-C to the CLI, which stops it (``close(abort=True)``), and dies
    without a traceback when stopped: SIGINT ignored (a terminal sends it to the whole process
    group), SIGTERM at its default (the CLI's handler, inherited by the fork, would raise). It
    dies with its sweep: on Linux the kernel kills it when the sweep's process ends, ``kill -9``
    included (the workers lived on); ``parent``: the sweep's process id, gone already = exit now."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the pool's own checks remain
        pass
    if parent is not None and os.getppid() != parent:  # the sweep died before the kernel was told
        os._exit(1)


def local_pool(workers: int):
    """Worker processes on this machine, forked from this one (no cluster to start, no imports to
    repeat): a ``concurrent.futures`` executor and its close function. Where fork is not available,
    spawned processes."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    import os

    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_quiet_worker, initargs=(os.getpid(),))
    ex.workers = workers  # the batches it runs at once (the campaign's tail is split for them)

    def close(abort: bool = False) -> None:
        """Wait for the workers; ``abort`` (Ctrl-C): drop the batches not started and stop the
        running ones at once (their runs are not in runs.jsonl, so a resume does them again)."""
        if not abort:
            ex.shutdown(wait=True, cancel_futures=True)
            return
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(5.0)
            if proc.is_alive():  # a worker that outlived SIGTERM would keep the pool's manager waiting
                proc.kill()
                proc.join(5.0)

    return ex, close
