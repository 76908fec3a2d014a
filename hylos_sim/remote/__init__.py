"""Controllers in their own process, in any language, in lock-step with the simulation (docs/protocol.md).

* :mod:`.protocol`: frames, payload pieces, addresses.
* :mod:`.messages`: the handshake, a tick's measurement and targets, from and to the port's objects.
* :mod:`.port`: :class:`ExternalController`, the port's controller that starts or reaches the process.
* :mod:`.client`: the Python client (``python -m hylos_sim.remote MODULE:CLASS``).

Imports no MuJoCo: it sits just above the control layer.
"""
