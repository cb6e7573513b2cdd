"""Integer-coded tables of the cell MDP for the fast environments (no numba, no gymnasium).

The Gymnasium adapters step the cell without building a state vector per step: a state
is the pair ``(mask index, belt index)`` of :class:`sbc.kernel.mdp.StateSpace` (belt
index ``tl_1 + (n+1) tl_2 + ...``), and one step is a handful of integer operations on
the per-mask table :attr:`CellTables.up`. The tables hold one row per feasible assembly
mask only (not per state), so they are small for every c, also where the dense state
space is too large to enumerate (8 TLs).

:class:`StateCache` keeps the (read-only) observation and action-mask arrays of the
states an environment has met, so that a step returns them without building arrays;
:class:`DrawBuffer` hands out the values of ``rng.integers(0, n + 1)`` from one vector
draw at a time — the same values, in the same order, as one scalar draw per call (NumPy's
bounded integers buffer inside the bit generator, so a vector of k draws equals k scalar
draws; tests check it).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sbc.kernel.feasible import feasible_masks
from sbc.kernel.product import Product, validate_tls

#: Values drawn from the generator at a time (the generator runs ahead by at most this).
DRAW_CHUNK = 256
#: Most states whose observation arrays one environment keeps (about 300 bytes a state).
CACHE_STATES = 200_000


@dataclass(frozen=True, eq=False)
class CellTables:
    """Per-mask tables of one product on ``tls`` TLs.

    Attributes:
        n_parts: Parts n.
        tls: Transfer locations c.
        masks: Feasible assembly masks, sorted (index 0 empty, the last complete).
        up: ``(F, n + 1)`` int64: ``up[i, p]`` is the mask index after mounting part p on
            ``masks[i]``, -1 where it may not be mounted (and for p = 0, an empty TL).
        heads: ``(F, n)`` int64: the ``a_1 .. a_n`` part of the state vector of each mask.
        up_rows: ``up`` as Python lists (the scalar environment indexes them per step).
    """

    n_parts: int
    tls: int
    masks: np.ndarray
    up: np.ndarray
    heads: np.ndarray
    up_rows: tuple[list[int], ...]

    @property
    def full(self) -> int:
        """Index of the complete assembly."""
        return int(self.masks.shape[0]) - 1

    @property
    def belts(self) -> int:
        """Belt allocations ``(n + 1)^c``."""
        return (self.n_parts + 1) ** self.tls

    def digits(self, belt: int) -> list[int]:
        """``[tl_1 .. tl_c]`` of a belt index."""
        m = self.n_parts + 1
        out = []
        for _ in range(self.tls):
            belt, d = divmod(belt, m)
            out.append(d)
        return out

    def state(self, mask_index: int, belt: int) -> tuple[int, ...]:
        """The state vector ``(a_1 .. a_n, tl_1 .. tl_c)``."""
        return tuple(self.heads[mask_index].tolist()) + tuple(self.digits(belt))

    def action_mask(self, mask_index: int, belt: int) -> np.ndarray:
        """int8 mask over the c + 1 actions (None is always permitted)."""
        row = self.up_rows[mask_index]
        return np.array([1] + [row[d] >= 0 for d in self.digits(belt)], dtype=np.int8)


@lru_cache(maxsize=32)
def cell_tables(product: Product, tls: int) -> CellTables:
    """The (cached) tables of a product on ``tls`` TLs.

    Raises:
        CellError: for a bad number of TLs.
    """
    c = validate_tls(tls)
    n = product.n_parts
    masks = np.array(feasible_masks(product), dtype=np.int64)
    index = {int(mk): i for i, mk in enumerate(masks.tolist())}
    up = np.full((len(masks), n + 1), -1, dtype=np.int64)
    for i, mk in enumerate(masks.tolist()):
        for p in range(1, n + 1):
            if product.can_mount(p, mk):
                up[i, p] = index.get(mk | (1 << (p - 1)), -1)
    bits = (masks[:, None] >> np.arange(n, dtype=np.int64)) & 1
    heads = np.where(bits == 1, np.arange(1, n + 1, dtype=np.int64), 0)
    rows = tuple(row.tolist() for row in up)
    return CellTables(n, c, masks, up, heads, rows)


@lru_cache(maxsize=32)
def state_cache(product: Product, tls: int) -> StateCache:
    """The :class:`StateCache` shared by every environment of a product on ``tls`` TLs."""
    return StateCache(cell_tables(product, tls))


class StateCache:
    """Read-only observation and action-mask arrays of the states met so far.

    The arrays are shared between steps that meet the same state, so they are made
    read-only; the environment returns copies (Gymnasium's checker demands new objects
    per call, as callers keep them). A copy of a small array costs a fraction of
    building it from the state.

    Args:
        tables: The cell's tables.
        limit: Most states kept; beyond it arrays are built afresh for every step.
    """

    def __init__(self, tables: CellTables, limit: int = CACHE_STATES) -> None:
        self.tables = tables
        self.limit = limit
        self.entries: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def get(self, mask_index: int, belt: int) -> tuple[np.ndarray, np.ndarray]:
        """``(observation, action mask)`` of a state (the hot path is a dict look-up)."""
        key = mask_index * self.tables.belts + belt
        entry = self.entries.get(key)
        if entry is None:
            entry = self._build(mask_index, belt)
            if len(self.entries) < self.limit:
                self.entries[key] = entry
        return entry

    def _build(self, mask_index: int, belt: int) -> tuple[np.ndarray, np.ndarray]:
        t = self.tables
        obs = np.array(t.state(mask_index, belt), dtype=np.int64)
        mask = t.action_mask(mask_index, belt)
        obs.flags.writeable = False
        mask.flags.writeable = False
        return obs, mask


class DrawBuffer:
    """The values of ``rng.integers(0, high)``, drawn :data:`DRAW_CHUNK` at a time.

    The sequence of values is exactly that of one scalar draw per :meth:`next`; only the
    generator's own state runs ahead (by at most a chunk). :meth:`clear` forgets the
    values drawn ahead, for a new generator.

    Args:
        high: Exclusive upper bound of the values.
    """

    def __init__(self, high: int) -> None:
        self.high = high
        #: The values drawn ahead, reversed: ``values.pop()`` is the next one while the list
        #: is not empty (a hot loop may pop itself and call :meth:`next` only when empty).
        self.values: list[int] = []

    def clear(self) -> None:
        """Forget the values drawn ahead (call when the generator is replaced)."""
        self.values = []

    def next(self, rng: np.random.Generator) -> int:
        """The next value of the stream."""
        values = self.values
        if not values:
            values = self.values = rng.integers(0, self.high, size=DRAW_CHUNK).tolist()[::-1]
        return values.pop()
