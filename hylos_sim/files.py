"""Writing output files so that nothing already there is lost or left half-written.

* :func:`check_output` refuses, before any work is done, an output that cannot be written: a
  directory, a path below a file, a missing or unwritable folder.
* :func:`atomic_path` writes a regular file through a unique temporary file beside it, moved over
  the target only when the block succeeds and removed on every failure (and on Ctrl-C). A symlink
  is written through (its target is replaced, the link stays); a device node or a FIFO
  (``/dev/stdout``, ``/dev/null``) is written into directly. Two writers of one file never share
  a temporary file: the last to finish wins, and the file is always one of theirs, whole.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import HylosError

STDOUT = "-"


class OutputError(HylosError):
    """An output file that cannot be written; exit 2 when found before the run."""

    def __init__(self, what: str, path, message: str):
        super().__init__(f"{what} {path}: {message}")


def _special(path: Path) -> bool:
    """An existing target that is not a regular file (device node, FIFO, socket): written into directly."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def real_target(target: str | Path) -> Path:
    """The file a write to ``target`` lands in: a symlink (chain) followed, even a dangling one."""
    return Path(os.path.realpath(target))


def check_output(target: str | Path, what: str = "output", *, create_parent: bool = False) -> Path:
    """Refuse ``target`` now if it cannot be written later; returns the path a write lands in.

    ``create_parent``: make the missing folders (for outputs inside a folder the tool owns).
    """
    if str(target) == "":
        raise OutputError(what, "''", "is empty")
    raw = Path(target)
    if str(target) == STDOUT:
        return raw
    path = real_target(raw)
    if path.is_dir():
        raise OutputError(what, raw, "is a directory")
    if _special(path):
        if not os.access(path, os.W_OK):
            raise OutputError(what, raw, "is not writable")
        return path
    parent = path.parent
    # walk up to the first part that exists: it must be a folder
    probe = parent
    while not probe.exists():
        if probe.is_symlink() or probe == probe.parent:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputError(what, raw, f"cannot be written below {probe}, which is a file")
    if not parent.is_dir():
        if not create_parent:
            raise OutputError(what, raw, f"folder {parent} does not exist")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(what, raw, f"cannot create folder {parent}: {exc.strerror}") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(what, raw, "is not writable")
    try:  # the one sure test (root passes os.access everywhere): create the temporary file, remove it
        unique_temp(path).unlink()
    except OSError as exc:
        raise OutputError(what, raw, f"cannot write in folder {parent}: {_explain(exc)}") from None
    return path


def unique_temp(target: Path) -> Path:
    """A new empty file beside ``target``, named ``.<name>.<random>.tmp<suffix>`` (the suffix kept for
    writers that infer the format from it)."""
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=target.parent)
    os.close(fd)
    return Path(name)


def _explain(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc)


@contextmanager
def atomic_path(target: str | Path, what: str = "output") -> Iterator[Path]:
    """A temporary path beside ``target``, moved over it only when the block succeeds.

    The temporary file is unique (concurrent writers do not share it) and removed on every
    failure, Ctrl-C included. A symlink is followed; a device node or FIFO is handed out as it is.
    An OSError (disk full, permissions) becomes a one-line :class:`OutputError`.
    """
    raw = Path(target)
    path = real_target(raw)
    if _special(path):
        yield path
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = unique_temp(path)
    except OSError as exc:
        raise OutputError(what, raw, _explain(exc)) from None
    try:
        try:
            yield tmp
            if path.exists():
                try:
                    os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
                except OSError:
                    pass
            else:
                os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except OSError as exc:
            raise OutputError(what, raw, _explain(exc)) from None
    finally:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(target: str | Path, text: str, what: str = "output") -> None:
    """Write ``text`` to ``target`` safely (:func:`atomic_path`); ``-`` is standard output."""
    import sys

    if str(target) == STDOUT:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    with atomic_path(target, what) as tmp:
        with open(tmp, "w") as fh:
            fh.write(text)


PLOT_HINT = "pip install matplotlib"  # right for an editable install and a wheel's alike


def need_matplotlib(what: str) -> None:
    """Refuse an option that plots, before any work, when matplotlib is not installed."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise HylosError(f"{what}: needs matplotlib, which is not installed: {PLOT_HINT}")


def pyplot():
    """matplotlib's pyplot on the Agg backend, or a one-line error naming what to install."""
    try:
        import matplotlib
    except ImportError:
        raise HylosError(f"plotting needs matplotlib: {PLOT_HINT}") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def check_name(name, source: str, key: str = "name") -> str:
    """A name that becomes a file name: not empty, no path separator, not ``.`` or ``..``, no control
    character; a ConfigError (exit 2) otherwise."""
    from .errors import ConfigError

    if not isinstance(name, str):
        raise ConfigError(source, key, f"must be a string (got {name!r})")
    if not name.strip():
        raise ConfigError(source, key, "must not be empty: it names the output files")
    bad = next((c for c in name if ord(c) < 32 or ord(c) == 127), None)
    if bad is not None:
        raise ConfigError(source, key, f"must not hold control characters (got {name!r})")
    if "/" in name or "\\" in name or name in (".", "..") or name.startswith("."):
        raise ConfigError(source, key, f"must be a plain file name, without '/', '\\\\' or a leading '.' (got {name!r})")
    if len(name.encode()) > 200:
        raise ConfigError(source, key, f"is too long for a file name ({len(name.encode())} bytes, at most 200)")
    return name
