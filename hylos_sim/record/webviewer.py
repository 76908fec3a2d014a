"""Rerun's web viewer served from this machine: ``hylos-sim run --serve`` and ``inspect --serve``.

As ``rerun [RUN.rrd] --web-viewer`` does: a child ``rerun`` process hosts a gRPC server (the run
streams into it, or it serves the recording's file) and the web viewer over HTTP, on loopback
only, and opens the browser where there is one. The web viewer's port is :data:`WEB_PORT`, or a
free one when that is taken; the gRPC port is a free one. The server keeps what it was sent, so a
browser opened late still gets the whole run. Ctrl-C (or SIGTERM) stops it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import quote

from ..errors import HylosError
from .readback import rerun_command


def rerun_cli() -> str | None:
    """The ``rerun`` binary of rerun-sdk itself where it is found (``bin/rerun`` is a Python wrapper
    that runs it as a child: stopping the wrapper would leave the server running), else that wrapper."""
    try:
        import rerun_cli as package

        exe = Path(package.__file__).with_name("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe)
    except ImportError:
        pass
    return rerun_command()

WEB_PORT = 9090  # Rerun's own default
BIND = "127.0.0.1"
START_TIMEOUT = 60.0  # s: the longest the viewer is given to answer on its ports


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind((BIND, port))
        except OSError:
            return False
    return True


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((BIND, 0))
        return s.getsockname()[1]


def _answers(port: int) -> bool:
    try:
        with socket.create_connection((BIND, port), timeout=1.0):
            return True
    except OSError:
        return False


class WebViewer:
    """A running web viewer; :meth:`stop` ends it. ``files``: recordings (and blueprints, ``.rbl``) to
    serve; none: it waits for a run to stream into it."""

    def __init__(self, *files: Path, web_port: int = WEB_PORT, open_browser: bool = True):
        cli = rerun_cli()
        if cli is None:
            raise HylosError("--serve: no `rerun` executable (it is installed with rerun-sdk)")
        self.web_port = web_port if web_port and _port_free(web_port) else _free_port()
        self.grpc_port = _free_port()
        cmd = [cli, *map(str, files), "--web-viewer", "--bind", BIND,
               "--port", str(self.grpc_port), "--web-viewer-port", str(self.web_port)]
        env = dict(os.environ)
        if not open_browser:
            env["BROWSER"] = "true"  # the browser it would open: `true URL`, which does nothing
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, errors="replace", env=env, start_new_session=True)
        self._last = []  # the child's last log lines, for an error message
        threading.Thread(target=self._drain, daemon=True).start()
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise

    def _drain(self) -> None:
        for line in self.proc.stderr:
            self._last = (self._last + [line.strip()])[-5:]

    def _wait_ready(self) -> None:
        end = time.monotonic() + START_TIMEOUT
        while not (_answers(self.web_port) and _answers(self.grpc_port)):
            if self.proc.poll() is not None:
                why = next((ln for ln in reversed(self._last) if "ERROR" in ln or "rror" in ln), self._last[-1] if self._last else "")
                raise HylosError(f"--serve: the web viewer stopped at start (exit {self.proc.returncode}): {why}".rstrip(": "))
            if time.monotonic() > end:
                raise HylosError(f"--serve: the web viewer did not answer on ports {self.web_port} and {self.grpc_port} "
                                 f"within {START_TIMEOUT:g} s")
            time.sleep(0.05)

    @property
    def grpc_url(self) -> str:
        """Where a run streams to (``--connect``)."""
        return f"rerun+http://{BIND}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """The page to open in a browser."""
        return f"http://{BIND}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def wait(self) -> None:
        """Serve until the viewer ends (Ctrl-C or SIGTERM raise in the caller: :func:`serve` stops there)."""
        self.proc.wait()

    def stop(self) -> None:
        """End the viewer's process group (its own session: the viewer and any child it started)."""
        for sig, timeout in ((signal.SIGTERM, 10), (signal.SIGKILL, None)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=timeout)
                break
            except subprocess.TimeoutExpired:
                continue
        self.proc.wait()


def serve(options, command, recording_of=None) -> int:
    """Run ``command(options)`` with the web viewer: before it, streaming the run into it (``run``), or
    after it, serving the file ``recording_of(options)`` names (``inspect``); then serve until Ctrl-C.
    ``options``: a dataclass with ``serve`` (and for ``run`` ``connect`` and ``spawn``), given to
    ``command`` with ``serve`` off (and ``connect`` the viewer's address)."""
    import dataclasses

    if getattr(options, "connect", None) or getattr(options, "spawn", False):
        raise HylosError("--serve: the run streams to one viewer: give --serve, --spawn or --connect, not two")
    options = dataclasses.replace(options, serve=False)
    viewer = None
    try:
        if recording_of is None:
            viewer = WebViewer()
            options = dataclasses.replace(options, connect=viewer.grpc_url)
            print(f"hylos-sim: web viewer: {viewer.url}", file=sys.stderr, flush=True)
        code = command(options)
        if recording_of is not None:
            viewer = WebViewer(Path(recording_of(options)))
        try:  # from the line that says "until Ctrl-C" on (a reader may act on it at once), Ctrl-C is the
            # way out, exiting as the command did
            print(f"hylos-sim: serving the web viewer at {viewer.url} until Ctrl-C", file=sys.stderr, flush=True)
            viewer.wait()
        except KeyboardInterrupt:
            pass
        return code
    finally:
        if viewer is not None:
            viewer.stop()
