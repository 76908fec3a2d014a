"""Views into an MjData's arrays, made once.

Each attribute access on an MjData (``d.qvel``, ``d.history``, ...) builds a new array object,
which costs microseconds inside the loop, where the caches are cold after the physics. MuJoCo's
buffers stay where they are for the MjData's life, so a view made once stays valid.
"""

from __future__ import annotations

import mujoco
import numpy as np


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


def as_slice(index):
    """``index`` (1-D integers) as a slice when its entries step evenly upwards, else ``index`` itself.

    Indexing with a slice makes a view (and a copy into a slice is a strided copy); with an array
    numpy gathers or scatters element by element. A slice is returned as it is.
    """
    if isinstance(index, slice):
        return index
    index = np.asarray(index)
    if index.ndim == 1 and len(index) and index.dtype.kind in "iu":
        start = int(index[0])
        step = int(index[1]) - start if len(index) > 1 else 1
        if step >= 1 and np.array_equal(index, start + step * np.arange(len(index))):
            return slice(start, start + step * (len(index) - 1) + 1, step)
    return index
