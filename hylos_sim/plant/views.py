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


def grid_view(flat: np.ndarray, index: np.ndarray) -> np.ndarray | None:
    """A read-only view of ``flat[index]`` for a 2-D ``index`` whose entries step evenly along both
    axes (``index[i, j] = index[0, 0] + i * row_step + j * col_step``, steps >= 1), else None.

    ``flat[index]`` gathers a new array each time; the view reads the same entries where they
    are, so a view of an MjData array made once follows it as MuJoCo writes.
    """
    index = np.asarray(index)
    if index.ndim != 2 or index.size == 0 or flat.ndim != 1:
        return None
    rows, cols = index.shape
    start = int(index[0, 0])
    row_step = int(index[1, 0]) - start if rows > 1 else 1
    col_step = int(index[0, 1]) - start if cols > 1 else 1
    if row_step < 1 or col_step < 1:
        return None
    if not np.array_equal(index, start + row_step * np.arange(rows)[:, None] + col_step * np.arange(cols)):
        return None
    s = flat.strides[0]
    return np.lib.stride_tricks.as_strided(flat[start:], (rows, cols), (row_step * s, col_step * s), writeable=False)
