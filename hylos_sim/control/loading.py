"""The scenario's ``[controller]`` table, and building the controller it names.

``controller.class = "package.module:Name"`` names the controller, or a registered controller's
short name (:data:`CONTROLLERS`: ``"paper"``, ``"preview"``, read as the ``package.module:Name`` of
the class it names, :func:`controller_name`); the module is imported by
name, from the Python path, then the scenario's own folder (``controller.search_path``
overrides that folder), then the working folder. Importing a module runs its code: a controller
named by a scenario is code the scenario runs, so a scenario is trusted as a script is. A
*received* recording is not: ``run --from-rrd`` and ``inspect --video`` build only the built-in
controllers (:data:`BUILTIN_CONTROLLERS`) unless ``--trust-controller`` is given
(:func:`check_trusted`), and search no recorded folder then.

``[controller]`` is the same for every controller: ``class``, ``options`` (handed to it as
``context.options``) and ``search_path``. The default is the paper's controller, whose options are
validated by its own config (:class:`hylos_sim.control.paper.PaperConfig`, as
``ControllerConfig.paper``). Scenarios of earlier versions wrote the paper's keys in
``[controller]`` itself (``controller.posture = false``): that short form is still read, and moved
into ``[controller.options]`` (:func:`migrate_paper_keys`); with another controller it is refused.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.machinery
import io
import os
import re
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from ..config import Config, field, load_config
from ..errors import ConfigError
from . import preview  # noqa: F401 (registers "preview" in CONTROLLERS)
from .paper import PAPER_KEYS, PaperConfig, PaperController, paper_options  # noqa: F401 (PAPER_KEYS: for callers)
from .ports import CONTROLLERS, ControllerContext

PAPER_CLASS = "hylos_sim.control.paper:PaperController"
PREVIEW_CLASS = "hylos_sim.control.preview:PreviewController"
BUILTIN_CONTROLLERS = frozenset({PAPER_CLASS, PREVIEW_CLASS})  # the controllers a received recording may name without --trust-controller
TRUST_FLAG = "--trust-controller"
_NAME = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


def controller_name(name: Any) -> Any:
    """The ``package.module:Name`` of a registered controller's short name (``"paper"``), else
    ``name`` as given: every check of a class name (the paper's? built in?) reads this."""
    if isinstance(name, str) and name in CONTROLLERS:
        return class_name(CONTROLLERS[name])
    return name


def _name_error(source: str, key: str, name: Any) -> ConfigError:
    known = ", ".join(map(repr, CONTROLLERS))
    return ConfigError(source, key, f"must be 'package.module:Name' or one of {known} (got {name!r})")


@dataclass
class ControllerConfig(Config):
    """The ``[controller]`` table, the same for every controller: which one, its options, and
    where its module is looked for. The paper's controller's options are its own config's
    (:attr:`paper`)."""

    cls: str = field(PAPER_CLASS, key="class", doc="the controller, as 'package.module:Name' (default: the paper's)")
    options: dict[str, Any] = field({}, doc="the controller's options (context.options); the paper's: the keys of "
                                    "its own table, below")
    search_path: str = field("", doc="folder searched for the controller's module after the Python path (default: the scenario's folder)")
    # a controller in its own process, in any language (docs/protocol.md, hylos_sim/remote/)
    external: str = field("", doc="a command that runs the controller in its own process, started with its address in "
                          "HYLOS_SIM_CONTROLLER; 'class' is then not built and its options are sent (docs/protocol.md)")
    external_address: str = field("", doc="connect to a controller already listening: 'unix:PATH' or 'tcp:HOST:PORT'")
    external_transport: str = field("unix", doc="the socket a started controller connects to: a Unix socket in a "
                                    "private folder, or TCP on 127.0.0.1", choices=("unix", "tcp"))
    external_deadline: float = field(5.0, unit="s", doc="wall-clock time the controller has to answer a tick", gt=0.0, le=3600.0)
    external_start_deadline: float = field(30.0, unit="s", doc="wall-clock time the controller has to connect and "
                                           "answer the handshake", gt=0.0, le=3600.0)

    @property
    def is_external(self) -> bool:
        """The controller runs in its own process (``external`` or ``external_address``)."""
        return bool(self.external or self.external_address)

    @property
    def is_paper(self) -> bool:
        return self.cls == PAPER_CLASS

    def validate(self, source, prefix):
        """A class name of the form ``package.module:Name``; the paper's options checked by its
        config (each error names ``controller.options.<key>``) and written out in full, so that a
        scenario as run holds every value the controller used."""
        self.cls = controller_name(self.cls)  # a short name: its class's full name, as run and recorded
        if not _NAME.fullmatch(self.cls):
            raise _name_error(source, f"{prefix}.class" if prefix else "class", self.cls)
        _check_external(self, source, f"{prefix}." if prefix else "")
        if self.is_paper:
            where = f"{prefix}.options" if prefix else "options"
            if not isinstance(self.options, dict):
                raise ConfigError(source, where, f"must be a table (got {self.options!r})")
            cfg = load_config(PaperConfig, self.options, source, where)
            self.__dict__["paper"] = cfg
            self.options = paper_options(cfg)

    @cached_property
    def paper(self) -> PaperConfig | None:
        """The paper's controller's config (its options, validated); None for another controller."""
        return load_config(PaperConfig, self.options, "controller", "options") if self.is_paper else None

    def context_options(self, cls: type, source: str = "") -> dict[str, Any]:
        """What a controller of class ``cls`` gets as ``context.options``: ``[controller.options]``
        (for the paper's controller, validated and complete)."""
        if cls is PaperController and self.paper is not None:
            return paper_options(self.paper)
        return dict(self.options)


_ADDRESS = re.compile(r"unix:.+|tcp:(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):[0-9]{1,5}")


def _check_external(cfg: ControllerConfig, source, prefix: str) -> None:
    """``external`` and ``external_address`` are one or the other; an address is ``unix:PATH`` or
    ``tcp:HOST:PORT`` (hylos_sim/remote/protocol.py parses it)."""
    if cfg.external and cfg.external_address:
        raise ConfigError(source, f"{prefix}external_address", "is given with controller.external: the simulator "
                          "either starts the controller (external) or connects to one listening (external_address)")
    if cfg.external and not cfg.external.split():
        raise ConfigError(source, f"{prefix}external", "is blank: give the command that runs the controller")
    a = cfg.external_address
    if a and (not _ADDRESS.fullmatch(a) or (a.startswith("tcp:") and not 0 < int(a.rsplit(":", 1)[1]) < 65536)):
        raise ConfigError(source, f"{prefix}external_address", f"must be 'unix:PATH' or 'tcp:HOST:PORT' (got {a!r})")


def migrate_paper_keys(table: Any, source: str, prefix: str = "controller", strict: bool = True,
                       family: bool = False) -> Any:
    """``[controller]`` with the paper's keys in it (the short form of earlier versions, and of
    ``--set controller.posture=false``): the keys moved into ``[controller.options]``. ``strict``
    (one file's table): a key given both ways is refused; otherwise (a file's keys with ``--set``
    applied) the short form's value wins, as an override should. The paper's keys beside another
    controller are refused (they would be ignored), unless ``family``: the class is a subclass of
    the paper's controller (the preview's), whose options they are too."""
    if not isinstance(table, dict):
        return table
    flat = {k: v for k, v in table.items() if k in PAPER_KEYS}
    if not flat:
        return table
    cls = controller_name(table.get("class", PAPER_CLASS))
    key = next(iter(flat))
    if cls != PAPER_CLASS and not family:
        raise ConfigError(source, f"{prefix}.{key}", f"is a key of the paper's controller, not of {cls!r}: give "
                          f"that controller's options in [{prefix}.options]")
    options = table.get("options", {})
    if not isinstance(options, dict):
        return table  # the table's own check says so
    both = sorted(set(flat) & set(options))
    if both and strict:
        raise ConfigError(source, f"{prefix}.{both[0]}", f"is given twice, as {prefix}.{both[0]} and as "
                          f"{prefix}.options.{both[0]}: keep one")
    return {**{k: v for k, v in table.items() if k not in flat}, "options": {**options, **flat}}


def of_paper_family(name: str, source: str, search_dir: str | Path | None) -> bool:
    """Whether the controller class ``name`` is the paper's or a subclass of it (imported to tell;
    False when it cannot be: the loader reports that in its own words)."""
    name = controller_name(name)
    if name == PAPER_CLASS:
        return True
    try:
        cls = load_controller_class(name, source, search_dir)
    except ConfigError:
        return False
    return isinstance(cls, type) and issubclass(cls, PaperController)


def short_form_key(exc: ConfigError, flat: set[str], prefix: str = "controller") -> ConfigError:
    """An error about ``controller.options.<key>`` named as the user wrote the key: ``controller.<key>``
    where it came in the short form (``flat``)."""
    head = f"{prefix}.options."
    if exc.key.startswith(head) and exc.key[len(head):].split(".")[0] in flat:
        return ConfigError(exc.source, prefix + "." + exc.key[len(head):], exc.message)
    return exc


def class_name(cls: type) -> str:
    """The import name ``package.module:Name`` of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def describe(exc: BaseException) -> str:
    """``Type: message`` of an exception the user's code raised, in one line, even when its
    ``__str__`` raises or returns something that is not a string."""
    try:
        text = str(exc)
    except KeyboardInterrupt:
        raise
    except BaseException as inner:
        text = f"(its message could not be read: {type(inner).__name__})"
    text = " ".join(text.split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def check_trusted(name: str, source: str, trusted: bool, external: str = "") -> None:
    """Refuse a controller a received file names (a recording) unless it is built in or ``trusted``:
    building it imports its module, which runs its code (issue 23). ``external``: the file's
    ``controller.external`` (or ``external_address``): a command it would run, refused the same way."""
    if external and not trusted:
        raise ConfigError(source, "controller.external", f"names an external controller ({external!r}): replaying "
                          f"it would run that command or reach that address; give {TRUST_FLAG} if you trust this recording")
    if not trusted and controller_name(name) not in BUILTIN_CONTROLLERS:
        raise ConfigError(source, "controller.class", f"{name!r} is not a built-in controller: replaying it would import "
                          f"and run its code; give {TRUST_FLAG} if you trust this recording")


class _ToStderr(io.TextIOBase):
    """What a controller sees as ``sys.stdout``: its text goes to standard error (standard output
    may hold ``--json -``), and closing it closes nothing of the run's."""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()

    def close(self) -> None:
        pass


CONTROLLER_STDOUT = _ToStderr()


_SEARCH_DIRS: set[str] = set()  # the folders _import appended to sys.path
_FROM_FOLDER: dict[tuple[str, str], Any] = {}  # (module, folder) -> the module imported from that folder


def _import(module_name: str, search_dir: str | Path | None):
    """The module ``module_name``: from the Python path, else from ``search_dir``, one module per
    folder. ``sys.modules`` holds one module a name: a sweep varying ``controller.search_path``
    between two folders with a ``ctl.py`` each ran the first folder's for every row; a module
    found in a folder is now imported from that folder, and kept per folder."""
    if search_dir is None:
        return importlib.import_module(module_name)
    folder = os.path.realpath(search_dir)
    key = (module_name, folder)
    if key in _FROM_FOLDER:  # the name is this folder's module again (for what reads sys.modules)
        sys.modules[module_name] = _FROM_FOLDER[key]
        return _FROM_FOLDER[key]
    top = module_name.split(".")[0]
    proper = [p for p in sys.path if p not in _SEARCH_DIRS]
    if _on_python_path(top, proper) or importlib.machinery.PathFinder.find_spec(top, [folder]) is None:
        _append(folder)  # on the Python path (it comes first), or not in the folder: by name
        return importlib.import_module(module_name)
    loaded = getattr(sys.modules.get(top), "__file__", None)
    if loaded is not None and not os.path.realpath(loaded).startswith(folder + os.sep):
        for name in [n for n in sys.modules if n == top or n.startswith(top + ".")]:
            del sys.modules[name]  # the same name from another folder: this folder's is imported below
    saved = list(sys.path)
    sys.path.insert(0, folder)
    try:
        module = importlib.import_module(module_name)
    finally:
        sys.path[:] = saved
        _append(folder)
    _FROM_FOLDER[key] = module
    return module


def _on_python_path(top: str, proper: list[str]) -> bool:
    """Whether the top-level module ``top`` is importable without the search folders: by any finder
    of ``sys.meta_path``, the folders of ``proper`` standing in for ``sys.path``. An editable install
    (``pip install -e``) is found by its own meta-path finder, not by a ``sys.path`` folder: with
    ``sys.path`` alone, a checkout of hylos-sim in the working folder replaced the installed package."""
    for finder in sys.meta_path:
        path_based = finder is importlib.machinery.PathFinder or (
            isinstance(finder, type) and issubclass(finder, importlib.machinery.PathFinder))
        try:
            if path_based:
                spec = importlib.machinery.PathFinder.find_spec(top, proper)
            else:
                find = getattr(finder, "find_spec", None)
                spec = find(top, None) if find is not None else None
        except Exception:  # a third-party finder that cannot answer: not found by it
            spec = None
        if spec is not None:
            return True
    return False


def _folder_of(module_name: str, search_dir: str | Path | None) -> str | Path | None:
    """The folder a module is imported from after the Python path: ``search_dir`` if it holds it,
    else the working folder if that does (else ``search_dir``, for the error)."""
    top = module_name.split(".")[0]
    for folder in (search_dir, Path.cwd()):
        if folder is not None and importlib.machinery.PathFinder.find_spec(top, [str(folder)]) is not None:
            return folder
    return search_dir


def _append(folder: str) -> None:
    if folder not in sys.path:
        sys.path.append(folder)
        _SEARCH_DIRS.add(folder)


def load_controller_class(name: str, source: str = "", search_dir: str | Path | None = None, key: str = "controller.class") -> type:
    """Import the controller class ``package.module:Name`` (a registered short name: its class,
    imported already); a one-line :class:`ConfigError` if it cannot be used.

    The module is looked for on the Python path, then in ``search_dir``, then in the working
    folder, one module per folder (:func:`_import`).
    """
    if name == PAPER_CLASS:
        return PaperController
    if isinstance(name, str) and name in CONTROLLERS:
        return CONTROLLERS[name]
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise _name_error(source, key, name)
    module_name, attr = name.split(":")
    folder = _folder_of(module_name, search_dir)  # the scenario's folder, else the working folder
    try:
        with contextlib.redirect_stdout(CONTROLLER_STDOUT):  # what its import prints is not the command's output (--json -)
            obj: Any = _import(module_name, folder)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # the user's module failed to import (or exited): say why, in one line
        raise ConfigError(source, key, f"cannot import module {module_name!r}: {describe(exc)}") from None
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ConfigError(source, key, f"module {module_name!r} has no {attr!r}")
    if not isinstance(obj, type) or not callable(getattr(obj, "step", None)):
        raise ConfigError(source, key, f"{name} is not a controller class (a class with a step(measurement) method)")
    return obj


def build_controller(cfg: ControllerConfig, context_args: dict, source: str = "", base_dir: Path | None = None,
                     cls: type | None = None):
    """The scenario's controller (or ``cls``, given in code), built as ``Cls(context)``.

    ``context_args``: ``params``, ``path`` and ``dt`` of the :class:`.ControllerContext`.
    """
    if cls is None:
        cls = load_controller_class(cfg.cls, source, cfg.search_path or base_dir)
    context = ControllerContext(options=cfg.context_options(cls, source), **context_args)
    try:
        with contextlib.redirect_stdout(CONTROLLER_STDOUT):  # as its step() (Simulation._control)
            return cls(context)
    except ConfigError:
        raise
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a sys.exit() in the user's __init__ is an error, not an exit
        raise ConfigError(source, "controller", f"{cfg.cls} could not be built: {describe(exc)}") from None
