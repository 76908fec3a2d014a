"""The output preflight every command shares: each output checked before anything runs (writable,
not a folder, not the same file as another output or an input), addresses probed, optional
packages asked for, so that a run's results are never lost to a bad path after it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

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


def check_plot(path: str) -> None:
    """--plot: writable, a suffix matplotlib writes, and matplotlib there (checked before the run or the
    sweep, not after; the path's own faults first, so that the message does not depend on what is installed)."""
    from ..files import check_output, need_matplotlib

    check_output(path, "--plot")
    if Path(path).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise HylosError(f"--plot {path}: the plot is written as .png, .pdf or .svg (got {Path(path).suffix or 'no suffix'!r})")
    need_matplotlib(f"--plot {path}")
