"""The robot's software: the controller port and the paper's controller. Imports no MuJoCo.

* :mod:`.ports`: :class:`Measurement`, :class:`ControllerContext`, :class:`ControlOutput`, the
  :class:`Controller` protocol: what a controller is given and returns.
* :mod:`.kinematics`: forward kinematics (eq. 16), contact frames, Jacobians (eq. 8-10), the
  locomotion matrix L (eq. 5-6), the decoupling matrix D (eq. 17-18).
* :mod:`.inverse_velocity`: the inverse velocity model (eq. 9-15).
* :mod:`.posture`: measured and desired posture (Sec. III-D, IV).
* :mod:`.trajectory`: trajectory feedback (eq. 21-23).
* :mod:`.paper`: the paper's controller (eq. 19-24), one implementation of the port.
* :mod:`.loading`: the scenario's ``[controller]`` table; a controller class found by name
  (``package.module:Name``, or a short name registered in :data:`.ports.CONTROLLERS`).
"""

from .loading import PAPER_CLASS, ControllerConfig, load_controller_class
from .paper import PaperConfig, PaperController
from .ports import CONTROLLERS, ControlOutput, Controller, ControllerContext, Measurement

__all__ = ["CONTROLLERS", "PAPER_CLASS", "ControlOutput", "Controller", "ControllerConfig", "ControllerContext", "Measurement",
           "PaperConfig", "PaperController", "load_controller_class"]
