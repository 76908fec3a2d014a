"""``hylos-sim``: run scenarios, list what there is. The parser and the exit codes; each command
is its own module in :mod:`hylos_sim.commands`.

Exit codes (the table: :mod:`hylos_sim.errors`): 0 done; 1 ``--check`` found broken bounds; 2 bad
input (one line, no traceback); 3 the simulation stopped (NaN, instability, tipover; what was
recorded is kept); 130 Ctrl-C; 143 SIGTERM (handled as Ctrl-C).
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib import import_module

from .errors import EXIT_SIGINT, HylosError


def _version_line() -> str:
    from .version import versions

    v = versions()
    return f"hylos-sim {v.pop('hylos_sim')} (" + ", ".join(f"{k} {x}" for k, x in v.items()) + ")"


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line, naming the command's --help, rather than argparse's usage block."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


TRUST = "--trust-controller"  # control.loading.TRUST_FLAG (not imported here: --help stays light)


def _video_options(p) -> None:
    """How ``--video`` films (:class:`hylos_sim.run.VideoOptions`), for ``run`` and ``inspect``."""
    g = p.add_argument_group("--video options")
    g.add_argument("--video-fps", type=float, default=30.0, metavar="F", help="frames per second (default: 30)")
    g.add_argument("--video-speed", type=float, default=1.0, metavar="S", help="simulated seconds per video second (default: 1)")
    g.add_argument("--video-size", default="640x480", metavar="WxH", help="frame size in pixels, both even (default: 640x480)")
    g.add_argument("--video-start", type=float, default=0.0, metavar="T", help="s of simulated time before filming starts")
    g.add_argument("--still", metavar="OUT.png", help="also write a PNG of one state (default: the middle of the clip)")
    g.add_argument("--still-time", type=float, metavar="T", help="s of simulated time of the --still")


TRUST_HELP = ("--from-rrd / --video: build the recording's controller even if it is not built in "
              "(importing its module runs its code: only for recordings you trust)")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command, one function a command (each sets ``module``: commands/<module>.py)."""
    parser = _Parser(prog="hylos-sim", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=_version_line())
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _run_parser(sub)
    _inspect_parser(sub)
    _sweep_parser(sub)
    _check_parser(sub)
    _check_controller_parser(sub)
    _falsify_parser(sub)
    _list_parser(sub)
    return parser


def _run_parser(sub) -> None:
    from .data import DOCS_DIR  # the docs: the checkout's docs/, or the copy a wheel ships

    run = sub.add_parser("run", help="run a scenario, print its metrics, write a recording")
    run.add_argument("scenario", nargs="?", help="scenario TOML file, or a shipped scenario's name (see `hylos-sim list`)")
    run.add_argument("--from-rrd", metavar="RUN.rrd", help="run again the scenario a recording carries (same metrics)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key (TOML value syntax); repeatable")
    out = run.add_mutually_exclusive_group()
    out.add_argument("--rrd", metavar="PATH", help="recording to write (default: <scenario>.rrd, none with --video)")
    out.add_argument("--no-rrd", action="store_true", help="write no recording")
    run.add_argument("--spawn", action="store_true", help="stream to a newly spawned Rerun viewer")
    run.add_argument("--serve", action="store_true", help="stream to Rerun's web viewer served here (loopback), until Ctrl-C")
    run.add_argument("--connect", metavar="URL", help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    run.add_argument("--video", metavar="OUT.mp4", help="film the run offscreen (a camera following the robot; needs OpenGL: EGL or OSMesa); "
                     "with --video no recording is written unless --rrd is given")
    _video_options(run)
    run.add_argument("--json", metavar="PATH", help="write metrics, units, bounds, versions, the scenario as run and the status as JSON "
                     f"(the format: {DOCS_DIR / 'json.md'})")
    run.add_argument("--check", action="store_true", help="exit 1 when a [bounds] entry is broken")
    run.add_argument(TRUST, action="store_true", help=TRUST_HELP)
    run.add_argument("--quiet", action="store_true", help="print one line: the status and the broken bounds (a stopped run: why, on stderr)")
    run.set_defaults(module="run")


def _inspect_parser(sub) -> None:
    from .data import DOCS_DIR  # the docs: the checkout's docs/, or the copy a wheel ships

    ins = sub.add_parser("inspect", help="read a recording back: scenario, versions, metrics from its traces")
    ins.add_argument("recording", help=".rrd file written by hylos-sim run")
    ins.add_argument("--compare", metavar="OTHER.rrd", help="put a second run beside it, with the differences")
    ins.add_argument("--json", metavar="PATH", help=f"write the summary as JSON, in the shape of `run --json` ({DOCS_DIR / 'json.md'})")
    ins.add_argument("--plot", metavar="OUT.png", help="draw pitch and roll against the ground slope (needs matplotlib)")
    ins.add_argument("--serve", action="store_true", help="show the recording in Rerun's web viewer served here (loopback), until Ctrl-C")
    ins.add_argument("--video", metavar="OUT.mp4", help="film the recorded run (its scenario is run again, the same run bit for bit)")
    _video_options(ins)
    ins.add_argument(TRUST, action="store_true", help=TRUST_HELP)
    ins.set_defaults(module="inspect")


def _sweep_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="run a parameter sweep in lock-step batches (local processes, or Dask with --address); one results table")
    sw.add_argument("sweep", help="sweep TOML file, or a shipped sweep's name (see `hylos-sim list`)")
    sw.add_argument("--out", metavar="DIR", help="output folder (default: results/<sweep name>)")
    sw.add_argument("--address", metavar="ADDR", help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: local worker processes)")
    sw.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    sw.add_argument("--batch", type=int, metavar="N", help="runs a worker steps in lock-step (default: from cores and memory)")
    sw.add_argument("--csv", action="store_true", help="also write results.csv")
    sw.add_argument("--rrd", action="store_true", help="write each run's recording into <out>/rrd/")
    sw.add_argument("--plot", metavar="OUT.png", help="draw each bounded metric against each varied key, the bounds drawn (needs matplotlib)")
    sw.add_argument("--fresh", action="store_true", help="forget finished runs instead of resuming")
    sw.add_argument("--retry-failed", action="store_true", help="on resume, run again the runs that failed "
                    "(lost runs and runs made by other code or inputs are always run again)")
    sw.add_argument("--check", action="store_true", help="exit 1 unless every run kept its bounds")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(module="sweep")


def _check_parser(sub) -> None:
    ck = sub.add_parser("check", help="scenarios over seeds against their gates, for CI: a table, JUnit XML, a baseline (docs/gates.md)")
    ck.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="scenario files, shipped names or folders (default: every shipped scenario)")
    ck.add_argument("--tag", action="append", metavar="NAME", help="only the scenarios tagged NAME (their `tags`); repeatable: any of them")
    ck.add_argument("--seeds", type=int, metavar="N", help="seeds per scenario (default: its bounds.seeds.count, or 1)")
    ck.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key in every scenario (TOML value syntax); repeatable")
    base = ck.add_mutually_exclusive_group()
    base.add_argument("--baseline", metavar="FILE", help="compare seed by seed with a baseline; exit 1 on a significant regression")
    base.add_argument("--save-baseline", metavar="FILE", help="write the per-seed metrics, the versions and the scenarios as a baseline")
    ck.add_argument("--junit", metavar="FILE", help="write JUnit XML: a testcase per scenario and gate")
    ck.add_argument("--markdown", metavar="FILE", help="write a summary for a CI page")
    ck.add_argument("--json", metavar="FILE", help="write the results machine-readably (docs/gates.md)")
    ck.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    ck.add_argument("--address", metavar="ADDR", help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: local worker processes)")
    ck.add_argument("--out", metavar="DIR", default="check-results", help="folder for the recordings of the failing and worst runs (default: check-results)")
    ck.add_argument("--no-rrd", action="store_true", help="keep no recordings")
    ck.add_argument("--quiet", action="store_true", help="no banner and no progress line")
    ck.set_defaults(module="check")


def _check_controller_parser(sub) -> None:
    cc = sub.add_parser("check-controller", help="check a controller against the port: output shape, finite, deterministic, "
                        "inputs untouched, step time (exit 0 all passed, 1 a check failed)")
    cc.add_argument("controller", metavar="module:Class", help="the controller class, found on the Python path, beside the scenario or in the working folder")
    cc.add_argument("--scenario", default="flat_line", help="the scenario whose context it is built with and whose run gives the recorded measurements (default: flat_line)")
    cc.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (TOML value syntax); repeatable")
    cc.set_defaults(module="check_controller")


def _list_parser(sub) -> None:
    ls = sub.add_parser("list", help="list scenarios, terrains and sweeps")
    ls.add_argument("--metrics", action="store_true", help="list the metric names instead")
    ls.set_defaults(module="listing")


def _falsify_parser(sub) -> None:
    """``hylos-sim falsify`` (docs/falsify.md)."""
    fz = sub.add_parser("falsify", help="search scenario keys for where the controller breaks its bounds, judged over seeds "
                        "(exit 0 nothing falsified, 1 falsified, 3 a run stopped)")
    fz.add_argument("target", metavar="PROBLEM_OR_SCENARIO", help="a problem file or shipped problem's name (falsify/), "
                    "or a scenario file or name with --vary")
    fz.add_argument("--vary", action="append", metavar="KEY=LOW:HIGH|KEY=a,b,c", help="a key to search: a range (whole "
                    "numbers: the integers LOW..HIGH) or choices (TOML values); repeatable")
    fz.add_argument("--set", action="append", metavar="KEY=VALUE", help="hold a key at a value (TOML value syntax); repeatable")
    fz.add_argument("--max", action="append", metavar="METRIC=THRESHOLD", help="a requirement instead of the scenario's "
                    "bounds: METRIC at most THRESHOLD, a number or an expression of scenario keys (0.5*path.speed); repeatable")
    fz.add_argument("--min", action="append", metavar="METRIC=THRESHOLD", help="as --max, METRIC at least THRESHOLD")
    fz.add_argument("--optimiser", default="cmaes", choices=("cmaes", "random", "lhs", "tpe"),
                    help="CMA-ES (default), random or Latin-hypercube sampling, optuna's TPE (if installed)")
    fz.add_argument("--budget", type=int, metavar="N", help="search simulations, candidates x seeds (default: the problem's, or 300)")
    fz.add_argument("--time", type=float, metavar="S", help="wall seconds of search at most (checked between generations)")
    fz.add_argument("--seed", type=int, default=0, help="the optimiser's seed (default: 0)")
    fz.add_argument("--seeds", type=int, metavar="N", help="seeds a candidate is judged over (default: 5)")
    fz.add_argument("--quantile", type=float, metavar="Q", help="a counterexample's robustness at this quantile of its "
                    "seeds is negative (default: 0.5, the median)")
    fz.add_argument("--population", type=int, metavar="N", help="candidates a generation (default: max(8, 4 + 3 ln d))")
    fz.add_argument("--confirm", type=int, default=2, metavar="N", help="falsifying candidates a generation run again "
                    "on fresh seeds (default: 2)")
    fz.add_argument("--first", action="store_true", help="stop at the first counterexample")
    fz.add_argument("--out", metavar="DIR", help="output folder (default: results/falsify/<name>); its journal resumes a search")
    fz.add_argument("--fresh", action="store_true", help="forget the output folder's journal instead of resuming")
    fz.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    fz.add_argument("--address", metavar="ADDR", help="a running Dask scheduler (default: local worker processes)")
    fz.add_argument("--top", type=int, default=10, metavar="N", help="counterexamples written out and listed, worst first (default: 10)")
    fz.add_argument("--record", action="store_true", help="record each counterexample's worst seed into <out>/rrd/")
    fz.add_argument("--no-plot", action="store_true", help="no robustness.png (drawn when matplotlib is installed)")
    fz.add_argument("--quiet", action="store_true", help="no banner and no progress line")
    fz.set_defaults(module="falsify")


SIMULATING = ("run", "inspect", "sweep", "check", "check-controller", "falsify")  # the commands that load MuJoCo


def _import_mujoco_without_opengl() -> None:
    """Import MuJoCo without an OpenGL backend.

    With ``MUJOCO_GL`` unset, ``import mujoco`` loads GLFW for its renderer (about 50 ms, a
    subprocess asking GLFW's version included: a fifth of the import) although most commands
    render nothing. MuJoCo is imported here with ``MUJOCO_GL=disable`` and the variable is
    unset again at once, so that nothing else (a video, a worker process) sees it: a video
    chooses its backend when one is asked for and puts that backend's context class in place
    (:func:`.record.gl.make_renderer`). A ``MUJOCO_GL`` the user set is left to MuJoCo.
    """
    if "mujoco" in sys.modules or os.environ.get("MUJOCO_GL", "").strip():
        return
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    finally:
        del os.environ["MUJOCO_GL"]


def main(argv: list[str] | None = None) -> int:
    from .signals import exit_code, install

    try:
        install()  # SIGTERM as Ctrl-C
        args = build_parser().parse_args(argv)
        _refuse_empty(args)
        if args.command in SIMULATING:
            _import_mujoco_without_opengl()
        return import_module(f"hylos_sim.commands.{args.module}").command(args)
    except HylosError as exc:
        print(f"hylos-sim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        return _stopped_by(exc, exit_code(exc))
    except ImportError as exc:
        interrupt = _interrupt_behind(exc)  # a Ctrl-C inside an extension's import surfaces as ImportError
        if interrupt is None:
            raise
        return _stopped_by(interrupt, exit_code(interrupt))
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except OSError as exc:  # a file the user named that the system refuses: one line, not a traceback
        where = f" {exc.filename}" if exc.filename else ""
        print(f"hylos-sim: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return 2


def _refuse_empty(args) -> None:
    """An option given an empty value (``--json ''``) is an error, not the option left out."""
    for name, value in vars(args).items():
        if isinstance(value, str) and value == "" and name not in ("command", "module"):
            where = name if name in ("scenario", "recording", "sweep") else f"--{name.replace('_', '-')}"
            raise HylosError(f"{where} '': is empty")


def _stopped_by(interrupt: KeyboardInterrupt, code: int) -> int:
    """Say in one line that Ctrl-C (130) or a signal (128 + its number) stopped the command."""
    print("hylos-sim: interrupted" if code == EXIT_SIGINT else f"hylos-sim: terminated ({interrupt})", file=sys.stderr)
    return code


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt an exception was raised from, if any (its causes and contexts)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


if __name__ == "__main__":
    sys.exit(main())
