"""The package version, apart from everything else so that any layer can read it cheaply."""

from __future__ import annotations

import functools

__version__ = "0.1.0"

# distribution name -> key in versions(): what a run's numbers depend on
_DISTRIBUTIONS = {"mujoco": "mujoco", "numpy": "numpy", "rerun-sdk": "rerun_sdk"}


def versions() -> dict[str, str]:
    """hylos_sim, mujoco, numpy and rerun_sdk versions, read from the installed metadata.

    Nothing is imported (Rerun is not loaded for a run that writes no recording); a package
    missing from the metadata (a source tree on the path) is asked for its ``__version__``.
    Read once a process (the metadata lookup costs about 40 ms; the installed packages do not
    change under a running process); each call gives a new dict.
    """
    return dict(_versions())


@functools.lru_cache(maxsize=None)
def _versions() -> tuple[tuple[str, str], ...]:
    from importlib import import_module, metadata

    out = {"hylos_sim": __version__}
    for dist, key in _DISTRIBUTIONS.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            try:
                out[key] = str(getattr(import_module(key.replace("_sdk", "")), "__version__", "unknown"))
            except ImportError:
                out[key] = "not installed"
    return tuple(out.items())
