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
    _leave_stray_threads(code)
    return code


def _leave_stray_threads(code: int) -> None:
    """A thread that is not a daemon and still runs (a controller's, left behind) would hold the
    exit for ever, Python joining it: say so and exit without it (every output is closed by now)."""
    threading = sys.modules.get("threading")
    if threading is None:
        return
    stray = [t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    if not stray:
        return
    import os

    print(f"hylos-sim: warning: {len(stray)} thread(s) still running ({', '.join(t.name for t in stray)}), "
          "(a controller's, say): not waited for", file=sys.stderr)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    sys.exit(entry())
