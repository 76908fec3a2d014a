"""``python -m hylos_sim`` and the ``hylos-sim`` console script (``hylos_sim.__main__:entry``).

Both enter through :func:`entry`, so that the start-up guards hold for both: a Ctrl-C while the
CLI's modules are still being imported, or while the interpreter shuts down, prints one line,
not a traceback. (The console script used to enter ``hylos_sim.cli:main`` and had none of them.)
"""

import sys


def _quiet_interrupts(unraisable) -> None:
    """A Ctrl-C that lands in a callback Python cannot raise from (an import lock's cleanup, a
    finaliser) is reported by the interpreter as "Exception ignored ... Traceback": the run is
    being interrupted anyway, so say nothing; anything else is reported as Python would."""
    if isinstance(unraisable.exc_value, KeyboardInterrupt):
        return
    sys.__unraisablehook__(unraisable)


def entry() -> int:
    """Run the CLI with the start-up and shut-down guards; returns the exit code."""
    sys.unraisablehook = _quiet_interrupts
    try:
        from .cli import main

        code = main()
    except KeyboardInterrupt:  # Ctrl-C while Python starts up, before main() handles it: no traceback
        print("hylos-sim: interrupted", file=sys.stderr)
        code = 130
    try:  # a Ctrl-C while the interpreter shuts down (its threads joined) has nothing left to stop
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except (ImportError, ValueError):
        pass
    return code


if __name__ == "__main__":
    sys.exit(entry())
