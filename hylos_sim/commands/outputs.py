"""The output preflight every command shares: each output checked before anything runs (writable,
not a folder, not the same file as another output or an input), addresses probed, optional
packages asked for, so that a run's results are never lost to a bad path after it."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence, TextIO

from ..errors import HylosError

PROBE_TIMEOUT = 3.0  # s: the longest a viewer or scheduler address is waited for before the run


def write_json_output(path: Path, data: dict) -> None:
    """Write atomically: a results file is never left half-written; ``-`` is standard output."""
    from ..files import write_json

    write_json(path, data, "--json")


def probe(url: str, what: str, default_port: int) -> None:
    """Refuse now an address where nothing listens (a one-line error, not a hang after the run)."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(url if "://" in url else f"tcp://{url}")
        host, port = parts.hostname, parts.port or default_port
    except ValueError as exc:
        raise HylosError(f"{what} {url}: not an address ({exc})") from None
    if not host:
        raise HylosError(f"{what} {url}: not an address (no host)")
    try:
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT):
            pass
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise HylosError(f"{what} {url}: nothing answers at {host}:{port} ({why})") from None


def check_distinct(outputs: list[tuple[str, Any]], inputs: list[tuple[str, Any]]) -> None:
    """No two outputs on one file and no output on an input file (the later write would destroy the
    other), checked before the run; ``-`` (stdout) and options not given are left out."""
    seen: dict[str, str] = {}
    for flag, path in inputs:
        if path and Path(path).is_file():
            seen[os.path.realpath(path)] = flag
    for flag, path in outputs:
        if path is None or str(path) == "-":
            continue
        key = os.path.realpath(path)
        if key in seen:
            other = seen[key]
            input_ = other in dict(inputs)
            raise HylosError(f"{flag} {path}: the same file as {other}" + ("; it would be overwritten" if input_ else ""))
        seen[key] = flag


FILE = "file"  # a regular file, written by name (a recording, a video, a PNG): '-' refused
STREAM = "stream"  # a file, or '-' (standard output) or a FIFO a process reads: written in one go (JSON, a report)
FOLDER = "folder"  # a folder the command writes into (a sweep's --out): an existing file refused
PLOT_SUFFIXES = (".png", ".pdf", ".svg")  # what matplotlib writes, for every --plot
PACKAGES = {"matplotlib": ("matplotlib", "pip install matplotlib"), "av": ("PyAV", "pip install av")}  # import name: (name, hint)


@dataclass(frozen=True)
class Output:
    """One output a command writes, as :func:`preflight` checks it."""

    flag: str  # the option naming it, e.g. "--json": every message names it
    path: str | Path | None  # where it goes, as the user gave it; None: the option was not given (skipped)
    kind: str = FILE  # FILE, STREAM or FOLDER (above)
    devices: bool = True  # a device such as /dev/null is written into; False: refused (a video seeks back to its start)
    suffixes: tuple[str, ...] = ()  # the suffixes it may end with, lower case (PLOT_SUFFIXES); (): any
    needs: tuple[str, ...] = ()  # import names of the packages it needs (PACKAGES): missing, it is refused now
    create_parent: bool = False  # make its missing folders (an output inside a folder the command owns)


@dataclass(frozen=True)
class Preflight:
    """What :func:`preflight` found: where each output lands, and which writes to standard output."""

    outputs: tuple[Output, ...]  # as given, in order
    paths: tuple[Path | None, ...]  # per output: absolute (a controller may move the process elsewhere), Path('-'), or None
    stdout: str | None  # the flag of the output written to standard output ('-'), if any

    def path(self, flag: str) -> Path | None:
        """The checked path of the first output named ``flag`` (None: not given)."""
        return next((p for o, p in zip(self.outputs, self.paths) if o.flag == flag), None)

    @property
    def report(self) -> TextIO:
        """Where the human-readable text goes: standard error when an output is on standard output
        (which then holds that output alone), else standard output. Read at each use (tests swap them)."""
        return sys.stderr if self.stdout else sys.stdout


def preflight(outputs: Sequence[Output], inputs: Sequence[tuple[str, Any]] = ()) -> Preflight:
    """Check every output before anything runs, so that no result is lost to a bad path after it.

    Each output given, in order: not empty; '-' only for a STREAM (then at most one of them); a
    FILE or STREAM not a folder nor a name ending in '/'; a FOLDER not a file; every part of its name
    within the file system's limit (NAME_MAX); a suffix it may have; writable (:func:`.files.check_output`:
    devices, FIFOs, sockets, missing folders); the packages it needs importable (after its path's
    own faults, so that the message does not depend on what is installed). Then no two outputs on
    one file and none on an input (``inputs``: (what, path) pairs; :func:`check_distinct`). The first
    fault is a one-line :class:`HylosError` (exit 2)."""
    outputs = tuple(outputs)
    streams = [o.flag for o in outputs if o.kind == STREAM]
    paths, on_stdout = [], []
    for o in outputs:
        if o.path is None:
            paths.append(None)
            continue
        if str(o.path) == "-":
            if o.kind != STREAM:
                only = f"takes only {' or '.join(dict.fromkeys(streams))}" if streams else "takes no output of this command"
                raise HylosError(f"{o.flag} -: standard output ('-') {only}: give a file name")
            on_stdout.append(o.flag)
            paths.append(Path("-"))
        else:
            paths.append(_check_one(o))
        need_packages(o)
    if len(on_stdout) > 1:
        raise HylosError(f"{' and '.join(f + ' -' for f in on_stdout)}: one standard output holds one output: give the others a file name")
    check_distinct([(o.flag, o.path) for o in outputs], inputs)
    return Preflight(outputs, tuple(paths), on_stdout[0] if on_stdout else None)


def _check_one(o: Output) -> Path:
    """One output's own faults (not '-'); returns its absolute path."""
    from ..files import OutputError, check_name_length, check_output

    raw = str(o.path)
    if o.kind == FOLDER:
        if os.path.exists(raw) and not os.path.isdir(raw):
            raise OutputError(o.flag, raw, "is a file, not a folder")
        check_name_length(raw, o.flag)
        return Path(os.path.abspath(raw))
    check_name_length(raw, o.flag)
    if raw.endswith(("/", os.sep)) or os.path.isdir(raw):
        raise OutputError(o.flag, raw, "is a directory" if os.path.isdir(raw) else "names a folder (it ends with '/'): give a file name")
    if o.suffixes and Path(raw).suffix.lower() not in o.suffixes:
        written = ", ".join(o.suffixes[:-1]) + f" or {o.suffixes[-1]}" if len(o.suffixes) > 1 else o.suffixes[0]
        raise OutputError(o.flag, raw, f"is written as {written} (got {Path(raw).suffix or 'no suffix'!r})")
    check_output(raw, o.flag, streams=o.kind == STREAM, devices=o.devices, create_parent=o.create_parent)
    return Path(os.path.abspath(raw))


def need_packages(o: Output) -> None:
    """Refuse an output whose packages cannot be imported: one line naming what to install."""
    import importlib.util

    for name in o.needs:
        try:
            there = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):  # a package hidden in sys.modules (None), or half there
            there = False
        if not there:
            label, hint = PACKAGES.get(name, (name, f"pip install {name}"))
            raise HylosError(f"{o.flag} {o.path}: needs {label}, which is not installed: {hint}")


def check_plot(path: str) -> None:
    """--plot: writable, a suffix matplotlib writes, and matplotlib there (checked before the run or the
    sweep, not after): :func:`preflight` of that one output."""
    preflight([Output("--plot", path, FILE, suffixes=PLOT_SUFFIXES, needs=("matplotlib",))])
