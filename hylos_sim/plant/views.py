"""Views into an MjData's arrays, made once.

Each attribute access on an MjData (``d.qvel``, ``d.history``, ...) builds a new array object,
which costs microseconds inside the loop, where the caches are cold after the physics. MuJoCo's
buffers stay where they are for the MjData's life, so a view made once stays valid.
"""

from __future__ import annotations

import mujoco


class DataViews:
    """The views ``make(d, *args)`` returns, made again only when asked for another MjData.

    ``make`` is given once, here, so that a read in the loop (``views.get(d, idx)``) builds no
    closure of its own.
    """

    def __init__(self, make):
        self._make = make
        self._d, self._views = None, None

    def get(self, d: mujoco.MjData, *args):
        if self._d is not d:
            self._d, self._views = d, self._make(d, *args)
        return self._views
