"""The paper's data structure DS on its own: growable hash tables ``state key -> row``.

:class:`learning.qtable.QTables` bundles a DS with the paper's Q-matrices; the default
learners keep more per explored state (a learned model, rule knowledge), so they hold a
:class:`DS` and grow their own row arrays beside it (:func:`grown`).
"""

from __future__ import annotations

import numpy as np

from learning.kernel import ROW_DTYPE, get_row
from learning.qtable import _rehash

#: Initial rows per table.
INITIAL_ROWS = 2048


class DS:
    """``tables`` hash tables of int64 state keys, each key numbered by its first visit.

    Attributes:
        keys: ``(tables, slots)`` state keys (-1 = free slot).
        rows: ``(tables, slots)`` the row of the key in each slot.
        n_rows: ``(tables,)`` keys (rows) in use.
    """

    def __init__(self, tables: int, row_capacity: int = INITIAL_ROWS) -> None:
        self.capacity = row_capacity
        self.keys = np.full((tables, 2 * row_capacity), -1, dtype=np.int64)
        self.rows = np.zeros((tables, 2 * row_capacity), dtype=ROW_DTYPE)
        self.n_rows = np.zeros(tables, dtype=np.int64)

    @property
    def shift(self) -> int:
        """Right shift that maps a 64-bit hash to a slot index."""
        return 64 - int(self.keys.shape[1]).bit_length() + 1

    def grow(self) -> None:
        """Double the capacity, keeping every key's row number."""
        old_keys, old_rows = self.keys, self.rows
        self.capacity *= 2
        self.keys = np.full((old_keys.shape[0], 2 * self.capacity), -1, dtype=np.int64)
        self.rows = np.zeros(self.keys.shape, dtype=ROW_DTYPE)
        _rehash(old_keys, old_rows, self.keys, self.rows, self.n_rows, self.shift)

    def keys_in_row_order(self) -> np.ndarray:
        """``(tables, max rows)`` the key of every row (-1 beyond a table's rows)."""
        out = np.full((self.keys.shape[0], int(self.n_rows.max(initial=0))), -1, np.int64)
        for t in range(self.keys.shape[0]):
            used = self.keys[t] != -1
            out[t, self.rows[t][used]] = self.keys[t][used]
        return out

    @staticmethod
    def from_keys(keys: np.ndarray, n_rows: np.ndarray) -> DS:
        """Rebuild from :meth:`keys_in_row_order` (the caller has checked the keys)."""
        cap = INITIAL_ROWS
        while cap < keys.shape[1] + 1:
            cap *= 2
        ds = DS(keys.shape[0], cap)
        for t in range(keys.shape[0]):
            for key in keys[t, : int(n_rows[t])]:
                get_row(ds.keys, ds.rows, ds.n_rows, t, np.int64(key), ds.shift)
        return ds


def grown(a: np.ndarray, axis: int, size: int, fill: float | int = 0) -> np.ndarray:
    """``a`` with axis ``axis`` enlarged to ``size``, the new entries ``fill``."""
    shape = list(a.shape)
    if shape[axis] >= size:
        return a
    shape[axis] = size
    out = np.full(shape, fill, dtype=a.dtype)
    index = [slice(None)] * a.ndim
    index[axis] = slice(0, a.shape[axis])
    out[tuple(index)] = a
    return out
