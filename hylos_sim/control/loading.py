"""The scenario's ``[controller]`` table, and building the controller it names.

``controller.class = "package.module:Name"`` names the controller; the module is imported by
name, from the Python path, then the scenario's own folder (``controller.search_path``
overrides that folder), then the working folder. Nothing is executed from a file path. The default is the paper's
controller, whose keys sit in ``[controller]`` itself; any other controller gets the
``[controller.options]`` table.
"""

from __future__ import annotations

import importlib
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import field
from ..errors import ConfigError
from .paper import PaperConfig, PaperController, paper_options
from .ports import ControllerContext

PAPER_CLASS = "hylos_sim.control.paper:PaperController"
_NAME = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


@dataclass
class ControllerConfig(PaperConfig):
    """The ``[controller]`` table: which controller, its options, and the paper controller's keys."""

    cls: str = field(PAPER_CLASS, key="class", doc="the controller, as 'package.module:Name' (default: the paper's)")
    options: dict[str, Any] = field({}, doc="options handed to a controller other than the paper's (context.options)")
    search_path: str = field("", doc="folder searched for the controller's module after the Python path (default: the scenario's folder)")

    @property
    def is_paper(self) -> bool:
        return self.cls == PAPER_CLASS

    def validate(self, source, prefix):  # options given to the paper's controller: refused when it is built
        if not _NAME.fullmatch(self.cls):
            raise ConfigError(source, f"{prefix}.class", f"must be 'package.module:Name' (got {self.cls!r})")

    def context_options(self, cls: type, source: str = "") -> dict[str, Any]:
        """What a controller of class ``cls`` gets as ``context.options``: the paper's keys for the
        paper's controller, ``[controller.options]`` for any other."""
        if cls is not PaperController:
            return dict(self.options)
        if self.options:
            raise ConfigError(source, "controller.options", "the paper's controller takes its keys in [controller] itself")
        return paper_options(self)


def class_name(cls: type) -> str:
    """The import name ``package.module:Name`` of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def load_controller_class(name: str, source: str = "", search_dir: str | Path | None = None, key: str = "controller.class") -> type:
    """Import the controller class ``package.module:Name``; a one-line :class:`ConfigError` if it cannot be used.

    The module is looked for on the Python path, then in ``search_dir``, then in the working
    folder (both appended to the path).
    """
    if name == PAPER_CLASS:
        return PaperController
    if not _NAME.fullmatch(name):
        raise ConfigError(source, key, f"must be 'package.module:Name' (got {name!r})")
    module_name, attr = name.split(":")
    for folder in (search_dir, Path.cwd()):  # after the Python path: the scenario's folder, then the working folder
        if folder is not None and str(folder) not in sys.path:
            sys.path.append(str(folder))
    try:
        obj: Any = importlib.import_module(module_name)
    except (Exception, SystemExit) as exc:  # the user's module failed to import (or exited): say why, in one line
        raise ConfigError(source, key, f"cannot import module {module_name!r}: {type(exc).__name__}: {exc}") from None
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
        return cls(context)
    except ConfigError:
        raise
    except (Exception, SystemExit) as exc:  # a sys.exit() in the user's __init__ is an error, not an exit
        raise ConfigError(source, "controller", f"{cfg.cls} could not be built: {type(exc).__name__}: {exc}") from None
