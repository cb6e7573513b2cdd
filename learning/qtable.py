"""Growable Q-matrices with their data structure DS (hash table of explored states)."""

from __future__ import annotations

import numpy as np
from numba import njit

from learning.kernel import ROW_DTYPE, Policy, get_row

#: Initial rows per table; tables double when a batch of episodes might overflow them.
INITIAL_ROWS = 2048


@njit(cache=True)
def _rehash(old_keys, old_rows, keys, rows, n_rows, shift):  # noqa: ANN001
    counter = np.zeros(keys.shape[0], dtype=np.int64)
    for t in range(old_keys.shape[0]):
        # Re-insert in row order so rows keep their numbers. (Row numbers are 0..n-1, so
        # inverting the slot table orders them; an argsort here took 3 s to compile.)
        key_of_row = np.empty(n_rows[t], dtype=np.int64)
        for j in range(old_keys.shape[1]):
            if old_keys[t, j] != -1:
                key_of_row[old_rows[t, j]] = old_keys[t, j]
        for r in range(n_rows[t]):
            get_row(keys, rows, counter, t, key_of_row[r], shift)


class QTables:
    """``tables`` Q-matrices with ``n_actions`` columns, each with its own DS.

    Attributes:
        keys: ``(tables, capacity)`` hash slots holding state keys (-1 = free).
        rows: ``(tables, capacity)`` row of the key in each slot.
        n_rows: ``(tables,)`` explored states per table (= rows in use).
        q: ``(tables, row_capacity, n_actions)`` Q-values; rows beyond ``n_rows`` are 0.
        visits: ``(tables, row_capacity, n_actions)`` updates of each Q-value (an
            action never tried in a state has no estimate).
    """

    def __init__(self, tables: int, n_actions: int, row_capacity: int = INITIAL_ROWS) -> None:
        self.n_actions = n_actions
        self.q = np.zeros((tables, row_capacity, n_actions))
        self.visits = np.zeros((tables, row_capacity, n_actions), dtype=np.int64)
        self.n_rows = np.zeros(tables, dtype=np.int64)
        self._alloc_hash(row_capacity)

    def _alloc_hash(self, row_capacity: int) -> None:
        # Twice as many slots as rows keeps the load factor <= 0.5 (short probes).
        slots = 2 * row_capacity
        self.keys = np.full((self.q.shape[0], slots), -1, dtype=np.int64)
        self.rows = np.zeros((self.q.shape[0], slots), dtype=ROW_DTYPE)

    @property
    def shift(self) -> int:
        """Right shift that maps a 64-bit hash to a slot index."""
        return 64 - int(self.keys.shape[1]).bit_length() + 1

    @property
    def tables(self) -> int:
        return int(self.q.shape[0])

    def grow(self) -> None:
        """Double the capacity, keeping every row and its number."""
        old_keys, old_rows = self.keys, self.rows
        cap = self.q.shape[1] * 2
        q = np.zeros((self.tables, cap, self.n_actions))
        q[:, : self.q.shape[1]] = self.q
        visits = np.zeros(q.shape, dtype=np.int64)
        visits[:, : self.q.shape[1]] = self.visits
        self.q, self.visits = q, visits
        self._alloc_hash(cap)
        _rehash(old_keys, old_rows, self.keys, self.rows, self.n_rows, self.shift)

    def explored(self) -> list[dict[int, int]]:
        """Per table: ``{state key: row}`` of every explored state."""
        out = []
        for t in range(self.tables):
            used = self.keys[t] != -1
            out.append(
                dict(zip(self.keys[t][used].tolist(), self.rows[t][used].tolist(), strict=True))
            )
        return out

    def policy(
        self, mode: int, shared: bool = False, tie_pick: bool = False, arbiter: int = 0
    ) -> Policy:
        """The kernel's view of a strategy derived from these tables."""
        return Policy(
            int(mode), self.keys, self.rows, self.q, self.visits, self.shift, bool(shared),
            bool(tie_pick), int(arbiter),
        )  # fmt: skip
