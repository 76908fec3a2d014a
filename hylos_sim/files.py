"""Writing output files so that nothing already there is lost or left half-written.

* :func:`check_output` refuses, before any work is done, an output that cannot be written: a
  directory, a path below a file, a missing or unwritable folder.
* :func:`atomic_path` writes a regular file through a unique temporary file beside it, moved over
  the target only when the block succeeds and removed on every failure (and on Ctrl-C). A symlink
  is written through (its target is replaced, the link stays); a device node (``/dev/null``) is
  written into directly, never replaced. Two writers of one file never share a temporary file:
  the last to finish wins, and the file is always one of theirs, whole.
* Standard output (``-``) and FIFOs are for text written in one go (``--json``): a FIFO is
  opened without waiting, so one that no process reads is an error, not a hang
  (:func:`open_fifo`). Other outputs refuse both, and sockets are refused everywhere.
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


def special_kind(path: str | Path) -> str | None:
    """What an existing output that is not a regular file or a folder is: ``"device"`` (a character
    or block device such as ``/dev/null``), ``"FIFO"`` (a named or anonymous pipe), ``"socket"``;
    None for a regular file, a folder or nothing. The path is stat'ed as given (symlinks followed
    by the system: ``/dev/stdout`` on a pipe is a FIFO)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    return "FIFO" if stat.S_ISFIFO(mode) else "socket"


def _special(path: Path) -> bool:
    """An existing target that is not a regular file (device node, FIFO, socket): never replaced."""
    return special_kind(path) is not None


_HELD_FIFOS: dict[str, int] = {}  # FIFO -> the write end check_output opened (and keeps open for the write)


def _fifo_key(path: str | Path) -> str:
    st = os.stat(path)
    return f"{st.st_dev}:{st.st_ino}"


def _fifo_fd(path: str | Path, what: str) -> int:
    """The write end of a FIFO, opened without waiting for a reader (blocking again once open): no
    reader is a one-line OutputError (a plain open would block until one came, deaf to Ctrl-C)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        if exc.errno == errno.ENXIO:
            raise OutputError(what, path, "is a FIFO that no process reads: start its reader first") from None
        raise OutputError(what, path, _explain(exc)) from None
    os.set_blocking(fd, True)
    return fd


def open_fifo(path: str | Path, what: str):
    """The write end of a FIFO as a binary file: the one :func:`check_output` opened and kept (so that
    its reader saw no end of file meanwhile), else one opened now (:func:`_fifo_fd`)."""
    fd = _HELD_FIFOS.pop(_fifo_key(path), None)
    return os.fdopen(_fifo_fd(path, what) if fd is None else fd, "wb")


def _check_special(raw: Path, kind: str, what: str, streams: bool, devices: bool) -> None:
    """An output that is a device, FIFO or socket: written into where that makes sense, else refused."""
    if kind == "socket":
        raise OutputError(what, raw, "is a socket: outputs are written to files")
    if kind == "FIFO":
        if not streams:
            raise OutputError(what, raw, "is a FIFO: this output is written to a file (a recording, a video, a table)")
        key = _fifo_key(raw)
        if key not in _HELD_FIFOS:  # its reader is there now; held open, it sees no end of file before the write
            _HELD_FIFOS[key] = _fifo_fd(raw, what)
        return
    if not devices:
        raise OutputError(what, raw, "is a device, not a regular file, which this output needs (a video's "
                          "index is written at its end, a sweep's log is read back); nothing is written to it")
    if not os.access(raw, os.W_OK):
        raise OutputError(what, raw, "is not writable")


def read_regular(path: str | Path, limit: int) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them; an OSError (no such file,
    permissions) passes, anything else is a ValueError saying why in a few words. A FIFO is opened
    without waiting for a writer and a device is not read (``/dev/zero`` never ends)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    with os.fdopen(fd, "rb") as fh:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(errno.EISDIR, "is a directory", str(path))
        if not stat.S_ISREG(mode):
            raise ValueError(f"is a {special_kind(path) or 'special file'}, not a regular file")
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"is larger than {limit / 2**20:g} MiB")
    return data


def real_target(target: str | Path) -> Path:
    """The file a write to ``target`` lands in: a symlink (chain) followed, even a dangling one."""
    return Path(os.path.realpath(target))


def check_output(target: str | Path, what: str = "output", *, create_parent: bool = False,
                 streams: bool = False, devices: bool = True) -> Path:
    """Refuse ``target`` now if it cannot be written later; returns the path a write lands in.

    ``create_parent``: make the missing folders (for outputs inside a folder the tool owns).
    ``streams``: the output may be standard output (``-``) or a FIFO that a process reads (text
    written in one go: ``--json``); otherwise both are refused. ``devices``: a device such as
    ``/dev/null`` is written into (otherwise refused: a video). A device, FIFO or socket is never
    replaced.
    """
    if str(target) == "":
        raise OutputError(what, "''", "is empty")
    raw = Path(target)
    if str(target) == STDOUT:
        if not streams:
            raise OutputError(what, "-", "standard output ('-') takes only --json: give a file name")
        return raw
    check_name_length(raw, what)  # first: a name too long makes pathlib's questions raise
    kind = special_kind(raw)
    if kind is not None:
        _check_special(raw, kind, what, streams, devices)
        return raw
    path = real_target(raw)
    if path.is_dir():
        raise OutputError(what, raw, "is a directory")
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


NAME_MAX = 255  # bytes in one file name, where the file system does not say (Linux, macOS, Windows alike)
PID_DIGITS = 7  # the widest process id (Linux's pid_max is at most 2**22): temporary names are bounded for any
RANDOM_CHARS = 8  # what tempfile.mkstemp adds
LONG_SUFFIX = 32  # bytes: a suffix longer than this is not kept on a temporary name (a writer infers no format from it)


def name_max(folder: str | Path) -> int:
    """The longest file name, in bytes, the file system holding ``folder`` (or its nearest existing
    parent) takes: ``pathconf``'s NAME_MAX, else :data:`NAME_MAX`."""
    probe = Path(folder)
    while not os.path.exists(probe) and probe != probe.parent:
        probe = probe.parent
    try:
        return int(os.pathconf(probe, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return NAME_MAX


def check_name_length(target: str | Path, what: str = "output") -> None:
    """Refuse a path one of whose names is longer than its file system takes (a one-line
    OutputError, before the run, rather than "File name too long" after it)."""
    path = Path(os.path.abspath(target))
    for part in (path, *path.parents):
        if os.path.exists(part):  # the rest exists too: names the file system took
            return
        size = len(os.fsencode(part.name))
        if size > name_max(part.parent):
            raise OutputError(what, target, f"the name {_clip(part.name)} is {size} bytes, longer than the "
                              f"{name_max(part.parent)} bytes a file name may have there")


def _clip(name: str) -> str:
    return repr(name if len(name) <= 24 else name[:12] + "..." + name[-8:])


def temp_prefix(target: Path) -> str:
    """``.<name>.`` of the temporary files of ``target``, the name cut short (in bytes) so that the
    whole temporary name, pid, random part and suffix included, fits in the folder's NAME_MAX."""
    suffix = _temp_suffix(target)
    budget = name_max(target.parent) - (2 + PID_DIGITS + 1 + RANDOM_CHARS + len(os.fsencode(suffix)))
    name = os.fsencode(target.name)
    return f".{target.name if len(name) <= budget else os.fsdecode(name[:max(budget, 1)])}."


def _temp_suffix(target: Path) -> str:
    return f".tmp{target.suffix}" if len(os.fsencode(target.suffix)) <= LONG_SUFFIX else ".tmp"


def unique_temp(target: Path) -> Path:
    """A new empty file beside ``target``, named ``.<name>.<pid>-<random>.tmp<suffix>`` (the suffix kept
    for writers that infer the format from it; a long name cut short so that the temporary one fits
    the file system: :func:`temp_prefix`). Those that a writer killed without a chance to
    clean up left (``kill -9``, SIGQUIT, ``os._exit``) are removed first: :func:`remove_stale_temps`."""
    remove_stale_temps(target)
    fd, name = tempfile.mkstemp(prefix=f"{temp_prefix(target)}{os.getpid()}-", suffix=_temp_suffix(target), dir=target.parent)
    os.close(fd)
    return Path(name)


def remove_stale_temps(target: Path) -> list[Path]:
    """Remove the temporary files of ``target`` whose writer process is gone; returns them."""
    removed = []
    prefix = temp_prefix(target)
    try:
        names = [n for n in os.listdir(target.parent) if n.startswith(prefix) and ".tmp" in n]
    except OSError:
        return removed
    for n in names:
        pid = n[len(prefix):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        try:
            os.unlink(target.parent / n)
            removed.append(target.parent / n)
        except OSError:
            pass
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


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
    if _special(raw):  # a device (checked by check_output): written into, never replaced
        yield raw
        return
    path = real_target(raw)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = unique_temp(path)
    except OSError as exc:
        raise OutputError(what, raw, _explain(exc)) from None
    try:
        try:
            yield tmp
            commit_temp(tmp, path)
        except OSError as exc:
            raise OutputError(what, raw, _explain(exc)) from None
    finally:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass


def commit_temp(tmp: Path, target: Path) -> None:
    """Move a finished temporary file over ``target`` (the real file, a symlink already followed):
    with the mode ``target`` had, or a new file's (0o666 less the umask). The one last step of every
    output (:func:`atomic_path`, the Rerun recording, the video)."""
    if target.exists():
        try:
            os.chmod(tmp, stat.S_IMODE(os.stat(target).st_mode))
        except OSError:
            pass
    else:
        os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, target)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(target: str | Path, text: str, what: str = "output") -> None:
    """Write ``text`` to ``target`` safely (:func:`write_bytes`); ``-`` is standard output."""
    import sys

    if str(target) == STDOUT:  # as text: a caller's sys.stdout may be a StringIO
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    write_bytes(target, text.encode(), what)


def write_bytes(target: str | Path, data: bytes, what: str = "output") -> None:
    """Write ``data`` to ``target`` safely (:func:`atomic_path`): ``-`` is standard output, a FIFO
    is written into (its reader there: :func:`open_fifo`), a device into as it is."""
    import sys

    if str(target) == STDOUT:
        sys.stdout.flush()  # the text before it first
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return
    if special_kind(target) == "FIFO":  # a reader is waited for by nobody: none, and it is an error
        with open_fifo(target, what) as fh:
            fh.write(data)
        return
    with atomic_path(target, what) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


PLOT_HINT = "pip install matplotlib"  # right for an editable install and a wheel's alike


def write_json(target: str | Path, data, what: str = "--json") -> None:
    """``data`` as indented JSON with sorted keys, written as :func:`write_text` writes (``-``: stdout)."""
    import json

    write_text(target, json.dumps(data, indent=2, sort_keys=True) + "\n", what)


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


_LOCKS: dict[str, int] = {}  # folder -> the descriptor holding its lock, for the life of the process


def lock_folder(folder: str | Path, what: str = "--out") -> bool:
    """Take the lock of an output folder (``flock`` on the folder itself: no file is left in it),
    held until :func:`unlock_folder` or the process ends; another process holding it is a one-line
    OutputError. Returns False when this process holds it already (a no-op)."""
    import fcntl

    key = os.path.realpath(folder)
    if key in _LOCKS:
        return False
    fd = os.open(key, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputError(what, folder, "another sweep is writing into this folder: wait for it, or give another --out") from None
    _LOCKS[key] = fd
    return True


def unlock_folder(folder: str | Path) -> None:
    fd = _LOCKS.pop(os.path.realpath(folder), None)
    if fd is not None:
        os.close(fd)  # the lock goes with its descriptor

