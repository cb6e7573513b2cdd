"""Integer-coded cell for the fast environments (no numba, no gymnasium).

The Gymnasium adapters step the cell without building a state vector per step: a state
is the pair ``(mask, belt)`` — the bit mask of mounted parts and the belt index
``tl_1 + (n+1) tl_2 + ...`` — and one step is a handful of integer operations.

- :class:`CellCode` holds, per assembly mask met so far, the row ``part -> mask after
  mounting it`` (-1 where forbidden), built on first use from the precedence masks. No
  table is sized by the number of feasible masks or states, so products whose feasible
  assemblies are too many to enumerate, and 8 TLs, cost nothing up front.
- :class:`StateCache` keeps the (read-only) observation and action-mask arrays of the
  states met so far, so that a step copies them instead of building them.
- :class:`DrawBuffer` hands out the values of ``rng.integers(0, n + 1)`` from one vector
  draw at a time — the same values, in the same order, as one scalar draw per call
  (NumPy's bounded integers buffer inside the bit generator, so a vector of k draws
  equals k scalar draws; tests check it).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sbc.kernel.mdp import mount_violation
from sbc.kernel.product import Product, validate_tls

#: Values drawn from the generator at a time (the generator runs ahead by at most this).
DRAW_CHUNK = 256
#: Most states whose arrays the shared cache keeps (about 300 bytes a state).
CACHE_STATES = 200_000


class CellCode:
    """Integer codes of one product on ``tls`` TLs.

    Args:
        product: The product (its precedence masks decide what may be mounted).
        tls: Transfer locations c.

    Raises:
        CellError: for a bad number of TLs.
    """

    def __init__(self, product: Product, tls: int) -> None:
        self.n_parts = n = product.n_parts
        self.tls = validate_tls(tls)
        self.prereq = [0, *product.prerequisite_masks]  # indexed by part number
        self.full = (1 << n) - 1
        self.belts = (n + 1) ** self.tls
        self.rows: dict[int, list[int]] = {}
        self.product = product
        self._reasons: dict[int, str] = {}

    def row(self, mask: int) -> list[int]:
        """``row[p]``: the mask after mounting part p on ``mask``; -1 where p may not be
        mounted (already mounted, a prerequisite missing) and for p = 0 (an empty TL)."""
        row = self.rows.get(mask)
        if row is None:
            row = [-1] * (self.n_parts + 1)
            for p in range(1, self.n_parts + 1):
                bit, need = 1 << (p - 1), self.prereq[p]
                if not mask & bit and mask & need == need:
                    row[p] = mask | bit
            self.rows[mask] = row
        return row

    def reason(self, mask: int, part: int) -> str:
        """Why ``part`` (1..n) may not be mounted on ``mask`` (the model's words, cached)."""
        key = mask * (self.n_parts + 1) + part
        text = self._reasons.get(key)
        if text is None:
            text = mount_violation(self.product, part, mask) or "forbidden"
            self._reasons[key] = text
        return text

    def digits(self, belt: int) -> list[int]:
        """``[tl_1 .. tl_c]`` of a belt index."""
        m = self.n_parts + 1
        out = []
        for _ in range(self.tls):
            belt, d = divmod(belt, m)
            out.append(d)
        return out

    def state(self, mask: int, belt: int) -> tuple[int, ...]:
        """The state vector ``(a_1 .. a_n, tl_1 .. tl_c)``."""
        heads = tuple(p if mask >> (p - 1) & 1 else 0 for p in range(1, self.n_parts + 1))
        return heads + tuple(self.digits(belt))

    def action_mask(self, mask: int, belt: int) -> np.ndarray:
        """int8 mask over the c + 1 actions (None is always permitted)."""
        row = self.row(mask)
        return np.array([1] + [row[d] >= 0 for d in self.digits(belt)], dtype=np.int8)


@lru_cache(maxsize=32)
def state_cache(product: Product, tls: int) -> StateCache:
    """The :class:`StateCache` shared by every environment of a product on ``tls`` TLs."""
    return StateCache(CellCode(product, tls))


class StateCache:
    """The cell's codes and the read-only arrays of the states met so far.

    The arrays are shared between steps that meet the same state, so they are made
    read-only; the environment returns copies (Gymnasium's checker demands new objects
    per call, as callers keep them). A copy of a small array costs a fraction of
    building it from the state.

    Args:
        code: The cell's integer codes.
        limit: Most states kept; beyond it arrays are built afresh for every step.
    """

    def __init__(self, code: CellCode, limit: int = CACHE_STATES) -> None:
        self.code = code
        self.limit = limit
        self.entries: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def get(self, mask: int, belt: int) -> tuple[np.ndarray, np.ndarray]:
        """``(observation, action mask)`` of a state (the hot path is a dict look-up)."""
        key = mask * self.code.belts + belt
        entry = self.entries.get(key)
        if entry is None:
            entry = self._build(mask, belt)
            if len(self.entries) < self.limit:
                self.entries[key] = entry
        return entry

    def _build(self, mask: int, belt: int) -> tuple[np.ndarray, np.ndarray]:
        obs = np.array(self.code.state(mask, belt), dtype=np.int64)
        amask = self.code.action_mask(mask, belt)
        obs.flags.writeable = False
        amask.flags.writeable = False
        return obs, amask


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
