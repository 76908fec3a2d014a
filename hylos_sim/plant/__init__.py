"""The plant: the MuJoCo model of Hylos, its sensors, and the probes MuJoCo samples while it steps.

Importing the package registers the sensors beyond the built-in ones (:data:`.sensors.SENSORS`),
so that a scenario's ``[sensors.<name>]`` table is known wherever the scenario is loaded.
"""

from . import heightscan  # noqa: F401 (registers [sensors.heightscan])
