"""The commands of ``hylos-sim``, one module each: ``command(args)`` does what the subcommand does.

:mod:`hylos_sim.cli` parses the arguments and maps errors to exit codes; the modules here do
the work (:mod:`.outputs`, the output preflight they share).
"""
