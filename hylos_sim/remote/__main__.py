"""``python -m hylos_sim.remote (MODULE:CLASS | --as-scenario) [--listen ADDRESS] [--once] [--search-path DIR]``:
serve a controller of the port to the simulator over the protocol (docs/protocol.md)."""

from __future__ import annotations

import argparse
import os
import sys

from .client import run_connect, run_listen
from .protocol import ENV_ADDRESS


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hylos_sim.remote", description=__doc__.split("\n\n")[0])
    ap.add_argument("controller", metavar="MODULE:CLASS", nargs="?",
                    help="the controller class, e.g. hylos_sim.control.paper:PaperController")
    ap.add_argument("--as-scenario", action="store_true", help="serve the scenario's controller.class (a built-in one)")
    ap.add_argument("--listen", metavar="ADDRESS", help="serve at unix:PATH or tcp:HOST:PORT (default: connect to $"
                    f"{ENV_ADDRESS})")
    ap.add_argument("--once", action="store_true", help="with --listen: serve one connection, then exit")
    ap.add_argument("--search-path", metavar="DIR", help="folder searched for MODULE after the Python path")
    args = ap.parse_args(argv)
    if (args.controller is None) == (not args.as_scenario):
        ap.error("give MODULE:CLASS or --as-scenario (one of them)")
    try:
        if args.listen:
            return run_listen(args.controller, args.listen, args.search_path, args.once)
        address = os.environ.get(ENV_ADDRESS)
        if not address:
            print(f"hylos_sim.remote: no address: set {ENV_ADDRESS} or give --listen", file=sys.stderr)
            return 2
        return run_connect(args.controller, address, args.search_path)
    except KeyboardInterrupt:
        return 130
    except (OSError, ValueError) as exc:
        print(f"hylos_sim.remote: {getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
