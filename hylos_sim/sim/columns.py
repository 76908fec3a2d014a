"""Run logs as preallocated column arrays, filled a batch at a time.

A log keeps what the loop hands it as it comes (a list append, no copy) and writes a batch of
rows into its arrays when ``BATCH`` rows are waiting or when a column is read. The arrays are allocated
and written when the run starts, so a run's memory does not grow while it runs.
"""

from __future__ import annotations

import numpy as np


def column(name: str, doc: str | None = None) -> property:
    """A log's column ``name``: the whole ``(capacity, ...)`` array, its first ``len(log)`` rows filled."""
    return property(lambda self: self._column(name), doc=doc)


class ColumnLog:
    """Columns ``shapes`` (name -> per-row shape) for ``capacity`` rows; ``n`` rows filled.

    Subclasses hand each item to :meth:`_keep` with the rows it makes, and lay a batch of items out
    into ``self._arrays`` rows ``a:b`` in :meth:`_fill`.
    """

    BATCH = 32  # rows

    def __init__(self, shapes: dict[str, tuple[int, ...]], capacity: int):
        self.n = 0
        self.capacity = 0
        self._shapes = shapes
        self._arrays: dict[str, np.ndarray] = {}
        self._waiting: list = []  # items not written yet
        self._waiting_rows = 0
        self._resize(max(1, capacity))

    def _resize(self, capacity: int) -> None:
        arrays = {name: np.full((capacity,) + shape, 0.0) for name, shape in self._shapes.items()}  # written: resident
        for name, old in self._arrays.items():
            arrays[name][: self.capacity] = old
        self._arrays, self.capacity = arrays, capacity

    def grow(self) -> None:
        self._resize(max(16, self.capacity * 2))

    def _keep(self, item, rows: int) -> None:
        """Keep ``item`` (``rows`` rows) to be written with the next batch."""
        self._waiting.append(item)
        self._waiting_rows += rows
        self.n += rows
        if self._waiting_rows >= self.BATCH:
            self._write()

    def flush(self) -> None:
        """Write the waiting rows now (reading a column does it too)."""
        self._write()

    def _write(self) -> None:
        """Write what is waiting into the rows ending at ``n``, growing the arrays if they are full."""
        if not self._waiting:
            return
        while self.n > self.capacity:
            self.grow()
        batch, a = self._waiting, self.n - self._waiting_rows
        self._waiting, self._waiting_rows = [], 0
        self._fill(batch, a, self.n)

    def _fill(self, batch: list, a: int, b: int) -> None:
        """Lay ``batch`` out into rows ``a:b`` of the arrays."""
        raise NotImplementedError

    def _column(self, name: str) -> np.ndarray:
        self._write()
        return self._arrays[name]

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self._arrays.values())

    def __len__(self) -> int:
        return self.n
