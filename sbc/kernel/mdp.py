"""The one cell MDP: assembly states, permitted actions, the transition, the target.

State vector ``SV = [a_1 .. a_n, tl_1 .. tl_c]``: ``a_p = p`` when part p is mounted,
else 0; ``tl_k`` is the part on transfer location k (0 = empty). Actions: 0 = None
(wait one cycle), k in 1..c = Pick&Place of the part on TL k.

Transition: a permitted Pick&Place mounts the part and empties its TL; then, after every
permitted action, the belt shifts (``tl_c`` leaves the cell, ``tl_k <- tl_{k-1}``) and a
new part, uniform in 0..n, arrives on TL 1. A Pick&Place is forbidden when its TL is
empty (rule 6), the part is already mounted (rule 5) or a precedence rule is violated
(rules 1-4); the episode then aborts. The target is every part mounted (the TLs may
hold anything). Episodes start with an empty assembly and every TL uniform in 0..n.

Two views of the same MDP live here:

- :class:`CellModel`, one state vector at a time (the readable reference; the guard,
  the state mapping and the RL adapters use it);
- :class:`StateSpace`, every state at once as a dense array indexed by
  ``mask index * (n+1)^c + belt index`` (belt index ``tl_1 + (n+1) tl_2 + ...``), for
  whole-strategy questions: which states a strategy meets, and exact evaluation.

Both rest on the feasible assembly states of :mod:`sbc.kernel.feasible` (re-exported
here). The compiled learning kernel (``learning.kernel``) is a third, integer-coded copy for
speed; tests check it against this module state by state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from sbc.kernel.errors import CellError, ConfigError, ControlModelError
from sbc.kernel.feasible import MAX_FEASIBLE, count_feasible, feasible_masks
from sbc.kernel.feed import shift_belt
from sbc.kernel.product import Product, validate_tls

__all__ = [
    "COMPLETES",
    "DEFAULT_MAX_CYCLES",
    "FORBIDDEN",
    "MAX_DENSE_STATES",
    "MAX_FEASIBLE",
    "MISSING",
    "NORMAL",
    "TARGET",
    "UNKNOWN_PART",
    "CellModel",
    "State",
    "StateSpace",
    "StepResult",
    "count_feasible",
    "dense_actions",
    "feasible_masks",
    "forbidden_reason",
    "is_action",
    "is_target",
    "matches",
    "mount_violation",
    "next_state",
    "reachable",
    "split_state",
    "state_count",
    "state_space",
    "strategy_table",
    "transitions",
]

State = tuple[int, ...]

#: Default cap on cycles per episode (an episode that never finishes is truncated).
DEFAULT_MAX_CYCLES = 1000


#: The part that arrives on TL 1 after a belt shift is not known in advance: an expected
#: state holds this (negative) value there, and :func:`matches` treats it as a wildcard.
UNKNOWN_PART = -1


# -- the rules and the transition, one state vector at a time --------------------------
def split_state(product: Product, tls: int, state: Sequence[int]) -> tuple[int, State]:
    """Validate a state vector ``[a_1..a_n, tl_1..tl_c]``; return (mounted mask, belt).

    Raises:
        CellError: for a wrong length or values outside their ranges.
    """
    n = product.n_parts
    values = tuple(state)
    if len(values) != n + tls or not all(
        isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values
    ):
        raise CellError(f"state vector: expected {n + tls} integers (n={n}, c={tls}), got {values}")
    mask = 0
    for p, a in enumerate(values[:n], start=1):
        if int(a) not in (0, p):
            raise CellError(f"state vector: a_{p} must be 0 or {p}, got {a}")
        if a:
            mask |= 1 << (p - 1)
    belt = tuple(int(v) for v in values[n:])
    for k, part in enumerate(belt, start=1):
        if not 0 <= part <= n:
            raise CellError(f"state vector: tl_{k} must be a part number 0..{n}, got {part}")
    return mask, belt


def mount_violation(product: Product, part: int, mask: int) -> str | None:
    """Why ``part`` may not be mounted on an assembly holding ``mask`` (None if it may)."""
    if product.can_mount(part, mask):
        return None
    if not 1 <= part <= product.n_parts:
        return f"part {part} is not a part of {product.name!r} (1..{product.n_parts})"
    if mask & (1 << (part - 1)):
        return f"part {part} is already mounted (rule 5)"
    need = product.prerequisite_masks[part - 1] & ~mask
    missing = [p for p in range(1, product.n_parts + 1) if need & (1 << (p - 1))]
    return f"part {part} needs parts {missing} mounted first (precedence, rules 1-4)"


def is_action(tls: int, action: object) -> bool:
    """Whether ``action`` is one of the actions 0..c (an integer, not a bool)."""
    return (
        isinstance(action, int | np.integer)
        and not isinstance(action, bool)
        and 0 <= int(action) <= tls
    )


def forbidden_reason(product: Product, tls: int, state: Sequence[int], action: int) -> str | None:
    """Why ``action`` is forbidden in ``state`` (rules 1-6), or None if it is permitted.

    Raises:
        CellError: for a malformed state vector.
    """
    mask, belt = split_state(product, tls, state)
    if not is_action(tls, action):
        return f"action {action!r}: no such action; expected 0..{tls}"
    if action == 0:
        return None
    part = belt[action - 1]
    if part == 0:
        return f"TL {action} is empty (rule 6)"
    return mount_violation(product, part, mask)


def next_state(
    product: Product, tls: int, state: Sequence[int], action: int, new_part: int
) -> State:
    """The state after a permitted ``action``: the part is mounted and its TL emptied,
    then the belt shifts and ``new_part`` (``UNKNOWN_PART`` if not known) arrives on TL 1.
    The caller checks the action first (:func:`forbidden_reason`)."""
    n = product.n_parts
    sv = [int(v) for v in state]
    if action > 0:
        idx = n + action - 1
        part = sv[idx]
        sv[part - 1] = part
        sv[idx] = 0
    sv[n:] = shift_belt(tuple(sv[n:]), int(new_part))
    return tuple(sv)


def is_target(product: Product, state: Sequence[int]) -> bool:
    """Whether every part is mounted (the TLs may hold anything)."""
    return all(int(state[p - 1]) == p for p in range(1, product.n_parts + 1))


def matches(state: Sequence[int], expected: Sequence[int]) -> bool:
    """Whether an observed state is the expected one (:data:`UNKNOWN_PART` matches any)."""
    return len(state) == len(expected) and all(
        e == UNKNOWN_PART or s == e for s, e in zip(state, expected, strict=True)
    )


@dataclass(frozen=True)
class StepResult:
    """Outcome of one action.

    Attributes:
        state: The next state vector (the unchanged state after a forbidden action).
        completed: True when the action completed the assembly (the target).
        forbidden: True when the action broke a rule (the episode aborts).
    """

    state: State
    completed: bool
    forbidden: bool

    @property
    def terminated(self) -> bool:
        """The episode ends: the assembly is complete or the action was forbidden."""
        return self.completed or self.forbidden


class CellModel:
    """The MDP for one product on a belt with ``tls`` transfer locations, one state at
    a time.

    Args:
        product: The product and its precedence rules.
        tls: Number of transfer locations c >= 1.
    """

    def __init__(self, product: Product, tls: int) -> None:
        self.product = product
        self.tls = validate_tls(tls)
        self.n_parts = product.n_parts
        self.n_actions = tls + 1

    def mask_of(self, state: Sequence[int]) -> int:
        """Bit mask of the mounted parts of a state vector."""
        return self.product.mask_of(state)

    def make_state(self, mask: int, tl_parts: Sequence[int] | NDArray[np.integer]) -> State:
        """The state vector of an assembly mask and a belt allocation."""
        a = tuple((p + 1) if mask >> p & 1 else 0 for p in range(self.n_parts))
        return a + tuple(int(x) for x in tl_parts)

    def is_target(self, state: Sequence[int]) -> bool:
        """Whether every part is mounted (the TLs may hold anything)."""
        return is_target(self.product, state)

    def forbidden_reason(self, state: Sequence[int], action: int) -> str | None:
        """Why ``action`` is forbidden in ``state`` (rules 1-6), or None if permitted."""
        return forbidden_reason(self.product, self.tls, state, action)

    def permitted_actions(self, state: Sequence[int]) -> np.ndarray:
        """Boolean mask over the ``tls + 1`` actions."""
        return np.array(
            [self.forbidden_reason(state, a) is None for a in range(self.n_actions)], dtype=bool
        )

    def start_state(self, rng: np.random.Generator) -> State:
        """Episode start: empty assembly, every TL independently uniform in 0..n."""
        return self.make_state(0, rng.integers(0, self.n_parts + 1, size=self.tls))

    def step(self, state: Sequence[int], action: int, new_part: int) -> StepResult:
        """Apply ``action``, with ``new_part`` arriving on TL 1 afterwards.

        A forbidden action aborts the episode and leaves the state unchanged; a
        permitted one mounts the part, then the belt shifts (``tl_c`` leaves) and
        ``new_part`` arrives on TL 1, as after None.
        """
        if self.forbidden_reason(state, action) is not None:
            return StepResult(tuple(int(v) for v in state), False, True)
        nxt = next_state(self.product, self.tls, state, action, new_part)
        return StepResult(nxt, self.is_target(nxt), False)

    def successors(self, state: Sequence[int], action: int) -> list[State]:
        """Every next state of a permitted ``action``, one per possible new part."""
        return [self.step(state, action, new).state for new in range(self.n_parts + 1)]


#: Largest dense state space the whole-strategy functions take on (about 60 bytes a state).
MAX_DENSE_STATES = 20_000_000

#: Kinds of a dense state under a strategy (see :func:`transitions`).
NORMAL, COMPLETES, FORBIDDEN, MISSING, TARGET = 0, 1, 2, 3, 4


@dataclass(frozen=True, eq=False)
class StateSpace:
    """Every state of one product and belt, as a dense array.

    Attributes:
        product: The product.
        tls: Transfer locations c.
        masks: Feasible assembly masks, sorted (index 0 is the empty assembly, the last
            the complete one).
        up: ``up[i, p]``: index of ``masks[i] | bit(p)``, or -1 where part p+1 cannot be
            mounted on ``masks[i]`` (already mounted or a prerequisite missing).
    """

    product: Product
    tls: int
    masks: np.ndarray
    up: np.ndarray

    @property
    def n_parts(self) -> int:
        return self.product.n_parts

    @property
    def belts(self) -> int:
        """Belt allocations: ``(n + 1)^c``."""
        return (self.n_parts + 1) ** self.tls

    @property
    def size(self) -> int:
        """Dense states: feasible masks times belt allocations."""
        return int(self.masks.shape[0]) * self.belts

    def digits(self, index: np.ndarray) -> np.ndarray:
        """``(len(index), c)`` belt allocations ``tl_1 .. tl_c`` of dense indices."""
        m = self.n_parts + 1
        b = np.asarray(index, dtype=np.int64) % self.belts
        return (b[:, None] // m ** np.arange(self.tls, dtype=np.int64)) % m

    def states(self, index: np.ndarray) -> list[State]:
        """State vectors of dense indices."""
        index = np.asarray(index, dtype=np.int64)
        masks = self.masks[index // self.belts]
        n = self.n_parts
        heads = np.where((masks[:, None] >> np.arange(n)) & 1, np.arange(1, n + 1), 0)
        return list(map(tuple, np.concatenate([heads, self.digits(index)], axis=1).tolist()))

    def index(self, states: Sequence[Sequence[int]]) -> np.ndarray:
        """Dense indices of state vectors (-1 for an assembly that is not feasible)."""
        arr = np.asarray(states, dtype=np.int64).reshape(len(states), self.n_parts + self.tls)
        n, m = self.n_parts, self.n_parts + 1
        masks = ((arr[:, :n] > 0).astype(np.int64) << np.arange(n)).sum(axis=1)
        i = np.searchsorted(self.masks, masks)
        i_ok = np.minimum(i, len(self.masks) - 1)
        ok = self.masks[i_ok] == masks
        belt = (arr[:, n:] * m ** np.arange(self.tls, dtype=np.int64)).sum(axis=1)
        return np.where(ok, i_ok * self.belts + belt, -1)


def state_count(product: Product, tls: int) -> int:
    """States of the MDP with its rules: ``F (n+1)^c``, without enumerating them."""
    return count_feasible(product) * (product.n_parts + 1) ** validate_tls(tls)


@lru_cache(maxsize=16)
def state_space(product: Product, tls: int) -> StateSpace:
    """The (cached) dense state space of a product on ``tls`` TLs.

    Raises:
        ConfigError: beyond :data:`MAX_DENSE_STATES` states (checked before enumerating).
    """
    size = state_count(product, tls)
    if size > MAX_DENSE_STATES:
        raise ConfigError(
            f"{size:,} states for c = {tls} and {product.n_parts} parts are more than a "
            f"whole-strategy computation takes on ({MAX_DENSE_STATES:,}); use fewer TLs or parts"
        )
    masks = np.array(feasible_masks(product), dtype=np.int64)
    index = {int(m): i for i, m in enumerate(masks)}
    n = product.n_parts
    up = np.full((len(masks), n), -1, dtype=np.int64)
    for i, m in enumerate(masks.tolist()):
        for p in range(n):
            if not m >> p & 1:
                up[i, p] = index.get(m | (1 << p), -1)
    return StateSpace(product, tls, masks, up)


def transitions(space: StateSpace, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a strategy leads from every dense state.

    Args:
        space: The state space.
        actions: The strategy's action in every dense state; -1 where it has none.

    Returns:
        ``(kind, block)``. ``kind``: :data:`TARGET` (complete assembly, no action),
        :data:`COMPLETES` (the action completes the assembly), :data:`FORBIDDEN`,
        :data:`MISSING` (no action), or :data:`NORMAL`, whose ``n + 1`` equally likely
        successors are the dense states ``block * (n+1) .. block * (n+1) + n`` (they
        differ only in the new part on TL 1).
    """
    c, m, belts = space.tls, space.n_parts + 1, space.belts
    if space.size > MAX_DENSE_STATES:
        raise ConfigError(
            f"{space.size:,} states for c = {c} and {space.n_parts} parts are more than a "
            f"whole-strategy computation takes on ({MAX_DENSE_STATES:,}); use fewer TLs or parts"
        )
    act = np.asarray(actions, dtype=np.int64).ravel()
    if act.shape != (space.size,):
        raise ValueError(f"expected {space.size} actions, got {act.shape}")
    idx = np.arange(space.size, dtype=np.int64)
    i = idx // belts
    tl = space.digits(idx)
    kind = np.full(space.size, NORMAL, dtype=np.int8)
    pick = act > 0
    a0 = np.clip(act - 1, 0, c - 1)
    part = np.where(pick, tl[idx, a0], 0)
    j = np.where(pick & (part > 0), space.up[i, np.maximum(part - 1, 0)], i)
    j = np.where(pick & (part == 0), -1, j)
    full = len(space.masks) - 1
    kind[pick & (j < 0)] = FORBIDDEN
    kind[pick & (j == full)] = COMPLETES
    kind[act < 0] = MISSING
    kind[i == full] = TARGET
    tl[idx[pick], a0[pick]] = 0  # the picked TL is empty before the belt shifts
    weights = m ** np.arange(c - 1, dtype=np.int64)
    blk = (tl[:, : c - 1] * weights).sum(axis=1) if c > 1 else np.zeros(space.size, np.int64)
    block = np.where(kind == NORMAL, np.maximum(j, 0) * (belts // m) + blk, -1)
    return kind, block


def reachable(space: StateSpace, kind: np.ndarray, block: np.ndarray) -> np.ndarray:
    """Which dense states the strategy can meet from any start state (boolean array)."""
    m = space.n_parts + 1
    seen = np.zeros(space.size, dtype=bool)
    frontier = np.arange(space.belts, dtype=np.int64)  # empty assembly, any belt
    seen[frontier] = True
    while frontier.size:
        blocks = np.unique(block[frontier[kind[frontier] == NORMAL]])
        nxt = (blocks[:, None] * m + np.arange(m)).ravel()
        nxt = nxt[~seen[nxt]]
        seen[nxt] = True
        frontier = nxt
    return seen


def strategy_table(space: StateSpace, actions: np.ndarray, where: str = "strategy") -> dict:
    """``{state: action}`` for every non-target state the strategy can meet.

    Raises:
        ControlModelError: if the strategy picks a forbidden action in, or lacks, a
            state it can reach (the error names ``where`` and the state).
    """
    act = np.asarray(actions, dtype=np.int64).ravel()
    kind, block = transitions(space, act)
    seen = reachable(space, kind, block)
    model = CellModel(space.product, space.tls)
    for bad, what in ((FORBIDDEN, "forbidden"), (MISSING, "missing")):
        hit = np.flatnonzero(seen & (kind == bad))
        if hit.size:
            state = space.states(hit[:1])[0]
            if bad == MISSING:
                raise ControlModelError(
                    f"{where} misses state {list(state)}, which the strategy can reach"
                )
            a = int(act[hit[0]])
            raise ControlModelError(
                f"{where} picks {what} action {a} in reachable state {list(state)}: "
                f"{model.forbidden_reason(state, a)}"
            )
    keep = np.flatnonzero(seen & (kind != TARGET))
    return dict(zip(space.states(keep), act[keep].tolist(), strict=True))


def dense_actions(space: StateSpace, table: dict[State, int]) -> np.ndarray:
    """A strategy table as an action per dense state (-1 where the table has none).

    Raises:
        ControlModelError: for a state whose assembly is not feasible under the rules.
    """
    act = np.full(space.size, -1, dtype=np.int64)
    if table:
        states = list(table)
        idx = space.index(states)
        if (idx < 0).any():
            bad = states[int(np.flatnonzero(idx < 0)[0])]
            raise ControlModelError(f"state {list(bad)}: its assembly breaks the rules")
        act[idx] = np.fromiter(table.values(), dtype=np.int64, count=len(states))
    return act
